"""Multirotor dynamics with PX4's position, velocity and attitude loops, for N vehicles at once.

The same model serves two callers: the controller-in-the-loop simulator (:mod:`hgam_fly.sim.fleet`
adds an emulated autopilot's modes and failsafes on top) and the batched env, through
:class:`MultirotorMotion` (``motion="multirotor"``).

Model (a reduced rigid body; why: the agents, the world and the figures we hold ourselves to
see only the translational response, which a quadrotor's attitude loop makes close to first
order, and a reduced model keeps 64 vehicles at 250 Hz cheap):

- translation: ``m dv/dt = -T z_b + m g e_z - c (v - wind)``, with ``z_b`` the body z axis
  from roll, pitch, yaw (Z-Y-X Euler angles), ``T`` the collective thrust, ``c`` the linear drag;
- collective thrust follows its command with the motor time constant, within ``[0, T_max]``;
- attitude: PX4's attitude P loop (``MC_*_P``) gives rate setpoints within ``MC_*RATE_MAX``;
  the rates follow them with the motor time constant, within the angular acceleration the
  rotors can give about each axis (from arm length, rotor thrust and torque, and inertia). Euler
  angle rates stand in for body rates (equal when level, within cos 45 deg otherwise);
- ground: the ground is ``down = 0``; a vehicle there rests (level, no velocity) until its
  thrust exceeds its weight;
- battery: the current is ``avionics + hover_current * (T / weight)^1.5`` while the motors run;
  the voltage falls linearly with charge between the cell limits, less the internal drop.

The hover thrust the controller uses is the true one (weight / full thrust) while ``MPC_USE_HTE``
is 1: PX4's hover thrust estimator converges to it within seconds, and nothing here is noisy;
with 0 it is ``MPC_THR_HOVER``, as in PX4.

Controller, per vehicle and physics step, as PX4's ``PositionControl``:
position P (``MPC_XY_P``, ``MPC_Z_P``) plus velocity feed-forward -> velocity limits -> a velocity
reference that moves towards that setpoint within ``MPC_ACC_HOR`` / ``MPC_ACC_UP_MAX`` /
``MPC_ACC_DOWN_MAX`` (its slew is fed forward as acceleration) -> velocity PID (``MPC_*_VEL_*_ACC``,
D on the measured acceleration) plus a drag feed-forward (``SIM_DRAG_FF``, ours) -> thrust vector
with PX4's tilt limit, vertical priority and anti-windup -> attitude setpoint and collective thrust.
A setpoint axis holding NaN is not controlled at that level (PX4's convention): position NaN
and velocity finite is velocity control; both NaN is acceleration only.

Arrays, vehicle axis first: positions (N, 3) NED metres, velocities (N, 3) m/s, attitude (N, 3)
roll, pitch, yaw in radians, rates (N, 3) rad/s, ``params`` (N, P) every autopilot parameter in
:func:`param_order` (the kernel reads the CONTROL_PARAMS columns), in PX4 units (degrees where PX4
uses degrees).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import NamedTuple

import numpy as np
from numba import njit

from hgam_fly.compiling import inner_kernel

# hgam_fly.dynamics.airframe is a leaf module (schema and loader, no simulator code), so the dynamics
# depending on it keeps dependencies pointing one way: dynamics <- sim.
from hgam_fly.dynamics.airframe import Airframe, WorldScale, load_airframe, load_world_scale
from hgam_fly.dynamics.kinematic import headings
from hgam_fly.errors import EnvUsageError
from hgam_fly.profile import Profile

# Controller parameters the kernel reads, as columns of the params matrix (PX4 names and units).
CONTROL_PARAMS = (
    "MPC_XY_P", "MPC_Z_P", "MPC_XY_VEL_P_ACC", "MPC_XY_VEL_I_ACC", "MPC_XY_VEL_D_ACC",
    "MPC_Z_VEL_P_ACC", "MPC_Z_VEL_I_ACC", "MPC_Z_VEL_D_ACC", "MPC_ACC_HOR", "MPC_ACC_UP_MAX",
    "MPC_ACC_DOWN_MAX", "MPC_TILTMAX_AIR", "MPC_THR_HOVER", "MPC_THR_MIN", "MPC_THR_MAX",
    "MPC_THR_XY_MARG", "MC_ROLL_P", "MC_PITCH_P", "MC_YAW_P", "MC_ROLLRATE_MAX", "MC_PITCHRATE_MAX",
    "MC_YAWRATE_MAX", "SIM_DRAG_FF", "MPC_USE_HTE",
)
(K_XY_P, K_Z_P, K_XY_VP, K_XY_VI, K_XY_VD, K_Z_VP, K_Z_VI, K_Z_VD, K_ACC_HOR, K_ACC_UP, K_ACC_DN,
 K_TILT, K_THR_HOVER, K_THR_MIN, K_THR_MAX, K_THR_XY_MARG, K_ROLL_P, K_PITCH_P, K_YAW_P, K_ROLLRATE,
 K_PITCHRATE, K_YAWRATE, K_DRAG_FF, K_USE_HTE) = range(len(CONTROL_PARAMS))


class BodyParams(NamedTuple):
    """The airframe's physical constants in the form the kernel takes (SI units)."""

    mass_kg: float
    drag_n_per_m_s: float
    thrust_max_n: float
    weight_n: float
    motor_tau_s: float
    ang_acc_max_roll: float    # rad/s^2
    ang_acc_max_pitch: float
    ang_acc_max_yaw: float
    gravity_m_s2: float
    capacity_as: float         # ampere-seconds
    cells: float
    v_charged_cell_v: float
    v_empty_cell_v: float
    r_internal_ohm: float
    hover_current_a: float
    avionics_current_a: float


