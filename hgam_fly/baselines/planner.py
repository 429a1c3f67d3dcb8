"""The pre-planned baseline ``planner``: plan the whole mission once from the initial layout, then fly it.

The paper argues that pre-planned routes lose to a learned policy. This is the strongest
pre-planned mission we could make, so that the comparison measures that claim rather than a
straw man. At ``reset`` it reads each world's initial layout from ``env.state`` (privileged: the
PoIs and their data, the obstacles, the start positions) and plans, per world:

1. **Map.** Obstacles are kept ``clearance`` away (and, only where nothing roomier exists,
   ``tight`` away; a UAV collides at its radius). Legs are straight where they keep that
   clearance, otherwise shortest paths over a visibility graph of corner nodes around each
   obstacle (boxes grown by the clearance, cylinders as octagons around the grown circle; one
   ring per clearance, tight edges counted ``1 + tight_penalty`` times longer).
2. **Stops** (set cover by sensing disks). Candidates are a grid and the PoIs themselves; a stop
   covers the PoIs within ``sensing_radius - step_length`` of it (a UAV halts within half a step
   of a stop, so they are all in range while it hovers). Greedy set cover (most new PoIs first,
   the most central among equals) with roomy candidates, then tight ones, then tight ones
   reaching out to the sensing radius less the arrival tolerance. A stop the map cannot route to
   from the base is dropped and the cover redone; a PoI that no safe position senses is left out
   (``skipped_pois``; about 3 in 10 000).
3. **Tour, split, order.** One closed tour from the base (the MUAVs' mean start) through every
   stop on geodesic distances: nearest neighbour, then 2-opt and Or-opt. It is cut in two where
   the estimated workloads (flight steps plus ``ceil(data / collect_rate)`` hover steps) balance:
   one MUAV flies the first part forwards, the other the rest backwards. Each part is re-ordered
   by 2-opt / Or-opt as an open path from its MUAV's start; each stop slides towards the line
   between its neighbours as far as its PoIs stay covered; legs that would cross an inflated
   obstacle get the graph's corners as waypoints. The cut then moves one stop at a time towards
   the MUAV that finishes first, as long as the later finish of the rehearsed flights (below)
   comes earlier.
4. **Rehearsal and schedule.** The planned flights are simulated forward with the world's own
   rules (:func:`~hgam_fly.world.rules.collect`, :func:`~hgam_fly.world.rules.charge_targets`,
   :func:`~hgam_fly.world.rules.apply_energy`): each MUAV flies its legs (collecting whatever is
   in range on the way) and, at a stop, hovers while a planned PoI in range still holds data;
   that fixes each stop's hover time (``dwell``) and predicts every battery at every step. The
   rehearsed CUAV serves the MUAV with the lowest predicted battery, switching only when
   another's is ``hysteresis`` battery units lower or the served one is full (switching costs
   flight); should a battery still run dry, the schedule is made again with less hysteresis,
   down to none. That gives the time-indexed schedule: which MUAV each CUAV serves at each step
   (``cuav_target``; as slots ``(cuav, start, end, muav)``, one MUAV at a time).

During the episode it executes the plan and never replans: each MUAV flies its waypoints and
hovers the planned number of steps at each stop; the CUAV flies, in each slot, towards the
current position of the slot's MUAV (shared over the team radio, as in the paper) along the
known map, and hovers within ``cuav_hover_fraction`` of its charging radius. When the world
changes the plan stays as it was: new PoIs are collected only where a route happens to pass them;
a lost MUAV's waypoints are left undone (nobody takes them over) and the CUAV idles through its
slots. What stays reactive is what any real vehicle has:

- obstacle avoidance: :func:`~hgam_fly.baselines.steering.steer` on the laser beams that see
  something the known map does not explain (an obstacle that appeared), on all beams while that
  lasts, and on any beam shorter than ``hard_range``; then a safety filter (:func:`_certify`)
  that turns, or hovers, rather than let the next position come within ``min_clear`` of the
  known map or of an unexplained laser return;
- a waypoint timeout: a waypoint not reached within ``timeout_factor`` x its planned leg time plus
  ``timeout_steps`` is skipped, so that one swallowed by a new obstacle does not hold a MUAV.

Assumptions: the kinematic model (every step flies exactly ``step_length``) and deterministic
rules, so that the rehearsal predicts a nominal episode step for step; UAVs fly on distinct
layers and cannot collide with one another; the team radio gives the CUAV every MUAV's position
and tells the team when a MUAV is lost.

Arrays: ``B`` worlds, ``M`` MUAVs, ``C`` CUAVs, ``U = M + C``, ``W`` waypoint slots, ``T`` the
step horizon, ``N`` navigation nodes; positions ``(x, y)`` in mission units.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from hgam_fly.baselines.steering import steer
from hgam_fly.errors import PolicyError
from hgam_fly.world.geometry import (
    beam_directions,
    box_signed_distance,
    cast_lasers,
    clearance,
    obstacle_distance,
    ray_box,
)
from hgam_fly.world.layout import points_clearance
from hgam_fly.world.rules import apply_energy, charge_targets, collect

# --- geometry on the known map ------------------------------------------------------------------


@njit(cache=True, inline="always")
def _seg_point_dist(ax, ay, bx, by, px, py):
    """Distance from point p to segment ab."""
    dx = bx - ax
    dy = by - ay
    l2 = dx * dx + dy * dy
    t = 0.0
    if l2 > 0.0:
        t = min(max(((px - ax) * dx + (py - ay) * dy) / l2, 0.0), 1.0)
    qx = ax + t * dx - px
    qy = ay + t * dy - py
    return math.sqrt(qx * qx + qy * qy)


@njit(cache=True)
def _seg_box_dist(ax, ay, bx, by, cx, cy, hx, hy):
    """Distance from segment ab to an axis-aligned box; 0 when they intersect."""
    dx = bx - ax
    dy = by - ay
    length = math.hypot(dx, dy)
    if length < 1e-12:
        hit = box_signed_distance(ax, ay, cx, cy, hx, hy) <= 0.0
    else:
        # the segment meets the box where the ray from a along it does, within its length
        hit = ray_box(ax, ay, dx / length, dy / length, cx, cy, hx, hy) <= length
    if hit:
        return 0.0
    d = min(box_signed_distance(ax, ay, cx, cy, hx, hy), box_signed_distance(bx, by, cx, cy, hx, hy))
    for sx in (-1.0, 1.0):
        for sy in (-1.0, 1.0):
            d = min(d, _seg_point_dist(ax, ay, bx, by, cx + sx * hx, cy + sy * hy))
    return d


@njit(cache=True)
def _clear(ax, ay, bx, by, cyl, cyl_on, box, box_on, margin):
    """True when segment ab keeps ``margin`` from every active obstacle (walls not checked)."""
    for j in range(cyl.shape[0]):
        if cyl_on[j] and _seg_point_dist(ax, ay, bx, by, cyl[j, 0], cyl[j, 1]) < cyl[j, 2] + margin:
            return False
    for j in range(box.shape[0]):
        if box_on[j] and _seg_box_dist(ax, ay, bx, by, box[j, 0], box[j, 1], box[j, 2], box[j, 3]) < margin:
            return False
    return True


def _nav_nodes(cyl, cyl_on, box, box_on, keeps, width, height):
    """Visibility-graph nodes around the known obstacles: one ring per clearance in ``keeps``
    (boxes grown by it; cylinders as octagons around the grown circle). Returns nodes (N, 2),
    and each node's clearance (N,), -1 where the node is unusable (off the workspace, inside
    another obstacle's clearance)."""
    pts = []
    grow = 1.0 + 1e-3
    for keep in keeps:
        for (cx, cy, r), on in zip(cyl, cyl_on, strict=True):
            rad = (r + keep) * grow / math.cos(math.pi / 8)
            for k in range(8):
                a = (k + 0.5) * math.pi / 4
                pts.append((cx + rad * math.cos(a), cy + rad * math.sin(a), on, keep))
        for (cx, cy, hx, hy), on in zip(box, box_on, strict=True):
            for sx in (-1.0, 1.0):
                for sy in (-1.0, 1.0):
                    pts.append((cx + sx * (hx + keep * grow), cy + sy * (hy + keep * grow), on, keep))
    if not pts:
        return np.zeros((0, 2)), np.zeros(0)
    arr = np.array(pts, dtype=np.float64)
    nodes = np.ascontiguousarray(arr[:, :2])
    node_keep = np.ascontiguousarray(arr[:, 3])
    ok = arr[:, 2] > 0.5
    ok &= (nodes[:, 0] >= node_keep) & (nodes[:, 0] <= width - node_keep)
    ok &= (nodes[:, 1] >= node_keep) & (nodes[:, 1] <= height - node_keep)
    for i in np.flatnonzero(ok):
        if obstacle_distance(nodes[i, 0], nodes[i, 1], cyl, cyl_on, box, box_on) < node_keep[i]:
            ok[i] = False
    return nodes, np.where(ok, node_keep, -1.0)


