"""AUTO.MISSION on the fleet: items flown as PX4's navigator flies them, with numbers from the airframe
(sih-quad: NAV_ACC_RAD 2 m, NAV_MC_ALT_RAD 0.8 m, MIS_TAKEOFF_ALT 2.5 m, MPC_XY_CRUISE 5 m/s); the
commands that start, pause and move a mission; the offset and body frames of offboard setpoints."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hgam_fly.link.px4 import (
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_CMD_DO_SET_MISSION_CURRENT,
    MAV_CMD_DO_SET_MODE,
    MAV_CMD_MISSION_START,
    MAV_FRAME_BODY_NED,
    MAV_FRAME_BODY_OFFSET_NED,
    MAV_FRAME_LOCAL_OFFSET_NED,
    MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    MAV_RESULT_FAILED,
    PX4_AUTO_SUB,
    PX4_MAIN,
)
from hgam_fly.sim.fleet import Fleet
from hgam_fly.sim.navigator import (
    MISSION_STATE_ACTIVE,
    MISSION_STATE_COMPLETE,
    MISSION_STATE_NOT_STARTED,
    MISSION_STATE_PAUSED,
    NavItem,
)

AUTO, OFFBOARD = PX4_MAIN["AUTO"], PX4_MAIN["OFFBOARD"]
MISSION, HOLD, RTL = PX4_AUTO_SUB["MISSION"], PX4_AUTO_SUB["LOITER"], PX4_AUTO_SUB["RTL"]
DT = 0.02
POS_ONLY = 0xDF8


def start(f: Fleet, first: float = -1, i: int = 0) -> int:
    return f.command_long(i, MAV_CMD_MISSION_START, (first, 0, 0, 0, 0, 0, 0))


def set_mode(f: Fleet, main: int, sub: int = 0) -> int:
    return f.command_long(0, MAV_CMD_DO_SET_MODE, (MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, main, sub, 0, 0, 0, 0))


def fly(f: Fleet, seconds: float, until=None):
    """Step ``seconds``; returns (times, positions, reached (seq, time)) and stops early at ``until()``."""
    ts, ps, reached = [], [], []
    for _ in range(round(seconds / DT)):
        f.step(DT)
        ts.append(f.time_s)
        ps.append(f.pos_ned_m[0].copy())
        reached += [(seq, f.time_s) for seq in f.pop_reached(0)]
        if until is not None and until():
            break
    return np.array(ts), np.array(ps), reached


def done(f: Fleet):
    return lambda: f.mission_progress(0)[2] == MISSION_STATE_COMPLETE


def test_from_the_ground_the_vehicle_climbs_first_then_flies_to_the_point_and_holds_there_in_mission():
    f = Fleet(1)
    f.set_mission(0, [NavItem.waypoint(0, 20.0, 0.0, 10.0)])
    assert f.mission_progress(0) == (0, 1, MISSION_STATE_NOT_STARTED)
    assert start(f) == MAV_RESULT_ACCEPTED and f.armed[0]                   # MISSION_START arms, as PX4's
    _ts, ps, reached = fly(f, 60.0, done(f))
    climbing = ps[:, 2] > -10.0 + 0.8
    assert np.abs(ps[climbing, 0]).max() < 0.5                              # straight up first
    assert [seq for seq, _ in reached] == [0]
    assert math.hypot(ps[-1, 0] - 20.0, ps[-1, 1]) <= 2.0 and abs(ps[-1, 2] + 10.0) <= 0.8
    _, held, _ = fly(f, 5.0)
    assert (f.main_mode[0], f.sub_mode[0]) == (AUTO, MISSION)               # PX4 stays in Mission at the end
    assert np.abs(held[-50:, :2] - [20.0, 0.0]).max() < 2.0 and f.mission_progress(0) == (0, 1, MISSION_STATE_COMPLETE)


def test_hold_time_speed_item_and_reached_order():
    f = Fleet(1)
    f.set_mission(0, [NavItem.takeoff(0, 10.0), NavItem.waypoint(1, 10.0, 0.0, 10.0, hold_s=3.0),
                      NavItem(2, "speed", speed_m_s=2.0), NavItem.waypoint(3, 50.0, 0.0, 10.0)])
    start(f)
    ts, ps, reached = fly(f, 120.0, done(f))
    assert [seq for seq, _ in reached] == [0, 1, 2, 3]
    t1 = dict(reached)[1]
    arrived = ts[np.flatnonzero(np.hypot(ps[:, 0] - 10.0, ps[:, 1]) <= 2.0)[0]]
    assert 3.0 <= t1 - arrived < 3.0 + 0.1                                   # held 3 s at the point
    leg = (ps[:, 0] > 20.0) & (ps[:, 0] < 40.0)
    speed = np.diff(ps[leg, 0]) / DT
    assert speed.mean() == pytest.approx(2.0, rel=0.05)                     # DO_CHANGE_SPEED 2 m/s, not 5


def test_a_land_item_lands_on_its_point_and_disarms_and_a_return_item_hands_over_to_return():
    f = Fleet(1)
    f.set_mission(0, [NavItem.takeoff(0, 8.0), NavItem(1, "land", north_m=15.0, east_m=5.0)])
    start(f)
    fly(f, 90.0, done(f))
    assert f.landed[0] and not f.armed[0]
    np.testing.assert_allclose(f.pos_ned_m[0, :2], [15.0, 5.0], atol=0.5)
    g = Fleet(1)
    g.set_mission(0, [NavItem.takeoff(0, 8.0), NavItem(1, "return")])
    start(g)
    fly(g, 30.0, lambda: g.sub_mode[0] == RTL)
    assert (g.main_mode[0], g.sub_mode[0]) == (AUTO, RTL) and g.mission_progress(0)[2] == MISSION_STATE_COMPLETE


def test_hold_pauses_the_mission_and_mission_mode_resumes_the_same_item():
    f = Fleet(1)
    f.set_mission(0, [NavItem.takeoff(0, 10.0), NavItem.waypoint(1, 60.0, 0.0, 10.0)])
    start(f)
    fly(f, 60.0, lambda: f.pos_ned_m[0, 0] > 20.0)
    assert f.mission_progress(0) == (1, 2, MISSION_STATE_ACTIVE)
    assert set_mode(f, AUTO, HOLD) == MAV_RESULT_ACCEPTED
    _, ps, _ = fly(f, 6.0)
    assert f.mission_progress(0) == (1, 2, MISSION_STATE_PAUSED) and np.ptp(ps[-50:, 0]) < 0.2
    assert set_mode(f, AUTO, MISSION) == MAV_RESULT_ACCEPTED
    _, ps, reached = fly(f, 60.0, done(f))
    assert [seq for seq, _ in reached] == [1] and ps[-1, 0] == pytest.approx(60.0, abs=2.0)


def test_mission_commands_are_refused_as_px4_refuses_them():
    f = Fleet(1)
    assert start(f) == MAV_RESULT_DENIED                                    # no mission
    assert set_mode(f, AUTO, MISSION) == MAV_RESULT_DENIED
    f.set_mission(0, [NavItem.takeoff(0, 5.0), NavItem.waypoint(1, 5.0, 0.0, 5.0)])
    assert start(f, first=2) == MAV_RESULT_DENIED and not f.armed[0]        # no item 2
    assert set_mode(f, AUTO, MISSION) == MAV_RESULT_ACCEPTED and not f.armed[0]   # disarmed: it waits
    setcur = lambda seq, reset=0.0: f.command_long(0, MAV_CMD_DO_SET_MISSION_CURRENT, (seq, reset, 0, 0, 0, 0, 0))  # noqa: E731
    assert setcur(2) == MAV_RESULT_FAILED and setcur(0, reset=3.0) == MAV_RESULT_DENIED
    assert setcur(1) == MAV_RESULT_ACCEPTED and f.mission_progress(0)[0] == 1
    assert f.command_long(0, MAV_CMD_COMPONENT_ARM_DISARM, (1, 0, 0, 0, 0, 0, 0)) == MAV_RESULT_ACCEPTED
    _, _, reached = fly(f, 40.0, done(f))
    assert [seq for seq, _ in reached] == [1]                               # flown from item 1


def test_offset_and_body_frames():
    start_pos = np.array([[3.0, 4.0, -10.0]])
    f = Fleet(1, start_ned_m=start_pos)
    f.bodies.att[0, 2] = math.pi / 2                                        # facing east
    nan3 = (math.nan,) * 3
    assert f.set_position_target_local_ned(0, MAV_FRAME_LOCAL_OFFSET_NED, POS_ONLY, (5.0, 0.0, -1.0), nan3, nan3,
                                           0.0, 0.0)
    np.testing.assert_allclose(f._ob_pos[0], [8.0, 4.0, -11.0])
    assert f.set_position_target_local_ned(0, MAV_FRAME_BODY_OFFSET_NED, POS_ONLY, (5.0, 0.0, 0.0), nan3, nan3,
                                           0.0, 0.0)
    np.testing.assert_allclose(f._ob_pos[0], [3.0, 9.0, -10.0], atol=1e-9)   # forward is east
    # PX4 reads no position in BODY_NED, and velocity all three or none
    assert not f.set_position_target_local_ned(0, MAV_FRAME_BODY_NED, POS_ONLY, (5.0, 0.0, 0.0), nan3, nan3, 0.0, 0.0)
    assert not f.set_position_target_local_ned(0, MAV_FRAME_BODY_NED, 0xDC7 | 0x20, nan3, (1.0, 0.0, 0.0), nan3,
                                               0.0, 0.0)
