"""Failures through the real simulator and agent processes: an agent killed mid-mission."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hgam_fly.sim.team import fly_mission
from tests.agent.test_flight import _children, _gone, _profile_copy
from tests.sim.fakes import free_base_port


@pytest.mark.slow
def test_a_killed_agents_vehicle_holds_and_the_others_fly_on_without_collision(tmp_path):
    profile = _profile_copy(tmp_path, max_steps=100)
    base = free_base_port(3)
    # MUAV 1 gets SIGKILL at step 40 (about 20 steps into its mission after the climb): no
    # Hold, no Land, its setpoints just stop
    result = fly_mission(profile, policy="greedy", seed=0, lockstep=True, base_port=base, bind_base_port=base + 2000,
                         tlog_dir=tmp_path / "runs", max_wall_s=180.0, kill_at_step={1: 40})
    kill = result.killed[1]
    assert 40 <= kill["step"] <= 45 and kill["mode"] == "OFFBOARD"
    assert result.exit_codes[1] == -9
    # the mission ran to its end, and nobody collided or ran dry
    assert result.ended and result.steps == 100 and result.cause == "time limit"
    assert all(v["alive"] for v in result.final_vehicles)
    assert result.lockstep_timeouts == 0                    # released from the clock, not waited for
    # its vehicle: PX4's offboard-loss failsafe, Hold, stopped on its layer close to where it was
    held = result.final_vehicles[1]
    assert held["mode"] == "AUTO.LOITER" and held["failsafe"] == "offboard_loss" and held["armed"]
    assert held["speed_m_s"] < 0.3
    drift_m = math.dist(held["pos_ned_m"][:2], kill["pos_ned_m"][:2])
    # COM_OF_LOSS_T (1 s) at the mission speed 5.2 m/s, then braking at MPC_ACC_HOR 3 m/s^2 (4.5 m),
    # 9.7 m in all (measured 9.9 m: the velocity loop lags the braking), with a step's travel to spare
    assert drift_m < 5.2 * 1.0 + 5.2**2 / (2 * 3.0) + 2.6
    assert abs(-held["pos_ned_m"][2] - 35.0) < 2.0           # UAV 1's layer: 1.75 units at 20 m
    # the others carried on to the end of the mission
    for i in (0, 2):
        rep = result.agents[i]
        assert rep["exit_reason"] == "mission ended" and rep["last_mission_step"] == 99, rep
        assert rep["decisions"] > 50 and rep["fallbacks"] == 0
    assert result.agents[1] is None                         # killed: it wrote no report
    assert np.isfinite(result.metrics["C"]) and result.metrics["C"] > 0
    assert all(_gone(pid) for pid in result.pids) and _children() == []
