"""Agents against the simulator over UDP: the start-up sequence, and a short mission flown by a team.

Both run the lockstep clock (time waits for the agents), so they take the same simulated course
however busy the machine is; the mission test spawns real agent processes and is marked slow.
"""

from __future__ import annotations

import json
import math
import os
import threading
from pathlib import Path

import numpy as np
import pytest
import yaml

from hgam_fly.agent.agent import PHASES, Agent, AgentConfig
from hgam_fly.env.batched import BatchedEnv
from hgam_fly.mission.world import MissionWorld
from hgam_fly.profile import load_profile
from hgam_fly.resources import resource_dir
from hgam_fly.sim.runner import SimConfig, Simulator, make_fleet
from hgam_fly.sim.team import TeamError, fly_mission
from hgam_fly.world.observation import observation_specs
from tests.sim.fakes import free_base_port


def _profile_copy(tmp_path: Path, name: str = "paper-2m1c-test", **world) -> Path:
    """paper-2m1c with some ``world`` (and ``team``) fields changed, as a YAML file; under the name
    ``paper-2m1c`` the shipped policies fit it."""
    raw = yaml.safe_load((resource_dir("mission_profiles") / "paper-2m1c.yaml").read_text())
    team = world.pop("team", None)
    if team is not None:
        raw["team"] = team
    raw["world"].update(world)
    raw["name"] = name
    path = tmp_path / "profile.yaml"
    path.write_text(yaml.safe_dump(raw))
    return path


def test_start_up_reaches_offboard_on_the_altitude_layer(tmp_path):
    profile = _profile_copy(tmp_path, team="1m0c", max_steps=24)
    mission = MissionWorld(str(profile), 0)
    base = free_base_port(1)
    fleet = make_fleet("1m0c", starts_ned_m=mission.start_ned_m(), geofence_ned_m=mission.geofence_ned_m)
    cfg = SimConfig(realtime=False, period_s=0.05, base_port=base, bind_base_port=base + 2000)
    agent = Agent(AgentConfig(connect=f"udpin://127.0.0.1:{base}", index=0, profile=str(profile), lockstep=True,
                              max_wall_s=60.0))
    agent.open()                                   # bound before the vehicle's first frame
    with Simulator(fleet, cfg, mission=mission) as sim:
        thread = sim.start_background(max_wall_s=60.0)
        try:
            report = agent.run()
        finally:
            sim.stop()
            thread.join(10.0)
    at = report.phase_at_s
    order = [p for p in PHASES if p in at]
    start_up = list(PHASES[: PHASES.index("mission") + 1])
    assert order[:len(start_up)] == start_up                            # every step, once, in order
    assert order[len(start_up):] in ([], ["ended"])                     # "ended": it saw the last status
    assert [at[p] for p in order] == sorted(at[p] for p in order)
    assert math.isfinite(report.offboard_at_s)
    assert report.layer_alt_m == pytest.approx(20.0)                    # 1.0 unit at 20 m per unit
    assert abs(report.alt_at_mission_m - 20.0) <= 0.8                   # within NAV_MC_ALT_RAD, in OFFBOARD
    assert report.decisions > 0 and report.last_mission_step == 23 and report.exit_reason == "mission ended"
    assert sim.result.lockstep_timeouts == 0
    assert not any(t.name == "hgam-sim" and t.is_alive() for t in threading.enumerate())


def _children() -> list[int]:
    """Processes whose parent is this one (Linux /proc), but for the agents' fork server, which
    lives as long as this process (hgam_fly.agent.launcher); its agents are its children."""
    from hgam_fly.agent.launcher import AgentLauncher

    server = AgentLauncher.server_pid()
    out = _children_of(server) if server is not None else []
    return out + [pid for pid in _children_of(os.getpid()) if pid != server]


def _children_of(parent: int) -> list[int]:
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == parent:
            out.append(int(stat.parent.name))
    return out


