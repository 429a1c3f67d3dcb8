"""Stage 1 of the planner, the known map: leg clearance against the obstacles, the visibility graph
of corner nodes around them, shortest routes over it and the geodesic distance matrix between points.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from hgam_fly.world.geometry import (
    box_signed_distance,
    obstacle_distance,
    ray_box,
)

# --- geometry on the known map ------------------------------------------------------------------


@njit(cache=True, inline="always")
def seg_point_dist(ax, ay, bx, by, px, py):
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
def seg_box_dist(ax, ay, bx, by, cx, cy, hx, hy):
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
            d = min(d, seg_point_dist(ax, ay, bx, by, cx + sx * hx, cy + sy * hy))
    return d


@njit(cache=True)
def leg_clear(ax, ay, bx, by, cyl, cyl_on, box, box_on, margin):
    """True when segment ab keeps ``margin`` from every active obstacle (walls not checked)."""
    for j in range(cyl.shape[0]):
        if cyl_on[j] and seg_point_dist(ax, ay, bx, by, cyl[j, 0], cyl[j, 1]) < cyl[j, 2] + margin:
            return False
    for j in range(box.shape[0]):
        if box_on[j] and seg_box_dist(ax, ay, bx, by, box[j, 0], box[j, 1], box[j, 2], box[j, 3]) < margin:
            return False
    return True


def nav_nodes(cyl, cyl_on, box, box_on, keeps, width, height):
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
def nav_graph(nodes, node_keep, cyl, cyl_on, box, box_on, roomy, tight_penalty):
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
            if node_keep[b] >= 0.0 and leg_clear(nodes[a, 0], nodes[a, 1], nodes[b, 0], nodes[b, 1], cyl, cyl_on, box,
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
def plan_route(px, py, qx, qy, nodes, keep, dist, nxt, cyl, cyl_on, box, box_on, margin_p, margin_q, out_nodes):
    """Shortest known-map path p -> q; writes its node indices to ``out_nodes``.

    The segments from p (from q) keep ``margin_p`` (``margin_q``), the straight leg the smaller
    one, and never more than the node's own clearance ``keep`` (N,; negative: unusable node);
    the nodes' edges keep theirs. Returns (length, number of nodes); length is inf when
    there is no such path. Zero nodes means the straight leg is clear.
    """
    if leg_clear(px, py, qx, qy, cyl, cyl_on, box, box_on, min(margin_p, margin_q)):
        return math.hypot(qx - px, qy - py), 0
    n = nodes.shape[0]
    to_q = np.full(n, np.inf)
    via = np.full(n, -1, np.int64)
    vis_q = np.zeros(n, np.bool_)
    for b in range(n):
        if keep[b] >= 0.0:
            vis_q[b] = leg_clear(nodes[b, 0], nodes[b, 1], qx, qy, cyl, cyl_on, box, box_on, min(margin_q, keep[b]))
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
        if keep[a] >= 0.0 and to_q[a] < np.inf and leg_clear(px, py, nodes[a, 0], nodes[a, 1], cyl, cyl_on, box,
                                                           box_on, min(margin_p, keep[a])):
            d = math.hypot(nodes[a, 0] - px, nodes[a, 1] - py) + to_q[a]
            if d < best:
                best = d
                first = a
    if first < 0:
        return np.inf, 0
    return best, node_path(first, via[first], nxt, out_nodes)


@njit(cache=True)
def node_path(a, b, nxt, out_nodes):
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
def distance_matrix(pts, margins, nodes, keep, dist, cyl, cyl_on, box, box_on):
    """Geodesic distances between ``pts`` (K, 2) on the known map, (K, K), as :func:`plan_route`
    measures them, each point keeping its own margin (``margins`` (K,)) on the segments that
    touch it. Also returns which pairs have a route (K, K); the others get 3 x the straight
    distance."""
    k = pts.shape[0]
    n = nodes.shape[0]
    vis = np.zeros((k, n), np.bool_)
    for i in range(k):
        for a in range(n):
            vis[i, a] = keep[a] >= 0.0 and leg_clear(pts[i, 0], pts[i, 1], nodes[a, 0], nodes[a, 1], cyl, cyl_on, box,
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
            if leg_clear(pts[i, 0], pts[i, 1], pts[j, 0], pts[j, 1], cyl, cyl_on, box, box_on,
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