# The record dtype of the kernel's copy of BodyParams (a numba call unboxes a record array at a
# fraction of a named tuple's cost).
BODY_DTYPE = np.dtype([(name, np.float64) for name in BodyParams._fields])

# The blocks of MultirotorBodies: (len, N, 3) float64 vectors, (len, N) float64 scalars and
# (len, N) bool flags; the kernels index them with the constants below.
VECTOR_FIELDS = ("pos", "vel", "att", "rates", "acc", "vel_ref", "vel_int", "pos_sp", "vel_sp", "acc_sp", "wind")
(V_POS, V_VEL, V_ATT, V_RATES, V_ACC, V_VEL_REF, V_VEL_INT, V_POS_SP, V_VEL_SP, V_ACC_SP,
 V_WIND) = range(len(VECTOR_FIELDS))
SCALAR_FIELDS = ("thrust", "soc", "current_a", "voltage_v", "ground_s", "path_m", "yaw_sp", "yawrate_sp",
                 "vxy_max", "vz_up", "vz_dn")
(S_THRUST, S_SOC, S_CURRENT_A, S_VOLTAGE_V, S_GROUND_S, S_PATH_M, S_YAW_SP, S_YAWRATE_SP, S_VXY_MAX, S_VZ_UP,
 S_VZ_DN) = range(len(SCALAR_FIELDS))
FLAG_FIELDS = ("motors_on", "idle")
F_MOTORS_ON, F_IDLE = range(len(FLAG_FIELDS))


def body_params(airframe: Airframe) -> BodyParams:
    b, bat = airframe.body, airframe.battery
    # Around hover each rotor has half its thrust (torque) to spare either way; in an X frame a
    # rotor's lever about the roll and pitch axes is arm * sin(45 deg).
    lever = b.arm_length_m / math.sqrt(2.0)
    torque_rp = b.rotors * 0.5 * b.rotor_thrust_max_n * lever
    torque_yaw = b.rotors * 0.5 * b.rotor_torque_max_nm
    ixx, iyy, izz = b.inertia_kg_m2
    return BodyParams(
        mass_kg=b.mass_kg, drag_n_per_m_s=b.linear_drag_n_per_m_s, thrust_max_n=airframe.thrust_max_n,
        weight_n=airframe.weight_n, motor_tau_s=b.motor_time_constant_s,
        ang_acc_max_roll=torque_rp / ixx, ang_acc_max_pitch=torque_rp / iyy, ang_acc_max_yaw=torque_yaw / izz,
        gravity_m_s2=airframe.simulation.gravity_m_s2, capacity_as=bat.capacity_ah * 3600.0,
        cells=float(bat.cells), v_charged_cell_v=bat.v_charged_cell_v, v_empty_cell_v=bat.v_empty_cell_v,
        r_internal_ohm=bat.internal_resistance_ohm, hover_current_a=bat.hover_current_a,
        avionics_current_a=bat.avionics_current_a,
    )