@njit(cache=True)
def _nav_graph(nodes, node_keep, cyl, cyl_on, box, box_on, roomy, tight_penalty):
    """All-pairs shortest paths over the visibility graph: lengths (N, N) and next hops (N, N).

    An edge keeps the smaller clearance of its two nodes; edges below ``roomy`` cost
    ``1 + tight_penalty`` times their length, so paths hug obstacles only where it pays."""
    n = nodes.shape[0]
    dist = np.full((n, n), np.inf)
    nxt = np.full((n, n), -1, np.int64)
    for a in range(n):
        if node_keep[a] < 0.0:
            continue
        dist[a, a] = 0.0
        nxt[a, a] = a
        for b in range(a + 1, n):
            margin = min(node_keep[a], node_keep[b])
            if node_keep[b] >= 0.0 and _clear(nodes[a, 0], nodes[a, 1], nodes[b, 0], nodes[b, 1], cyl, cyl_on, box,
                                              box_on,
                                margin * (1.0 - 1e-4)):
                d = math.hypot(nodes[a, 0] - nodes[b, 0], nodes[a, 1] - nodes[b, 1])
                if margin < roomy - 1e-9:
                    d *= 1.0 + tight_penalty
                dist[a, b] = d
                dist[b, a] = d
                nxt[a, b] = b
                nxt[b, a] = a
    for k in range(n):
        for a in range(n):
            if dist[a, k] == np.inf:
                continue
            for b in range(n):
                d = dist[a, k] + dist[k, b]
                if d < dist[a, b]:
                    dist[a, b] = d
                    nxt[a, b] = nxt[a, k]
    return dist, nxt


@njit(cache=True)
def _route(px, py, qx, qy, nodes, keep, dist, nxt, cyl, cyl_on, box, box_on, margin_p, margin_q, out_nodes):
    """Shortest known-map path p -> q; writes its node indices to ``out_nodes``.

    The segments from p (from q) keep ``margin_p`` (``margin_q``), the straight leg the smaller
    one, and never more than the node's own clearance ``keep`` (N,; negative: unusable node);
    the nodes' edges keep theirs. Returns (length, number of nodes); length is inf when
    there is no such path. Zero nodes means the straight leg is clear.
    """
    if _clear(px, py, qx, qy, cyl, cyl_on, box, box_on, min(margin_p, margin_q)):
        return math.hypot(qx - px, qy - py), 0
    n = nodes.shape[0]
    to_q = np.full(n, np.inf)
    via = np.full(n, -1, np.int64)
    vis_q = np.zeros(n, np.bool_)
    for b in range(n):
        if keep[b] >= 0.0:
            vis_q[b] = _clear(nodes[b, 0], nodes[b, 1], qx, qy, cyl, cyl_on, box, box_on, min(margin_q, keep[b]))
    for a in range(n):
        if keep[a] < 0.0:
            continue
        for b in range(n):
            if vis_q[b]:
                d = dist[a, b] + math.hypot(qx - nodes[b, 0], qy - nodes[b, 1])
                if d < to_q[a]:
                    to_q[a] = d
                    via[a] = b
    best = np.inf
    first = -1
    for a in range(n):
        if keep[a] >= 0.0 and to_q[a] < np.inf and _clear(px, py, nodes[a, 0], nodes[a, 1], cyl, cyl_on, box,
                                                           box_on, min(margin_p, keep[a])):
            d = math.hypot(nodes[a, 0] - px, nodes[a, 1] - py) + to_q[a]
            if d < best:
                best = d
                first = a
    if first < 0:
        return np.inf, 0
    return best, _node_path(first, via[first], nxt, out_nodes)


@njit(cache=True)
def _node_path(a, b, nxt, out_nodes):
    """Writes the shortest node path a .. b (both included) to ``out_nodes``; returns its length."""
    k = 0
    out_nodes[k] = a
    k += 1
    cur = a
    while cur != b and k < out_nodes.shape[0]:
        cur = nxt[cur, b]
        if cur < 0:
            break
        out_nodes[k] = cur
        k += 1
    return k


@njit(cache=True)
def _distance_matrix(pts, margins, nodes, keep, dist, cyl, cyl_on, box, box_on):
    """Geodesic distances between ``pts`` (K, 2) on the known map, (K, K), as :func:`_route`
    measures them, each point keeping its own margin (``margins`` (K,)) on the segments that
    touch it. Also returns which pairs have a route (K, K); the others get 3 x the straight
    distance."""
    k = pts.shape[0]
    n = nodes.shape[0]
    vis = np.zeros((k, n), np.bool_)
    for i in range(k):
        for a in range(n):
            vis[i, a] = keep[a] >= 0.0 and _clear(pts[i, 0], pts[i, 1], nodes[a, 0], nodes[a, 1], cyl, cyl_on, box,
                                                  box_on, min(margins[i], keep[a]))
    to_pt = np.full((k, n), np.inf)     # to_pt[j, a]: node a -> point j over the graph
    for j in range(k):
        for b in range(n):
            if vis[j, b]:
                last = math.hypot(pts[j, 0] - nodes[b, 0], pts[j, 1] - nodes[b, 1])
                for a in range(n):
                    d = dist[a, b] + last
                    if d < to_pt[j, a]:
                        to_pt[j, a] = d
    out = np.zeros((k, k))
    routed = np.ones((k, k), np.bool_)
    for i in range(k):
        for j in range(i + 1, k):
            straight = math.hypot(pts[i, 0] - pts[j, 0], pts[i, 1] - pts[j, 1])
            if _clear(pts[i, 0], pts[i, 1], pts[j, 0], pts[j, 1], cyl, cyl_on, box, box_on,
                      min(margins[i], margins[j])):
                d = straight
            else:
                d = np.inf
                for a in range(n):
                    if vis[i, a]:
                        d = min(d, math.hypot(pts[i, 0] - nodes[a, 0], pts[i, 1] - nodes[a, 1]) + to_pt[j, a])
                if d == np.inf:
                    d = 3.0 * straight
                    routed[i, j] = False
                    routed[j, i] = False
            out[i, j] = d
            out[j, i] = d
    return out, routed


