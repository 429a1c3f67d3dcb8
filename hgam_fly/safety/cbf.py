"""The safety layer: a control-barrier-function QP that changes a commanded velocity as little as
possible so the UAV keeps off obstacles, walls and team mates on its own altitude layer.

    safety = SafetyFilter(SafetyParams(...))          # the QP is built once (CasADi + qpOASES)
    v_safe, info = safety.certify(state, v_cmd)       # one call per decision

Horizontal plane, consistent units chosen by the caller (mission units and steps in the batched
env, metres and seconds on a vehicle). With ``v`` the certified velocity (2,):

    minimise   |v - v_cmd|^2
    subject to  -d_k . v  >= -gamma (r_k - r_safe) / dt   for every laser beam k that sees
                                                          something (d_k its unit direction,
                                                          r_k its range): the UAV may close at
                                                          most a fraction gamma of its margin to
                                                          that point per period
                n_w . v   >= -gamma (g_w - r_safe) / dt   for each wall w (inward normal n_w,
                                                          g_w distance to it)
                u_ij . (v - v_j) >= -gamma (|p - p_j| - d_sep) / dt   for each neighbour j on the
                                                          same layer (u_ij away from it)
                c_m . v   <= v_max                        speed limit (8-sided polygon)
                c_m . (v - v_prev) <= a_max dt            acceleration limit (8-sided polygon)

Every barrier ``h`` here is convex in position (distance to a point, to a half-plane), so
``h(p + v dt) >= h(p) + grad h . v dt``: the linear constraint keeps the true distance at or
above ``(1 - gamma) h`` at the next period; with ``0 < gamma < 1`` a UAV outside its margin never
enters it. The laser points sample the obstacles' surfaces, so ``r_safe`` includes an allowance
for a surface bulging between two beams.

If the QP is infeasible (closing in faster than the acceleration limit can stop), the filter
brakes: the previous velocity shrunk towards zero by ``a_max dt``, and ``info["fallback"]`` is
True. It never raises in flight.
"""

from __future__ import annotations

import math
import os
import sys
from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np

POLYGON_SIDES = 8


@dataclass(frozen=True)
class SafetyParams:
    """Limits and margins, in the caller's units."""

    dt: float                     # control period
    v_max: float                  # speed limit
    a_max: float                  # acceleration limit
    r_safe: float                 # keep this far from any laser point (UAV radius + margin + beam gap)
    d_sep: float                  # separation from a team mate on the same layer
    gamma: float = 0.5            # fraction of the margin that may be closed per period
    n_beams: int = 16             # laser beams (beam k at world angle 2*pi*k/n_beams)
    beam_range: float = 4.0       # beams at or beyond this see nothing
    max_neighbours: int = 4       # neighbour constraints kept (nearest first)
    workspace: tuple[float, float] | None = None   # (W, H): walls at 0 and W, 0 and H


@dataclass
class SafetyState:
    """What the filter needs to know: position (2,), last velocity (2,), laser ranges (N,), and the
    positions/velocities of team mates on the same altitude layer ((K, 2) each)."""

    pos: np.ndarray
    vel: np.ndarray
    ranges: np.ndarray
    others_pos: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    others_vel: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))


@contextmanager
def _quiet_stdout():
    """qpOASES prints a licence banner on construction; keep it out of our output."""
    try:
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):
        yield
        return
    sys.stdout.flush()
    saved = os.dup(fd)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, fd)
        yield
    finally:
        os.dup2(saved, fd)
        os.close(devnull)
        os.close(saved)


class SafetyFilter:
    """The CBF-QP, built once; :meth:`certify` fills its data and solves it."""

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
        self.n_rows = params.n_beams + 4 + params.max_neighbours + 2 * POLYGON_SIDES
        with _quiet_stdout():
            self.qp = ca.conic("cbf", "qpoases", {"h": ca.Sparsity.dense(2, 2), "a": ca.Sparsity.dense(self.n_rows, 2)},
                               {"printLevel": "none", "error_on_fail": False})
        self.h = 2.0 * np.eye(2)
        self.a = np.zeros((self.n_rows, 2))
        self.lb = np.full(self.n_rows, -1e9)
        self.ub = np.full(self.n_rows, np.inf)

    def certify(self, state: SafetyState, v_cmd: np.ndarray) -> tuple[np.ndarray, dict]:
        """The certified velocity (2,) closest to ``v_cmd`` and a report of the intervention."""
        p = self.p
        v_cmd = np.asarray(v_cmd, dtype=np.float64)
        if not np.isfinite(v_cmd).all():
            v_cmd = np.zeros(2)   # a NaN command is treated as "hold": the caller also counts it
        a, lb, ub = self.a, self.lb, self.ub
        a[:] = 0.0
        lb[:] = -1e9
        ub[:] = np.inf
        row = 0
        k_gain = p.gamma / p.dt
        ranges = np.asarray(state.ranges, dtype=np.float64)
        seen = ranges < p.beam_range - 1e-9
        n = len(self.beams)
        a[row:row + n][seen] = -self.beams[seen]
        lb[row:row + n][seen] = -k_gain * (ranges[seen] - p.r_safe)
        row += n
        if p.workspace is not None:
            w, h = p.workspace
            x, y = state.pos
            for normal, gap in (((1.0, 0.0), x), ((-1.0, 0.0), w - x), ((0.0, 1.0), y), ((0.0, -1.0), h - y)):
                a[row] = normal
                lb[row] = -k_gain * (gap - p.r_safe)
                row += 1
        else:
            row += 4
        others = np.asarray(state.others_pos, dtype=np.float64).reshape(-1, 2)
        others_v = np.asarray(state.others_vel, dtype=np.float64).reshape(-1, 2)
        if len(others):
            rel = state.pos - others
            dist = np.linalg.norm(rel, axis=1)
            for j in np.argsort(dist)[: p.max_neighbours]:
                u = rel[j] / max(dist[j], 1e-9)
                a[row] = u
                lb[row] = -k_gain * (dist[j] - p.d_sep) + u @ others_v[j]
                row += 1
        row = self.n_rows - 2 * POLYGON_SIDES
        a[row:row + POLYGON_SIDES] = self.poly
        ub[row:row + POLYGON_SIDES] = p.v_max * self.poly_scale
        row += POLYGON_SIDES
        v_prev = np.asarray(state.vel, dtype=np.float64)
        a[row:row + POLYGON_SIDES] = self.poly
        ub[row:row + POLYGON_SIDES] = self.poly @ v_prev + p.a_max * p.dt * self.poly_scale
        lb_clip = np.where(lb > -1e9, lb, -1e9)

        sol = self.qp(h=self.h, g=-2.0 * v_cmd, a=a, lba=lb_clip, uba=ub)
        stats = self.qp.stats()
        v = np.asarray(sol["x"]).reshape(2)
        feasible = bool(stats.get("success", False)) and np.isfinite(v).all() and self._satisfies(v, lb_clip, ub)
        if not feasible:
            speed = float(np.linalg.norm(v_prev))
            shrink = max(speed - p.a_max * p.dt, 0.0) / speed if speed > 0 else 0.0
            v = v_prev * shrink
        change = float(np.linalg.norm(v - v_cmd))
        return v, {"fallback": not feasible, "intervened": change > 1e-6, "change": change,
                   "status": stats.get("return_status", "")}

    def _satisfies(self, v: np.ndarray, lb: np.ndarray, ub: np.ndarray, tol: float = 1e-6) -> bool:
        av = self.a @ v
        return bool((av >= lb - tol).all() and (av <= ub + tol).all())
