"""``hgam-fly fly`` against our simulator started without agents and without a mission, as PX4
SITL would be: real UDP on 127.0.0.1, the mission world in shadow mode inside the agent.

(a) without --arm it refuses, names the flag, and the vehicle stays disarmed with nothing sent;
(b) with --dry-run nothing that changes the vehicle is sent, and the run folder has the setpoints;
(c) with --arm it arms, climbs to its layer and flies the shadow mission's decisions.
"""

from __future__ import annotations

import csv
import json
import subprocess
import sys
import threading
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from hgam_fly.cli import main
from hgam_fly.dynamics.airframe import load_world_scale
from hgam_fly.link.px4 import mode_name
from hgam_fly.mission.world import MissionWorld
from hgam_fly.sim.runner import SimConfig, Simulator, make_fleet
from tests.agent.test_flight import _children, _profile_copy
from tests.sim.fakes import free_base_port


class _Sim:
    """One vehicle behind its endpoint, no mission world: what an external autopilot offers."""

    def __init__(self, lockstep: bool, airborne_m: float = 0.0):
        self.base = free_base_port(1)
        # airborne: armed and flying there, in Hold, as a vehicle a pilot has already taken off
        self.fleet = make_fleet("1m0c", starts_ned_m=np.array([[0.0, 0.0, -airborne_m]]))
        cfg = SimConfig(realtime=not lockstep, period_s=0.05 if lockstep else None, base_port=self.base,
                        bind_base_port=self.base + 2000)
        self.sim = Simulator(self.fleet, cfg)
        self.url = f"udpin://127.0.0.1:{self.base}"
        self.start_ned = self.fleet.snapshot(0).pos_ned_m.copy()

    @property
    def counters(self):
        return self.sim.endpoints[0].counters


@pytest.fixture
def vehicle(request) -> Iterator[_Sim]:
    lockstep, airborne_m = getattr(request, "param", (False, 0.0))
    v = _Sim(lockstep=lockstep, airborne_m=airborne_m)
    thread = v.sim.start_background(max_wall_s=120.0)
    try:
        yield v
    finally:
        v.sim.stop()
        thread.join(10.0)
        v.sim.close()
    assert not thread.is_alive()


def _rows(run_dir: Path) -> list[dict]:
    with open(run_dir / "setpoints.csv", newline="") as f:
        return list(csv.DictReader(f))


def test_without_arm_it_refuses_names_the_flag_and_sends_nothing(vehicle, tmp_path):
    run_dir = tmp_path / "fly"
    done = subprocess.run(
        [sys.executable, "-m", "hgam_fly.cli", "fly", "--connect", vehicle.url, "--role", "muav", "--index", "0",
         "--run-dir", str(run_dir), "--max-wall", "60"],
        capture_output=True, text=True, timeout=120)
    assert done.returncode == 2, done.stderr[-3000:]
    assert "disarmed" in done.stderr and "--arm" in done.stderr and "--dry-run" in done.stderr
    s = vehicle.fleet.snapshot(0)
    assert not s.armed and mode_name(s.main_mode, s.sub_mode) != "OFFBOARD"
    c = vehicle.counters
    assert c.commands == 0 and c.setpoints_accepted == 0 and c.setpoints_rejected == 0
    report = json.loads((run_dir / "agent.json").read_text())
    assert report["exit_reason"].startswith("refused") and report["decisions"] == 0
    assert _rows(run_dir) == []
    assert _children() == []


def test_dry_run_sends_nothing_and_logs_the_setpoints(vehicle, tmp_path, capsys):
    run_dir = tmp_path / "dry"
    # 3 wall seconds in real time: the shadow world steps every 0.5 s, about 6 decisions
    code = main(["fly", "--connect", vehicle.url, "--role", "muav", "--index", "0", "--dry-run",
                 "--run-dir", str(run_dir), "--max-wall", "3"])
    assert code == 1                                      # stopped by --max-wall, not by the mission's end
    c = vehicle.counters
    assert c.commands == 0 and c.setpoints_accepted == 0 and c.setpoints_rejected == 0
    assert c.rx_messages > 0                              # it did talk: parameter reads
    s = vehicle.fleet.snapshot(0)
    assert not s.armed and np.allclose(s.pos_ned_m, vehicle.start_ned, atol=1e-6)
    rows = _rows(run_dir)
    assert len(rows) >= 3 and all(r["sent"] == "0" for r in rows)
    assert [int(r["step"]) for r in rows] == list(range(len(rows)))     # one decision per shadow step
    # the vehicle stands still at the anchor: the layout's start position of UAV 0
    start = MissionWorld("paper-2m1c", 0).start_xy[0]
    assert float(rows[0]["x"]) == pytest.approx(start[0], abs=1e-3)
    assert float(rows[0]["y"]) == pytest.approx(start[1], abs=1e-3)
    speed = load_world_scale("paper").speed_m_s(0.13)
    policy = np.array([[float(r["policy_vn_m_s"]), float(r["policy_ve_m_s"])] for r in rows])
    assert (np.linalg.norm(policy, axis=1) <= speed + 1e-3).all() and np.abs(policy).max() > 0
    shadow = json.loads((run_dir / "shadow.json").read_text())
    assert shadow["dry_run"] and shadow["setpoints_sent"] == 0 and shadow["absent_mates"] == [1, 2]
    assert "dry run, nothing sent" in capsys.readouterr().err


