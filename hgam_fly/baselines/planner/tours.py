"""Stage 3 of the planner, tours: nearest neighbour, 2-opt and Or-opt over geodesic distances, and the
refinement that slides each stop towards its neighbours' line while its PoIs stay covered.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from hgam_fly.baselines.planner.navmap import leg_clear
from hgam_fly.world.geometry import (
    obstacle_distance,
)

# --- tours --------------------------------------------------------------------------------------


@njit(cache=True)
def path_cost(seq, dmat, closed):
    c = 0.0
    for i in range(seq.shape[0] - 1):
        c += dmat[seq[i], seq[i + 1]]
    if closed:
        c += dmat[seq[-1], seq[0]]
    return c


@njit(cache=True)
def improve(seq, dmat, closed):
    """2-opt and Or-opt on a path whose first element is fixed (closed: it returns to it)."""
    n = seq.shape[0]
    s = seq.copy()
    if closed:
        s = np.append(s, s[0])
    last = s.shape[0] - (2 if closed else 1)   # last movable position
    improved = True
    rounds = 0
    while improved and rounds < 50:
        improved = False
        rounds += 1
        # 2-opt: reverse s[i..j]
        for i in range(1, last):
            for j in range(i + 1, last + 1):
                a, b, c = s[i - 1], s[i], s[j]
                before = dmat[a, b]
                after = dmat[a, c]
                if j + 1 < s.shape[0]:
                    d = s[j + 1]
                    before += dmat[c, d]
                    after += dmat[b, d]
                if after < before - 1e-9:
                    s[i:j + 1] = s[i:j + 1][::-1].copy()
                    improved = True
        # Or-opt: move a run of 1..3 elements elsewhere (either orientation)
        for length in range(1, 4):
            i = 1
            while i + length - 1 <= last:
                j = i + length - 1
                p, f, g = s[i - 1], s[i], s[j]
                has_next = j + 1 < s.shape[0]
                q = s[j + 1] if has_next else -1
                removed = dmat[p, f] + (dmat[g, q] - dmat[p, q] if has_next else 0.0)
                best_gain = 1e-9
                best_k = -1
                best_rev = False
                rest = np.concatenate((s[:i], s[j + 1:]))
                for k in range(rest.shape[0]):
                    if k > (rest.shape[0] - (2 if closed else 1)):
                        break
                    u = rest[k]
                    has_v = k + 1 < rest.shape[0]
                    v = rest[k + 1] if has_v else -1
                    base = dmat[u, v] if has_v else 0.0
                    add = dmat[u, f] + (dmat[g, v] if has_v else 0.0) - base
                    add_r = dmat[u, g] + (dmat[f, v] if has_v else 0.0) - base
                    if removed - add > best_gain:
                        best_gain = removed - add
                        best_k = k
                        best_rev = False
                    if removed - add_r > best_gain:
                        best_gain = removed - add_r
                        best_k = k
                        best_rev = True
                if best_k >= 0:
                    run = s[i:j + 1].copy()
                    if best_rev:
                        run = run[::-1].copy()
                    s = np.concatenate((rest[:best_k + 1], run, rest[best_k + 1:]))
                    improved = True
                i += 1
    return s[:n]


@njit(cache=True)
def nearest_neighbour(start, members, dmat):
    """A path from ``start`` through ``members`` by nearest neighbour (start first)."""
    n = members.shape[0]
    out = np.empty(n + 1, np.int64)
    out[0] = start
    used = np.zeros(n, np.bool_)
    cur = start
    for k in range(n):
        best = np.inf
        bi = -1
        for i in range(n):
            if not used[i] and dmat[cur, members[i]] < best:
                best = dmat[cur, members[i]]
                bi = i
        used[bi] = True
        cur = members[bi]
        out[k + 1] = cur
    return out


# --- refinement: slide stops towards their neighbours' line ---------------------------------------


@njit(cache=True)
def feasible(x, y, pois, poi_ok, reach, keep, width, height, cyl, cyl_on, box, box_on):
    if x < keep or x > width - keep or y < keep or y > height - keep:
        return False
    if obstacle_distance(x, y, cyl, cyl_on, box, box_on) < keep:
        return False
    for i in range(pois.shape[0]):
        if poi_ok[i] and math.hypot(pois[i, 0] - x, pois[i, 1] - y) > reach:
            return False
    return True


@njit(cache=True)
def refine(path, keep, owner, poi_pos, reach, width, height, cyl, cyl_on, box, box_on, passes):
    """Move each stop of ``path`` (S+1, 2; row 0 the start, fixed) towards the segment between its
    neighbours while its PoIs (``owner[i] == stop index``) stay within its reach and both legs
    stay straight and clear. ``keep`` / ``reach`` (S+1,): each stop's clearance and cover radius."""
    s = path.shape[0]
    mask = np.zeros(poi_pos.shape[0], np.bool_)
    for _ in range(passes):
        for i in range(1, s):
            for p in range(poi_pos.shape[0]):
                mask[p] = owner[p] == i
            px, py = path[i - 1, 0], path[i - 1, 1]
            has_next = i + 1 < s
            x, y = path[i, 0], path[i, 1]
            m_prev = min(keep[i - 1], keep[i])
            if not leg_clear(px, py, x, y, cyl, cyl_on, box, box_on, m_prev):
                continue
            if has_next:
                nx, ny = path[i + 1, 0], path[i + 1, 1]
                m_next = min(keep[i + 1], keep[i])
                if not leg_clear(x, y, nx, ny, cyl, cyl_on, box, box_on, m_next):
                    continue
                dx, dy = nx - px, ny - py
                l2 = dx * dx + dy * dy
                t = 0.0 if l2 <= 0 else min(max(((x - px) * dx + (y - py) * dy) / l2, 0.0), 1.0)
                tx, ty = px + t * dx, py + t * dy
            else:
                nx, ny, m_next = x, y, keep[i]
                tx, ty = px, py
            lo, hi = 0.0, 1.0
            for _k in range(8):
                f = hi if _k == 0 else 0.5 * (lo + hi)
                cx, cy = x + f * (tx - x), y + f * (ty - y)
                good = feasible(cx, cy, poi_pos, mask, reach[i], keep[i], width, height, cyl, cyl_on, box, box_on) \
                    and leg_clear(px, py, cx, cy, cyl, cyl_on, box, box_on, m_prev)
                if good and has_next:
                    good = leg_clear(cx, cy, nx, ny, cyl, cyl_on, box, box_on, m_next)
                if good:
                    lo = f
                    if _k == 0:
                        break
                else:
                    hi = f
            path[i, 0] = x + lo * (tx - x)
            path[i, 1] = y + lo * (ty - y)
    return path