# --- stops -------------------------------------------------------------------------------------


@njit(cache=True)
def _greedy_cover(cand, gap, pois, needs, reaches):
    """Greedy set cover of ``pois`` (P, 2) by disks around ``cand`` (K, 2) whose clearance ``gap``
    (K,) allows them. Level by level (clearance ``needs[l]``, radius ``reaches[l]``) it takes the
    candidate covering the most open PoIs, the most central among equals. Returns the chosen
    candidates (S,), their levels (S,) and each PoI's stop (P,), -1 where none covers it."""
    k_n = cand.shape[0]
    p_n = pois.shape[0]
    owner = np.full(p_n, -1, np.int64)
    chosen = np.zeros(p_n, np.int64)
    level = np.zeros(p_n, np.int64)
    s_n = 0
    d = np.empty((k_n, p_n))
    for k in range(k_n):
        for i in range(p_n):
            d[k, i] = math.hypot(cand[k, 0] - pois[i, 0], cand[k, 1] - pois[i, 1])
    score = np.zeros(k_n)
    for lvl in range(needs.shape[0]):
        reach = reaches[lvl]
        usable = gap >= needs[lvl] - 1e-9
        for k in range(k_n):
            score[k] = 0.0
            if usable[k]:
                for i in range(p_n):
                    if owner[i] < 0 and d[k, i] <= reach:
                        score[k] += 1.0 - 1e-3 * d[k, i]
        while True:
            best = 0
            for k in range(1, k_n):
                if score[k] > score[best]:
                    best = k
            if score[best] < 0.5:
                break
            for i in range(p_n):
                if owner[i] < 0 and d[best, i] <= reach:
                    owner[i] = s_n
                    for k in range(k_n):
                        if usable[k] and d[k, i] <= reach:
                            score[k] -= 1.0 - 1e-3 * d[k, i]
            chosen[s_n] = best
            level[s_n] = lvl
            s_n += 1
    return chosen[:s_n], level[:s_n], owner


# --- tours --------------------------------------------------------------------------------------


@njit(cache=True)
def _path_cost(seq, dmat, closed):
    c = 0.0
    for i in range(seq.shape[0] - 1):
        c += dmat[seq[i], seq[i + 1]]
    if closed:
        c += dmat[seq[-1], seq[0]]
    return c


@njit(cache=True)
def _improve(seq, dmat, closed):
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
def _nearest_neighbour(start, members, dmat):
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
def _feasible(x, y, pois, poi_ok, reach, keep, width, height, cyl, cyl_on, box, box_on):
    if x < keep or x > width - keep or y < keep or y > height - keep:
        return False
    if obstacle_distance(x, y, cyl, cyl_on, box, box_on) < keep:
        return False
    for i in range(pois.shape[0]):
        if poi_ok[i] and math.hypot(pois[i, 0] - x, pois[i, 1] - y) > reach:
            return False
    return True


@njit(cache=True)
def _refine(path, keep, owner, poi_pos, reach, width, height, cyl, cyl_on, box, box_on, passes):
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
            if not _clear(px, py, x, y, cyl, cyl_on, box, box_on, m_prev):
                continue
            if has_next:
                nx, ny = path[i + 1, 0], path[i + 1, 1]
                m_next = min(keep[i + 1], keep[i])
                if not _clear(x, y, nx, ny, cyl, cyl_on, box, box_on, m_next):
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
                good = _feasible(cx, cy, poi_pos, mask, reach[i], keep[i], width, height, cyl, cyl_on, box, box_on) \
                    and _clear(px, py, cx, cy, cyl, cyl_on, box, box_on, m_prev)
                if good and has_next:
                    good = _clear(cx, cy, nx, ny, cyl, cyl_on, box, box_on, m_next)
                if good:
                    lo = f
                    if _k == 0:
                        break
                else:
                    hi = f
            path[i, 0] = x + lo * (tx - x)
            path[i, 1] = y + lo * (ty - y)
    return path


# --- execution (shared by the rehearsal and the episode) ------------------------------------------


@njit(cache=True)
def _muav_goal(j, px, py, wps, is_stop, n_wp, idx, dwelling, dwell_left, age, dwell_plan, leg_plan,
               rehearse, poi_pos, poi_data, poi_ok, r2, tol_stop, tol_via, t_factor, t_steps, out):
    """Vector to MUAV j's current waypoint, advancing through its plan; zero while it hovers.

    In the rehearsal a stop's hover lasts while a planned PoI in range still has data, and is
    written to ``dwell_plan``; in the episode the planned count is hovered. Leg times go to
    ``leg_plan`` in the rehearsal and bound each leg in the episode (timeout)."""
    out[0] = 0.0
    out[1] = 0.0
    for _ in range(wps.shape[0] + 2):
        i = idx[j]
        if i >= n_wp[j]:
            return
        if dwelling[j]:
            if rehearse:
                busy = False
                for p in range(poi_pos.shape[0]):
                    if poi_ok[p] and poi_data[p] > 0.0:
                        dx = poi_pos[p, 0] - px
                        dy = poi_pos[p, 1] - py
                        if dx * dx + dy * dy <= r2:
                            busy = True
                            break
                if busy:
                    dwell_plan[j, i] += 1
                    return
            elif dwell_left[j] > 0:
                dwell_left[j] -= 1
                return
            dwelling[j] = False
            idx[j] += 1
            age[j] = 0
            continue
        dx = wps[j, i, 0] - px
        dy = wps[j, i, 1] - py
        d = math.hypot(dx, dy)
        if d <= (tol_stop if is_stop[j, i] else tol_via):
            if rehearse:
                leg_plan[j, i] = age[j]
            if is_stop[j, i]:
                dwelling[j] = True
                if rehearse:
                    dwell_plan[j, i] = 0
                else:
                    dwell_left[j] = dwell_plan[j, i]
                continue
            idx[j] += 1
            age[j] = 0
            continue
        if not rehearse and age[j] > t_factor * leg_plan[j, i] + t_steps:
            idx[j] += 1   # the timeout: this waypoint cannot be reached (a new obstacle?)
            age[j] = 0
            continue
        age[j] += 1
        out[0] = dx
        out[1] = dy
        return