@pytest.mark.parametrize("vehicle", [(True, 0.0)], indirect=True)
def test_with_arm_it_flies_the_shadow_mission(vehicle, tmp_path, capsys):
    """Lockstep: our simulator's clock waits for the agent, so the flight does not depend on load."""
    profile = _profile_copy(tmp_path, max_steps=12)
    run_dir = tmp_path / "armed"
    # greedy flies at full speed from the first step, which the distance check below counts on
    code = main(["fly", "--connect", vehicle.url, "--role", "muav", "--index", "0", "--arm", "--lockstep",
                 "--profile", str(profile), "--policy", "greedy", "--run-dir", str(run_dir), "--max-wall", "90"])
    assert code == 0, capsys.readouterr().err[-3000:]
    report = json.loads((run_dir / "agent.json").read_text())
    assert report["exit_reason"] == "mission ended" and report["last_mission_step"] == 12
    assert report["decisions"] == 12 and report["fallbacks"] == 0
    assert abs(report["alt_at_mission_m"] - 20.0) <= 0.8               # its layer: 1 unit at 20 m per unit
    shadow = json.loads((run_dir / "shadow.json").read_text())
    assert shadow["steps"] == 12 and shadow["cause"] == "time limit" and shadow["absent_mates"] == [1, 2]
    assert shadow["setpoints_sent"] > 12 * 10 // 2                    # 10 control periods per mission step
    rows = _rows(run_dir)
    assert [int(r["step"]) for r in rows] == list(range(12)) and all(r["sent"] == "1" for r in rows)
    # the shadow world saw the vehicle where its telemetry put it: shifted by the anchor's offset
    scale = load_world_scale("paper")
    offset = np.array(shadow["ned_offset_m"])
    s = vehicle.fleet.snapshot(0)
    xy, _ = scale.from_ned_m(s.pos_ned_m + offset)
    last = np.array([float(rows[-1]["x"]), float(rows[-1]["y"])])
    # moved on since by under one step, plus Hold's stopping distance from the mission speed (5.2 m/s
    # at MPC_ACC_HOR 3 m/s2: 4.5 m, 0.23 units): the clock runs on once the agent has said goodbye
    assert np.linalg.norm(xy - last) < 0.13 + 0.23 + 0.05
    start = MissionWorld(str(profile), 0).start_xy[0]
    assert np.linalg.norm(last - start) > 0.5                          # it did fly: 11 steps of up to 0.13
    assert s.armed and mode_name(s.main_mode, s.sub_mode) in ("AUTO.LOITER", "AUTO.LAND")   # Hold, then Land


@pytest.mark.parametrize("vehicle", [(True, 12.0)], indirect=True)
def test_a_vehicle_already_flying_is_flown_without_arm(vehicle, tmp_path):
    profile = _profile_copy(tmp_path, max_steps=6)
    run_dir = tmp_path / "airborne"
    code = main(["fly", "--connect", vehicle.url, "--role", "muav", "--index", "0", "--lockstep",
                 "--profile", str(profile), "--run-dir", str(run_dir), "--max-wall", "90"])
    assert code == 0
    report = json.loads((run_dir / "agent.json").read_text())
    # no arming, no takeoff: from the heartbeat straight to streaming, OFFBOARD and its layer
    assert list(report["phase_at_s"]) == ["connect", "healthy", "armed", "streaming", "offboard", "mission", "ended"]
    assert report["decisions"] == 6 and abs(report["alt_at_mission_m"] - 20.0) <= 0.8


@pytest.mark.parametrize("vehicle", [(True, 12.0)], indirect=True)
def test_when_the_pilot_takes_over_the_agent_stops_and_sends_nothing_more(vehicle, tmp_path):
    from hgam_fly.link.client import VehicleLink

    profile = _profile_copy(tmp_path, max_steps=60)
    run_dir = tmp_path / "takeover"
    took_over: dict[str, int] = {}

    def pilot() -> None:
        """A ground station switching the vehicle to Hold 10 s (vehicle time) into the flight."""
        with VehicleLink(0, target_system=1) as gcs:
            gcs.vehicle_addr = ("127.0.0.1", vehicle.base + 2000)
            for _ in range(6000):
                if vehicle.sim.clock.sim_time_s >= 10.0:
                    break
                threading.Event().wait(0.01)
            gcs.set_hold(timeout_s=2.0)
            took_over["commands"] = vehicle.counters.commands

    thread = threading.Thread(target=pilot)
    thread.start()
    try:
        code = main(["fly", "--connect", vehicle.url, "--role", "muav", "--index", "0", "--lockstep",
                     "--profile", str(profile), "--run-dir", str(run_dir), "--max-wall", "90"])
    finally:
        thread.join(30.0)
    assert code == 1
    report = json.loads((run_dir / "agent.json").read_text())
    assert "took over" in report["exit_reason"] and 0 < report["decisions"] < 60
    assert json.loads((run_dir / "shadow.json").read_text())["taken_over_by"] == "AUTO.LOITER"
    s = vehicle.fleet.snapshot(0)
    assert mode_name(s.main_mode, s.sub_mode) == "AUTO.LOITER" and s.armed     # not landed by the agent
    assert vehicle.counters.commands == took_over["commands"]                  # no Hold, no Land from it