def param_order(airframe: Airframe) -> tuple[str, ...]:
    """Every autopilot parameter name, the kernel's CONTROL_PARAMS first (the params matrix columns)."""
    names = tuple(airframe.autopilot.model_dump())
    return CONTROL_PARAMS + tuple(n for n in names if n not in CONTROL_PARAMS)


def param_row(airframe: Airframe) -> np.ndarray:
    """The airframe's autopilot parameters as one row in :func:`param_order` order."""
    values = airframe.autopilot.model_dump()
    return np.array([float(values[name]) for name in param_order(airframe)])


class MultirotorBodies:
    """The state, setpoints and parameters of N multirotors, and :meth:`advance` to step them.

    State: ``pos`` (N, 3) NED m; ``vel`` (N, 3) m/s; ``att`` (N, 3) roll, pitch, yaw rad;
    ``rates`` (N, 3) rad/s; ``thrust`` (N,) collective motor output 0..1 of ``thrust_max_n``;
    ``acc`` (N, 3) m/s^2 of the last physics step; ``soc`` (N,) battery charge 0..1;
    ``current_a``, ``voltage_v`` (N,); ``ground_s`` (N,) time in continuous ground contact
    (0 while airborne); ``path_m`` (N,) horizontal distance flown, accumulated.
    Controller memory: ``vel_ref`` (N, 3) the acceleration-limited velocity reference,
    ``vel_int`` (N, 3) the velocity integrators (m/s^2).
    Setpoints (NaN = axis not controlled at that level): ``pos_sp``, ``vel_sp``, ``acc_sp`` (N, 3);
    ``yaw_sp`` (N,) rad (NaN: yaw-rate control), ``yawrate_sp`` (N,) rad/s feed-forward;
    limits ``vxy_max``, ``vz_up``, ``vz_dn`` (N,) m/s; ``motors_on`` (N,) armed;
    ``idle`` (N,) armed but kept idling on the ground; ``wind`` (N, 3) m/s NED.
    """

    def __init__(self, airframe: Airframe, n: int):
        self.airframe = airframe
        self.body = body_params(airframe)
        self._body = np.array([tuple(self.body)], BODY_DTYPE)   # the kernel's copy: a (1,) record array
        self.n = n
        # Every array the kernel steps is a row of one of three blocks: a compiled call unboxes
        # each array argument (~0.15 us apiece), so three blocks cost a physics call a tenth of
        # what its 25 arrays did. The rows are updated in place, never rebound.
        self.vectors = np.zeros((len(VECTOR_FIELDS), n, 3))
        self.scalars = np.zeros((len(SCALAR_FIELDS), n))
        self.flags = np.zeros((len(FLAG_FIELDS), n), bool)
        for block, names in ((self.vectors, VECTOR_FIELDS), (self.scalars, SCALAR_FIELDS), (self.flags, FLAG_FIELDS)):
            for k, name in enumerate(names):
                setattr(self, name, block[k])
        self.soc[:] = airframe.battery.initial_fraction
        self.ground_s[:] = np.inf
        self.pos_sp[:] = np.nan
        self.acc_sp[:] = np.nan
        self.yawrate_sp[:] = np.nan
        ap = airframe.autopilot
        self.vxy_max[:] = ap.MPC_XY_VEL_MAX
        self.vz_up[:] = ap.MPC_Z_VEL_MAX_UP
        self.vz_dn[:] = ap.MPC_Z_VEL_MAX_DN
        self.params = np.tile(param_row(airframe), (n, 1))
        self._update_voltage()

    def advance(self, sel: np.ndarray, n_sub: int, h_s: float) -> None:
        """Step the vehicles listed in ``sel`` (K,) int64 by ``n_sub`` physics steps of ``h_s``."""
        _advance(np.ascontiguousarray(sel, dtype=np.int64), int(n_sub), float(h_s), self._body, self.params,
                 self.vectors, self.scalars, self.flags)

    def trim_hover(self, idx: np.ndarray) -> None:
        """Put vehicles ``idx`` in trimmed hover where they are: level, still, thrust equal to weight
        and the vertical integrator holding the difference between that and ``MPC_THR_HOVER``."""
        b = self.body
        self.vel[idx] = 0.0
        self.acc[idx] = 0.0
        self.att[idx, :2] = 0.0
        self.rates[idx] = 0.0
        u = b.weight_n / b.thrust_max_n
        self.thrust[idx] = u
        self.vel_ref[idx] = 0.0
        self.vel_int[idx] = 0.0
        hover = np.where(self.params[idx, K_USE_HTE] > 0.5, u, self.params[idx, K_THR_HOVER])
        # PX4 maps acc_z to thrust as ht * (1 - acc_z / g): the integrator supplies the acc_z giving u.
        self.vel_int[idx, 2] = b.gravity_m_s2 * (1.0 - u / hover)
        self.ground_s[idx] = 0.0
        self.motors_on[idx] = True
        self.idle[idx] = False

    def _update_voltage(self) -> None:
        b = self.body
        self.voltage_v[:] = b.cells * (b.v_empty_cell_v + (b.v_charged_cell_v - b.v_empty_cell_v) * self.soc)


