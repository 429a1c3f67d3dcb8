"""The safety layer: a control-barrier-function QP that changes a commanded velocity as little as
possible so the UAV keeps off obstacles, walls and team mates on its own altitude layer.

    safety = SafetyFilter(SafetyParams(...))          # the QP is built once (CasADi + qpOASES)
    v_safe, info = safety.certify(state, v_cmd)       # one call per decision

Horizontal plane, consistent units chosen by the caller (mission units and steps in the batched
env, metres and seconds on a vehicle). With ``v`` the certified velocity (2,), held for one
period ``dt``:

    minimise   |v - v_cmd|^2
    subject to  -d_k . v  >= -f(r_k - r_safe)            for every laser beam k that sees
                                                          something (d_k its unit direction,
                                                          r_k its range)
                n_w . v   >= -f(g_w - r_safe)            for each wall w (inward normal n_w,
                                                          g_w distance to it)
                u_ij . (v - v_j) >= -gamma (|p - p_j| - d_sep) / dt   for each neighbour j on the
                                                          same layer (u_ij away from it)
                c_m . v   <= v_max                        speed limit (8-sided polygon)
                c_m . (v - v_prev) <= a_max dt            acceleration limit (8-sided polygon;
                                                          v_prev: SafetyState.vel, a flying
                                                          agent's previous setpoint)

**The barriers' braking curve** ``f(h)``: the fastest closing speed from which the UAV can still
stop within the gap ``h`` to its margin, shedding ``a_brake dt`` of speed per period (velocities
held for a period each). From ``(n + phi) a_brake dt`` (``0 <= phi < 1``) the stop covers
``a_brake dt^2 ((n + 1) phi + n (n + 1) / 2)``; ``f`` inverts that, piecewise linear in ``h``,
and ``f(h) = gamma h / dt`` inside the margin (``h < 0``: move out). So a UAV closes at full
speed until its braking distance and not before (the earlier rule, closing at most a fraction
``gamma`` of the gap per period, slowed every UAV within ~25 m of anything at 5.2 m/s).

Why it holds. Every barrier here is convex in position (distance to a point, to a half-plane), so
``h(p + v dt) >= h(p) - c dt`` with ``c`` the closing speed. One period at ``c <= f(h)`` leaves
``h' >= h - f(h) dt``, and ``f(h - f(h) dt) = f(h) - a_brake dt`` exactly (the stop's next
period; below one period's braking, ``h < a_brake dt^2``, ``f(h) = h / dt`` reaches the margin
in one period and 0 is allowed next): the closing speed allowed next period is what braking at
``a_brake`` leaves, so the constraints stay feasible and ``h`` never goes below 0
(``tests/safety`` checks the identity and flies the filter at walls, boxes and cylinders).
``a_brake`` is at most the acceleration polygon's inscribed ``a_max cos(pi/8)``, which the
polygon allows in every direction; by default half of it: a vehicle's velocity lags its setpoint
(PX4's ramp at MPC_ACC_HOR and its velocity loop), and the other half and ``r_safe``'s margin
absorb that lag. The laser points sample the
obstacles' surfaces, so ``r_safe`` includes an allowance for a surface bulging between two beams
(a box corner midway between two 22.5-degree beams reads 1.27 times its distance).

If the QP is infeasible (closing in faster than the acceleration limit can stop, two barriers
and a limit in conflict), the filter brakes: the previous velocity shrunk towards zero by
``a_max dt``, and ``info["fallback"]`` is True. It never raises in flight.

**Speed.** The constraint rows are filled by one compiled kernel; the commanded velocity is then
checked against them, and the QP is solved only when it breaks one (a command that satisfies
every constraint is the QP's unique minimiser, cost zero: returned as it is, ``intervened`` and
``solved`` False). The solver is called through a CasADi ``FunctionBuffer`` bound to numpy
arrays once, so a solve copies and converts nothing (about 10 us, against ~150 us for a call with
keyword arrays).
"""

from __future__ import annotations

import io
import math
import os
import sys
from contextlib import contextmanager, redirect_stdout
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from hgam_fly.compiling import inner_kernel
from hgam_fly.errors import HgamFlyError

POLYGON_SIDES = 8
_FREE = -1e9            # lower bound of a row that constrains nothing
BINDING_KINDS = ("obstacle", "wall", "mate", "speed", "accel")