def test_an_agent_that_cannot_start_fails_the_run_and_leaves_no_process(tmp_path):
    base = free_base_port(3)
    with pytest.raises(TeamError, match="before it was ready"):
        fly_mission(_profile_copy(tmp_path, max_steps=10), policy="no-such-policy", base_port=base,
                    bind_base_port=base + 2000, tlog_dir=tmp_path / "runs", agent_start_timeout_s=60.0)
    assert _children() == []


def _gone(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    return False


@pytest.mark.slow
def test_a_short_mission_flown_by_greedy_agents_ends_with_metrics_and_no_process_left(tmp_path):
    profile = _profile_copy(tmp_path, max_steps=60)
    base = free_base_port(3)
    result = fly_mission(profile, policy="greedy", seed=0, lockstep=True, base_port=base, bind_base_port=base + 2000,
                         tlog_dir=tmp_path / "runs", max_wall_s=120.0, log_decisions=True)
    assert result.ended and result.steps == 60 and result.cause == "time limit"
    assert set(result.metrics) == {"C", "omega", "upsilon", "D", "F"}
    assert result.metrics["C"] > 0                                      # the MUAVs collected on their layers
    assert result.lockstep_timeouts == 0
    assert len(result.tlogs) == 3 and all(p.stat().st_size > 0 for p in result.tlogs)
    assert all(code is not None for code in result.exit_codes) and all(_gone(pid) for pid in result.pids)
    assert _children() == []
    # the first decision saw what the batched env's first observation holds: every mate known
    # (the team radio runs during the climb), the same lasers, neighbours, team block and map
    prof = load_profile(profile)
    first = BatchedEnv(prof, num_envs=1, seed=0, auto_reset=False).reset(seeds=np.array([0]))
    for i in range(len(result.agents)):
        log = np.load(result.run_dir / f"decisions-{i}.npz")
        world = first.muav[0, i] if i < 2 else first.cuav[0, i - 2]
        np.testing.assert_allclose(log["obs"][0], world, atol=2e-3, err_msg=f"UAV {i}'s first observation")
        np.testing.assert_array_equal(log["mask"][0], first.graph_mask[0, i])
    for i, rep in enumerate(result.agents):
        assert rep is not None and rep["index"] == i and rep["decisions"] > 0, rep
        assert rep["exit_reason"] == "mission ended" and rep["fallbacks"] == 0
        # every step decided on the lasers, PoIs and status the vehicle pushed, none requested
        assert rep["steps_pushed"] >= rep["decisions"] == 60
        log = np.load(result.run_dir / f"decisions-{i}.npz")       # every decision, one per step
        np.testing.assert_array_equal(log["step"], np.arange(60))
        size = observation_specs(prof)["muav" if i < 2 else "cuav"].size
        assert log["obs"].shape == (60, size) and log["graph"].shape[:2] == (60, 2) and log["mask"].shape == (60, 2)
        assert np.isfinite(log["obs"]).all() and (np.abs(log["action"]) <= 1.0).all()
        speed = np.hypot(log["cmd_ne_m_s"][:, 0], log["cmd_ne_m_s"][:, 1])
        # never above the mission speed, but for the QP solver's tolerance
        assert 0 < speed.max() <= 1.001 * np.hypot(*log["policy_ne_m_s"].T).max()
    assert (result.run_dir / "metrics.json").is_file()


@pytest.mark.slow
def test_the_pre_planned_mission_flies_over_mavlink_too(tmp_path):
    """``--policy planner``: each agent plans the episode's layout before take-off and flies its part."""
    profile = _profile_copy(tmp_path, max_steps=60)
    base = free_base_port(3)
    result = fly_mission(profile, policy="planner", seed=0, lockstep=True, base_port=base, bind_base_port=base + 2000,
                         tlog_dir=tmp_path / "runs", max_wall_s=120.0)
    assert result.ended and result.steps == 60 and result.cause == "time limit"
    assert result.metrics["C"] > 0.1                       # both MUAVs flew their routes and collected
    for rep in result.agents:
        assert rep["policy"] == "planner" and rep["exit_reason"] == "mission ended" and rep["decisions"] == 60


@pytest.mark.slow
def test_hgam_fly_sim_front_door_flies_a_short_mission_with_the_default_policy(tmp_path, capsys):
    """``hgam-fly sim --uavs 2m1c`` end to end (short horizon), no --policy: the shipped HGAM flies,
    metrics are printed, the run folder is written and the JSON is strict."""
    from hgam_fly.cli import main

    profile = _profile_copy(tmp_path, name="paper-2m1c", max_steps=30)
    out_json = tmp_path / "sim.json"
    code = main(["sim", "--uavs", "2m1c", "--profile", str(profile),
                 "--tlog-dir", str(tmp_path / "runs"), "--json", str(out_json)])
    assert code == 0
    captured = capsys.readouterr()
    assert "30/30 steps" in captured.out and "C " in captured.out
    assert "policy: hgam" in captured.err
    payload = json.loads(out_json.read_text(), parse_constant=_refuse)
    assert payload["policy"] == "hgam"
    episode = payload["episodes"][0]
    assert episode["steps"] == 30 and 0.0 <= episode["metrics"]["C"] <= 1.0
    run_dir = Path(episode["run_dir"])
    metrics = json.loads((run_dir / "metrics.json").read_text(), parse_constant=_refuse)
    assert [a["policy"] for a in metrics["agents"]] == ["hgam"] * 3
    # each agent saw the last step and ended by itself, its vehicle answering Hold and Land
    assert [a["exit_reason"] for a in metrics["agents"]] == ["mission ended"] * 3
    assert [v["mode"] for v in metrics["final_vehicles"]] == ["AUTO.LAND"] * 3
    assert (run_dir / "trajectory.png").is_file()
    assert len(list(run_dir.glob("*.tlog"))) == 3


def _refuse(constant: str):
    raise ValueError(f"{constant} is not JSON")


@pytest.mark.slow
def test_holding_the_setpoint_between_decisions_flies_the_same_mission(tmp_path):
    """The agents' lockstep holds (HGAM_LOCKSTEP.hold_until_step) leave the clock free between
    decisions; the vehicles fly the same course, to the last bit of their final positions."""
    profile = _profile_copy(tmp_path, max_steps=40)
    runs = {}
    for hold in (False, True):
        base = free_base_port(3)
        runs[hold] = fly_mission(profile, policy="hgam", seed=0, lockstep=True, base_port=base,
                                 bind_base_port=base + 2000, tlog_dir=tmp_path / f"runs-{hold}", max_wall_s=120.0,
                                 agent_args=() if hold else ("--no-lockstep-hold",))
    plain, held = runs[False], runs[True]
    assert plain.steps == held.steps == 40 and plain.lockstep_timeouts == held.lockstep_timeouts == 0
    assert plain.metrics == held.metrics
    assert [v["pos_ned_m"] for v in plain.final_vehicles] == [v["pos_ned_m"] for v in held.final_vehicles]
    assert all(rep["steps_held"] == 0 for rep in plain.agents)
    # 10 periods a mission step: the hold answers 8 of them after every decision but the last
    assert all(rep["steps_held"] >= 8 * 38 for rep in held.agents)
    assert sum(c["lockstep_holds"] for c in held.sim.counters) >= 3 * 38


def test_an_agent_ends_its_hold_when_the_heartbeat_shows_another_arming_state_or_mode():
    """The simulator ends a hold when the vehicle's arming state or mode changes; the agent sees
    the same change in the HEARTBEAT sent with that step and answers the steps again."""
    from hgam_fly.link.dialect import load_dialect

    m = load_dialect()
    agent = Agent(AgentConfig(index=0, profile="paper-2m1c", policy="greedy", lockstep=True))
    offboard = m.MAVLink_heartbeat_message(2, 12, 128 | 1, 6 << 16, 4, 3)      # armed, OFFBOARD
    agent._on_message(offboard)
    agent._held, agent._answered = (10, (128, 6 << 16)), 18
    agent._on_message(offboard)                                                 # the same: still held
    assert agent._answered == 18 and agent._held is not None
    agent._on_message(m.MAVLink_heartbeat_message(2, 12, 128 | 1, (4 << 16) | (3 << 24), 4, 3))   # Hold
    assert agent._answered == 10 and agent._held is None
