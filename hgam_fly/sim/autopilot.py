"""The fleet's emulated PX4 commander and navigator as numba kernels over its vehicle arrays.

:class:`hgam_fly.sim.fleet.Fleet` keeps the state and says what the logic means (its module
docstring); this module runs it, one vehicle at a time, so that an autopilot tick (50 Hz on
sih-quad) costs a few microseconds instead of a hundred numpy calls on three-element arrays:

- :func:`autopilot_tick`: land detector and disarming, failsafes (offboard loss, geofence, low
  battery), navigation (takeoff done, the phases of Return), then the controller setpoints;
- :func:`enter_hold`, :func:`enter_land`, :func:`enter_return`: one vehicle's mode entries, which
  the tick's failsafes and the fleet's commands share;
- :func:`write_setpoints`: one vehicle's controller setpoints from its mode.

The one-vehicle kernels and the helpers are inner kernels (:func:`hgam_fly.compiling.inner_kernel`):
compiled into the tick, and run from their source when the fleet calls them for a command, with
the same numbers (a test compares the two).

:data:`STATE_FIELDS` names the fleet's arrays, vehicle axis first, V vehicles. Each is a row of
a block (:data:`FLEET_VECTORS` and the others, the bodies' in
:mod:`hgam_fly.dynamics.multirotor`), and :func:`autopilot_tick` takes the blocks
(:data:`TICK_ARGS`; the fleet keeps them as one tuple, ``Fleet._tick_args``, and splats it). The
one-vehicle kernels take the vehicle's index, then only the arrays they use, named as in
:data:`STATE_FIELDS` (:func:`state_args`; a 42-array signature costs half a second of compile
per kernel on a first run). Parameters are
read from the fleet's ``params`` (V, P) matrix through ``cols`` (len(:data:`AUTOPILOT_PARAMS`),)
int64, the matrix column of each parameter this module reads. Every vehicle's logic reads and
writes only its own rows (team mates never see each other here), so one vehicle after the other
is the same as all at once; a test flies a vehicle alone and in a team and compares, bit for bit.
"""

from __future__ import annotations

import inspect
import math
from typing import Any

import numpy as np
from numba import njit

from hgam_fly.compiling import inner_kernel
from hgam_fly.dynamics.multirotor import (
    F_IDLE,
    F_MOTORS_ON,
    S_GROUND_S,
    S_SOC,
    S_VXY_MAX,
    S_VZ_DN,
    S_VZ_UP,
    S_YAW_SP,
    S_YAWRATE_SP,
    V_ACC_SP,
    V_ATT,
    V_POS,
    V_POS_SP,
    V_VEL,
    V_VEL_SP,
)
from hgam_fly.link.px4 import PX4_AUTO_SUB, PX4_MAIN

AUTO, OFFBOARD = PX4_MAIN["AUTO"], PX4_MAIN["OFFBOARD"]
TAKEOFF, LOITER, RTL, LAND = PX4_AUTO_SUB["TAKEOFF"], PX4_AUTO_SUB["LOITER"], PX4_AUTO_SUB["RTL"], PX4_AUTO_SUB["LAND"]
MISSION = PX4_AUTO_SUB["MISSION"]

# What AUTO.MISSION does with the current item (``mis_nav``; the navigator in
# :mod:`hgam_fly.sim.navigator` sets it and ``target``): fly to the target, climb to it at the
# take-off speed, or descend onto ``land_ne``.
MIS_GOTO, MIS_TAKEOFF, MIS_LAND = range(3)

FAILSAFES = ("", "offboard_loss", "low_battery", "geofence")
FS_NONE, FS_OFFBOARD, FS_BATTERY, FS_GEOFENCE = range(len(FAILSAFES))

RTL_CLIMB, RTL_TRANSIT, RTL_LAND = range(3)