class SafetyConfigError(HgamFlyError):
    """The safety filter's parameters cannot work together."""


@dataclass(frozen=True)
class SafetyParams:
    """Limits and margins, in the caller's units."""

    dt: float                     # control period (a certified velocity is held this long)
    v_max: float                  # speed limit
    a_max: float                  # acceleration limit
    r_safe: float                 # keep this far from any laser point (UAV radius + margin + beam gap)
    d_sep: float                  # separation from a team mate on the same layer
    gamma: float = 0.5            # inside a margin: leave at least this fraction of the overlap per period;
    #                               for mates: the fraction of the separation margin that may close per period
    n_beams: int = 16             # laser beams (beam k at world angle 2*pi*k/n_beams)
    beam_range: float = 4.0       # beams at or beyond this see nothing
    max_neighbours: int = 4       # neighbour constraints kept (nearest first)
    workspace: tuple[float, float] | None = None   # (W, H): walls at 0 and W, 0 and H
    a_brake: float | None = None  # deceleration the barriers count on; None: half of a_max cos(pi/8)

    def __post_init__(self) -> None:
        for name in ("dt", "v_max", "a_max"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise SafetyConfigError(f"SafetyParams.{name} must be a finite number > 0, got {value!r}.")
        limit = self.a_max * math.cos(math.pi / POLYGON_SIDES)
        if self.a_brake is not None and not 0 < self.a_brake <= limit * (1 + 1e-12):
            raise SafetyConfigError(
                f"SafetyParams.a_brake {self.a_brake!r} must be > 0 and at most a_max cos(pi/8) = {limit:.4g}: the "
                "acceleration polygon guarantees no more braking than that in every direction.")

    @property
    def brake(self) -> float:
        """The deceleration the barriers' braking curve uses (``a_brake``, or its default)."""
        return self.a_brake if self.a_brake is not None else 0.5 * self.a_max * math.cos(math.pi / POLYGON_SIDES)


@dataclass
class SafetyState:
    """What the filter needs to know: position (2,), the velocity being flown (2,), laser ranges
    (N,), and the positions/velocities of team mates on the same altitude layer ((K, 2) each).

    ``vel`` is what the acceleration limit and the braking fallback are measured from. A flying
    agent passes its previous certified setpoint: PX4 ramps its velocity reference towards each
    setpoint at MPC_ACC_HOR, so setpoints that change by at most ``a_max dt`` per period are
    followed as sent. The measured velocity lags the reference by the velocity loop's tracking
    error, and limiting the change from it slowed every acceleration below the vehicle's own
    (greedy over the multirotor model: C 0.887 against 0.921 from the setpoint, seeds 0..19)."""

    pos: np.ndarray
    vel: np.ndarray
    ranges: np.ndarray
    others_pos: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    others_vel: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))


def mission_safety_params(profile, unit_m: float, step_s: float, acc_hor_m_s2: float,
                          margin_m: float | None = None) -> SafetyParams:
    """The filter a flying agent uses, in metres and seconds in the mission frame's axes (x east,
    y north): dt one mission step (the time a command is held), v_max from the mission speed,
    a_max the vehicle's MPC_ACC_HOR, r_safe the UAV radius plus ``margin_m`` (None: one mission
    step of travel), walls the profile's workspace, beams and range the profile's lasers."""
    p = profile
    margin = p.uav.step_length * unit_m if margin_m is None else margin_m
    speed_m_s = p.uav.step_length * unit_m / step_s
    w, h, _ = p.world.size
    # The filter's speed polygon is scaled so that no direction exceeds v_max; with v_max the
    # mission speed itself every full-speed command would be cut by 8% (an "intervention" at
    # every decision). The polygon's inscribed circle is the mission speed instead: commands
    # pass untouched, the worst direction allows 8% more, far below MPC_XY_VEL_MAX.
    v_max = speed_m_s / math.cos(math.pi / POLYGON_SIDES)
    # Mates (and the way out of a margin) close at most a fraction gamma of the margin per
    # period, which needs a deceleration of (gamma / dt) v at speed v: half of a_max at full speed.
    gamma = min(0.5 * step_s * acc_hor_m_s2 / v_max, 0.9)
    return SafetyParams(
        dt=step_s, v_max=v_max, gamma=gamma, a_max=acc_hor_m_s2, r_safe=p.uav.radius * unit_m + margin,
        d_sep=2.0 * p.uav.radius * unit_m + margin, n_beams=p.sensors.laser_beams,
        beam_range=p.view_range * unit_m, workspace=(w * unit_m, h * unit_m))


