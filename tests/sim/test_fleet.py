"""The fleet's emulated PX4 autopilot: modes, arming, offboard, failsafes, and the velocity loop.

Numbers worked out by hand from the airframe (sih-quad): braking from 5 m/s at MPC_ACC_HOR 3 m/s^2
takes 25 / 6 = 4.2 m; hover draws 10 A + 0.5 A avionics from a 5 Ah (18 000 As) pack, so a minute
of hover uses 630 / 18 000 = 3.5% of it.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from numba import njit

from hgam_fly.bench.sim_bench import format_sim_bench, plot_step_response, run_fleet_bench, step_response
from hgam_fly.errors import EnvUsageError
from hgam_fly.link.px4 import (
    ARM_DISARM_FORCE,
    LANDED_IN_AIR,
    LANDED_LANDING,
    LANDED_ON_GROUND,
    LANDED_TAKEOFF,
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_CMD_DO_SET_MODE,
    MAV_CMD_NAV_LAND,
    MAV_CMD_NAV_RETURN_TO_LAUNCH,
    MAV_CMD_NAV_TAKEOFF,
    MAV_FRAME_BODY_NED,
    MAV_FRAME_LOCAL_NED,
    MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    MAV_PARAM_TYPE_INT32,
    MAV_PARAM_TYPE_REAL32,
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    MAV_RESULT_TEMPORARILY_REJECTED,
    MAV_RESULT_UNSUPPORTED,
    PX4_AUTO_SUB,
    PX4_MAIN,
    TYPEMASK_VELOCITY_NED,
    decode_custom_mode,
    encode_custom_mode,
)
from hgam_fly.sim import autopilot
from hgam_fly.sim.fleet import Fleet
from hgam_fly.sim.fleet_api import FleetApi

NAN = math.nan
ZERO = np.zeros(3)
AUTO, OFFBOARD = PX4_MAIN["AUTO"], PX4_MAIN["OFFBOARD"]
HOLD, TAKEOFF, RTL, LAND = PX4_AUTO_SUB["LOITER"], PX4_AUTO_SUB["TAKEOFF"], PX4_AUTO_SUB["RTL"], PX4_AUTO_SUB["LAND"]
POS_MASK = 0xDF8          # position only (MAVSDK set_position_ned: pos + yaw)


# --- helpers ---------------------------------------------------------------------------------
def flying(n: int = 1, alt_m: float = 10.0, north_m: float = 0.0, **kw) -> Fleet:
    start = np.zeros((n, 3))
    start[:, 0] = north_m
    start[:, 1] = 5.0 * np.arange(n)
    start[:, 2] = -alt_m
    return Fleet(n_vehicles=n, start_ned_m=start, **kw)


def arm(f: Fleet, i: int = 0, force: bool = False) -> int:
    return f.command_long(i, MAV_CMD_COMPONENT_ARM_DISARM, (1, ARM_DISARM_FORCE if force else 0, 0, 0, 0, 0, 0))


def disarm(f: Fleet, i: int = 0, force: bool = False) -> int:
    return f.command_long(i, MAV_CMD_COMPONENT_ARM_DISARM, (0, ARM_DISARM_FORCE if force else 0, 0, 0, 0, 0, 0))


def set_mode(f: Fleet, main: int, sub: int = 0, i: int = 0) -> int:
    return f.command_long(i, MAV_CMD_DO_SET_MODE, (MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, main, sub, 0, 0, 0, 0))


def send_vel(f: Fleet, vel, i: int = 0, frame: int = MAV_FRAME_LOCAL_NED, yaw: float = 0.0) -> bool:
    return f.set_position_target_local_ned(i, frame, TYPEMASK_VELOCITY_NED, ZERO, np.asarray(vel, float), ZERO,
                                           yaw, 0.0)


def stream(f: Fleet, seconds: float, vel, i: int = 0, **kw) -> None:
    """Send the velocity setpoint at 20 Hz (MAVSDK's rate) while stepping the fleet."""
    for _ in range(round(seconds / 0.05)):
        assert send_vel(f, vel, i, **kw)
        f.step(0.05)


def in_mode(f: Fleet, main: int, sub: int = 0, i: int = 0) -> bool:
    s = f.snapshot(i)
    return (s.main_mode, s.sub_mode) == (main, sub)


def offboard(f: Fleet, vel=(0.0, 0.0, 0.0), i: int = 0) -> None:
    assert send_vel(f, vel, i)
    assert set_mode(f, OFFBOARD, 0, i) == MAV_RESULT_ACCEPTED


# --- the seam ----------------------------------------------------------------------------------
def test_fleet_implements_the_api():
    f = Fleet(2)
    api: FleetApi = f
    assert api.n_vehicles == 2 and api.time_s == 0.0
    assert {"MPC_XY_VEL_MAX", "COM_OF_LOSS_T", "MPC_TILTMAX_AIR", "GF_ACTION"} <= set(api.param_names())
    snap = api.snapshot(1)
    assert snap.landed_state == LANDED_ON_GROUND and not snap.armed and snap.healthy and snap.armable
    np.testing.assert_allclose(snap.pos_ned_m, [0.0, 2.0, 0.0])
    with pytest.raises(EnvUsageError, match="vehicle index 2 is out of range"):
        api.snapshot(2)


def test_custom_mode_encoding_both_ways():
    assert encode_custom_mode(OFFBOARD) == 6 << 16 == 393216
    assert encode_custom_mode(AUTO, HOLD) == (4 << 16) | (3 << 24) == 50593792
    for main in PX4_MAIN.values():
        assert decode_custom_mode(encode_custom_mode(main)) == (main, 0)
    for sub in PX4_AUTO_SUB.values():
        assert decode_custom_mode(encode_custom_mode(AUTO, sub)) == (AUTO, sub)
    # the vehicle reports what a DO_SET_MODE carrying a decoded custom mode asked for
    f = flying()
    for main, sub in [(AUTO, LAND), (AUTO, HOLD), (AUTO, RTL)]:
        assert set_mode(f, *decode_custom_mode(encode_custom_mode(main, sub))) == MAV_RESULT_ACCEPTED
        snap = f.snapshot(0)
        assert encode_custom_mode(snap.main_mode, snap.sub_mode) == encode_custom_mode(main, sub)


def test_set_mode_refuses_what_the_simulator_cannot_do():
    f = flying()
    assert f.command_long(0, MAV_CMD_DO_SET_MODE, (0, AUTO, HOLD, 0, 0, 0, 0)) == MAV_RESULT_UNSUPPORTED
    assert set_mode(f, PX4_MAIN["POSCTL"]) == MAV_RESULT_DENIED         # needs sticks
    assert set_mode(f, AUTO, PX4_AUTO_SUB["MISSION"]) == MAV_RESULT_DENIED
    assert set_mode(f, 42) == MAV_RESULT_UNSUPPORTED
    assert f.command_long(0, 31000, (0,) * 7) == MAV_RESULT_UNSUPPORTED
    assert in_mode(f, AUTO, HOLD)


# --- dynamics through the autopilot -------------------------------------------------------------
def test_hover_holds_altitude_and_does_not_drift_without_wind():
    f = flying(alt_m=10.0)
    z = []
    for _ in range(300):                                # 30 s
        f.step(0.1)
        z.append(f.pos_ned_m[0, 2])
    assert np.ptp(z) < 0.01 and abs(z[-1] + 10.0) < 0.005
    assert np.abs(f.pos_ned_m[0, :2]).max() < 1e-3
    assert f.bodies.thrust[0] == pytest.approx(9.80665 / 20.0, rel=1e-3)   # thrust equals weight


def test_velocity_step_rises_in_time_without_overshoot(tmp_path):
    r = step_response(speed_m_s=5.0, seconds=6.0)
    assert r["rise_time_s"] is not None and r["rise_time_s"] <= 2.5
    assert r["overshoot"] <= 0.10
    assert abs(r["final_m_s"] - 5.0) < 0.1
    assert r["t_s"].shape == r["v_m_s"].shape and r["t_s"][0] == 0.0 and r["v_m_s"][0] == pytest.approx(0, abs=1e-6)
    assert "90% at" in format_sim_bench(step=r)
    png = plot_step_response([r], tmp_path / "step.png")
    assert png.stat().st_size > 1000


def test_wind_is_rejected_by_the_integrators_and_gusts_by_the_loop():
    f = flying(wind=np.array([0.0, 3.0, 0.0]))          # 3 m/s from the west
    f.step(20.0)
    assert np.abs(f.pos_ned_m[0] - [0.0, 0.0, -10.0]).max() < 0.1
    gust = (np.array([0.0, 1.0, 1.5, 3.0]), np.array([[0, 0, 0], [0, 0, 0], [0, 6.0, 0], [0, 0, 0]]))
    g = flying(wind=gust)
    east = []
    for _ in range(100):
        g.step(0.05)
        east.append(g.pos_ned_m[0, 1])
    assert 0.2 < max(east) < 2.0                         # pushed, not blown away
    g.step(10.0)
    assert abs(g.pos_ned_m[0, 1]) < 0.1                  # and back on its hold point
    h = flying(wind=lambda t: np.array([0.0, 2.0 * math.sin(t), 0.0]))
    h.step(5.0)
    assert abs(h.pos_ned_m[0, 1]) < 1.0


def test_a_landed_vehicle_rests_on_the_ground():
    f = Fleet(1)
    f.step(5.0)
    assert f.pos_ned_m[0, 2] == 0.0 and not f.vel_ned_m_s[0].any()
    assert arm(f) == MAV_RESULT_ACCEPTED
    f.step(5.0)                                          # armed, in Hold on the ground: idles
    assert f.pos_ned_m[0, 2] == 0.0 and f.snapshot(0).landed_state == LANDED_ON_GROUND


# --- arming -------------------------------------------------------------------------------------
def test_arming_is_refused_when_not_armable():
    f = Fleet(1)
    f.battery_remaining[0] = 0.10                        # below BAT_LOW_THR 0.15
    assert not f.snapshot(0).armable
    assert arm(f) == MAV_RESULT_TEMPORARILY_REJECTED and not f.armed[0]
    assert arm(f, force=True) == MAV_RESULT_ACCEPTED and f.armed[0]
    g = Fleet(1)
    g.healthy[0] = False
    assert arm(g) == MAV_RESULT_TEMPORARILY_REJECTED
    assert g.command_long(0, MAV_CMD_COMPONENT_ARM_DISARM, (NAN, 0, 0, 0, 0, 0, 0)) == MAV_RESULT_DENIED


def test_disarm_only_when_landed_unless_forced():
    f = flying()
    assert disarm(f) == MAV_RESULT_TEMPORARILY_REJECTED and f.armed[0]
    assert disarm(f, force=True) == MAV_RESULT_ACCEPTED and not f.armed[0]
    f.step(1.0)
    # motors off: it falls, g (t - (1 - e^-t)) = 3.6 m in 1 s with 1 N/(m/s) drag, less the motors' spin-down
    assert 3.0 < f.pos_ned_m[0, 2] + 10.0 < 3.7


def test_takeoff_reaches_the_height_then_holds():
    f = Fleet(1)
    assert arm(f) == MAV_RESULT_ACCEPTED
    assert f.command_long(0, MAV_CMD_NAV_TAKEOFF, (0, 0, 0, NAN, NAN, NAN, 10.0)) == MAV_RESULT_ACCEPTED
    f.step(1.0)
    assert f.snapshot(0).landed_state == LANDED_TAKEOFF
    assert -f.vel_ned_m_s[0, 2] == pytest.approx(1.5, abs=0.1)          # MPC_TKO_SPEED
    f.step(11.0)
    snap = f.snapshot(0)
    assert (snap.main_mode, snap.sub_mode, snap.landed_state) == (AUTO, HOLD, LANDED_IN_AIR)
    f.step(5.0)
    assert f.pos_ned_m[0, 2] == pytest.approx(-10.0, abs=0.05)
    # no usable altitude (NaN, as MAVSDK sends): MIS_TAKEOFF_ALT
    g = Fleet(1)
    arm(g)
    g.command_long(0, MAV_CMD_NAV_TAKEOFF, (NAN,) * 7)
    g.step(8.0)
    assert in_mode(g, AUTO, HOLD) and g.pos_ned_m[0, 2] == pytest.approx(-2.5, abs=0.05)


def test_land_disarms_on_touchdown():
    f = flying(alt_m=6.0)
    assert f.command_long(0, MAV_CMD_NAV_LAND, (0,) * 7) == MAV_RESULT_ACCEPTED
    f.step(1.0)
    assert f.snapshot(0).landed_state == LANDED_LANDING and f.vel_ned_m_s[0, 2] > 0.5
    for _ in range(400):
        f.step(0.05)
        if not f.armed[0]:
            break
    assert not f.armed[0] and f.pos_ned_m[0, 2] == 0.0
    assert f.snapshot(0).landed_state == LANDED_ON_GROUND
    assert np.abs(f.pos_ned_m[0, :2]).max() < 0.05       # where it was


def test_return_climbs_flies_home_and_lands():
    f = Fleet(1)
    arm(f)
    f.command_long(0, MAV_CMD_NAV_TAKEOFF, (0, 0, 0, NAN, NAN, NAN, 5.0))
    f.step(6.0)
    offboard(f, (5.0, 0.0, 0.0))
    stream(f, 8.0, (5.0, 0.0, 0.0))
    assert f.pos_ned_m[0, 0] > 30.0
    assert f.command_long(0, MAV_CMD_NAV_RETURN_TO_LAUNCH, (0,) * 7) == MAV_RESULT_ACCEPTED
    top = 0.0
    for _ in range(1200):
        f.step(0.05)
        top = min(top, f.pos_ned_m[0, 2])
        if not f.armed[0]:
            break
    assert top == pytest.approx(-10.0, abs=0.3)          # climbed to RTL_RETURN_ALT first
    assert not f.armed[0] and np.abs(f.pos_ned_m[0] - f.home_ned_m[0]).max() < 0.3
    assert Fleet(1).command_long(0, MAV_CMD_NAV_RETURN_TO_LAUNCH, (0,) * 7) == MAV_RESULT_DENIED   # on the ground


# --- offboard ---------------------------------------------------------------------------------
def test_offboard_is_refused_without_streaming_setpoints():
    f = flying()
    assert set_mode(f, OFFBOARD) == MAV_RESULT_DENIED and in_mode(f, AUTO, HOLD)
    assert send_vel(f, (1.0, 0.0, 0.0))
    f.step(1.5)                                           # older than COM_OF_LOSS_T by now
    assert set_mode(f, OFFBOARD) == MAV_RESULT_DENIED
    assert send_vel(f, (1.0, 0.0, 0.0))
    assert set_mode(f, OFFBOARD) == MAV_RESULT_ACCEPTED and in_mode(f, OFFBOARD)
    stream(f, 3.0, (1.0, 0.0, 0.0))
    assert f.vel_ned_m_s[0, 0] == pytest.approx(1.0, abs=0.05)


def test_setpoint_loss_fails_safe_to_hold_and_the_position_is_held():
    f = flying()
    offboard(f, (5.0, 0.0, 0.0))
    stream(f, 5.0, (5.0, 0.0, 0.0))
    t_last = f.time_s - 0.05                              # the last setpoint went in before the last step
    while in_mode(f, OFFBOARD):
        f.step(0.01)
    t_hold = f.time_s
    snap = f.snapshot(0)
    assert 1.0 < t_hold - t_last <= 1.0 + 0.2
    assert (snap.main_mode, snap.sub_mode, snap.failsafe) == (AUTO, HOLD, "offboard_loss")
    north0, v0 = f.pos_ned_m[0, 0], f.vel_ned_m_s[0, 0]
    track = []
    for _ in range(300):                                  # 15 s
        f.step(0.05)
        track.append(f.pos_ned_m[0].copy())
    track = np.array(track)
    stop = north0 + v0 * v0 / (2 * 3.0)                   # braking at MPC_ACC_HOR
    assert track[:, 0].max() < stop + 1.0                 # brakes without overshooting by a metre
    held = track[60:]                                     # from 3 s after the switch on
    assert np.abs(held - held[-1]).max() < 1.0
    assert np.abs(held[:, 0] - stop).max() < 1.0 and np.abs(held[:, 2] + 10.0).max() < 0.3


def test_body_ned_velocity_is_rotated_by_yaw():
    f = flying()
    offboard(f)
    stream(f, 4.0, (0.0, 0.0, 0.0), yaw=math.pi / 2)       # face east
    assert f.att_rpy_rad[0, 2] == pytest.approx(math.pi / 2, abs=0.01)
    stream(f, 5.0, (2.0, 0.0, 0.0), frame=MAV_FRAME_BODY_NED, yaw=math.pi / 2)   # forward
    np.testing.assert_allclose(f.vel_ned_m_s[0], [0.0, 2.0, 0.0], atol=0.05)


def test_bad_setpoints_are_rejected_and_change_nothing():
    f = flying()
    offboard(f, (1.0, 0.0, 0.0))
    stored = f._ob_vel[0].copy()
    for vel in [(NAN, 0, 0), (0, math.inf, 0), (12.5, 0, 0), (9.0, 9.0, 0), (0, 0, -3.5), (0, 0, 2.0)]:
        assert not send_vel(f, vel), vel
    assert not send_vel(f, (1.0, 0.0, 0.0), yaw=NAN)
    assert not f.set_position_target_local_ned(0, 11, TYPEMASK_VELOCITY_NED, ZERO, ZERO, ZERO, 0.0, 0.0)   # frame
    assert not f.set_position_target_local_ned(0, 1, 0xFFF, ZERO, ZERO, ZERO, 0.0, 0.0)   # nothing used
    assert not f.set_position_target_local_ned(0, 1, 0x9C7 | 512, ZERO, ZERO, ZERO, 0.0, 0.0)   # force
    assert not f.set_position_target_local_ned(0, 1, 0x9C7 & ~2048, ZERO, ZERO, ZERO, 0.0, 10.0)   # yaw rate
    np.testing.assert_array_equal(f._ob_vel[0], stored)
    # NaN in ignored fields is fine (the mask says they are not read)
    assert f.set_position_target_local_ned(0, 1, TYPEMASK_VELOCITY_NED, np.full(3, NAN), np.array([2.0, 0, 0]),
                                           np.full(3, NAN), 0.0, NAN)


def test_a_setpoint_is_judged_the_same_whether_its_frame_and_mask_were_seen_before():
    """The fleet works out once per (frame, mask) what a setpoint uses; a fleet that has seen
    thousands of setpoints takes or refuses each one as a fleet that has seen none does, and
    stores the same (both fly alike: they only take setpoints, never step)."""
    rng = np.random.default_rng(11)
    seasoned = flying()
    values = np.array([0.0, 0.5, -1.0, 3.0, 40.0, NAN, math.inf])
    frames = [1, 7, 8, 9, 11, 0]      # LOCAL_NED, the three others PX4 or MAVLink define, two refused
    masks = [0x9C7, 0xDC7, 0xDF8, 0xC38, 0x1C7, 0xFFF, 0x9C7 | 512, 0x5C7, 0]
    fresh = flying()
    taken = 0
    for _ in range(3000):
        frame = int(rng.choice(frames))
        mask = int(rng.choice(masks)) if rng.random() < 0.7 else int(rng.integers(0, 0x1000))
        pos, vel, acc = (rng.choice(values, 3) for _ in range(3))
        yaw, yaw_rate = float(rng.choice(values)), float(rng.choice(values[:4]))
        fresh._setpoint_plans.clear()           # a fleet that has seen no setpoint
        got = seasoned.set_position_target_local_ned(0, frame, mask, pos, vel, acc, yaw, yaw_rate)
        want = fresh.set_position_target_local_ned(0, frame, mask, pos, vel, acc, yaw, yaw_rate)
        assert got == want, (frame, hex(mask), pos, vel, acc, yaw, yaw_rate)
        if got:
            taken += 1
            for name in ("_ob_pos", "_ob_vel", "_ob_acc", "_ob_yaw", "_ob_yawrate"):
                np.testing.assert_array_equal(getattr(seasoned, name)[0], getattr(fresh, name)[0])
    assert 100 < taken < 2900                  # both outcomes were tried
    assert len(seasoned._setpoint_plans) <= 4096


def test_position_setpoints_fly_to_the_point():
    f = flying()
    assert f.set_position_target_local_ned(0, 1, POS_MASK, np.array([10.0, -5.0, -12.0]), ZERO, ZERO, 0.0, 0.0)
    assert set_mode(f, OFFBOARD) == MAV_RESULT_ACCEPTED
    for _ in range(300):
        f.set_position_target_local_ned(0, 1, POS_MASK, np.array([10.0, -5.0, -12.0]), ZERO, ZERO, 0.0, 0.0)
        f.step(0.05)
    np.testing.assert_allclose(f.pos_ned_m[0], [10.0, -5.0, -12.0], atol=0.05)
    assert np.linalg.norm(f.vel_ned_m_s[0, :2]) < 0.05


# --- failsafes ---------------------------------------------------------------------------------
def test_geofence_holds_the_vehicle_inside_the_walls():
    fence = np.array([0.0, 50.0, -20.0, 20.0, -30.0, 0.0])
    f = flying(north_m=10.0, geofence_ned_m=fence)
    offboard(f, (5.0, 0.0, 0.0))
    north = []
    for _ in range(300):
        send_vel(f, (5.0, 0.0, 0.0))                       # the agent keeps pushing at the wall
        f.step(0.05)
        north.append(f.pos_ned_m[0, 0])
        if not in_mode(f, OFFBOARD):
            break
    assert in_mode(f, AUTO, HOLD) and f.snapshot(0).failsafe == "geofence"
    assert north[-1] < 50.0 - 3.0                          # predictive: it saw the braking distance coming
    f.step(10.0)
    assert 45.0 < f.pos_ned_m[0, 0] < 50.0
    # the agent may take over again and fly back in
    offboard(f, (-2.0, 0.0, 0.0))
    stream(f, 2.0, (-2.0, 0.0, 0.0))
    assert in_mode(f, OFFBOARD)
    # with GF_ACTION 3 the breach sends it home
    g = flying(north_m=40.0, geofence_ned_m=fence)
    assert g.set_param(0, "GF_ACTION", 3)
    offboard(g, (5.0, 0.0, 0.0))
    stream(g, 2.5, (5.0, 0.0, 0.0))                        # the stopping point passes 50 m after ~1.8 s
    assert in_mode(g, AUTO, RTL) and g.snapshot(0).failsafe == "geofence"


def test_arming_is_refused_outside_the_geofence():
    f = Fleet(1, start_ned_m=np.array([[10.0, 0.0, 0.0]]), geofence_ned_m=np.array([0, 50, -20, 20, -30, 0.0]))
    f.bodies.pos[0, 0] = 60.0                             # carried outside by hand
    assert arm(f) == MAV_RESULT_TEMPORARILY_REJECTED
    with pytest.raises(EnvUsageError, match="outside the geofence"):
        Fleet(1, start_ned_m=np.array([[60.0, 0.0, 0.0]]), geofence_ned_m=np.array([0, 50, -20, 20, -30, 0.0]))


def test_low_battery_returns_then_lands():
    f = flying(north_m=30.0)
    f.home_ned_m[0] = 0.0                                 # home 30 m away, so Return has a way to go
    f.battery_remaining[0] = 0.08
    f.step(0.5)
    assert in_mode(f, AUTO, HOLD)                         # above BAT_CRIT_THR: warning level only
    f.battery_remaining[0] = 0.069
    f.step(0.1)
    assert in_mode(f, AUTO, RTL) and f.snapshot(0).failsafe == "low_battery"
    f.battery_remaining[0] = 0.049                        # emergency: land where it is
    f.step(0.1)
    assert in_mode(f, AUTO, LAND)
    g = flying()
    assert g.set_param(0, "COM_LOW_BAT_ACT", 2)
    g.battery_remaining[0] = 0.06
    g.step(0.1)
    assert in_mode(g, AUTO, LAND) and g.snapshot(0).failsafe == "low_battery"


def test_the_battery_drains_with_thrust():
    f = flying()
    f.step(60.0)
    snap = f.snapshot(0)
    assert 1.0 - snap.battery_remaining == pytest.approx(60 * 10.5 / 18000.0, rel=0.02)
    assert snap.battery_current_a == pytest.approx(10.5, rel=0.01)
    assert 14.0 < snap.battery_voltage_v < 16.2
    g = Fleet(1)                                          # disarmed: avionics only
    g.step(60.0)
    assert 1.0 - g.battery_remaining[0] == pytest.approx(60 * 0.5 / 18000.0, rel=0.02)


# --- parameters, time, determinism ---------------------------------------------------------------
def test_parameters_are_per_vehicle_and_validated():
    f = flying(n=2)
    assert f.get_param(0, "MPC_XY_VEL_MAX") == 12.0 and f.get_param(0, "NOPE") is None
    assert f.set_param(1, "MPC_XY_VEL_MAX", 6.0) and f.get_param(1, "MPC_XY_VEL_MAX") == 6.0
    assert f.get_param(0, "MPC_XY_VEL_MAX") == 12.0
    assert send_vel(f, (7.0, 0.0, 0.0), i=0) and not send_vel(f, (7.0, 0.0, 0.0), i=1)
    assert not f.set_param(0, "MPC_TILTMAX_AIR", 95.0)
    assert not f.set_param(0, "BAT_CRIT_THR", 0.5)        # above BAT_LOW_THR
    assert not f.set_param(0, "GF_ACTION", 4.0) and not f.set_param(0, "GF_ACTION", 2.5)
    assert not f.set_param(0, "MPC_XY_P", NAN) and not f.set_param(0, "NOPE", 1.0)
    assert f.param_type("GF_ACTION") == MAV_PARAM_TYPE_INT32 and f.param_type("MPC_XY_P") == MAV_PARAM_TYPE_REAL32


def test_time_advances_in_whole_physics_steps():
    f = Fleet(1)
    for _ in range(10):
        f.step(0.003)                                     # less than a 4 ms physics step
    assert f.time_s == pytest.approx(0.028)               # 7 steps; 2 ms carried over
    f.step(0.002)
    assert f.time_s == pytest.approx(0.032)
    with pytest.raises(EnvUsageError, match="finite, non-negative"):
        f.step(NAN)


def test_same_commands_give_bit_identical_flights():
    def run() -> np.ndarray:
        f = Fleet(3, wind=lambda t: np.array([math.sin(t), 0.5, 0.0]))
        for i in range(3):
            arm(f, i)
            f.command_long(i, MAV_CMD_NAV_TAKEOFF, (0, 0, 0, NAN, NAN, NAN, 4.0 + i))
        f.step(5.0)
        for i in range(3):
            offboard(f, (1.0 + i, -1.0, 0.0), i)
        for _ in range(40):
            for i in range(3):
                send_vel(f, (1.0 + i, -1.0, 0.0), i)
            f.step(0.05)
        return np.concatenate([f.pos_ned_m, f.vel_ned_m_s, f.att_rpy_rad], 1)

    np.testing.assert_array_equal(run(), run())


def _address(a: np.ndarray) -> tuple[int, tuple]:
    return a.__array_interface__["data"][0], a.shape


def test_the_autopilot_kernels_take_the_fleet_state_in_one_order():
    import inspect

    from hgam_fly.dynamics import multirotor

    def params(kernel) -> tuple[str, ...]:
        return tuple(inspect.signature(kernel.py_func).parameters)

    # the fleet splats its block tuple into the tick: a name out of place would wire the wrong block
    assert params(autopilot.autopilot_tick) == ("time_s", *autopilot.TICK_ARGS)
    fleet = Fleet(2)
    b = fleet.bodies
    blocks = {"body_vectors": (b.vectors, multirotor.VECTOR_FIELDS),
              "body_scalars": (b.scalars, multirotor.SCALAR_FIELDS), "body_flags": (b.flags, multirotor.FLAG_FIELDS),
              "vectors": (fleet._vectors, autopilot.FLEET_VECTORS),
              "scalars": (fleet._scalars, autopilot.FLEET_SCALARS), "flags": (fleet._flags, autopilot.FLEET_FLAGS),
              "modes": (fleet._modes, autopilot.FLEET_MODES)}
    for name, arg in zip(autopilot.TICK_ARGS, fleet._tick_args, strict=True):
        if name in blocks:
            assert arg is blocks[name][0]
    # every state array but the constants and land_ne is a row of exactly one block
    rows = {field: block[k] for block, fields in blocks.values() for k, field in enumerate(fields)}
    assert sum(len(fields) for _, fields in blocks.values()) == len(rows)
    assert set(autopilot.STATE_FIELDS) - set(rows) == {"params", "cols", "emu", "has_fence", "fence", "land_ne"}
    # a one-vehicle kernel takes the index, then fleet arrays by name: the fleet wires each by its
    # name, to the very row of its block that the tick reads
    for entry in (autopilot.enter_hold, autopilot.enter_land, autopilot.enter_return, autopilot.write_setpoints):
        names = params(entry)
        assert names[0] == "i" and set(names[1:]) <= set(autopilot.STATE_FIELDS)
        for a, n in zip(fleet._kernel_args[entry], names[1:], strict=True):
            if n in rows:
                assert _address(a) == _address(rows[n]), n
    # and the attributes the fleet's Python code reads are those rows too
    assert _address(fleet.armed) == _address(rows["armed"]) and _address(b.pos) == _address(rows["pos"])
    assert _address(fleet.home_ned_m) == _address(rows["home"])
    assert _address(fleet._mis_nav) == _address(rows["mis_nav"])
    with pytest.raises(TypeError, match="not fleet state fields"):
        autopilot.state_args(njit(lambda i, speed: None))


def _compiled(kernel):
    """A one-vehicle kernel as the autopilot tick calls it: compiled, inside another kernel."""
    @njit
    def call(i, args):
        kernel(i, *args)
    return call


def test_the_one_vehicle_kernels_called_from_python_give_the_compiled_numbers():
    # a command (arm, land, a mode) runs them from their source; the tick runs them compiled
    rng = np.random.default_rng(7)
    fence = np.array([-30.0, 30.0, -30.0, 30.0, -25.0, 0.0])
    entries = (autopilot.enter_hold, autopilot.enter_land, autopilot.enter_return, autopilot.write_setpoints)
    compiled = [_compiled(entry) for entry in entries]
    for trial in range(40):
        fleets = [Fleet(3, geofence_ned_m=fence) for _ in range(2)]
        for f in fleets:           # the same random state in both: flight, modes, offboard setpoints
            r = np.random.default_rng(trial)
            f.bodies.pos[:] = r.uniform(-20.0, 0.0, (3, 3))
            f.bodies.vel[:] = r.normal(0.0, 3.0, (3, 3))
            f.armed[:], f.landed[:] = r.random(3) < 0.8, r.random(3) < 0.3
            f.main_mode[:] = r.choice([AUTO, OFFBOARD], 3)
            f.sub_mode[:] = r.choice(list(PX4_AUTO_SUB.values()), 3)
            f._rtl_phase[:] = r.integers(0, 3, 3)
            f._mis_nav[:] = r.integers(0, 3, 3)
            f._mis_speed[:] = np.where(r.random(3) < 0.5, np.nan, r.uniform(0.5, 20.0, 3))
            f._ob_pos[:] = np.where(r.random((3, 3)) < 0.5, np.nan, r.normal(0.0, 5.0, (3, 3)))
            f._ob_vel[:] = np.where(r.random((3, 3)) < 0.5, np.nan, r.normal(0.0, 2.0, (3, 3)))
        kind = int(rng.integers(0, 4))
        i = int(rng.integers(0, 3))
        entry = entries[kind]
        entry(i, *fleets[0]._kernel_args[entry])                     # from its source
        compiled[kind](i, fleets[1]._kernel_args[entry])
        for name, a, b in zip(autopilot.TICK_ARGS, fleets[0]._tick_args, fleets[1]._tick_args, strict=True):
            np.testing.assert_array_equal(a, b, err_msg=f"{entry.__name__}: {name}")


def test_a_vehicle_flies_the_same_alone_as_in_a_team():
    # the autopilot and the physics run one vehicle at a time: team mates must not leak into each other
    fence = np.array([-30.0, 30.0, -30.0, 30.0, -25.0, 0.0])
    starts = np.array([[0.0, 0.0, 0.0], [5.0, 5.0, -8.0], [-5.0, 0.0, 0.0]])

    def fly(f: Fleet, vehicles: list[int]) -> np.ndarray:
        """Vehicle k of ``vehicles`` (its index in the team) gets the team's commands for k."""
        track = []
        for j, k in enumerate(vehicles):
            if k != 1:
                arm(f, j)
                f.command_long(j, MAV_CMD_NAV_TAKEOFF, (0, 0, 0, NAN, NAN, NAN, 5.0 + k))
        f.step(4.0)
        for j, k in enumerate(vehicles):
            offboard(f, (2.0 + k, -1.0, 0.0), j)
        for n in range(200):
            if n < 100:        # then the setpoints stop: offboard loss -> Hold
                for j, k in enumerate(vehicles):
                    send_vel(f, (2.0 + k, 1.0 - k, 0.0), j)
            if n == 150:
                for j in range(len(vehicles)):
                    f.command_long(j, MAV_CMD_NAV_RETURN_TO_LAUNCH, ())
            f.step(0.05)
            track.append(np.concatenate([f.pos_ned_m, f.vel_ned_m_s, f.main_mode[:, None], f.sub_mode[:, None]], 1))
        return np.stack(track)          # (T, V, 8)

    team = fly(Fleet(3, start_ned_m=starts, geofence_ned_m=fence), [0, 1, 2])
    for k in range(3):
        alone = fly(Fleet(1, start_ned_m=starts[k:k + 1], geofence_ned_m=fence), [k])
        np.testing.assert_array_equal(team[:, k], alone[:, 0])
    assert set(team[-1, :, 7]) == {RTL}            # and all three got somewhere: Return after the loss


def test_fleet_bench_reports_its_figures():
    r = run_fleet_bench(n_vehicles=4, seconds=0.5)
    assert r["n_vehicles"] == 4 and r["sim_seconds"] == pytest.approx(0.5) and r["physics_hz"] == 250
    assert r["real_time_factor"] > 1.0 and r["vehicle_steps_per_s"] == pytest.approx(4 * r["physics_steps_per_s"])
    assert "x real time" in format_sim_bench(bench=r)


def test_reposition_holds_at_the_target_and_is_refused_on_the_ground():
    f = Fleet(1)
    assert f.reposition(0, np.array([10.0, 0.0, -5.0]), NAN) == MAV_RESULT_DENIED      # disarmed, landed
    assert arm(f) == MAV_RESULT_ACCEPTED
    f.command_long(0, MAV_CMD_NAV_TAKEOFF, (0, 0, 0, NAN, NAN, NAN, 5.0))
    for _ in range(200):
        f.step(0.05)
    assert f.reposition(0, np.array([8.0, -6.0, NAN]), math.pi / 2) == MAV_RESULT_ACCEPTED
    assert in_mode(f, AUTO, HOLD)
    alt = f.snapshot(0).pos_ned_m[2]
    for _ in range(400):                                   # 20 s: 10 m at up to 12 m/s, then settled
        f.step(0.05)
    s = f.snapshot(0)
    np.testing.assert_allclose(s.pos_ned_m[:2], [8.0, -6.0], atol=0.3)
    assert s.pos_ned_m[2] == pytest.approx(alt, abs=0.5)             # NaN altitude: kept
    assert s.att_rpy_rad[2] == pytest.approx(math.pi / 2, abs=0.05)  # the yaw asked for
