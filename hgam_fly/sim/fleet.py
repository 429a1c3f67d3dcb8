"""V multirotors with an emulated PX4-like autopilot each, stepped together: the :class:`FleetApi`.

    fleet = Fleet(n_vehicles=3, geofence_ned_m=scale.walls_ned_m(profile.world.size))
    fleet.command_long(0, MAV_CMD_COMPONENT_ARM_DISARM, (1, 0, 0, 0, 0, 0, 0))
    fleet.command_long(0, MAV_CMD_NAV_TAKEOFF, (0, 0, 0, nan, nan, nan, 10.0))
    fleet.step(0.02)

The bodies and the position -> velocity -> acceleration -> attitude/thrust loops are
:class:`hgam_fly.dynamics.multirotor.MultirotorBodies` (the batched env's ``multirotor`` motion
runs the same kernel). On top of them this module runs, every ``1 / autopilot_hz`` of simulation
time, what PX4's commander and navigator do (the per-tick logic and the mode entries are numba
kernels in :mod:`hgam_fly.sim.autopilot`, looping over vehicles; this class holds the state,
takes the commands and setpoints, and reports snapshots):

- **arming**: refused (TEMPORARILY_REJECTED, as PX4) unless healthy, the battery is above
  ``BAT_LOW_THR``, the vehicle is on the ground and inside the geofence; disarming is refused
  in the air. ``param2 = 21196`` forces either. Home is set where the vehicle arms.
- **modes** (``main_mode``/``sub_mode`` hold PX4's numbers): Hold (AUTO.LOITER) brakes to the
  stopping point ``p + v|v| / 2a`` and holds it; Takeoff climbs at ``MPC_TKO_SPEED`` to the
  command's height (param7 AMSL, else ``MIS_TAKEOFF_ALT`` above home), then Holds; Land descends
  at ``MPC_Z_VEL_MAX_DN`` above ``MPC_LAND_ALT1`` and ``MPC_LAND_SPEED`` below ``MPC_LAND_ALT2`` and
  disarms on touchdown; Return climbs to ``RTL_RETURN_ALT`` (or keeps a higher altitude), flies home
  at ``MPC_XY_CRUISE`` and lands; Offboard follows SET_POSITION_TARGET_LOCAL_NED and is entered
  only while a setpoint younger than ``COM_OF_LOSS_T`` exists (else DENIED). Arming in Land or
  Return switches to Hold (on the ground those modes have nothing left to do); Return is DENIED on
  the ground. Mission (AUTO.MISSION, by DO_SET_MODE or MAV_CMD_MISSION_START) flies the uploaded
  mission (:mod:`hgam_fly.sim.navigator`; DENIED without one). Modes that need a pilot's sticks
  (MANUAL, ALTCTL, POSCTL, ACRO, STABILIZED) are DENIED.
- **land detector**: ground contact for ``LNDMC_TRIG_TIME`` is landed; ``COM_DISARM_LAND`` after
  a landing that followed a flight the vehicle disarms.
- **failsafes** (``failsafe`` names the last one, cleared by the next accepted mode change):
  ``offboard_loss`` -- in Offboard with the newest setpoint older than ``COM_OF_LOSS_T``: Hold;
  ``geofence`` -- the stopping point (braking at ``MPC_ACC_HOR``) leaves the box given at
  construction: ``GF_ACTION`` (2 Hold, at the stopping point pulled ``geofence_margin_m`` inside;
  3 Return; 5 Land; 1 report only), on each new breach; ``low_battery`` -- at ``BAT_CRIT_THR``
  ``COM_LOW_BAT_ACT`` (3: Return, then Land at ``BAT_EMERGEN_THR``; 2: Land), once per level.

Arrays for fast access, vehicle axis first (the lockstep runner reads them directly; write only
``battery_remaining``, ``healthy`` and the wind): ``pos_ned_m`` (V, 3) m, ``vel_ned_m_s`` (V, 3)
m/s, ``att_rpy_rad`` (V, 3), ``rates_rad_s`` (V, 3), ``battery_remaining`` (V,) 0..1, ``armed``,
``landed``, ``healthy`` (V,) bool, ``main_mode``, ``sub_mode`` (V,) int, ``home_ned_m`` (V, 3).
Frames: NED metres from the local origin; yaw from north, clockwise seen from above.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
from pydantic import ValidationError

from hgam_fly.dynamics.airframe import INT_PARAMS, Airframe, AutopilotSpec, load_airframe
from hgam_fly.dynamics.multirotor import MultirotorBodies, param_order
from hgam_fly.errors import EnvUsageError
from hgam_fly.link.px4 import (
    ARM_DISARM_FORCE,
    LANDED_IN_AIR,
    LANDED_LANDING,
    LANDED_ON_GROUND,
    LANDED_TAKEOFF,
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_CMD_DO_SET_MISSION_CURRENT,
    MAV_CMD_DO_SET_MODE,
    MAV_CMD_MISSION_START,
    MAV_CMD_NAV_LAND,
    MAV_CMD_NAV_RETURN_TO_LAUNCH,
    MAV_CMD_NAV_TAKEOFF,
    MAV_FRAME_BODY_NED,
    MAV_FRAME_BODY_OFFSET_NED,
    MAV_FRAME_LOCAL_NED,
    MAV_FRAME_LOCAL_OFFSET_NED,
    MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    MAV_PARAM_TYPE_INT32,
    MAV_PARAM_TYPE_REAL32,
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    MAV_RESULT_FAILED,
    MAV_RESULT_TEMPORARILY_REJECTED,
    MAV_RESULT_UNSUPPORTED,
    PX4_AUTO_SUB,
    PX4_MAIN,
    TYPEMASK_ACC,
    TYPEMASK_FORCE,
    TYPEMASK_POS,
    TYPEMASK_VEL,
    TYPEMASK_YAW,
    TYPEMASK_YAW_RATE,
)
from hgam_fly.sim import autopilot
from hgam_fly.sim.autopilot import FAILSAFES, FS_NONE, MIS_LAND, RTL_LAND
from hgam_fly.sim.fleet_api import VehicleSnapshot
from hgam_fly.sim.navigator import Navigator, NavItem

AUTO, OFFBOARD = PX4_MAIN["AUTO"], PX4_MAIN["OFFBOARD"]
TAKEOFF, LOITER, RTL, LAND = PX4_AUTO_SUB["TAKEOFF"], PX4_AUTO_SUB["LOITER"], PX4_AUTO_SUB["RTL"], PX4_AUTO_SUB["LAND"]
MISSION = PX4_AUTO_SUB["MISSION"]
# Modes that exist in PX4 but need a pilot (sticks) or a mission: known, refused.
_REFUSED_MAIN = {PX4_MAIN[m] for m in ("MANUAL", "ALTCTL", "POSCTL", "ACRO", "STABILIZED")}

_OTHER_FRAMES = (MAV_FRAME_BODY_NED, MAV_FRAME_LOCAL_OFFSET_NED, MAV_FRAME_BODY_OFFSET_NED)
_POS_BITS = TYPEMASK_POS[0] | TYPEMASK_POS[1] | TYPEMASK_POS[2]
_VEL_BITS = TYPEMASK_VEL[0] | TYPEMASK_VEL[1] | TYPEMASK_VEL[2]

WindSpec = None | np.ndarray | Callable[[float], np.ndarray] | tuple[np.ndarray, np.ndarray]


class Fleet:
    """V multirotors with PX4-like autopilots (see the module docstring); implements FleetApi.

    ``start_ned_m`` (V, 3) or (V, 2): where each vehicle starts (default: a row along east, 2 m
    apart, at the origin). A vehicle whose start is above the ground (down < 0) starts flying
    there, armed, in Hold, with home on the ground below it; the others start landed, disarmed,
    in Hold. ``geofence_ned_m`` (6,): north_min, north_max, east_min, east_max, down_min (the
    ceiling), down_max (the ground, unused: the ground stops vehicles itself); None for no fence.
    ``wind``: see :meth:`set_wind`. ``origin_alt_amsl_m``: altitude of the NED origin, for
    MAV_CMD_NAV_TAKEOFF's AMSL param7.
    """

    def __init__(self, n_vehicles: int = 1, airframe: str | Path | Airframe = "sih-quad",
                 start_ned_m: np.ndarray | None = None, geofence_ned_m: np.ndarray | None = None,
                 wind: WindSpec = None, origin_alt_amsl_m: float = 0.0):
        if n_vehicles < 1:
            raise EnvUsageError(f"a fleet needs at least one vehicle, got n_vehicles={n_vehicles}.")
        self.airframe = airframe if isinstance(airframe, Airframe) else load_airframe(airframe)
        af = self.airframe
        self.n_vehicles = v = int(n_vehicles)
        self.origin_alt_amsl_m = float(origin_alt_amsl_m)
        self.bodies = MultirotorBodies(af, v)
        self._names = param_order(af)
        self._col = {name: k for k, name in enumerate(self._names)}
        self._limit_cols = [self._col[n] for n in ("MPC_XY_VEL_MAX", "MPC_Z_VEL_MAX_UP", "MPC_Z_VEL_MAX_DN",
                                                   "MPC_TILTMAX_AIR", "MC_YAWRATE_MAX")]
        self._g = af.simulation.gravity_m_s2
        self._update_limits()
        self._h = 1.0 / af.simulation.physics_hz
        self._ratio = af.simulation.physics_hz // af.simulation.autopilot_hz
        self._k = 0                     # physics steps taken
        self._carry_s = 0.0
        self._all = np.arange(v, dtype=np.int64)
        self._emu = af.emulation
        self._fence = self._check_fence(geofence_ned_m)
        self.healthy = np.ones(v, bool)
        # the autopilot's arrays, each a row of one of four blocks (autopilot.FLEET_VECTORS and the
        # others; the tick takes the blocks); every one is updated in place from here on, never rebound
        self._vectors = np.zeros((len(autopilot.FLEET_VECTORS), v, 3))
        self._scalars = np.zeros((len(autopilot.FLEET_SCALARS), v))
        self._flags = np.zeros((len(autopilot.FLEET_FLAGS), v), bool)
        self._modes = np.zeros((len(autopilot.FLEET_MODES), v), np.int64)
        (self.home_ned_m, self._target,                          # Hold / Takeoff / Return target, NED m
         self._ob_pos, self._ob_vel, self._ob_acc) = self._vectors
        self._target_yaw, self._ob_yaw, self._ob_yawrate, self._ob_time, self._mis_speed = self._scalars
        self.armed, self.landed, self._flew, self._gf_breached = self._flags
        (self.main_mode, self.sub_mode, self.failsafe_code, self._rtl_phase, self._bat_level,
         self._mis_nav) = self._modes                            # _mis_nav: what AUTO.MISSION's item does (MIS_*)
        self.landed[:] = True
        self.main_mode[:] = AUTO
        self.sub_mode[:] = LOITER
        self._ob_pos[:] = self._ob_vel[:] = self._ob_acc[:] = np.nan
        self._ob_yaw[:] = self._ob_yawrate[:] = np.nan
        self._ob_time[:] = -np.inf
        self._mis_speed[:] = np.nan     # AUTO.MISSION: horizontal speed m/s, NaN: MPC_XY_CRUISE
        self._land_ne = np.zeros((v, 2))
        self._setpoint_plans: dict[tuple[int, int], tuple | bool] = {}   # see _setpoint_plan
        # every array the autopilot kernels work on, by its name in hgam_fly.sim.autopilot.STATE_FIELDS
        b = self.bodies
        fence = self._fence if self._fence is not None else np.zeros(6)
        emu = np.array([self._emu.takeoff_climb_m, self._emu.takeoff_climb_rate_m_s, self._emu.geofence_margin_m])
        named = {
            "params": b.params, "cols": autopilot.state_cols(self._col), "emu": emu,
            "has_fence": self._fence is not None, "fence": fence,
            "pos": b.pos, "vel": b.vel, "att": b.att, "ground_s": b.ground_s, "soc": b.soc,
            "armed": self.armed, "landed": self.landed, "main_mode": self.main_mode, "sub_mode": self.sub_mode,
            "home": self.home_ned_m, "failsafe_code": self.failsafe_code, "target": self._target,
            "target_yaw": self._target_yaw, "land_ne": self._land_ne, "rtl_phase": self._rtl_phase,
            "flew": self._flew, "bat_level": self._bat_level, "gf_breached": self._gf_breached,
            "ob_pos": self._ob_pos, "ob_vel": self._ob_vel, "ob_acc": self._ob_acc, "ob_yaw": self._ob_yaw,
            "ob_yawrate": self._ob_yawrate, "ob_time": self._ob_time,
            "pos_sp": b.pos_sp, "vel_sp": b.vel_sp, "acc_sp": b.acc_sp, "yaw_sp": b.yaw_sp,
            "yawrate_sp": b.yawrate_sp, "vxy_max": b.vxy_max, "vz_up": b.vz_up, "vz_dn": b.vz_dn,
            "motors_on": b.motors_on, "idle": b.idle, "mis_nav": self._mis_nav, "mis_speed": self._mis_speed,
        }
        named.update({"body_vectors": b.vectors, "body_scalars": b.scalars, "body_flags": b.flags,
                      "vectors": self._vectors, "scalars": self._scalars, "flags": self._flags, "modes": self._modes})
        self._tick_args = tuple(named[name] for name in autopilot.TICK_ARGS)
        # the one-vehicle kernels take only the arrays they name (autopilot.state_args)
        self._kernel_args = {entry: tuple(named[name] for name in autopilot.state_args(entry))
                            for entry in (autopilot.enter_hold, autopilot.enter_land, autopilot.enter_return,
                                          autopilot.write_setpoints)}
        self.navigator = Navigator(self)
        self._place(start_ned_m)
        self.set_wind(wind)
        self._tick()

    # --- fast-access arrays ------------------------------------------------------------------
    @property
    def pos_ned_m(self) -> np.ndarray:
        return self.bodies.pos

    @property
    def vel_ned_m_s(self) -> np.ndarray:
        return self.bodies.vel

    @property
    def att_rpy_rad(self) -> np.ndarray:
        return self.bodies.att

    @property
    def rates_rad_s(self) -> np.ndarray:
        return self.bodies.rates

    @property
    def battery_remaining(self) -> np.ndarray:
        return self.bodies.soc

    @property
    def time_s(self) -> float:
        return self._k * self._h

    @property
    def failsafe(self) -> list[str]:
        return [FAILSAFES[c] for c in self.failsafe_code]

    def param(self, name: str) -> np.ndarray:
        """One parameter for every vehicle (V,), a view."""
        return self.bodies.params[:, self._col[name]]

    @property
    def armable(self) -> np.ndarray:
        """(V,) the pre-arm checks pass: healthy, battery above BAT_LOW_THR, inside the geofence."""
        return self.healthy & (self.bodies.soc > self.param("BAT_LOW_THR")) & self._inside(self.bodies.pos, 0.0)

    # --- FleetApi -----------------------------------------------------------------------------
    def step(self, dt_s: float) -> None:
        """Advance every vehicle by dt_s of simulation time (whole physics steps; the remainder
        carries over to the next call). The autopilot logic runs every 1 / autopilot_hz."""
        if not (math.isfinite(dt_s) and dt_s >= 0):
            raise EnvUsageError(f"step needs a finite, non-negative dt_s in seconds, got {dt_s!r}.")
        total = self._carry_s + dt_s
        n = math.floor(total / self._h + 1e-9)
        self._carry_s = max(total - n * self._h, 0.0)
        while n > 0:
            phase = self._k % self._ratio
            if phase == 0:
                self._tick()
            m = min(n, self._ratio - phase)
            self.bodies.advance(self._all, m, self._h)
            self._k += m
            n -= m

    def state_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The live (V, 3) arrays telemetry reads: position NED (m), velocity NED (m/s), roll pitch
        yaw (rad), body rates (rad/s), home NED (m). Read them, never write them; the next step
        changes them."""
        b = self.bodies
        return b.pos, b.vel, b.att, b.rates, self.home_ned_m

    def status_key(self, i: int) -> tuple[bool, int, int, int]:
        """(armed, main mode, sub mode, failsafe code) of vehicle i: what a snapshot's STATUSTEXT and
        immediate HEARTBEAT follow, read without building one."""
        return bool(self.armed[i]), int(self.main_mode[i]), int(self.sub_mode[i]), int(self.failsafe_code[i])

    def snapshot(self, i: int) -> VehicleSnapshot:
        self._check_index(i)
        b = self.bodies
        # scalar work only: the endpoint takes a snapshot per vehicle for every telemetry burst
        main, sub = int(self.main_mode[i]), int(self.sub_mode[i])
        if self.landed[i]:
            landed_state = LANDED_ON_GROUND
        elif main == AUTO and (sub == LAND or (sub == RTL and self._rtl_phase[i] == RTL_LAND)
                               or (sub == MISSION and self._mis_nav[i] == MIS_LAND)):
            landed_state = LANDED_LANDING
        elif main == AUTO and sub == TAKEOFF:
            landed_state = LANDED_TAKEOFF
        else:
            landed_state = LANDED_IN_AIR
        soc = float(b.soc[i])
        healthy = bool(self.healthy[i])
        pos = b.pos[i].copy()
        armable = healthy and soc > b.params[i, self._col["BAT_LOW_THR"]] and self._inside_one(pos)
        return VehicleSnapshot(
            self._k * self._h, pos, b.vel[i].copy(), b.att[i].copy(), b.rates[i].copy(), bool(self.armed[i]),
            main, sub, landed_state, soc, float(b.voltage_v[i]), float(b.current_a[i]), self.home_ned_m[i].copy(),
            FAILSAFES[self.failsafe_code[i]], healthy, armable)

    def landed_state(self) -> np.ndarray:
        """(V,) MAV_LANDED_STATE: on ground, taking off, landing, in air."""
        out = np.full(self.n_vehicles, LANDED_IN_AIR, np.int64)
        out[self._in_mode(AUTO, TAKEOFF)] = LANDED_TAKEOFF
        out[self._landing_now()] = LANDED_LANDING
        out[self.landed] = LANDED_ON_GROUND
        return out

    def command_long(self, i: int, command: int, params: tuple[float, ...]) -> int:
        """Handle a MAV_CMD for vehicle i; returns a MAV_RESULT. params are param1..param7
        (missing ones read as NaN)."""
        self._check_index(i)
        p = [float(x) for x in params[:7]] + [math.nan] * (7 - min(len(params), 7))
        if command == MAV_CMD_COMPONENT_ARM_DISARM:
            return self._cmd_arm(i, p)
        if command == MAV_CMD_NAV_TAKEOFF:
            return self._cmd_takeoff(i, p[6], p[3])
        if command == MAV_CMD_NAV_LAND:
            self._enter_land(np.array([i]))
            return self._accepted(i)
        if command == MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return self._cmd_return(i)
        if command == MAV_CMD_DO_SET_MODE:
            return self._cmd_set_mode(i, p[0], p[1], p[2])
        if command == MAV_CMD_MISSION_START:
            return self._cmd_mission_start(i, p[0])
        if command == MAV_CMD_DO_SET_MISSION_CURRENT:
            return self._cmd_set_mission_current(i, p[0], p[1])
        return MAV_RESULT_UNSUPPORTED

    # --- missions (AUTO.MISSION; hgam_fly.sim.navigator flies them) ------------------------------
    def set_mission(self, i: int, items: list[NavItem]) -> None:
        """Give vehicle ``i`` a mission in the fleet's NED frame (an empty list clears it)."""
        self._check_index(i)
        self.navigator.set_mission(i, list(items))

    def mission_progress(self, i: int) -> tuple[int, int, int]:
        """(current seq, item count, MISSION_STATE) of vehicle ``i``'s mission."""
        self._check_index(i)
        return self.navigator.progress(i)

    def set_mission_current(self, i: int, seq: int) -> bool:
        self._check_index(i)
        return self.navigator.set_current(i, seq)

    def pop_reached(self, i: int) -> list[int]:
        """The mission items vehicle ``i`` reached since the last call."""
        self._check_index(i)
        return self.navigator.pop_reached(i)

    def _cmd_mission_start(self, i: int, first: float) -> int:
        """MAV_CMD_MISSION_START as PX4's commander: DENIED without a mission or for an item it does
        not have (param1 -1: the current one); arms first (TEMPORARILY_REJECTED if it may not)."""
        n = len(self.navigator.items[i])
        if n == 0 or not (math.isfinite(first) and -1 <= first < n):
            return MAV_RESULT_DENIED
        if not self.armed[i] and self._cmd_arm(i, [1.0] + [math.nan] * 6) != MAV_RESULT_ACCEPTED:
            return MAV_RESULT_TEMPORARILY_REJECTED
        return self._mission_result(i, self.navigator.start(i, int(first) if first >= 0 else None))

    def _cmd_set_mission_current(self, i: int, seq: float, reset_jumps: float) -> int:
        """MAV_CMD_DO_SET_MISSION_CURRENT as PX4's navigator: DENIED for a bad param1 (-1 keeps the
        item) or param2 (0 or 1), FAILED without a mission or for an item past its end."""
        reset = 0.0 if math.isnan(reset_jumps) else reset_jumps
        if not (math.isfinite(seq) and seq >= -1 and reset in (0.0, 1.0)):
            return MAV_RESULT_DENIED
        n = len(self.navigator.items[i])
        if n == 0 or seq >= n:
            return MAV_RESULT_FAILED
        if seq >= 0 and int(seq) != self.navigator.current[i]:
            self.navigator.set_current(i, int(seq))
        return MAV_RESULT_ACCEPTED

    def _mission_result(self, i: int, result: int) -> int:
        return self._accepted(i) if result == MAV_RESULT_ACCEPTED else result

    def set_position_target_local_ned(self, i: int, frame: int, type_mask: int, pos: np.ndarray,
                                      vel: np.ndarray, acc: np.ndarray, yaw: float, yaw_rate: float) -> bool:
        """Take an offboard setpoint; False (nothing changed) for an unsupported frame or mask,
        NaN/inf in a used field, an axis with nothing used, or a value beyond the limits
        (MPC_XY_VEL_MAX, MPC_Z_VEL_MAX_UP/DN, the tilt limit, MC_YAWRATE_MAX).

        Frames: LOCAL_NED as given. BODY_NED as PX4 reads it: no position, and velocity (all three
        or none) and acceleration rotated from the heading frame (forward, right, down) by the yaw.
        LOCAL_OFFSET_NED and BODY_OFFSET_NED as the MAVLink spec defines them (PX4 1.15 drops
        them): the position is an offset from where the vehicle is, in NED or in the heading
        frame; BODY_OFFSET_NED rotates velocity and acceleration as BODY_NED does."""
        # Scalar Python on purpose: this runs 20 times a second per vehicle, and numpy on
        # 3-vectors costs more in call overhead than the physics of a vehicle. What the frame and
        # mask use is worked out once per (frame, mask) pair.
        if not 0 <= i < self.n_vehicles:
            self._check_index(i)
        plan = self._setpoint_plans.get((frame, type_mask))
        if plan is None:
            plan = self._setpoint_plan(frame, type_mask)
        if not plan:
            return False
        pos_axes, vel_axes, acc_axes, use_yaw, use_yr = plan
        isfinite, nan = math.isfinite, math.nan
        p, v, a = [nan, nan, nan], [nan, nan, nan], [nan, nan, nan]
        for k in pos_axes:
            p[k] = x = float(pos[k])
            if not isfinite(x):
                return False
        for k in vel_axes:
            v[k] = x = float(vel[k])
            if not isfinite(x):
                return False
        for k in acc_axes:
            a[k] = x = float(acc[k])
            if not isfinite(x):
                return False
        yaw, yaw_rate = float(yaw), float(yaw_rate)
        if (use_yaw and not isfinite(yaw)) or (use_yr and not isfinite(yaw_rate)):
            return False
        if frame != MAV_FRAME_LOCAL_NED:
            # velocities and accelerations in the vehicle's heading frame (forward, right, down)
            # are rotated by the current yaw; offsets are added to where the vehicle is
            psi = float(self.bodies.att[i, 2])
            c, s = math.cos(psi), math.sin(psi)
            if frame != MAV_FRAME_LOCAL_OFFSET_NED:
                v = [c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]]
                a = [c * a[0] - s * a[1], s * a[0] + c * a[1], a[2]]
            if frame == MAV_FRAME_BODY_OFFSET_NED:
                p = [c * p[0] - s * p[1], s * p[0] + c * p[1], p[2]]
            if frame != MAV_FRAME_BODY_NED:
                here = self.bodies.pos[i]
                p = [p[k] + float(here[k]) for k in range(3)]     # NaN (unused) stays NaN
        if not self._setpoint_in_limits(i, p, v, a, yaw_rate if use_yr else 0.0):
            return False
        self._ob_pos[i] = p
        self._ob_vel[i] = v
        self._ob_acc[i] = a
        if use_yaw:
            self._ob_yaw[i] = math.remainder(yaw, 2 * math.pi)
        elif use_yr:
            self._ob_yaw[i] = nan
        else:
            self._ob_yaw[i] = self.bodies.att[i, 2]     # neither: hold the current heading
        self._ob_yawrate[i] = yaw_rate if use_yr else nan
        self._ob_time[i] = self._k * self._h
        return True

    def get_param(self, i: int, name: str) -> float | None:
        self._check_index(i)
        col = self._col.get(name)
        return None if col is None else float(self.bodies.params[i, col])

    def set_param(self, i: int, name: str, value: float) -> bool:
        """Set one vehicle's parameter; False (nothing changed) for an unknown name or a value the
        airframe schema refuses (range, allowed values, order of thresholds)."""
        self._check_index(i)
        col = self._col.get(name)
        if col is None or not math.isfinite(value):
            return False
        values = {n: float(self.bodies.params[i, k]) for n, k in self._col.items()}
        for n in INT_PARAMS:
            values[n] = int(values[n])
        if name in INT_PARAMS:
            if value != int(value):
                return False
            values[name] = int(value)
        else:
            values[name] = float(value)
        try:
            AutopilotSpec.model_validate(values)
        except ValidationError:
            return False
        self.bodies.params[i, col] = float(value)
        self._update_limits()
        return True

    def param_names(self) -> list[str]:
        return list(self._names)

    def param_type(self, name: str) -> int:
        return MAV_PARAM_TYPE_INT32 if name in INT_PARAMS else MAV_PARAM_TYPE_REAL32

    # --- wind -------------------------------------------------------------------------------
    def set_wind(self, wind: WindSpec) -> None:
        """Wind in NED m/s, evaluated every autopilot tick: None (calm); a constant (3,) or (V, 3);
        a function of simulation time returning (3,) or (V, 3); or ``(times_s (T,), values (T, 3)
        or (T, V, 3))`` interpolated linearly in time (held beyond the ends). Gusts are any of
        these that vary in time."""
        v = self.n_vehicles
        # calm or constant wind is written once here; functions and tables again every tick
        self._wind_constant = wind is None or not (callable(wind) or isinstance(wind, tuple))
        if wind is None:
            self._wind = lambda t: np.zeros(3)
        elif callable(wind):
            self._wind = wind
        elif isinstance(wind, tuple):
            times, values = np.asarray(wind[0], np.float64), np.asarray(wind[1], np.float64)
            if times.ndim != 1 or values.shape[0] != times.shape[0] or values.shape[-1] != 3 \
                    or values.ndim not in (2, 3) or (values.ndim == 3 and values.shape[1] != v):
                raise EnvUsageError(
                    f"wind as (times, values) needs times (T,) and values (T, 3) or (T, {v}, 3), got "
                    f"{times.shape} and {values.shape}.")
            if not (np.diff(times) > 0).all():
                raise EnvUsageError("wind times must be strictly increasing.")
            flat = values.reshape(times.shape[0], -1)

            def interp(t: float) -> np.ndarray:
                out = np.array([np.interp(t, times, flat[:, k]) for k in range(flat.shape[1])])
                return out.reshape(values.shape[1:])
            self._wind = interp
        else:
            const = np.asarray(wind, np.float64)
            if const.shape not in ((3,), (v, 3)):
                raise EnvUsageError(f"a constant wind is (3,) or ({v}, 3) m/s NED, got shape {const.shape}.")
            self._wind = lambda t: const
        self._update_wind()

    def _update_wind(self) -> None:
        w = np.asarray(self._wind(self.time_s), np.float64)
        if w.shape not in ((3,), (self.n_vehicles, 3)) or not np.isfinite(w).all():
            raise EnvUsageError(
                f"the wind function must return finite (3,) or ({self.n_vehicles}, 3) m/s NED, got {w!r}.")
        self.bodies.wind[:] = w

    # --- the autopilot tick -------------------------------------------------------------------
    def _tick(self) -> None:
        """The autopilot logic of every vehicle, run every 1 / autopilot_hz (land detector, failsafes,
        navigation, controller setpoints): :func:`hgam_fly.sim.autopilot.autopilot_tick`."""
        if not self._wind_constant:
            self._update_wind()
        if self.navigator.any:
            self.navigator.tick(self._k * self._h)
        autopilot.autopilot_tick(self._k * self._h, *self._tick_args)

    def _write_setpoints(self, i: int) -> None:
        """Vehicle ``i``'s controller setpoints from its mode, after a command to it, as the tick
        writes them (a vehicle's logic touches only its own rows: the others' stand)."""
        autopilot.write_setpoints(i, *self._kernel_args[autopilot.write_setpoints])

    # --- mode entry (idx: int array of vehicles) ------------------------------------------------
    def _each(self, kernel: Callable[..., None], idx: np.ndarray) -> None:
        """A one-vehicle kernel of :mod:`hgam_fly.sim.autopilot` for each vehicle of ``idx``."""
        args = self._kernel_args[kernel]
        for i in np.asarray(idx, np.int64).reshape(-1).tolist():
            kernel(i, *args)

    def _enter_hold(self, idx: np.ndarray) -> None:
        self._each(autopilot.enter_hold, idx)

    def _enter_takeoff(self, idx: np.ndarray, height_m: np.ndarray, yaw_rad: np.ndarray) -> None:
        b = self.bodies
        self.main_mode[idx], self.sub_mode[idx] = AUTO, TAKEOFF
        base = np.where(self.armed[idx], self.home_ned_m[idx, 2], b.pos[idx, 2])
        self._target[idx, :2] = b.pos[idx, :2]
        self._target[idx, 2] = base - height_m
        self._target_yaw[idx] = np.where(np.isfinite(yaw_rad), yaw_rad, b.att[idx, 2])

    def _enter_land(self, idx: np.ndarray) -> None:
        self._each(autopilot.enter_land, idx)

    def _enter_return(self, idx: np.ndarray) -> None:
        self._each(autopilot.enter_return, idx)

    # --- commands -------------------------------------------------------------------------------
    def _cmd_arm(self, i: int, p: list[float]) -> int:
        if not math.isfinite(p[0]) or p[0] not in (0.0, 1.0):
            return MAV_RESULT_DENIED
        force = math.isfinite(p[1]) and round(p[1]) == ARM_DISARM_FORCE
        on_ground = self.bodies.ground_s[i] > 0
        if p[0] == 1.0:
            if self.armed[i]:
                return MAV_RESULT_ACCEPTED
            if not force and not (self.armable[i] and on_ground):
                return MAV_RESULT_TEMPORARILY_REJECTED
            self.armed[i] = True
            self.home_ned_m[i] = self.bodies.pos[i]
            self._flew[i] = False
            self.failsafe_code[i] = FS_NONE
            if self._in_mode(AUTO, LAND)[i] or self._in_mode(AUTO, RTL)[i]:
                self._enter_hold(np.array([i]))
            self._write_setpoints(i)
            return MAV_RESULT_ACCEPTED
        if not self.armed[i]:
            return MAV_RESULT_ACCEPTED
        if not force and not on_ground:
            return MAV_RESULT_TEMPORARILY_REJECTED
        self._disarm(np.arange(self.n_vehicles) == i)
        return MAV_RESULT_ACCEPTED

    def _cmd_takeoff(self, i: int, alt_amsl_m: float, yaw_deg: float) -> int:
        if not self.healthy[i]:
            return MAV_RESULT_DENIED
        # param7 is AMSL; the height counts from home (armed) or from where the vehicle is (not yet armed)
        base_down = self.home_ned_m[i, 2] if self.armed[i] else self.bodies.pos[i, 2]
        height = alt_amsl_m - self.origin_alt_amsl_m + base_down
        if not (math.isfinite(height) and height > self.param("NAV_MC_ALT_RAD")[i]):
            height = self.param("MIS_TAKEOFF_ALT")[i]      # PX4: no usable altitude -> MIS_TAKEOFF_ALT
        yaw = math.radians(yaw_deg) if math.isfinite(yaw_deg) else math.nan
        self._enter_takeoff(np.array([i]), np.array([height]), np.array([yaw]))
        return self._accepted(i)

    def _cmd_return(self, i: int) -> int:
        if self.landed[i]:
            return MAV_RESULT_DENIED
        if not self._in_mode(AUTO, RTL)[i]:
            self._enter_return(np.array([i]))
        return self._accepted(i)

    def reposition(self, i: int, target_ned_m: np.ndarray, yaw_rad: float) -> int:
        """Goto: Hold at a target (see :meth:`FleetApi.reposition`); refused on the ground, as PX4
        refuses a reposition before take-off."""
        self._check_index(i)
        if not self.armed[i] or self.landed[i]:
            return MAV_RESULT_DENIED
        target = np.asarray(target_ned_m, dtype=np.float64).reshape(3)
        f = self._fence
        if f is not None and np.isfinite(target).all() and not (
                f[0] <= target[0] <= f[1] and f[2] <= target[1] <= f[3] and target[2] >= f[4]):
            return MAV_RESULT_DENIED       # PX4 refuses a goto outside its geofence
        self._enter_hold(np.array([i]))
        for k in range(3):
            if math.isfinite(target[k]):
                self._target[i, k] = min(target[k], 0.0) if k == 2 else target[k]
        if math.isfinite(yaw_rad):
            self._target_yaw[i] = yaw_rad
        self.failsafe_code[i] = FS_NONE
        return self._accepted(i)

    def _cmd_set_mode(self, i: int, base: float, main: float, sub: float) -> int:
        if not (math.isfinite(base) and math.isfinite(main)):
            return MAV_RESULT_DENIED
        if not int(base) & MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return MAV_RESULT_UNSUPPORTED
        main_i, sub_i = int(main), int(sub) if math.isfinite(sub) else 0
        if main_i == OFFBOARD:
            if self.time_s - self._ob_time[i] > self.param("COM_OF_LOSS_T")[i]:
                return MAV_RESULT_DENIED       # PX4: offboard needs a recent setpoint first
            self.main_mode[i], self.sub_mode[i] = OFFBOARD, 0
            return self._accepted(i)
        if main_i == AUTO:
            idx = np.array([i])
            if sub_i == LOITER:
                if not self._in_mode(AUTO, LOITER)[i]:
                    self._enter_hold(idx)
            elif sub_i == TAKEOFF:
                if not self._in_mode(AUTO, TAKEOFF)[i]:
                    return self._cmd_takeoff(i, math.nan, math.nan)
            elif sub_i == LAND:
                if not self._in_mode(AUTO, LAND)[i]:
                    self._enter_land(idx)
            elif sub_i == RTL:
                return self._cmd_return(i)
            elif sub_i == MISSION:
                return self._mission_result(i, self.navigator.start(i))
            elif sub_i in PX4_AUTO_SUB.values():
                return MAV_RESULT_DENIED       # READY: not a mode a vehicle is put in
            else:
                return MAV_RESULT_UNSUPPORTED
            return self._accepted(i)
        if main_i in _REFUSED_MAIN:
            return MAV_RESULT_DENIED           # needs a pilot's sticks, which the simulator has not
        return MAV_RESULT_UNSUPPORTED

    def _accepted(self, i: int) -> int:
        self.failsafe_code[i] = FS_NONE
        self._write_setpoints(i)
        return MAV_RESULT_ACCEPTED

    # --- helpers --------------------------------------------------------------------------------
    def _in_mode(self, main: int, sub: int) -> np.ndarray:
        return (self.main_mode == main) & (self.sub_mode == sub)

    def _landing_now(self) -> np.ndarray:
        return (self._in_mode(AUTO, LAND) | (self._in_mode(AUTO, RTL) & (self._rtl_phase == RTL_LAND))
                | (self._in_mode(AUTO, MISSION) & (self._mis_nav == MIS_LAND)))

    def _disarm(self, mask: np.ndarray) -> None:
        self.armed[mask] = False
        self._flew[mask] = False
        self.bodies.motors_on[mask] = False

    def _inside(self, pts: np.ndarray, margin: float) -> np.ndarray:
        if self._fence is None:
            return np.ones(pts.shape[0], bool)
        f = self._fence
        return ((pts[:, 0] >= f[0] + margin) & (pts[:, 0] <= f[1] - margin) & (pts[:, 1] >= f[2] + margin)
                & (pts[:, 1] <= f[3] - margin) & (pts[:, 2] >= f[4] + margin))

    def _inside_one(self, pos_ned_m: np.ndarray) -> bool:
        """:meth:`_inside` for one point (3,), in scalars."""
        f = self._fence
        if f is None:
            return True
        n, e, d = pos_ned_m.tolist()
        return bool(f[0] <= n <= f[1] and f[2] <= e <= f[3] and d >= f[4])

    def _setpoint_plan(self, frame: int, type_mask: int) -> tuple | bool:
        """What a setpoint of ``frame`` and ``type_mask`` uses: (position axes, velocity axes,
        acceleration axes, yaw used, yaw rate used); False for a frame or mask refused whatever
        the values. Kept per (frame, mask)."""
        plan: tuple | bool = False
        mask = int(type_mask)
        if (frame == MAV_FRAME_LOCAL_NED or frame in _OTHER_FRAMES) and not mask & TYPEMASK_FORCE:
            if frame == MAV_FRAME_BODY_NED:
                mask |= _POS_BITS                   # PX4: a body-frame setpoint has no position
                if mask & _VEL_BITS:
                    mask |= _VEL_BITS               # PX4: velocity all three, or none
            axes = [tuple(k for k in range(3) if not mask & bits[k]) for bits in (TYPEMASK_POS, TYPEMASK_VEL,
                                                                                 TYPEMASK_ACC)]
            if all(any(k in used for used in axes) for k in range(3)):   # else an axis with nothing to follow
                plan = (*axes, not mask & TYPEMASK_YAW, not mask & TYPEMASK_YAW_RATE)
        if len(self._setpoint_plans) < 4096:         # a client cycling through masks cannot grow it for ever
            self._setpoint_plans[(frame, type_mask)] = plan
        return plan

    def _setpoint_in_limits(self, i: int, pos: list[float], vel: list[float], acc: list[float],
                            yaw_rate: float) -> bool:
        # plain scalar code (no comprehensions): this runs for every setpoint
        vxy2, vup, vdn, axy2, az_max, yr_max = self._limits[i]
        lim = self._emu.max_position_m
        x, y, z = pos                               # x == x: not NaN (an unused axis)
        if (x == x and abs(x) > lim) or (y == y and abs(y) > lim) or (z == z and abs(z) > lim):
            return False
        x, y, z = vel
        x, y, z = (x if x == x else 0.0), (y if y == y else 0.0), (z if z == z else 0.0)
        if x * x + y * y > vxy2 or not -vup <= z <= vdn:
            return False
        x, y, z = acc
        x, y, z = (x if x == x else 0.0), (y if y == y else 0.0), (z if z == z else 0.0)
        if x * x + y * y > axy2 or abs(z) > az_max:
            return False
        return abs(yaw_rate) <= yr_max

    def _update_limits(self) -> None:
        # setpoint limits per vehicle as plain floats (with a 1e-6 tolerance), refreshed by set_param
        tol, g = 1.0 + 1e-6, self._g
        rows = self.bodies.params[:, self._limit_cols].tolist()
        self._limits = [((vxy * tol) ** 2, vup * tol, vdn * tol, (g * math.tan(math.radians(tilt)) * tol) ** 2,
                         g * tol, math.radians(yr) * tol) for vxy, vup, vdn, tilt, yr in rows]

    def _check_index(self, i: int) -> None:
        if not 0 <= i < self.n_vehicles:
            raise EnvUsageError(f"vehicle index {i} is out of range: this fleet has vehicles 0..{self.n_vehicles - 1}.")

    def _check_fence(self, fence: np.ndarray | None) -> np.ndarray | None:
        if fence is None:
            return None
        f = np.asarray(fence, np.float64)
        if f.shape != (6,) or not np.isfinite(f).all() or not (f[0] < f[1] and f[2] < f[3] and f[4] < 0):
            raise EnvUsageError(
                "geofence_ned_m must be (north_min, north_max, east_min, east_max, down_min, down_max) in metres "
                f"with min < max and a ceiling down_min below 0 (above the ground), got {fence!r}.")
        return f

    def _place(self, start: np.ndarray | None) -> None:
        v, b = self.n_vehicles, self.bodies
        if start is None:
            start = np.zeros((v, 3))
            start[:, 1] = 2.0 * np.arange(v)
        start = np.asarray(start, np.float64)
        if start.ndim != 2 or start.shape[0] != v or start.shape[1] not in (2, 3) or not np.isfinite(start).all():
            raise EnvUsageError(f"start_ned_m must be finite ({v}, 3) or ({v}, 2) metres NED, got shape {start.shape}.")
        if start.shape[1] == 2:
            start = np.concatenate([start, np.zeros((v, 1))], axis=1)
        if (start[:, 2] > 0).any():
            raise EnvUsageError("start_ned_m has vehicles below the ground (down > 0); the ground is down = 0.")
        if not self._inside(start, 0.0).all():
            raise EnvUsageError("start_ned_m has vehicles outside the geofence; start them inside geofence_ned_m.")
        b.pos[:] = start
        self.home_ned_m[:] = start
        self.home_ned_m[:, 2] = 0.0
        self._target[:] = start
        flying = np.flatnonzero(start[:, 2] < 0)
        if len(flying):
            b.trim_hover(flying)
            self.armed[flying] = True
            self.landed[flying] = False
            self._flew[flying] = True