@inner_kernel
def braking_speed(h: float, a_brake: float, dt: float, gamma: float) -> float:
    """``f(h)``: the largest closing speed with which a gap ``h`` to the margin can still be
    stopped in, shedding ``a_brake dt`` per period (see the module docstring); ``gamma h / dt``
    for ``h < 0``."""
    if h < 0.0:
        return gamma * h / dt
    u = h / (a_brake * dt * dt)                       # the gap in units of one period's braking
    n = math.floor(math.sqrt(2.0 * u + 0.25) - 0.5)   # whole periods of braking: n (n + 1) / 2 <= u
    while n * (n + 1) * 0.5 > u:                      # (guard against rounding at the integer points)
        n -= 1
    while (n + 1) * (n + 2) * 0.5 <= u:
        n += 1
    return (n + (u - n * (n + 1) * 0.5) / (n + 1)) * a_brake * dt


@inner_kernel
def _ascending(x):
    """The indices that sort ``x`` (m,) ascending, ties in index order: an insertion sort, for
    the few mates a UAV has (numba's np.argsort costs seconds of compile on a first run)."""
    m = x.shape[0]
    order = np.empty(m, np.int64)
    for j in range(m):
        i = j
        while i > 0 and x[order[i - 1]] > x[j]:
            order[i] = order[i - 1]
            i -= 1
        order[i] = j
    return order


@njit(cache=True)
def _fill_rows(a, lb, ub, beams, ranges, beam_range, pos, walls, width, height, r_safe, a_brake, dt, gamma,
               others_pos, others_vel, d_sep, mate_row, n_mate_rows, poly, accel_row, dv_max, v_prev, v_cmd):
    """Fill the rows that depend on the state (beams, walls, mates, acceleration) and return
    whether ``v_cmd`` satisfies every row. Rows: beams 0..N-1, walls N..N+3, mates, speed, accel."""
    n = beams.shape[0]
    for k in range(n):
        r = ranges[k]
        lb[k] = -braking_speed(r - r_safe, a_brake, dt, gamma) if r < beam_range - 1e-9 else _FREE
    if walls:
        lb[n] = -braking_speed(pos[0] - r_safe, a_brake, dt, gamma)
        lb[n + 1] = -braking_speed(width - pos[0] - r_safe, a_brake, dt, gamma)
        lb[n + 2] = -braking_speed(pos[1] - r_safe, a_brake, dt, gamma)
        lb[n + 3] = -braking_speed(height - pos[1] - r_safe, a_brake, dt, gamma)
    k_gain = gamma / dt
    for r in range(n_mate_rows):
        a[mate_row + r, 0] = 0.0
        a[mate_row + r, 1] = 0.0
        lb[mate_row + r] = _FREE
    m = others_pos.shape[0]
    if m > 0:
        dist = np.empty(m)
        for j in range(m):
            dist[j] = math.hypot(pos[0] - others_pos[j, 0], pos[1] - others_pos[j, 1])
        order = _ascending(dist)
        for r in range(min(m, n_mate_rows)):
            j = order[r]
            d = max(dist[j], 1e-9)
            ux, uy = (pos[0] - others_pos[j, 0]) / d, (pos[1] - others_pos[j, 1]) / d
            a[mate_row + r, 0] = ux
            a[mate_row + r, 1] = uy
            lb[mate_row + r] = -k_gain * (dist[j] - d_sep) + ux * others_vel[j, 0] + uy * others_vel[j, 1]
    for s in range(poly.shape[0]):
        ub[accel_row + s] = poly[s, 0] * v_prev[0] + poly[s, 1] * v_prev[1] + dv_max
    ok = True
    for row in range(a.shape[0]):
        av = a[row, 0] * v_cmd[0] + a[row, 1] * v_cmd[1]
        if av < lb[row] or av > ub[row]:
            ok = False
            break
    return ok