# The parameters the kernels read; ``cols[P_...]`` is each one's column in the params matrix.
AUTOPILOT_PARAMS = (
    "LNDMC_TRIG_TIME", "COM_DISARM_LAND", "COM_OF_LOSS_T", "GF_ACTION", "BAT_LOW_THR", "BAT_CRIT_THR",
    "BAT_EMERGEN_THR", "COM_LOW_BAT_ACT", "NAV_MC_ALT_RAD", "NAV_ACC_RAD", "MPC_XY_CRUISE", "MPC_XY_VEL_MAX",
    "MPC_Z_VEL_MAX_UP", "MPC_Z_VEL_MAX_DN", "MPC_TKO_SPEED", "MPC_LAND_SPEED", "MPC_LAND_ALT1", "MPC_LAND_ALT2",
    "MPC_ACC_HOR", "MPC_ACC_UP_MAX", "MPC_ACC_DOWN_MAX", "RTL_RETURN_ALT",
)
(P_LNDMC_TRIG_TIME, P_COM_DISARM_LAND, P_COM_OF_LOSS_T, P_GF_ACTION, P_BAT_LOW_THR, P_BAT_CRIT_THR,
 P_BAT_EMERGEN_THR, P_COM_LOW_BAT_ACT, P_NAV_MC_ALT_RAD, P_NAV_ACC_RAD, P_MPC_XY_CRUISE, P_MPC_XY_VEL_MAX,
 P_MPC_Z_VEL_MAX_UP, P_MPC_Z_VEL_MAX_DN, P_MPC_TKO_SPEED, P_MPC_LAND_SPEED, P_MPC_LAND_ALT1, P_MPC_LAND_ALT2,
 P_MPC_ACC_HOR, P_MPC_ACC_UP_MAX, P_MPC_ACC_DOWN_MAX, P_RTL_RETURN_ALT) = range(len(AUTOPILOT_PARAMS))

# ``emu`` (3,) float64: the airframe's emulation constants the kernels read.
E_TAKEOFF_CLIMB_M, E_TAKEOFF_CLIMB_RATE_M_S, E_GEOFENCE_MARGIN_M = range(3)

STATE_FIELDS = (
    # constants and parameters: params (V, P), cols (see above), emu (3,), has_fence, fence (6,) NED m
    "params", "cols", "emu", "has_fence", "fence",
    # the bodies' state (read): pos (V, 3) m, vel (V, 3) m/s, att (V, 3) rad, ground_s (V,) s, soc (V,) 0..1
    "pos", "vel", "att", "ground_s", "soc",
    # the autopilot's state: (V,) bool / int64 flags and modes, (V, 3) / (V, 2) NED m targets, (V,) rad yaw
    "armed", "landed", "main_mode", "sub_mode", "home", "failsafe_code", "target", "target_yaw", "land_ne",
    "rtl_phase", "flew", "bat_level", "gf_breached",
    # the newest offboard setpoint (NaN: axis unused) and its simulation time in s
    "ob_pos", "ob_vel", "ob_acc", "ob_yaw", "ob_yawrate", "ob_time",
    # the controller setpoints the bodies follow (written)
    "pos_sp", "vel_sp", "acc_sp", "yaw_sp", "yawrate_sp", "vxy_max", "vz_up", "vz_dn", "motors_on", "idle",
    # AUTO.MISSION: (V,) int64 MIS_* of the current item, (V,) horizontal speed m/s (NaN: MPC_XY_CRUISE)
    "mis_nav", "mis_speed",
)


# The fleet's own arrays are rows of four blocks, as the bodies' are of three
# (:data:`hgam_fly.dynamics.multirotor.VECTOR_FIELDS` and the others): the tick takes the seven
# blocks (:data:`TICK_ARGS`), as a compiled call unboxes each array argument (~0.15 us apiece).
FLEET_VECTORS = ("home", "target", "ob_pos", "ob_vel", "ob_acc")                 # (V, 3) float64 each
FV_HOME, FV_TARGET, FV_OB_POS, FV_OB_VEL, FV_OB_ACC = range(len(FLEET_VECTORS))
FLEET_SCALARS = ("target_yaw", "ob_yaw", "ob_yawrate", "ob_time", "mis_speed")   # (V,) float64 each
FS_TARGET_YAW, FS_OB_YAW, FS_OB_YAWRATE, FS_OB_TIME, FS_MIS_SPEED = range(len(FLEET_SCALARS))
FLEET_FLAGS = ("armed", "landed", "flew", "gf_breached")                         # (V,) bool each
FF_ARMED, FF_LANDED, FF_FLEW, FF_GF_BREACHED = range(len(FLEET_FLAGS))
FLEET_MODES = ("main_mode", "sub_mode", "failsafe_code", "rtl_phase", "bat_level", "mis_nav")   # (V,) int64 each
FM_MAIN_MODE, FM_SUB_MODE, FM_FAILSAFE_CODE, FM_RTL_PHASE, FM_BAT_LEVEL, FM_MIS_NAV = range(len(FLEET_MODES))
TICK_ARGS = ("params", "cols", "emu", "has_fence", "fence", "body_vectors", "body_scalars", "body_flags",
             "vectors", "scalars", "flags", "modes", "land_ne")


