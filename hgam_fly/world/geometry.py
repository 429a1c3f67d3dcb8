"""Plane geometry of the workspace: laser rays and clearances against walls and obstacles.

Obstacles are vertical prisms spanning every altitude layer, so the problem is 2-D:

- a cylinder is ``(cx, cy, r)``;
- a box is axis-aligned, ``(cx, cy, hx, hy)`` with half sizes ``hx, hy``;
- the walls bound ``[0, W] x [0, H]``.

These are numba kernels on one point at a time; the batched callers loop over worlds and UAVs.
Laser beam ``k`` of ``N`` points at world angle ``2*pi*k/N`` from the ``+x`` axis, so beam 0 is
``+x`` and beams go counter-clockwise.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


def beam_directions(n_beams: int) -> np.ndarray:
    """Unit vectors of the laser beams, ``(N, 2)`` float64."""
    angles = 2.0 * np.pi * np.arange(n_beams) / n_beams
    return np.stack([np.cos(angles), np.sin(angles)], axis=1)


@njit(cache=True, inline="always")
def ray_circle(px, py, dx, dy, cx, cy, r):
    """Distance along the unit ray ``(dx, dy)`` from ``(px, py)`` to a circle; inf on a miss.

    A point inside the circle sees it at distance 0.
    """
    fx = px - cx
    fy = py - cy
    c = fx * fx + fy * fy - r * r
    if c <= 0.0:
        return 0.0
    b = fx * dx + fy * dy
    disc = b * b - c
    if disc < 0.0 or b > 0.0:
        return math.inf
    return -b - math.sqrt(disc)


@njit(cache=True, inline="always")
def ray_box(px, py, dx, dy, cx, cy, hx, hy):
    """Distance along the unit ray ``(dx, dy)`` to an axis-aligned box; inf on a miss."""
    tmin = -math.inf
    tmax = math.inf
    if abs(dx) < 1e-12:
        if abs(px - cx) > hx:
            return math.inf
    else:
        t1 = (cx - hx - px) / dx
        t2 = (cx + hx - px) / dx
        if t1 > t2:
            t1, t2 = t2, t1
        tmin = max(tmin, t1)
        tmax = min(tmax, t2)
    if abs(dy) < 1e-12:
        if abs(py - cy) > hy:
            return math.inf
    else:
        t1 = (cy - hy - py) / dy
        t2 = (cy + hy - py) / dy
        if t1 > t2:
            t1, t2 = t2, t1
        tmin = max(tmin, t1)
        tmax = min(tmax, t2)
    if tmax < tmin or tmax < 0.0:
        return math.inf
    return max(tmin, 0.0)


@njit(cache=True, inline="always")
def ray_walls(px, py, dx, dy, width, height):
    """Distance along the unit ray to the workspace boundary, from a point inside it."""
    t = math.inf
    if dx > 1e-12:
        t = min(t, (width - px) / dx)
    elif dx < -1e-12:
        t = min(t, -px / dx)
    if dy > 1e-12:
        t = min(t, (height - py) / dy)
    elif dy < -1e-12:
        t = min(t, -py / dy)
    return max(t, 0.0)


@njit(cache=True)
def cast_lasers(px, py, dirs, cyl, cyl_on, box, box_on, width, height, max_range, out):
    """Fill ``out`` (N,) with the range of each beam, clipped at ``max_range``.

    ``dirs`` (N, 2) unit vectors; ``cyl`` (Kc, 3), ``box`` (Kb, 4) with activity masks.
    Obstacles whose bounding circle lies beyond ``max_range`` are skipped.
    """
    for k in range(dirs.shape[0]):
        dx = dirs[k, 0]
        dy = dirs[k, 1]
        best = ray_walls(px, py, dx, dy, width, height)
        for j in range(cyl.shape[0]):
            if cyl_on[j]:
                reach = max_range + cyl[j, 2]
                if (px - cyl[j, 0]) ** 2 + (py - cyl[j, 1]) ** 2 <= reach * reach:
                    best = min(best, ray_circle(px, py, dx, dy, cyl[j, 0], cyl[j, 1], cyl[j, 2]))
        for j in range(box.shape[0]):
            if box_on[j]:
                reach = max_range + box[j, 2] + box[j, 3]
                if (px - box[j, 0]) ** 2 + (py - box[j, 1]) ** 2 <= reach * reach:
                    best = min(best, ray_box(px, py, dx, dy, box[j, 0], box[j, 1], box[j, 2], box[j, 3]))
        out[k] = min(best, max_range)


@njit(cache=True, inline="always")
def box_signed_distance(px, py, cx, cy, hx, hy):
    """Signed distance from a point to an axis-aligned box (negative inside)."""
    qx = abs(px - cx) - hx
    qy = abs(py - cy) - hy
    ox = max(qx, 0.0)
    oy = max(qy, 0.0)
    return math.sqrt(ox * ox + oy * oy) + min(max(qx, qy), 0.0)


@njit(cache=True)
def obstacle_distance(px, py, cyl, cyl_on, box, box_on):
    """Distance from a point to the nearest active obstacle surface (negative inside one; inf
    when there is none). Walls are not obstacles here: see :func:`clearance`."""
    best = math.inf
    for j in range(cyl.shape[0]):
        if cyl_on[j]:
            dx, dy = px - cyl[j, 0], py - cyl[j, 1]
            d = math.sqrt(dx * dx + dy * dy) - cyl[j, 2]       # (numba's x ** 2 is x * x; Python's is pow)
            best = min(best, d)
    for j in range(box.shape[0]):
        if box_on[j]:
            best = min(best, box_signed_distance(px, py, box[j, 0], box[j, 1], box[j, 2], box[j, 3]))
    return best


@njit(cache=True)
def clearance(px, py, cyl, cyl_on, box, box_on, width, height):
    """Distance from a point to the nearest wall or obstacle surface (negative inside one)."""
    walls = min(min(px, width - px), min(py, height - py))
    return min(walls, obstacle_distance(px, py, cyl, cyl_on, box, box_on))
