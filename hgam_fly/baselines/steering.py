"""Reactive steering shared by the non-learned policies: head for a goal, keep off obstacles.

Works from what a UAV senses (its laser ranges), so the same code can fly a real vehicle:
beams shorter than ``safe`` push the heading away from what they see and, when the goal lies
behind an obstacle, slide the UAV along its surface on the side nearer the goal.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


def steer(goal: np.ndarray, ranges: np.ndarray, dirs: np.ndarray, safe: float) -> np.ndarray:
    """A unit heading towards ``goal`` that avoids obstacles.

    goal (..., 2) vector to the goal (zero keeps zero: hover); ranges (..., N) laser ranges in
    units; dirs (N, 2) beam unit vectors; safe: distance below which a beam repels.
    Returns (..., 2): unit headings, or zeros where the goal is zero and nothing is near.

    Per UAV: ``g`` the unit goal; each beam shorter than ``safe`` pushes with weight
    ``((safe - r) / safe)^2`` away along its direction (``repulse``); the heading
    ``g + 2 repulse + side * tangent`` (the tangent of the repulsion on the goal's side, added
    when |repulse| > 0.05) is normalised. A numba loop: one decision of a flying agent costs
    microseconds, not the ~100 us of the equivalent dozen numpy calls.
    """
    goal = np.asarray(goal, np.float64)
    ranges = np.asarray(ranges, np.float64)
    n = ranges.shape[-1]
    if goal.shape[:-1] == ranges.shape[:-1]:
        lead = goal.shape[:-1]
        g, r = np.ascontiguousarray(goal).reshape(-1, 2), np.ascontiguousarray(ranges).reshape(-1, n)
    else:
        lead = np.broadcast_shapes(goal.shape[:-1], ranges.shape[:-1])
        g = np.ascontiguousarray(np.broadcast_to(goal, (*lead, 2))).reshape(-1, 2)
        r = np.ascontiguousarray(np.broadcast_to(ranges, (*lead, n))).reshape(-1, n)
    out = np.empty_like(g)
    _steer_rows(g, r, np.ascontiguousarray(dirs, np.float64), float(safe), out)
    return out.reshape(*lead, 2)


@njit(cache=True)
def _steer_rows(goal, ranges, dirs, safe, out):
    for k in range(goal.shape[0]):
        gx, gy = goal[k, 0], goal[k, 1]
        norm = math.sqrt(gx * gx + gy * gy)
        if norm > 1e-9:
            ux, uy = gx / max(norm, 1e-9), gy / max(norm, 1e-9)
        else:
            ux, uy = 0.0, 0.0
        rx, ry = 0.0, 0.0
        for b in range(ranges.shape[1]):
            push = min(max((safe - ranges[k, b]) / safe, 0.0), 1.0) ** 2
            rx -= push * dirs[b, 0]
            ry -= push * dirs[b, 1]
        tx, ty = -ry, rx                                  # the repulsion's tangent
        dot = tx * ux + ty * uy
        side = 1.0 if dot > 0 else (-1.0 if dot < 0 else 1.0)
        r_norm = math.sqrt(rx * rx + ry * ry)
        slide = 1.0 if r_norm > 0.05 else 0.0
        hx = ux + 2.0 * rx + side * tx * slide
        hy = uy + 2.0 * ry + side * ty * slide
        h_norm = math.sqrt(hx * hx + hy * hy)
        if h_norm > 1e-6 and (norm > 1e-9 or r_norm > 1e-6):
            out[k, 0] = hx / max(h_norm, 1e-9)
            out[k, 1] = hy / max(h_norm, 1e-9)
        else:
            out[k, 0] = 0.0
            out[k, 1] = 0.0