# --- scalar helpers (numpy's NaN semantics, so results match the array code bit for bit) --------
@inner_kernel
def _minimum(a: float, b: float) -> float:
    """np.minimum: NaN if either is NaN."""
    return a if (a < b or a != a) else b


@inner_kernel
def _maximum(a: float, b: float) -> float:
    """np.maximum: NaN if either is NaN."""
    return a if (a > b or a != a) else b


@inner_kernel
def _in_mode(i, main_mode, sub_mode, main, sub) -> bool:
    return main_mode[i] == main and sub_mode[i] == sub


@inner_kernel
def _landing_now(i, main_mode, sub_mode, rtl_phase, mis_nav) -> bool:
    """Land, Return's landing phase, or a mission's land item descending."""
    if main_mode[i] != AUTO:
        return False
    sub = sub_mode[i]
    return sub == LAND or (sub == RTL and rtl_phase[i] == RTL_LAND) or (sub == MISSION and mis_nav[i] == MIS_LAND)


@inner_kernel
def _stopping_point(i, params, cols, pos, vel):
    """Where vehicle ``i`` stops if it brakes now at the reference's acceleration limits (NED m)."""
    vx, vy, vz = vel[i, 0], vel[i, 1], vel[i, 2]
    speed_xy = math.sqrt(vx * vx + vy * vy)
    two_a_xy = 2.0 * params[i, cols[P_MPC_ACC_HOR]]
    a_z = params[i, cols[P_MPC_ACC_UP_MAX]] if vz > 0 else params[i, cols[P_MPC_ACC_DOWN_MAX]]
    stop_n = pos[i, 0] + vx * speed_xy / two_a_xy
    stop_e = pos[i, 1] + vy * speed_xy / two_a_xy
    stop_d = _minimum(pos[i, 2] + vz * abs(vz) / (2.0 * a_z), 0.0)
    return stop_n, stop_e, stop_d


@inner_kernel
def _inside(n, e, d, fence) -> bool:
    return n >= fence[0] and n <= fence[1] and e >= fence[2] and e <= fence[3] and d >= fence[4]


# --- mode entries ------------------------------------------------------------------------------------
@inner_kernel
def enter_hold(i, params, cols, pos, vel, att, landed, main_mode, sub_mode, target, target_yaw):
    """Hold (AUTO.LOITER) at the stopping point, or where it is when landed."""
    main_mode[i], sub_mode[i] = AUTO, LOITER
    stop_n, stop_e, stop_d = _stopping_point(i, params, cols, pos, vel)
    if landed[i]:
        target[i, 0], target[i, 1], target[i, 2] = pos[i, 0], pos[i, 1], pos[i, 2]
    else:
        target[i, 0], target[i, 1], target[i, 2] = stop_n, stop_e, stop_d
    target_yaw[i] = att[i, 2]


@inner_kernel
def enter_land(i, pos, att, main_mode, sub_mode, land_ne, target_yaw):
    """Land straight down from where it is."""
    main_mode[i], sub_mode[i] = AUTO, LAND
    land_ne[i, 0], land_ne[i, 1] = pos[i, 0], pos[i, 1]
    target_yaw[i] = att[i, 2]