@njit(cache=True)
def _cuav_goal(px, py, qx, qy, hover_r, nodes, keep, dist, nxt, cyl, cyl_on, box, box_on, margin, floor, scratch,
               out):
    """Vector towards (qx, qy) along the known map; zero once within ``hover_r``, or where the
    map has no route. Segments keep ``margin``, or as much as the end points have (not below
    ``floor``), so that a UAV that sits a little closer to an obstacle can still leave."""
    out[0] = 0.0
    out[1] = 0.0
    if math.hypot(qx - px, qy - py) <= hover_r:
        return
    m_p = max(min(margin, obstacle_distance(px, py, cyl, cyl_on, box, box_on) - 1e-3), floor)
    m_q = max(min(margin, obstacle_distance(qx, qy, cyl, cyl_on, box, box_on) - 1e-3), floor)
    d, k = _route(px, py, qx, qy, nodes, keep, dist, nxt, cyl, cyl_on, box, box_on, m_p, m_q, scratch)
    if d == np.inf:
        return
    if k == 0:
        out[0] = qx - px
        out[1] = qy - py
    else:
        out[0] = nodes[scratch[0], 0] - px
        out[1] = nodes[scratch[0], 1] - py


@njit(cache=True)
def _rehearse(wps, is_stop, n_wp, pos0, poi_pos, poi_data0, poi_ok, e_init, nodes, keep, dist, nxt,
              cyl, cyl_on, box, box_on, margin, floor, r_sense, rate, beta, kappa, e0, bmax, charge_r, step,
              tol_stop, tol_via, hover_r, hysteresis, horizon):
    """Simulate the planned flights with the world's rules. Returns dwell (M, W), leg (M, W),
    cuav_target (C, T), battery (T + 1, M), muav_path (T + 1, M, 2), finish (M,) (the step a
    route ends, or T) and wp_hist (T, M): the waypoint each MUAV works on in each step. Without
    CUAVs in ``pos0`` it stops once every route has ended."""
    m = wps.shape[0]
    u = pos0.shape[0]
    c = u - m
    pos = pos0.copy()
    data = poi_data0.copy()
    battery = e_init.copy()
    e_chg = np.zeros(m)
    e_con = np.zeros(m)
    idx = np.zeros(m, np.int64)
    dwelling = np.zeros(m, np.bool_)
    dwell_left = np.zeros(m, np.int64)
    age = np.zeros(m, np.int64)
    dwell = np.zeros(wps.shape[:2], np.int64)
    leg = np.full(wps.shape[:2], horizon, np.int64)
    tgt_hist = np.full((c, horizon), -1, np.int64)
    batt_hist = np.zeros((horizon + 1, m))
    path_hist = np.zeros((horizon + 1, m, 2))
    finish = np.full(m, horizon, np.int64)
    wp_hist = np.zeros((horizon, m), np.int64)
    batt_hist[0] = battery
    path_hist[0] = pos[:m]
    cur = np.full(c, -1, np.int64)
    goal = np.zeros(2)
    moved = np.zeros(m)
    collected = np.zeros(m)
    demand = np.zeros(m)
    target = np.zeros(c, np.int64)
    stored = np.zeros(c)
    wasted = np.zeros(c)
    depleted = np.zeros(m, np.bool_)
    in_range = np.zeros(m, np.bool_)
    incoming = np.zeros(m)
    stored_m = np.zeros(m)
    alive_m = np.ones(m, np.bool_)
    alive_c = np.ones(c, np.bool_)
    scratch = np.zeros(nodes.shape[0] + 2, np.int64)
    taken = np.zeros(m, np.bool_)
    r2 = r_sense * r_sense
    before = np.zeros((m, 2))
    for t in range(horizon):
        before[:] = pos[:m]   # every UAV decides on the positions at the start of the step
        for j in range(m):
            _muav_goal(j, pos[j, 0], pos[j, 1], wps, is_stop, n_wp, idx, dwelling, dwell_left, age, dwell, leg,
                       True, poi_pos, data, poi_ok, r2, tol_stop, tol_via, 0.0, 0.0, goal)
            if idx[j] >= n_wp[j] and finish[j] == horizon:
                finish[j] = t
            wp_hist[t, j] = idx[j]
            g = math.hypot(goal[0], goal[1])
            moved[j] = 0.0
            if g > 1e-9:
                pos[j, 0] += step * goal[0] / g
                pos[j, 1] += step * goal[1] / g
                moved[j] = step
        taken[:] = False
        for k in range(c):
            # Serve the MUAV with the largest deficit; switch only for a clearly larger one.
            best = -1
            for j in range(m):
                if not taken[j] and (best < 0 or battery[j] < battery[best]):
                    best = j
            if best >= 0:
                if cur[k] < 0 or taken[cur[k]] or bmax - battery[cur[k]] < e0 \
                        or battery[cur[k]] - battery[best] > hysteresis:
                    cur[k] = best
                taken[cur[k]] = True
            tgt_hist[k, t] = cur[k]
            if cur[k] >= 0:
                q = cur[k]
                _cuav_goal(pos[m + k, 0], pos[m + k, 1], before[q, 0], before[q, 1], hover_r, nodes, keep, dist, nxt,
                           cyl, cyl_on, box, box_on, margin, floor, scratch, goal)
                g = math.hypot(goal[0], goal[1])
                if g > 1e-9:
                    pos[m + k, 0] += step * goal[0] / g
                    pos[m + k, 1] += step * goal[1] / g
        collect(pos[:m], alive_m, poi_pos, data, poi_ok, r_sense, rate, collected, in_range)
        for j in range(m):
            demand[j] = beta * collected[j] + kappa * moved[j]
        charge_targets(pos[m:], alive_c, pos[:m], alive_m, charge_r, target)
        apply_energy(demand, target, e0, bmax, battery, e_chg, e_con, stored, wasted, depleted, incoming, stored_m)
        batt_hist[t + 1] = battery
        path_hist[t + 1] = pos[:m]
        if c == 0 and finish.max() < horizon:
            break
    return dwell, leg, tgt_hist, batt_hist, path_hist, finish, wp_hist


@njit(cache=True)
def _act_kernel(pos, alive, t, wps, is_stop, n_wp, dwell_plan, leg_plan, cuav_target, idx, dwelling,
                dwell_left, age, nodes, node_keep, dist, nxt, cyl, cyl_on, box, box_on, margin, floor, tol_stop,
                tol_via, t_factor, t_steps, hover_r, goals):
    """Goals (B, U, 2) of every UAV for this step, from the plan (episode mode)."""
    b_n = pos.shape[0]
    m = wps.shape[1]
    u = pos.shape[1]
    goal = np.zeros(2)
    dummy_pos = np.zeros((1, 2))
    dummy_data = np.zeros(1)
    dummy_ok = np.zeros(1, np.bool_)
    scratch = np.zeros(nodes.shape[1] + 2, np.int64)
    horizon = cuav_target.shape[2]
    for b in range(b_n):
        for j in range(m):
            if not alive[b, j]:
                goals[b, j] = 0.0
                continue
            _muav_goal(j, pos[b, j, 0], pos[b, j, 1], wps[b], is_stop[b], n_wp[b], idx[b], dwelling[b],
                       dwell_left[b], age[b], dwell_plan[b], leg_plan[b], False, dummy_pos, dummy_data, dummy_ok,
                       0.0, tol_stop, tol_via, t_factor, t_steps, goal)
            goals[b, j, 0] = goal[0]
            goals[b, j, 1] = goal[1]
        for k in range(u - m):
            goals[b, m + k] = 0.0
            q = cuav_target[b, k, min(t[b], horizon - 1)]
            if not alive[b, m + k] or q < 0 or not alive[b, q]:
                continue   # a lost MUAV's slot is idled through, not reassigned
            _cuav_goal(pos[b, m + k, 0], pos[b, m + k, 1], pos[b, q, 0], pos[b, q, 1], hover_r, nodes[b],
                       node_keep[b], dist[b], nxt[b], cyl[b], cyl_on[b], box[b], box_on[b], margin, floor, scratch,
                       goal)
            goals[b, m + k, 0] = goal[0]
            goals[b, m + k, 1] = goal[1]