@inner_kernel
def _wrap_pi(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@inner_kernel
def _clip(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else (hi if x > hi else x)


@inner_kernel
def _pos_to_vel(p_sp: float, v_sp: float, p: float, kp: float) -> float:
    # PX4: velocity setpoint = feed-forward + P * position error; NaN where the axis is free.
    if math.isfinite(p_sp):
        return (v_sp if math.isfinite(v_sp) else 0.0) + kp * (p_sp - p)
    return v_sp


@inner_kernel
def _rate_step(w: float, w_sp: float, k: float, dw_max: float) -> float:
    return w + _clip((w_sp - w) * k, -dw_max, dw_max)


@njit(cache=True)
def _advance(sel, n_sub, h, body_rec, prm, vectors, scalars, flags):
    body = body_rec[0]
    pos, vel, att, rates, acc = vectors[V_POS], vectors[V_VEL], vectors[V_ATT], vectors[V_RATES], vectors[V_ACC]
    vel_ref, vel_int, wind = vectors[V_VEL_REF], vectors[V_VEL_INT], vectors[V_WIND]
    pos_sp, vel_sp, acc_sp = vectors[V_POS_SP], vectors[V_VEL_SP], vectors[V_ACC_SP]
    thrust, soc, current, voltage = scalars[S_THRUST], scalars[S_SOC], scalars[S_CURRENT_A], scalars[S_VOLTAGE_V]
    ground_s, path_m = scalars[S_GROUND_S], scalars[S_PATH_M]
    yaw_sp, yawrate_sp = scalars[S_YAW_SP], scalars[S_YAWRATE_SP]
    vxy_max, vz_up, vz_dn = scalars[S_VXY_MAX], scalars[S_VZ_UP], scalars[S_VZ_DN]
    motors_on, idle = flags[F_MOTORS_ON], flags[F_IDLE]
    g = body.gravity_m_s2
    k_motor = 1.0 - math.exp(-h / body.motor_tau_s)
    drag_m = body.drag_n_per_m_s / body.mass_kg
    for j in range(sel.shape[0]):
        i = sel[j]
        px, py, pz = pos[i, 0], pos[i, 1], pos[i, 2]
        vx, vy, vz = vel[i, 0], vel[i, 1], vel[i, 2]
        roll, pitch, yaw = att[i, 0], att[i, 1], att[i, 2]
        wr, wp, wy = rates[i, 0], rates[i, 1], rates[i, 2]
        u = thrust[i]
        rx, ry, rz = vel_ref[i, 0], vel_ref[i, 1], vel_ref[i, 2]
        ix, iy, iz = vel_int[i, 0], vel_int[i, 1], vel_int[i, 2]
        amx, amy, amz = acc[i, 0], acc[i, 1], acc[i, 2]
        q = soc[i]
        gs = ground_s[i]
        path = path_m[i]
        kp_xy, kp_z = prm[i, K_XY_P], prm[i, K_Z_P]
        kvp, kvi, kvd = prm[i, K_XY_VP], prm[i, K_XY_VI], prm[i, K_XY_VD]
        kzp, kzi, kzd = prm[i, K_Z_VP], prm[i, K_Z_VI], prm[i, K_Z_VD]
        a_hor, a_up, a_dn = prm[i, K_ACC_HOR], prm[i, K_ACC_UP], prm[i, K_ACC_DN]
        tilt = math.radians(prm[i, K_TILT])
        # PX4's hover thrust estimator (MPC_USE_HTE), noise-free here, is taken as converged
        ht = body.weight_n / body.thrust_max_n if prm[i, K_USE_HTE] > 0.5 else prm[i, K_THR_HOVER]
        thr_min, thr_max = prm[i, K_THR_MIN], prm[i, K_THR_MAX]
        xy_marg = prm[i, K_THR_XY_MARG]
        k_roll, k_pitch, k_yaw = prm[i, K_ROLL_P], prm[i, K_PITCH_P], prm[i, K_YAW_P]
        wr_max, wp_max = math.radians(prm[i, K_ROLLRATE]), math.radians(prm[i, K_PITCHRATE])
        wy_max = math.radians(prm[i, K_YAWRATE])
        dff = prm[i, K_DRAG_FF] * drag_m
        arw = 2.0 / kvp if kvp > 0 else 0.0
        fx_sp, fy_sp, fz_sp = acc_sp[i, 0], acc_sp[i, 1], acc_sp[i, 2]
        ffx = fx_sp if math.isfinite(fx_sp) else 0.0
        ffy = fy_sp if math.isfinite(fy_sp) else 0.0
        ffz = fz_sp if math.isfinite(fz_sp) else 0.0
        ysp, yrf = yaw_sp[i], yawrate_sp[i]
        yr_ff = yrf if math.isfinite(yrf) else 0.0
        vmax, vup, vdn = vxy_max[i], vz_up[i], vz_dn[i]
        wx, wy_, wz = wind[i, 0], wind[i, 1], wind[i, 2]
        on = motors_on[i] and q > 0.0
        resting = idle[i] or not on
        dwr, dwp, dwy = body.ang_acc_max_roll * h, body.ang_acc_max_pitch * h, body.ang_acc_max_yaw * h
        cur = body.avionics_current_a
        for _ in range(n_sub):
            # --- position -> velocity setpoint, limits ------------------------------------
            cx = _pos_to_vel(pos_sp[i, 0], vel_sp[i, 0], px, kp_xy)
            cy = _pos_to_vel(pos_sp[i, 1], vel_sp[i, 1], py, kp_xy)
            cz = _pos_to_vel(pos_sp[i, 2], vel_sp[i, 2], pz, kp_z)
            okx, oky, okz = math.isfinite(cx), math.isfinite(cy), math.isfinite(cz)
            nh = math.sqrt((cx * cx if okx else 0.0) + (cy * cy if oky else 0.0))
            if nh > vmax:
                s = vmax / nh
                cx *= s
                cy *= s
            if okz:
                cz = _clip(cz, -vup, vdn)
            # --- acceleration-limited velocity reference (its slew is fed forward) ---------
            dx = cx - rx if okx else 0.0
            dy = cy - ry if oky else 0.0
            nd = math.sqrt(dx * dx + dy * dy)
            lim = a_hor * h
            if nd > lim:
                s = lim / nd
                dx *= s
                dy *= s
            if okx:
                rx += dx
            else:
                rx = vx
            if oky:
                ry += dy
            else:
                ry = vy
            dz = _clip(cz - rz, -a_up * h, a_dn * h) if okz else 0.0
            if okz:
                rz += dz
            else:
                rz = vz
            # --- velocity PID -> acceleration setpoint -----------------------------------
            ex = rx - vx if okx else 0.0
            ey = ry - vy if oky else 0.0
            ez = rz - vz if okz else 0.0
            if okx:
                ax_sp = dx / h + ffx + dff * rx + kvp * ex + ix - kvd * amx
            else:
                ax_sp = ffx
            if oky:
                ay_sp = dy / h + ffy + dff * ry + kvp * ey + iy - kvd * amy
            else:
                ay_sp = ffy
            if okz:
                az_sp = dz / h + ffz + dff * rz + kzp * ez + iz - kzd * amz
            else:
                az_sp = ffz
            # --- acceleration -> thrust vector (PX4 _accelerationControl) -----------------
            bx, by, bz = -ax_sp, -ay_sp, g
            nb = math.sqrt(bx * bx + by * by + bz * bz)
            bx, by, bz = bx / nb, by / nb, bz / nb
            if math.acos(_clip(bz, -1.0, 1.0)) > tilt:
                nr = math.sqrt(bx * bx + by * by)
                if nr < 1e-12:
                    bx, by, nr = 1.0, 0.0, 1.0
                bx, by, bz = math.sin(tilt) * bx / nr, math.sin(tilt) * by / nr, math.cos(tilt)
            coll = (az_sp * ht / g - ht) / bz
            coll = min(coll, -thr_min)
            tx, ty, tz = bx * coll, by * coll, bz * coll
            # vertical anti-windup, vertical priority with a horizontal margin (PX4 _velocityControl)
            if (tz >= -thr_min and ez >= 0.0) or (tz <= -thr_max and ez <= 0.0):
                ez = 0.0
            txy = math.sqrt(tx * tx + ty * ty)
            alloc = min(txy, xy_marg)
            tz = max(tz, -math.sqrt(max(thr_max * thr_max - alloc * alloc, 0.0)))
            txy_max = math.sqrt(max(thr_max * thr_max - tz * tz, 0.0))
            if txy > txy_max:
                s = txy_max / txy
                tx *= s
                ty *= s
            # tracking anti-windup of the horizontal integrators
            prx, pry = tx * g / ht, ty * g / ht
            if ax_sp * ax_sp + ay_sp * ay_sp > prx * prx + pry * pry:
                ex -= arw * (ax_sp - prx)
                ey -= arw * (ay_sp - pry)
            # --- thrust vector -> attitude setpoint ---------------------------------------
            tn = math.sqrt(tx * tx + ty * ty + tz * tz)
            zx, zy, zz = -tx / tn, -ty / tn, -tz / tn
            yaw_ref = ysp if math.isfinite(ysp) else yaw
            cyr, syr = math.cos(yaw_ref), math.sin(yaw_ref)
            zxp = cyr * zx + syr * zy
            zyp = -syr * zx + cyr * zy
            roll_sp = math.asin(_clip(-zyp, -1.0, 1.0))
            pitch_sp = math.atan2(zxp, zz)
            u_cmd = min(tn, thr_max)
            if resting:
                u_cmd = 0.0
                ix = iy = iz = 0.0
                rx, ry, rz = vx, vy, vz
            else:
                ix += ex * kvi * h
                iy += ey * kvi * h
                iz = _clip(iz + ez * kzi * h, -g, g)
            # --- attitude P -> rates (motor lag, torque-limited) -> attitude ---------------
            if resting:
                wr_sp = wp_sp = wy_sp = 0.0
            else:
                wr_sp = _clip(k_roll * (roll_sp - roll), -wr_max, wr_max)
                wp_sp = _clip(k_pitch * (pitch_sp - pitch), -wp_max, wp_max)
                if math.isfinite(ysp):
                    wy_sp = _clip(k_yaw * _wrap_pi(ysp - yaw) + yr_ff, -wy_max, wy_max)
                else:
                    wy_sp = _clip(yr_ff, -wy_max, wy_max)
            wr = _rate_step(wr, wr_sp, k_motor, dwr)
            wp = _rate_step(wp, wp_sp, k_motor, dwp)
            wy = _rate_step(wy, wy_sp, k_motor, dwy)
            roll += wr * h
            pitch += wp * h
            yaw = _wrap_pi(yaw + wy * h)
            u += (u_cmd - u) * k_motor
            t_n = u * body.thrust_max_n
            # --- translation --------------------------------------------------------------
            cr, sr = math.cos(roll), math.sin(roll)
            cp, sp = math.cos(pitch), math.sin(pitch)
            cyw, syw = math.cos(yaw), math.sin(yaw)
            zbx = cyw * sp * cr + syw * sr
            zby = syw * sp * cr - cyw * sr
            zbz = cp * cr
            ax = (-t_n * zbx) / body.mass_kg - drag_m * (vx - wx)
            ay = (-t_n * zby) / body.mass_kg - drag_m * (vy - wy_)
            az = (-t_n * zbz) / body.mass_kg - drag_m * (vz - wz) + g
            if pz >= 0.0 and az >= 0.0:
                # resting on the ground: the ground carries the weight, friction holds it still
                touch = True
            else:
                vx += ax * h
                vy += ay * h
                vz += az * h
                dpx, dpy = vx * h, vy * h
                px += dpx
                py += dpy
                pz += vz * h
                path += math.sqrt(dpx * dpx + dpy * dpy)
                touch = pz >= 0.0
            if touch:
                pz = 0.0
                vx = vy = vz = 0.0
                ax = ay = az = 0.0
                roll = pitch = 0.0
                wr = wp = wy = 0.0
                gs += h
            else:
                gs = 0.0
            amx, amy, amz = ax, ay, az
            # --- battery ------------------------------------------------------------------
            cur = body.avionics_current_a
            if on:
                cur += body.hover_current_a * (t_n / body.weight_n) ** 1.5
            q = max(q - cur * h / body.capacity_as, 0.0)
            if q <= 0.0:
                on = False
                resting = True
        pos[i, 0], pos[i, 1], pos[i, 2] = px, py, pz
        vel[i, 0], vel[i, 1], vel[i, 2] = vx, vy, vz
        att[i, 0], att[i, 1], att[i, 2] = roll, pitch, yaw
        rates[i, 0], rates[i, 1], rates[i, 2] = wr, wp, wy
        thrust[i] = u
        vel_ref[i, 0], vel_ref[i, 1], vel_ref[i, 2] = rx, ry, rz
        vel_int[i, 0], vel_int[i, 1], vel_int[i, 2] = ix, iy, iz
        acc[i, 0], acc[i, 1], acc[i, 2] = amx, amy, amz
        soc[i] = q
        current[i] = cur
        voltage[i] = body.cells * (body.v_empty_cell_v + (body.v_charged_cell_v - body.v_empty_cell_v) * q) \
            - cur * body.r_internal_ohm
        ground_s[i] = gs
        path_m[i] = path


# --- the batched env's motion model -----------------------------------------------------------
def layer_altitudes(profile: Profile) -> np.ndarray:
    """Each UAV's altitude layer (U,) in units, spread evenly over ``world.altitude`` (as the env does)."""
    n = profile.team.size
    return np.linspace(*profile.world.altitude, n) if n > 1 else np.array([profile.world.altitude[0]])


class MultirotorMotion:
    """The batched env's ``multirotor`` motion: each UAV is a multirotor under PX4-like velocity control.

    Every step, a UAV's action heading times the profile's speed (``uav.step_length`` units per
    step, 5.2 m/s in the ``paper`` world) becomes a horizontal velocity setpoint, as an agent
    flying over MAVLink sends it in offboard; an action with norm below ``uav.hover_below_norm``
    asks for zero velocity. Height is held on the UAV's altitude layer by position control. The
    model then runs ``step_s * physics_hz`` physics steps (125 at 0.5 s and 250 Hz).

    ``state.pos`` and ``state.vel`` of the world stay 2-D in units (``vel`` is the displacement
    over the step); the 3-D bodies live here, one per world and UAV (B * U). A world whose step
    counter is 0, or whose UAV was moved by someone else (tests placing UAVs by hand), starts that
    UAV afresh: in trimmed hover on its layer at the world's position. ``move`` returns the
    horizontal distance flown in units (the path, not the displacement), which the world charges
    as movement energy.
    """

    def __init__(self, profile: Profile, airframe: str | Path | Airframe = "sih-quad",
                 world: str | Path | WorldScale = "paper", physics_hz: int | None = None):
        self.airframe = airframe if isinstance(airframe, Airframe) else load_airframe(airframe)
        self.scale = world if isinstance(world, WorldScale) else load_world_scale(world)
        self.physics_hz = int(physics_hz or self.airframe.simulation.physics_hz)
        n_sub = self.scale.step_s * self.physics_hz
        if n_sub < 1 or abs(n_sub - round(n_sub)) > 1e-9:
            raise EnvUsageError(
                f"physics_hz {self.physics_hz} must give a whole number of physics steps per mission step "
                f"of {self.scale.step_s} s (world {self.scale.name!r})."
            )
        self.n_sub = round(n_sub)
        self.h_s = 1.0 / self.physics_hz
        self.speed_m_s = self.scale.speed_m_s(profile.uav.step_length)
        if self.speed_m_s > self.airframe.autopilot.MPC_XY_VEL_MAX:
            raise EnvUsageError(
                f"the profile's speed {self.speed_m_s:.2f} m/s (uav.step_length in world {self.scale.name!r}) "
                f"exceeds the airframe's MPC_XY_VEL_MAX {self.airframe.autopilot.MPC_XY_VEL_MAX} m/s."
            )
        self.profile = profile
        self.layers_m = layer_altitudes(profile) * self.scale.unit_m
        self.n_uav = profile.team.size
        self.bodies: MultirotorBodies | None = None
        self._last_pos: np.ndarray | None = None

    def _allocate(self, n_envs: int) -> None:
        self.bodies = MultirotorBodies(self.airframe, n_envs * self.n_uav)
        self.bodies.pos_sp[:] = np.nan
        self.bodies.pos_sp[:, 2] = -np.tile(self.layers_m, n_envs)
        self.bodies.vel_sp[:, 2] = np.nan
        self.bodies.yaw_sp[:] = 0.0
        self._last_pos = np.full((n_envs, self.n_uav, 2), np.nan)

    def move(self, state, actions: np.ndarray, envs: np.ndarray) -> np.ndarray:
        """actions (B, U, 2) in [-1, 1] (clipped); returns moved (B, U), horizontal path in units."""
        n_envs, n_uav = state.alive.shape
        if self.bodies is None or self.bodies.n != n_envs * n_uav:
            self._allocate(n_envs)
        bod, unit = self.bodies, self.scale.unit_m
        envs = np.asarray(envs, dtype=np.int64)
        flat = (envs[:, None] * n_uav + np.arange(n_uav)[None, :])           # (E, U) body index
        same = (np.abs(state.pos[envs] - self._last_pos[envs]) <= 1e-9).all(-1)     # False where NaN
        fresh = (state.t[envs] == 0)[:, None] | ~same
        if fresh.any():
            idx = flat[fresh]
            xy = state.pos[envs][fresh]
            bod.pos[idx, 0] = xy[:, 1] * unit
            bod.pos[idx, 1] = xy[:, 0] * unit
            bod.pos[idx, 2] = -self.layers_m[np.nonzero(fresh)[1]]
            bod.att[idx, 2] = 0.0
            bod.soc[idx] = self.airframe.battery.initial_fraction
            bod.trim_hover(idx)
        a = np.clip(actions[envs], -1.0, 1.0)
        direction, frac = headings(a, self.profile)
        head = direction * (frac * self.speed_m_s)[..., None]
        bod.vel_sp[flat, 0] = head[..., 1]                                     # north <- mission y
        bod.vel_sp[flat, 1] = head[..., 0]                                     # east  <- mission x
        alive = state.alive[envs]
        sel = flat[alive]
        path0 = bod.path_m[sel].copy()
        bod.advance(sel, self.n_sub, self.h_s)
        moved = np.zeros((n_envs, n_uav))
        e_idx, u_idx = np.nonzero(alive)
        moved[envs[e_idx], u_idx] = (bod.path_m[sel] - path0) / unit
        new_xy = np.stack([bod.pos[sel, 1], bod.pos[sel, 0]], -1) / unit
        rows, cols = envs[e_idx], u_idx
        state.vel[rows, cols] = new_xy - state.pos[rows, cols]
        state.pos[rows, cols] = new_xy
        dead = ~alive
        if dead.any():
            state.vel[envs[np.nonzero(dead)[0]], np.nonzero(dead)[1]] = 0.0
        self._last_pos[envs] = state.pos[envs]
        return moved