@inner_kernel
def enter_return(i, params, cols, emu, has_fence, fence, pos, att, main_mode, sub_mode, home, target, target_yaw,
                  rtl_phase):
    """Return: climb to RTL_RETURN_ALT above home (or keep a higher altitude, below the fence's ceiling)."""
    main_mode[i], sub_mode[i] = AUTO, RTL
    rtl_phase[i] = RTL_CLIMB
    z_rtl = _minimum(pos[i, 2], home[i, 2] - params[i, cols[P_RTL_RETURN_ALT]])
    if has_fence:
        z_rtl = _maximum(z_rtl, fence[4] + emu[E_GEOFENCE_MARGIN_M])
    target[i, 0], target[i, 1], target[i, 2] = pos[i, 0], pos[i, 1], z_rtl
    target_yaw[i] = att[i, 2]


@inner_kernel
def write_setpoints(i, params, cols, emu, pos, armed, landed, main_mode, sub_mode, home, target, target_yaw,
                         land_ne, rtl_phase, ob_pos, ob_vel, ob_acc, ob_yaw, ob_yawrate, pos_sp, vel_sp, acc_sp,
                         yaw_sp, yawrate_sp, vxy_max, vz_up, vz_dn, motors_on, idle, mis_nav, mis_speed):
    nan = math.nan
    main, sub = main_mode[i], sub_mode[i]
    for k in range(3):
        pos_sp[i, k], vel_sp[i, k], acc_sp[i, k] = nan, nan, nan
    yaw_sp[i], yawrate_sp[i] = target_yaw[i], nan
    vxy_max[i] = params[i, cols[P_MPC_XY_CRUISE]]
    vz_up[i] = params[i, cols[P_MPC_Z_VEL_MAX_UP]]
    if main == AUTO and (sub == LOITER or sub == TAKEOFF or (sub == RTL and rtl_phase[i] != RTL_LAND)):
        for k in range(3):
            pos_sp[i, k] = target[i, k]
    if main == AUTO and sub == TAKEOFF:
        vz_up[i] = params[i, cols[P_MPC_TKO_SPEED]]
    if main == AUTO and sub == MISSION:
        if mis_nav[i] != MIS_LAND:
            for k in range(3):
                pos_sp[i, k] = target[i, k]
        if mis_nav[i] == MIS_TAKEOFF:
            vz_up[i] = params[i, cols[P_MPC_TKO_SPEED]]
        speed = mis_speed[i]
        if speed > 0.0:       # (False for NaN) DO_CHANGE_SPEED, never above MPC_XY_VEL_MAX
            vxy_max[i] = _minimum(speed, params[i, cols[P_MPC_XY_VEL_MAX]])
    if _landing_now(i, main_mode, sub_mode, rtl_phase, mis_nav):
        # MPC_Z_VEL_MAX_DN above MPC_LAND_ALT1, MPC_LAND_SPEED below MPC_LAND_ALT2, linear between
        height = home[i, 2] - pos[i, 2]
        alt1, alt2 = params[i, cols[P_MPC_LAND_ALT1]], params[i, cols[P_MPC_LAND_ALT2]]
        fast, slow = params[i, cols[P_MPC_Z_VEL_MAX_DN]], params[i, cols[P_MPC_LAND_SPEED]]
        frac = _minimum(_maximum((height - alt2) / _maximum(alt1 - alt2, 1e-9), 0.0), 1.0)
        pos_sp[i, 0], pos_sp[i, 1] = land_ne[i, 0], land_ne[i, 1]
        vel_sp[i, 2] = slow + frac * (fast - slow)
    if main == OFFBOARD:
        for k in range(3):
            pos_sp[i, k], vel_sp[i, k], acc_sp[i, k] = ob_pos[i, k], ob_vel[i, k], ob_acc[i, k]
        yaw_sp[i], yawrate_sp[i] = ob_yaw[i], ob_yawrate[i]
        vxy_max[i] = params[i, cols[P_MPC_XY_VEL_MAX]]
    vz_dn[i] = params[i, cols[P_MPC_Z_VEL_MAX_DN]]
    # a landed vehicle idles until its setpoint asks it up (PX4's takeoff detection)
    p_d, v_d = pos_sp[i, 2], vel_sp[i, 2]
    up = (math.isfinite(p_d) and p_d < pos[i, 2] - emu[E_TAKEOFF_CLIMB_M]) or (
        math.isfinite(v_d) and v_d < -emu[E_TAKEOFF_CLIMB_RATE_M_S])
    motors_on[i] = armed[i]
    idle[i] = armed[i] and landed[i] and not up