@njit(cache=True)
def _check_solution(a, lb, ub, v, tol, kind_of_row):
    """Whether ``v`` satisfies every row within ``tol``, and a bit mask of the kinds of rows
    (``kind_of_row``, indices into BINDING_KINDS) that hold with equality at ``v``."""
    ok = math.isfinite(v[0]) and math.isfinite(v[1])
    bits = 0
    for row in range(a.shape[0]):
        av = a[row, 0] * v[0] + a[row, 1] * v[1]
        if av < lb[row] - tol or av > ub[row] + tol:
            ok = False
        if abs(av - lb[row]) <= tol or abs(av - ub[row]) <= tol:
            bits |= 1 << kind_of_row[row]
    return ok, bits


@contextmanager
def _quiet_stdout():
    """qpOASES prints a licence banner on construction; keep it out of our output. CasADi prints
    through Python's ``sys.stdout`` (which buffers it until exit when stdout is a pipe or a file),
    its plugins' C code to file descriptor 1: both are pointed away meanwhile."""
    try:
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):
        with redirect_stdout(io.StringIO()):
            yield
        return
    sys.stdout.flush()
    saved = os.dup(fd)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, fd)
        with redirect_stdout(io.StringIO()):
            yield
    finally:
        os.dup2(saved, fd)
        os.close(devnull)
        os.close(saved)