@njit(cache=True)
def _expected_lasers(pos, dirs, cyl, cyl_on, box, box_on, width, height, max_range, out):
    """Laser ranges the known map predicts at ``pos`` (B, U, 2) -> out (B, U, N)."""
    for b in range(pos.shape[0]):
        for j in range(pos.shape[1]):
            cast_lasers(pos[b, j, 0], pos[b, j, 1], dirs, cyl[b], cyl_on[b], box[b], box_on[b], width, height,
                        max_range, out[b, j])


@njit(cache=True)
def _certify(pos, heading, alive, lasers, unmapped, dirs, cyl, cyl_on, box, box_on, width, height, step,
             min_clear, out):
    """The safety filter: each UAV's heading (B, U, 2), or the nearest beam direction, or a hover,
    so that its next position keeps ``min_clear`` from the known map (walls included) and from
    every laser return ``unmapped`` (B, U, N) marks as something the map does not hold."""
    n = dirs.shape[0]
    cand = np.zeros((n + 1, 2))
    score = np.zeros(n + 1)
    for b in range(pos.shape[0]):
        for j in range(pos.shape[1]):
            out[b, j, 0] = 0.0
            out[b, j, 1] = 0.0
            hx = heading[b, j, 0]
            hy = heading[b, j, 1]
            norm = math.hypot(hx, hy)
            if not alive[b, j] or norm < 1e-9:
                continue
            hx /= norm
            hy /= norm
            cand[0, 0] = hx
            cand[0, 1] = hy
            score[0] = 2.0
            for k in range(n):
                cand[k + 1, 0] = dirs[k, 0]
                cand[k + 1, 1] = dirs[k, 1]
                score[k + 1] = dirs[k, 0] * hx + dirs[k, 1] * hy
            order = np.argsort(-score)
            for c in order:
                if score[c] <= 1e-6:
                    break   # never turn sideways or back: hover instead
                nx = pos[b, j, 0] + step * cand[c, 0]
                ny = pos[b, j, 1] + step * cand[c, 1]
                ok = clearance(nx, ny, cyl[b], cyl_on[b], box[b], box_on[b], width, height) >= min_clear
                for k in range(n):
                    if ok and unmapped[b, j, k]:
                        ex = pos[b, j, 0] + lasers[b, j, k] * dirs[k, 0] - nx
                        ey = pos[b, j, 1] + lasers[b, j, k] * dirs[k, 1] - ny
                        ok = ex * ex + ey * ey >= min_clear * min_clear
                if ok:
                    out[b, j, 0] = cand[c, 0]
                    out[b, j, 1] = cand[c, 1]
                    break


# --- the plan -------------------------------------------------------------------------------------


@dataclass(frozen=True)
class MissionPlan:
    """One world's pre-planned mission (arrays are read-only).

    routes[j] (W_j, 2): MUAV j's waypoints in order (its start excluded); is_stop[j] (W_j,): which
    are collection stops (the rest are detour corners); dwell[j] (W_j,): planned hover steps on
    arrival; leg_steps[j] (W_j,): planned steps from the previous waypoint. stop_pois[j]: for each
    stop of MUAV j (in route order) the indices of the PoIs it was chosen to cover. skipped_pois:
    initial PoIs that no safe position senses (left out of the plan; normally none).
    workload (M,): planned steps (flight + hover) until each route ends; estimated_workload (M,):
    the estimate the split balanced. cuav_target (C, T): the MUAV each CUAV serves at each step;
    slots (S, 4) int64: the same as ``(cuav, start, end, muav)`` runs, ``end`` exclusive.
    battery (T + 1, M): the rehearsal's predicted batteries; muav_path (T + 1, M, 2) its positions.
    nodes (N, 2), node_keep (N,), node_dist / node_next (N, N): the known map's visibility graph
    (node clearance, -1 unusable; shortest lengths; next hops), which the CUAV navigates by.
    """

    routes: tuple[np.ndarray, ...]
    is_stop: tuple[np.ndarray, ...]
    dwell: tuple[np.ndarray, ...]
    leg_steps: tuple[np.ndarray, ...]
    stop_pois: tuple[tuple[np.ndarray, ...], ...]
    skipped_pois: np.ndarray
    unrouted_legs: int
    workload: np.ndarray
    estimated_workload: np.ndarray
    cuav_target: np.ndarray
    slots: np.ndarray
    battery: np.ndarray
    muav_path: np.ndarray
    nodes: np.ndarray
    node_keep: np.ndarray
    node_dist: np.ndarray
    node_next: np.ndarray


@dataclass
class _World:
    """One world's planning inputs and its known-map visibility graph (filled in by ``plan``)."""

    start: np.ndarray
    poi_pos: np.ndarray
    poi_data: np.ndarray
    e_init: np.ndarray
    cyl: np.ndarray
    cyl_on: np.ndarray
    box: np.ndarray
    box_on: np.ndarray
    nodes: np.ndarray | None = None
    node_keep: np.ndarray | None = None
    node_dist: np.ndarray | None = None
    node_next: np.ndarray | None = None
    planned: np.ndarray | None = None


def _freeze(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a)
    a.flags.writeable = False
    return a


def _slots(cuav_target: np.ndarray) -> np.ndarray:
    rows = []
    for k, seq in enumerate(cuav_target):
        start = 0
        for t in range(1, len(seq) + 1):
            if t == len(seq) or seq[t] != seq[start]:
                if seq[start] >= 0:
                    rows.append((k, start, t, int(seq[start])))
                start = t
    return np.array(rows, dtype=np.int64).reshape(-1, 4)