# --- kernels over vehicles ---------------------------------------------------------------------------
@njit(cache=True)
def autopilot_tick(time_s, params, cols, emu, has_fence, fence, body_vectors, body_scalars, body_flags, vectors,
                   scalars, flags, modes, land_ne):
    """One autopilot tick at simulation time ``time_s`` for every vehicle (see the module docstring)."""
    pos, vel, att = body_vectors[V_POS], body_vectors[V_VEL], body_vectors[V_ATT]
    pos_sp, vel_sp, acc_sp = body_vectors[V_POS_SP], body_vectors[V_VEL_SP], body_vectors[V_ACC_SP]
    ground_s, soc, yaw_sp, yawrate_sp = (body_scalars[S_GROUND_S], body_scalars[S_SOC], body_scalars[S_YAW_SP],
                                         body_scalars[S_YAWRATE_SP])
    vxy_max, vz_up, vz_dn = body_scalars[S_VXY_MAX], body_scalars[S_VZ_UP], body_scalars[S_VZ_DN]
    motors_on, idle = body_flags[F_MOTORS_ON], body_flags[F_IDLE]
    home, target, ob_pos, ob_vel, ob_acc = (vectors[FV_HOME], vectors[FV_TARGET], vectors[FV_OB_POS],
                                            vectors[FV_OB_VEL], vectors[FV_OB_ACC])
    target_yaw, ob_yaw, ob_yawrate, ob_time, mis_speed = (scalars[FS_TARGET_YAW], scalars[FS_OB_YAW],
                                                           scalars[FS_OB_YAWRATE], scalars[FS_OB_TIME],
                                                           scalars[FS_MIS_SPEED])
    armed, landed, flew, gf_breached = flags[FF_ARMED], flags[FF_LANDED], flags[FF_FLEW], flags[FF_GF_BREACHED]
    main_mode, sub_mode, failsafe_code = modes[FM_MAIN_MODE], modes[FM_SUB_MODE], modes[FM_FAILSAFE_CODE]
    rtl_phase, bat_level, mis_nav = modes[FM_RTL_PHASE], modes[FM_BAT_LEVEL], modes[FM_MIS_NAV]
    for i in range(pos.shape[0]):
        # land detector; touchdown in Land or Return's landing disarms, otherwise COM_DISARM_LAND after a flight
        trig_s = params[i, cols[P_LNDMC_TRIG_TIME]]
        landed[i] = ground_s[i] >= trig_s
        if armed[i] and ground_s[i] == 0.0:
            flew[i] = True
        touchdown = armed[i] and landed[i] and _landing_now(i, main_mode, sub_mode, rtl_phase, mis_nav)
        after_flight = (armed[i] and flew[i] and ground_s[i] >= trig_s + params[i, cols[P_COM_DISARM_LAND]]
                        and not _in_mode(i, main_mode, sub_mode, AUTO, TAKEOFF))
        if touchdown or after_flight:
            armed[i] = False
            flew[i] = False
            motors_on[i] = False

        # failsafes
        airborne = armed[i] and not landed[i]
        if main_mode[i] == OFFBOARD and time_s - ob_time[i] > params[i, cols[P_COM_OF_LOSS_T]]:
            enter_hold(i, params, cols, pos, vel, att, landed, main_mode, sub_mode, target, target_yaw)
            failsafe_code[i] = FS_OFFBOARD
        if has_fence:
            # predictive: on each new breach of the stopping point
            stop_n, stop_e, stop_d = _stopping_point(i, params, cols, pos, vel)
            breach = airborne and not _inside(stop_n, stop_e, stop_d, fence)
            new = breach and not gf_breached[i]
            gf_breached[i] = breach
            action = int(params[i, cols[P_GF_ACTION]])
            if new and action != 0:
                failsafe_code[i] = FS_GEOFENCE
                if action == 2:
                    enter_hold(i, params, cols, pos, vel, att, landed, main_mode, sub_mode, target, target_yaw)
                    m = emu[E_GEOFENCE_MARGIN_M]
                    target[i, 0] = _minimum(_maximum(target[i, 0], fence[0] + m), fence[1] - m)
                    target[i, 1] = _minimum(_maximum(target[i, 1], fence[2] + m), fence[3] - m)
                    target[i, 2] = _maximum(target[i, 2], fence[4] + m)
                elif action == 3:
                    enter_return(i, params, cols, emu, has_fence, fence, pos, att, main_mode, sub_mode, home, target,
                                  target_yaw, rtl_phase)
                elif action == 5:
                    enter_land(i, pos, att, main_mode, sub_mode, land_ne, target_yaw)
        # low battery: at BAT_CRIT_THR and BAT_EMERGEN_THR, once per level
        q = soc[i]
        if q <= params[i, cols[P_BAT_EMERGEN_THR]]:
            level = 3
        elif q <= params[i, cols[P_BAT_CRIT_THR]]:
            level = 2
        elif q <= params[i, cols[P_BAT_LOW_THR]]:
            level = 1
        else:
            level = 0
        if airborne and level > bat_level[i] and level >= 2:
            act = int(params[i, cols[P_COM_LOW_BAT_ACT]])
            landing = _landing_now(i, main_mode, sub_mode, rtl_phase, mis_nav)
            to_land = not landing and ((act == 3 and level == 3) or act == 2)
            to_rtl = (not landing and act == 3 and level == 2 and not _in_mode(i, main_mode, sub_mode, AUTO, RTL))
            if to_land:
                enter_land(i, pos, att, main_mode, sub_mode, land_ne, target_yaw)
            if to_rtl:
                enter_return(i, params, cols, emu, has_fence, fence, pos, att, main_mode, sub_mode, home, target,
                              target_yaw, rtl_phase)
            if to_land or to_rtl:
                failsafe_code[i] = FS_BATTERY
        bat_level[i] = level if airborne else 0

        # navigation: Takeoff done -> Hold at the takeoff point; Return climb -> transit -> land
        at_alt = abs(pos[i, 2] - target[i, 2]) < params[i, cols[P_NAV_MC_ALT_RAD]]
        if armed[i] and _in_mode(i, main_mode, sub_mode, AUTO, TAKEOFF) and not landed[i] and at_alt:
            sub_mode[i] = LOITER
        if armed[i] and _in_mode(i, main_mode, sub_mode, AUTO, RTL):
            if rtl_phase[i] == RTL_CLIMB and at_alt:
                rtl_phase[i] = RTL_TRANSIT
                target[i, 0], target[i, 1] = home[i, 0], home[i, 1]
            if rtl_phase[i] == RTL_TRANSIT and (
                    math.hypot(pos[i, 0] - home[i, 0], pos[i, 1] - home[i, 1]) < params[i, cols[P_NAV_ACC_RAD]]):
                rtl_phase[i] = RTL_LAND
                land_ne[i, 0], land_ne[i, 1] = home[i, 0], home[i, 1]

        write_setpoints(i, params, cols, emu, pos, armed, landed, main_mode, sub_mode, home, target, target_yaw,
                        land_ne, rtl_phase, ob_pos, ob_vel, ob_acc, ob_yaw, ob_yawrate, pos_sp, vel_sp, acc_sp,
                        yaw_sp, yawrate_sp, vxy_max, vz_up, vz_dn, motors_on, idle, mis_nav, mis_speed)


def state_args(kernel: Any) -> tuple[str, ...]:
    """The :data:`STATE_FIELDS` a one-vehicle kernel takes after the vehicle index, in its order."""
    names = tuple(inspect.signature(kernel.py_func).parameters)[1:]
    unknown = [n for n in names if n not in STATE_FIELDS]
    if unknown:
        raise TypeError(f"{kernel.__name__} takes {unknown}, which are not fleet state fields (STATE_FIELDS).")
    return names


def state_cols(col: dict[str, int]) -> np.ndarray:
    """``cols`` for the kernels from the fleet's parameter-name -> column map."""
    return np.array([col[name] for name in AUTOPILOT_PARAMS], np.int64)