class SafetyFilter:
    """The CBF-QP, built once; :meth:`certify` fills its data and solves it (module docstring)."""

    def __init__(self, params: SafetyParams):
        import casadi as ca

        self.p = params
        angles = 2 * np.pi * np.arange(params.n_beams) / params.n_beams
        self.beams = np.stack([np.cos(angles), np.sin(angles)], 1)
        sides = 2 * np.pi * (np.arange(POLYGON_SIDES) + 0.5) / POLYGON_SIDES
        self.poly = np.stack([np.cos(sides), np.sin(sides)], 1)
        # The polygon's inscribed radius is v_max, so it allows a little more than v_max on the
        # diagonals; scale it in so no direction exceeds the limit.
        self.poly_scale = math.cos(math.pi / POLYGON_SIDES)
        n, k = params.n_beams, params.max_neighbours
        self.n_rows = n + 4 + k + 2 * POLYGON_SIDES
        self._walls = slice(n, n + 4)
        self._mates = slice(n + 4, n + 4 + k)
        self._speed = slice(n + 4 + k, n + 4 + k + POLYGON_SIDES)
        self._accel = slice(n + 4 + k + POLYGON_SIDES, self.n_rows)
        with _quiet_stdout():
            self.qp = ca.conic("cbf", "qpoases", {"h": ca.Sparsity.dense(2, 2), "a": ca.Sparsity.dense(self.n_rows, 2)},
                               {"printLevel": "none", "error_on_fail": False})
            self._buf, self._solve = self.qp.buffer()
        # The QP's data, bound to the solver's buffer once (dense matrices in column-major order).
        self._in = {name: np.zeros(self.qp.nnz_in(i)) for i, name in enumerate(self.qp.name_in())}
        self._out = {name: np.zeros(self.qp.nnz_out(i)) for i, name in enumerate(self.qp.name_out())}
        self._in["h"][:] = (2.0 * np.eye(2)).ravel(order="F")
        self._in["lbx"][:] = -np.inf
        self._in["ubx"][:] = np.inf
        for i, name in enumerate(self.qp.name_in()):
            self._buf.set_arg(i, memoryview(self._in[name]))
        for i, name in enumerate(self.qp.name_out()):
            self._buf.set_res(i, memoryview(self._out[name]))
        self.a = self._in["a"].reshape(2, self.n_rows).T      # (rows, 2) view of the solver's buffer
        self.lb, self.ub = self._in["lba"], self._in["uba"]
        self._g, self._x = self._in["g"], self._out["x"]
        self.a[:] = 0.0
        self.lb[:] = _FREE
        self.ub[:] = np.inf
        self.a[:n] = -self.beams
        self.a[self._walls] = ((1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0))
        self.a[self._speed] = self.poly
        self.ub[self._speed] = params.v_max * self.poly_scale
        self.a[self._accel] = self.poly
        self._kind_of_row = np.zeros(self.n_rows, np.int64)     # index into BINDING_KINDS of each row
        for k, rows in enumerate((slice(0, n), self._walls, self._mates, self._speed, self._accel)):
            self._kind_of_row[rows] = k
        w, h = params.workspace if params.workspace is not None else (0.0, 0.0)
        self._consts = (params.beam_range, params.workspace is not None, float(w), float(h), params.r_safe,
                        params.brake, params.dt, params.gamma)
        self._dv_max = params.a_max * params.dt * self.poly_scale
        self._zeros = np.zeros((0, 2))
        self.solves = 0            # QPs solved (a command that already satisfies every constraint needs none)
        self.certify(SafetyState(np.zeros(2), np.zeros(2), np.full(n, params.beam_range)), np.zeros(2))
        self.solves = 0

    def certify(self, state: SafetyState, v_cmd: np.ndarray) -> tuple[np.ndarray, dict]:
        """The certified velocity (2,) closest to ``v_cmd`` and a report of the intervention.

        The QP is solved only when ``v_cmd`` breaks one of its constraints: a command that
        satisfies them all is the QP's unique minimiser (its cost is zero there), so it is
        returned unchanged with ``intervened`` False and ``solved`` False, exactly what the solver
        would have given. Report keys: ``intervened`` (the velocity changed), ``change``
        (|v - v_cmd|), ``fallback`` (the QP was infeasible: braking instead), ``solved`` (the QP
        was solved), ``status`` (the solver's status when it failed, else ""), ``binding`` (the
        kinds of constraint that hold with equality at the certified velocity: "obstacle",
        "wall", "mate", "speed", "accel")."""
        p = self.p
        v_cmd = np.ascontiguousarray(v_cmd, dtype=np.float64).reshape(2)
        if not (math.isfinite(v_cmd[0]) and math.isfinite(v_cmd[1])):
            v_cmd = np.zeros(2)   # a NaN command is treated as "hold": the caller also counts it
        v_prev = np.ascontiguousarray(state.vel, dtype=np.float64).reshape(2)
        others = state.others_pos
        if len(others):
            # C-contiguous float64 whatever the caller passes: one compiled signature of _fill_rows
            others = np.ascontiguousarray(others, dtype=np.float64).reshape(-1, 2)
            others_v = np.ascontiguousarray(state.others_vel, dtype=np.float64).reshape(-1, 2)
        else:
            others = others_v = self._zeros
        beam_range, walls, w, h, r_safe, a_brake, dt, gamma = self._consts
        ranges = np.ascontiguousarray(state.ranges, dtype=np.float64)
        pos = np.ascontiguousarray(state.pos, dtype=np.float64)
        ok = _fill_rows(self.a, self.lb, self.ub, self.beams, ranges, beam_range, pos, walls, w, h, r_safe, a_brake,
                        dt, gamma, others, others_v, p.d_sep, self._mates.start, p.max_neighbours, self.poly,
                        self._accel.start, self._dv_max, v_prev, v_cmd)
        if ok:
            return v_cmd, {"fallback": False, "intervened": False, "change": 0.0, "solved": False, "status": "",
                           "binding": ()}

        self._g[:] = -2.0 * v_cmd
        self._solve()
        self.solves += 1
        v = self._x.copy()
        feasible, bits = _check_solution(self.a, self.lb, self.ub, v, 1e-6, self._kind_of_row)
        status = ""
        if not feasible:
            status = str(self._buf.stats().get("return_status", ""))
            speed = float(np.linalg.norm(v_prev))
            shrink = max(speed - p.a_max * p.dt, 0.0) / speed if speed > 0 else 0.0
            v = v_prev * shrink
        change = float(np.linalg.norm(v - v_cmd))
        binding = tuple(kind for k, kind in enumerate(BINDING_KINDS) if bits >> k & 1) if feasible else ()
        return v, {"fallback": not feasible, "intervened": change > 1e-6, "change": change, "solved": True,
                   "status": status, "binding": binding}


def warm_up(params: SafetyParams) -> None:
    """Compile (or load from numba's cache) the filter's kernels for the arguments a flying agent
    passes them: mates in view, a command to certify."""
    mates = np.array([[5.0, 5.0], [9.0, 2.0]])
    SafetyFilter(params).certify(SafetyState(pos=np.zeros(2), vel=np.zeros(2),
                                             ranges=np.full(params.n_beams, params.beam_range),
                                             others_pos=mates, others_vel=np.zeros_like(mates)), np.array([1.0, 0.5]))
