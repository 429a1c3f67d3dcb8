"""The pre-planned mission as autopilot missions: the path simplification worked by hand, plan files
read back (and refused when they cannot be flown), and, slow, a whole episode flown from the .plan
files ``hgam-fly plan`` writes, uploaded over MAVLink and flown in AUTO.MISSION with no agent."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from hgam_fly.baselines.planner.autopilot import path_keyframes, simplify
from hgam_fly.errors import PlanFileError
from hgam_fly.link.mission_client import MissionItemInt
from hgam_fly.link.qgc_plan import read_plan, write_plan


def test_simplify_keeps_corners_and_whatever_an_obstacle_needs():
    line = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [3.0, 0.0], [3.0, 1.0], [3.0, 2.0]])
    assert simplify(line, 0.1).tolist() == [0, 3, 5]                    # the L's corner only
    assert simplify(line, 5.0).tolist() == [0, 5]                       # everything within 5
    blocked = lambda a, b: not (a[0] == 0.0 and b[0] == 3.0 and b[1] == 2.0)   # noqa: E731  the diagonal hits
    assert simplify(line, 5.0, blocked).tolist() == [0, 3, 5]


def test_path_keyframes_turn_hovers_into_hold_steps():
    # 0 -> 2 along x in two steps, hover 3 steps, then 1 up in y
    path = np.array([[0, 0], [1, 0], [2, 0], [2, 0], [2, 0], [2, 0], [2, 1]], float)
    frames = path_keyframes(path, end=6, tolerance=0.1)
    assert [(f[0].tolist(), f[1]) for f in frames] == [([2.0, 0.0], 3), ([2.0, 1.0], 0)]
    start_hover = path_keyframes(np.array([[0, 0], [0, 0], [1, 0]], float), end=2, tolerance=0.1)
    assert [(f[0].tolist(), f[1]) for f in start_hover] == [([0.0, 0.0], 1), ([1.0, 0.0], 0)]


def test_a_plan_file_round_trips_and_bad_ones_are_refused_with_the_item_named(tmp_path):
    items = [MissionItemInt.takeoff(20.0), MissionItemInt.speed(5.2),
             MissionItemInt.waypoint(47.3981, 8.5461, 20.0, hold_s=2.5, accept_m=1.3),
             MissionItemInt.loiter_time(47.3982, 8.5462, 20.0, 4.0)]
    path = write_plan(tmp_path / "v.plan", items, (47.3977, 8.5456, 0.0), 5.2)
    doc = json.loads(path.read_text())                                   # strict JSON: NaN is null
    assert doc["fileType"] == "Plan" and doc["mission"]["items"][2]["params"][3] is None
    back = read_plan(path)
    assert [(b.command, b.frame, b.x, b.y, b.z, b.param1) for b in back] == [
        (it.command, it.frame, it.x, it.y, it.z, it.param1) for it in items]
    assert math.isnan(back[2].param4)
    doc["mission"]["items"].append({"type": "ComplexItem", "complexItemType": "survey"})
    (tmp_path / "survey.plan").write_text(json.dumps(doc))
    with pytest.raises(PlanFileError, match="item 4 is a 'survey'"):
        read_plan(tmp_path / "survey.plan")
    (tmp_path / "bad.plan").write_text("{not json")
    with pytest.raises(PlanFileError, match=r"bad\.plan"):
        read_plan(tmp_path / "bad.plan")


@pytest.mark.slow
def test_hgam_fly_plan_files_are_flown_to_the_end_as_autopilot_missions(tmp_path):
    from hgam_fly.cli import main
    from hgam_fly.sim.mission_flight import fly_autopilot_missions
    from tests.sim.fakes import free_base_port

    assert main(["plan", "--seed", "10004", "--out", str(tmp_path / "plans")]) == 0
    files = sorted(p.name for p in (tmp_path / "plans").glob("*.plan"))
    assert files == ["vehicle-1.plan", "vehicle-2.plan", "vehicle-3.plan"]
    base = free_base_port(3)
    result = fly_autopilot_missions("paper-2m1c", seed=10004, plan_dir=tmp_path / "plans", tlog_dir=tmp_path,
                                    base_port=base, bind_base_port=base + 2000, max_wall_s=240.0)
    assert result.cause == "time limit" and result.lockstep_timeouts == 0
    assert result.metrics["C"] >= 0.95
    assert all(v["mode"] == "AUTO.MISSION" and v["alive"] for v in result.final_vehicles)
    for counters in result.sim.counters:
        assert counters["handler_errors"] == 0 and counters["dropped"] == 0