class PlannerPolicy:
    """Plan once per episode from the initial layout (privileged), then execute without replanning.

    Settings (multiples of profile values where they are distances):

    - ``clearance_radii``: routes and stops keep this many UAV radii from obstacles and walls;
      ``tight_radii`` for stops no roomier position covers.
    - ``grid_steps``: candidate stops every this many step lengths.
    - ``hysteresis``: battery units by which another MUAV's deficit must exceed the served one's
      before the rehearsed CUAV switches.
    - ``cuav_hover_fraction``: the CUAV hovers within this fraction of its charging radius.
    - ``timeout_factor``, ``timeout_steps``: a waypoint is skipped after this x its planned leg
      time plus this many steps.
    - ``hard_range_radii``: beams shorter than this many UAV radii always steer, mapped or not.
    - ``min_clear_radii``: the safety filter keeps every next position this many UAV radii from
      the known map and from unmapped laser returns, turning or hovering when it must.
    - ``tight_penalty``: legs that keep only the tight clearance count this much longer.
    """

    name = "planner"

    def __init__(self, profile, clearance_radii: float = 2.25, tight_radii: float = 1.5, grid_steps: float = 2.0,
                 hysteresis: float = 30.0, cuav_hover_fraction: float = 0.5, timeout_factor: float = 1.5,
                 timeout_steps: int = 30, hard_range_radii: float = 1.25, tight_penalty: float = 0.1,
                 min_clear_radii: float = 1.2, max_waypoints: int = 1024):
        self.profile = profile
        self.m, self.c = profile.team.muavs, profile.team.cuavs
        self.u = self.m + self.c
        w, h, _ = profile.world.size
        self.width, self.height = float(w), float(h)
        r = profile.uav.radius
        self.step = profile.uav.step_length
        self.clearance = clearance_radii * r
        self.tight = tight_radii * r
        self.tight_penalty = tight_penalty
        self.grid = grid_steps * self.step
        self.r_sense = profile.muav.sensing_radius
        self.cover_r = self.r_sense - self.step
        self.tol_stop = 0.5 * self.step
        self.tol_via = 0.5 * self.step       # small, so that corners are not cut
        self.hysteresis = hysteresis
        self.hover_r = cuav_hover_fraction * profile.cuav.charging_radius
        self.t_factor = timeout_factor
        self.t_steps = timeout_steps
        self.horizon = profile.world.max_steps
        self.view = profile.view_range
        self.dirs = beam_directions(profile.sensors.laser_beams)
        self.safe = 2.5 * r + self.step          # the greedy baseline's steering distance
        self.hard_range = hard_range_radii * r
        self.min_clear = min_clear_radii * r
        self.max_wp = max_waypoints
        self.plans: list[MissionPlan | None] = []
        self._b = 0

    # --- planning ---------------------------------------------------------------------------
    def plan(self, start: np.ndarray, poi_pos: np.ndarray, poi_data: np.ndarray, poi_on: np.ndarray,
             cyl: np.ndarray, cyl_on: np.ndarray, box: np.ndarray, box_on: np.ndarray,
             e_init: np.ndarray) -> MissionPlan:
        """Plan one world. start (U, 2); PoIs (P, 2) / (P,) / (P,) bool; obstacles as in the world
        state; e_init (M,) initial batteries."""
        m = self.m
        w = _World(
            start=np.ascontiguousarray(start, np.float64), poi_pos=np.ascontiguousarray(poi_pos, np.float64),
            poi_data=np.ascontiguousarray(poi_data, np.float64), e_init=np.ascontiguousarray(e_init, np.float64),
            cyl=np.ascontiguousarray(cyl, np.float64), cyl_on=np.ascontiguousarray(cyl_on, bool),
            box=np.ascontiguousarray(box, np.float64), box_on=np.ascontiguousarray(box_on, bool))
        w.nodes, w.node_keep = _nav_nodes(w.cyl, w.cyl_on, w.box, w.box_on, (self.clearance, self.tight),
                                          self.width, self.height)
        w.node_dist, w.node_next = _nav_graph(w.nodes, w.node_keep, w.cyl, w.cyl_on, w.box, w.box_on,
                                              self.clearance, self.tight_penalty)
        initial = np.flatnonzero(poi_on & (poi_data > 0))
        stops, keep, reach, owner, dmat = self._stops(w, initial)
        planned, owner = initial[owner >= 0], owner[owner >= 0]
        w.planned = np.zeros(len(poi_pos), bool)
        w.planned[planned] = True
        n_s = len(stops)
        est_dwell = np.array([np.ceil(poi_data[planned][owner == s].max() / self.profile.pois.collect_rate)
                              for s in range(n_s)])
        first = m + 1
        if n_s:
            tour = _improve(_nearest_neighbour(m, np.arange(first, first + n_s, dtype=np.int64), dmat), dmat, True)[1:]
        else:
            tour = np.zeros(0, np.int64)

        cut = self._balanced_cut(tour, dmat, est_dwell, first) if m == 2 else 0
        swap = m == 2 and self._swap(self._split(tour, dmat, est_dwell, first, cut, False), dmat)

        def build(cut):
            parts = self._split(tour, dmat, est_dwell, first, cut, swap)
            return self._routes(w, parts, stops, keep, reach, owner, planned, dmat, est_dwell, first)

        # Balance on the flown plan, not only the estimate: move the cut one stop at a time
        # towards the MUAV that finishes first while the later finish comes earlier.
        best = build(cut)
        best_finish = self._fly(w, best, False)[5]
        while m == 2 and n_s:
            a_late = best_finish[1 if swap else 0] > best_finish[0 if swap else 1]   # the forward part's MUAV
            step = -1 if a_late else 1
            trial_cut = cut + step
            if not 0 <= trial_cut <= n_s:
                break
            trial = build(trial_cut)
            finish = self._fly(w, trial, False)[5]
            if finish.max() >= best_finish.max():
                break
            cut, best, best_finish = trial_cut, trial, finish
        routes, is_stop, stop_pois, est, unrouted = best
        for hysteresis in (self.hysteresis, 0.5 * self.hysteresis, 0.0):
            # Should a battery run dry in the rehearsal, the CUAV switches sooner.
            dwell, leg, target, battery, muav_path, finish, _ = self._fly(w, (routes, is_stop), True, hysteresis)
            if battery.min() > 0.0:
                break
        return MissionPlan(
            routes=tuple(_freeze(r) for r in routes),
            is_stop=tuple(_freeze(f) for f in is_stop),
            dwell=tuple(_freeze(dwell[j, : len(routes[j])]) for j in range(m)),
            leg_steps=tuple(_freeze(leg[j, : len(routes[j])]) for j in range(m)),
            stop_pois=tuple(stop_pois),
            skipped_pois=_freeze(np.setdiff1d(initial, planned)),
            unrouted_legs=unrouted,
            workload=_freeze(finish.astype(np.float64)),
            estimated_workload=_freeze(est),
            cuav_target=_freeze(target),
            slots=_freeze(_slots(target)),
            battery=_freeze(battery),
            muav_path=_freeze(muav_path),
            nodes=_freeze(w.nodes),
            node_keep=_freeze(w.node_keep),
            node_dist=_freeze(w.node_dist),
            node_next=_freeze(w.node_next),
        )

    def _stops(self, w: _World, initial: np.ndarray):
        """Stops covering the PoIs ``initial`` that the known map can reach from the base: their
        positions (S, 2), clearance (S,), cover radius (S,), each PoI's stop (P',; -1: skipped) and
        the geodesic distances (K, K) between the MUAV starts, the base and the stops."""
        m = self.m
        cand, gap = self._candidates(w.poi_pos[initial], w.cyl, w.cyl_on, w.box, w.box_on)
        depot = w.start[:m].mean(0)
        first = m + 1
        for _ in range(4):
            chosen, keep, reach, owner = self._set_cover(cand, gap, w.poi_pos[initial])
            stops = cand[chosen]
            pts = np.ascontiguousarray(np.concatenate([w.start[:m], depot[None], stops]))   # K = M + 1 + S
            margins = np.concatenate([np.full(m + 1, self.tight), keep])
            dmat, routed = _distance_matrix(pts, margins, w.nodes, w.node_keep, w.node_dist,
                                            w.cyl, w.cyl_on, w.box, w.box_on)
            # A stop the known map gives no route to from the base (a pocket behind gaps
            # narrower than the clearance) is not used; its PoIs go to other stops or are skipped.
            unreachable = ~routed[m, first:]
            if not unreachable.any():
                break
            gap[chosen[unreachable]] = -1.0
        return stops, keep, reach, owner, dmat

    def _routes(self, w: _World, parts, stops, keep, reach, owner, planned, dmat, est_dwell, first):
        """Each MUAV's route from its part of the tour: ordered (2-opt from its start), stops slid
        towards their neighbours, legs detoured around obstacles. Returns (routes, is_stop,
        stop_pois, estimated workload (M,), legs left unrouted)."""
        routes, is_stop, stop_pois, est, unrouted = [], [], [], np.zeros(self.m), 0
        poi_pos = np.ascontiguousarray(w.poi_pos[planned])
        for j in range(self.m):
            seq = _improve(np.concatenate([[j], parts[j]]).astype(np.int64), dmat, False)[1:]
            est[j] = (_path_cost(np.concatenate([[j], seq]).astype(np.int64), dmat, False) / self.step
                      + est_dwell[seq - first].sum())
            path = np.ascontiguousarray(np.concatenate([w.start[j][None], stops[seq - first]]))
            path_keep = np.concatenate([[self.tight], keep[seq - first]])
            path_reach = np.concatenate([[self.cover_r], reach[seq - first]])
            own = np.full(len(planned), -1, np.int64)
            for k, s in enumerate(seq - first):
                own[owner == s] = k + 1
            path = _refine(path, path_keep, own, poi_pos, path_reach, self.width, self.height,
                           w.cyl, w.cyl_on, w.box, w.box_on, 4)
            wps, flags, n_unrouted = self._expand(w, path, path_keep)
            routes.append(wps)
            is_stop.append(flags)
            unrouted += n_unrouted
            stop_pois.append(tuple(_freeze(planned[owner == s]) for s in seq - first))
        return routes, is_stop, stop_pois, est, unrouted

    def _fly(self, w: _World, routes_flags, with_cuav: bool, hysteresis: float = 0.0):
        """Rehearse the routes ``(routes, is_stop, ...)`` (see :func:`_rehearse`)."""
        p = self.profile
        routes, is_stop = routes_flags[0], routes_flags[1]
        m = self.m
        w_max = max(1, max(len(r) for r in routes))
        wps_arr = np.zeros((m, w_max, 2))
        stop_arr = np.zeros((m, w_max), bool)
        n_wp = np.zeros(m, np.int64)
        for j in range(m):
            n_wp[j] = len(routes[j])
            wps_arr[j, : n_wp[j]] = routes[j]
            stop_arr[j, : n_wp[j]] = is_stop[j]
        pos0 = w.start if with_cuav else np.ascontiguousarray(w.start[:m])
        return _rehearse(
            wps_arr, stop_arr, n_wp, pos0, w.poi_pos, w.poi_data, w.planned, w.e_init, w.nodes, w.node_keep,
            w.node_dist, w.node_next, w.cyl, w.cyl_on, w.box, w.box_on, self.tight, self.hard_range, self.r_sense,
            p.pois.collect_rate, p.energy.beta, p.energy.kappa, p.cuav.charge_per_step, p.energy.battery_max,
            p.cuav.charging_radius, self.step, self.tol_stop, self.tol_via, self.hover_r, hysteresis, self.horizon)

    def _candidates(self, pois: np.ndarray, cyl, cyl_on, box, box_on):
        """Candidate stops (K, 2): a grid over the workspace and the PoIs themselves, kept
        ``tight`` inside the walls; and each one's clearance from obstacles and walls (K,)."""
        lo, hi_x, hi_y = self.tight, self.width - self.tight, self.height - self.tight
        gx = np.arange(lo, hi_x + 1e-9, self.grid)
        gy = np.arange(lo, hi_y + 1e-9, self.grid)
        grid = np.stack(np.meshgrid(gx, gy, indexing="ij"), -1).reshape(-1, 2)
        cand = np.ascontiguousarray(np.concatenate([grid, np.clip(pois, lo, [hi_x, hi_y])]))
        gap = points_clearance(cand, cyl[cyl_on], box[box_on])
        walls = np.minimum(np.minimum(cand[:, 0], self.width - cand[:, 0]),
                           np.minimum(cand[:, 1], self.height - cand[:, 1]))
        return cand, np.minimum(gap, walls)

    def _set_cover(self, cand: np.ndarray, gap: np.ndarray, pois: np.ndarray):
        """Stops covering the PoIs ``pois`` (P', 2), chosen among ``cand``: their indices (S,),
        clearance (S,) and cover radius (S,); owner (P',): each PoI's stop, -1 for none."""
        if len(pois) == 0:
            return np.zeros(0, np.int64), np.zeros(0), np.zeros(0), np.zeros(0, np.int64)
        # Roomy stops first; then tight ones; then tight ones that cover out to the sensing radius
        # less the arrival tolerance. A PoI none of these covers cannot be sensed from a safe
        # position and is left out of the plan.
        needs = np.array([self.clearance, self.tight, self.tight])
        reaches = np.array([self.cover_r, self.cover_r, self.r_sense - self.tol_stop - 1e-3])
        chosen, level, owner = _greedy_cover(cand, gap, np.ascontiguousarray(pois), needs, reaches)
        return chosen, needs[level], reaches[level], owner

    def _balanced_cut(self, tour, dmat, est_dwell, first) -> int:
        """For two MUAVs: how many stops of the closed tour (base excluded) MUAV A flies forwards
        from the base so that MUAV B, flying the rest backwards, has the same estimated workload
        (flight steps plus estimated hover steps)."""
        depot = self.m
        seq = np.concatenate([[depot], tour, [depot]])
        leg = dmat[seq[:-1], seq[1:]] / self.step
        work = est_dwell[tour - first]
        fwd = np.cumsum(leg[:-1] + work)                 # finishing tour[:k + 1] going forwards
        bwd = np.cumsum((leg[1:] + work)[::-1])[::-1]    # finishing tour[k:] going backwards
        n = len(tour)
        load = [max(fwd[k - 1] if k > 0 else 0.0, bwd[k] if k < n else 0.0) for k in range(n + 1)]
        return int(np.argmin(load))

    def _split(self, tour, dmat, est_dwell, first, cut, swap):
        """The MUAVs' parts of the tour. Two MUAVs: ``tour[:cut]`` forwards and ``tour[cut:]``
        backwards (``swap``: the other way round); more: ``m`` runs of equal estimated work."""
        m = self.m
        if m == 1:
            return [tour]
        if m == 2:
            parts = [tour[:cut], tour[cut:][::-1]]
            return parts[::-1] if swap else parts
        seq = np.concatenate([[m], tour])
        leg = dmat[seq[:-1], seq[1:]] / self.step
        total = np.cumsum(leg + est_dwell[tour - first])
        return np.split(tour, np.searchsorted(total, total[-1] * np.arange(1, m) / m))

    def _swap(self, parts, dmat) -> bool:
        """For two MUAVs: True when MUAV 0 should fly part 1 (its start is the nearer one)."""
        def cost(j, part):
            return dmat[j, part[0]] if len(part) else 0.0
        return cost(0, parts[1]) + cost(1, parts[0]) < cost(0, parts[0]) + cost(1, parts[1])

    def _expand(self, w: _World, path, keep):
        """Waypoints (W, 2) and stop flags (W,) for ``path`` (S+1, 2; row 0 the start): legs that
        would cross an inflated obstacle get the visibility-graph corners in between. Also returns
        how many legs found no route on the known map (they are flown straight)."""
        wps, flags = [], []
        unrouted = 0
        scratch = np.zeros(len(w.nodes) + 2, np.int64)
        for i in range(1, len(path)):
            d, k = _route(path[i - 1, 0], path[i - 1, 1], path[i, 0], path[i, 1], w.nodes, w.node_keep, w.node_dist,
                          w.node_next, w.cyl, w.cyl_on, w.box, w.box_on, keep[i - 1], keep[i], scratch)
            if d < np.inf:
                for a in scratch[:k]:
                    wps.append(w.nodes[a])
                    flags.append(False)
            else:
                unrouted += 1
            wps.append(path[i])
            flags.append(True)
        if len(wps) > self.max_wp:
            raise PolicyError(
                f"A planned route has {len(wps)} waypoints, more than the planner's max_waypoints "
                f"({self.max_wp}); construct PlannerPolicy with a larger max_waypoints."
            )
        return np.array(wps, dtype=np.float64).reshape(-1, 2), np.array(flags, dtype=bool), unrouted

    # --- the Policy interface ---------------------------------------------------------------
    def reset(self, env, envs: np.ndarray) -> None:
        """Plan the episodes just started in worlds ``envs`` from their initial layout."""
        b_n = env.num_envs
        if self._b != b_n:
            self._allocate(env)
        s = env.state
        for b in np.asarray(envs, dtype=np.int64):
            plan = self.plan(s.pos[b], s.poi_pos[b], s.poi_data0[b], s.poi_on[b], s.cyl[b], s.cyl_on[b],
                             s.box[b], s.box_on[b], s.e_rem[b])
            self.plans[b] = plan
            self._load(b, plan, s)

    def rewind(self, env, envs: np.ndarray) -> None:
        """Start the plans of worlds ``envs`` over from their first waypoint (no new plan: the
        ones made at :meth:`reset`), e.g. after a warm-up call of :meth:`act`."""
        for b in np.asarray(envs, dtype=np.int64):
            self._load(b, self.plans[b], env.state)

    def _allocate(self, env) -> None:
        s = env.state
        b, m = env.num_envs, self.m
        n_nodes = 2 * (8 * s.cyl.shape[1] + 4 * s.box.shape[1])
        self._b = b
        self.plans = [None] * b
        self.wps = np.zeros((b, m, self.max_wp, 2))
        self.is_stop = np.zeros((b, m, self.max_wp), bool)
        self.n_wp = np.zeros((b, m), np.int64)
        self.dwell_plan = np.zeros((b, m, self.max_wp), np.int64)
        self.leg_plan = np.zeros((b, m, self.max_wp), np.int64)
        self.cuav_target = np.full((b, max(self.c, 1), self.horizon), -1, np.int64)
        self.idx = np.zeros((b, m), np.int64)
        self.dwelling = np.zeros((b, m), bool)
        self.dwell_left = np.zeros((b, m), np.int64)
        self.age = np.zeros((b, m), np.int64)
        self.nodes = np.zeros((b, n_nodes, 2))
        self.node_keep = np.full((b, n_nodes), -1.0)
        self.node_dist = np.full((b, n_nodes, n_nodes), np.inf)
        self.node_next = np.full((b, n_nodes, n_nodes), -1, np.int64)
        self.map_cyl = np.zeros_like(s.cyl)
        self.map_cyl_on = np.zeros_like(s.cyl_on)
        self.map_box = np.zeros_like(s.box)
        self.map_box_on = np.zeros_like(s.box_on)
        self.expected = np.zeros(s.lasers.shape)
        self.goals = np.zeros((b, self.u, 2))

    def _load(self, b: int, plan: MissionPlan, s) -> None:
        for j in range(self.m):
            n = len(plan.routes[j])
            self.n_wp[b, j] = n
            self.wps[b, j, :n] = plan.routes[j]
            self.is_stop[b, j, :n] = plan.is_stop[j]
            self.dwell_plan[b, j, :n] = plan.dwell[j]
            self.leg_plan[b, j, :n] = plan.leg_steps[j]
        if self.c:
            self.cuav_target[b] = plan.cuav_target
        self.idx[b] = 0
        self.dwelling[b] = False
        self.dwell_left[b] = 0
        self.age[b] = 0
        n = len(plan.nodes)
        self.nodes[b] = 0.0
        self.node_keep[b] = -1.0
        self.node_dist[b] = np.inf
        self.node_next[b] = -1
        self.nodes[b, :n] = plan.nodes
        self.node_keep[b, :n] = plan.node_keep
        self.node_dist[b, :n, :n] = plan.node_dist
        self.node_next[b, :n, :n] = plan.node_next
        self.map_cyl[b] = s.cyl[b]
        self.map_cyl_on[b] = s.cyl_on[b]
        self.map_box[b] = s.box[b]
        self.map_box_on[b] = s.box_on[b]

    def act(self, env, obs) -> np.ndarray:
        """Headings (B, U, 2): unit vectors, or zeros to hover."""
        if self._b != env.num_envs:
            self.reset(env, np.arange(env.num_envs))
        s = env.state
        _act_kernel(s.pos, s.alive, s.t, self.wps, self.is_stop, self.n_wp, self.dwell_plan, self.leg_plan,
                    self.cuav_target, self.idx, self.dwelling, self.dwell_left, self.age, self.nodes, self.node_keep,
                    self.node_dist, self.node_next, self.map_cyl, self.map_cyl_on, self.map_box, self.map_box_on,
                    self.tight, self.hard_range, self.tol_stop, self.tol_via, self.t_factor, self.t_steps,
                    self.hover_r, self.goals)
        # Steer only on what the map does not explain (an obstacle that appeared), or on what is
        # dangerously close: elsewhere the plan already keeps its clearance.
        _expected_lasers(s.pos, self.dirs, self.map_cyl, self.map_cyl_on, self.map_box, self.map_box_on,
                         self.width, self.height, self.view, self.expected)
        ranges = s.lasers    # each UAV's own laser ranges at the current position
        unmapped = (ranges < self.expected - 1e-6) & (ranges < self.safe)
        # While it avoids something unmapped a UAV leaves its planned corridor: then every beam
        # counts, lest it slide from the new obstacle into a known one.
        avoiding = unmapped.any(-1, keepdims=True)
        surprise = unmapped | (ranges < self.hard_range) | avoiding
        heading = steer(self.goals, np.where(surprise, ranges, self.view), self.dirs, self.safe)
        actions = np.zeros_like(heading)
        _certify(s.pos, heading, s.alive, ranges, ranges < self.expected - 1e-6, self.dirs, self.map_cyl,
                 self.map_cyl_on, self.map_box, self.map_box_on, self.width, self.height, self.step,
                 self.min_clear, actions)
        return actions
