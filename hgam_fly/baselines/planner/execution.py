"""Stage 4 of the planner and its flight: the per-step goals of a MUAV (waypoints, dwell) and a CUAV
(the slot's MUAV), the rehearsal that simulates the planned flights with the world's rules, the
executing kernel of an episode, and the safety filter against what the known map does not explain.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from hgam_fly.baselines.planner.navmap import plan_route
from hgam_fly.world.geometry import (
    cast_lasers,
    clearance,
    obstacle_distance,
)
from hgam_fly.world.rules import apply_energy, charge_targets, collect

# --- execution (shared by the rehearsal and the episode) ------------------------------------------


@njit(cache=True)
def muav_goal(j, px, py, wps, is_stop, n_wp, idx, dwelling, dwell_left, age, dwell_plan, leg_plan,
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
def cuav_goal(px, py, qx, qy, hover_r, nodes, keep, dist, nxt, cyl, cyl_on, box, box_on, margin, floor, scratch,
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
    d, k = plan_route(px, py, qx, qy, nodes, keep, dist, nxt, cyl, cyl_on, box, box_on, m_p, m_q, scratch)
    if d == np.inf:
        return
    if k == 0:
        out[0] = qx - px
        out[1] = qy - py
    else:
        out[0] = nodes[scratch[0], 0] - px
        out[1] = nodes[scratch[0], 1] - py


@njit(cache=True)
def rehearse_flights(wps, is_stop, n_wp, pos0, poi_pos, poi_data0, poi_ok, e_init, nodes, keep, dist, nxt,
              cyl, cyl_on, box, box_on, margin, floor, r_sense, rate, beta, kappa, e0, bmax, charge_r, step,
              tol_stop, tol_via, hover_r, hysteresis, horizon):
    """Simulate the planned flights with the world's rules. Returns dwell (M, W), leg (M, W),
    cuav_target (C, T), battery (T + 1, M), muav_path (T + 1, M, 2), finish (M,) (the step a
    route ends, or T), wp_hist (T, M): the waypoint each MUAV works on in each step, and
    cuav_path (T + 1, C, 2). Without CUAVs in ``pos0`` it stops once every route has ended."""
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
    cuav_hist = np.zeros((horizon + 1, c, 2))
    finish = np.full(m, horizon, np.int64)
    wp_hist = np.zeros((horizon, m), np.int64)
    batt_hist[0] = battery
    path_hist[0] = pos[:m]
    cuav_hist[0] = pos[m:]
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
            muav_goal(j, pos[j, 0], pos[j, 1], wps, is_stop, n_wp, idx, dwelling, dwell_left, age, dwell, leg,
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
                cuav_goal(pos[m + k, 0], pos[m + k, 1], before[q, 0], before[q, 1], hover_r, nodes, keep, dist, nxt,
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
        cuav_hist[t + 1] = pos[m:]
        if c == 0 and finish.max() < horizon:
            break
    return dwell, leg, tgt_hist, batt_hist, path_hist, finish, wp_hist, cuav_hist


@njit(cache=True)
def act_kernel(pos, alive, t, wps, is_stop, n_wp, dwell_plan, leg_plan, cuav_target, idx, dwelling,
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
            muav_goal(j, pos[b, j, 0], pos[b, j, 1], wps[b], is_stop[b], n_wp[b], idx[b], dwelling[b],
                       dwell_left[b], age[b], dwell_plan[b], leg_plan[b], False, dummy_pos, dummy_data, dummy_ok,
                       0.0, tol_stop, tol_via, t_factor, t_steps, goal)
            goals[b, j, 0] = goal[0]
            goals[b, j, 1] = goal[1]
        for k in range(u - m):
            goals[b, m + k] = 0.0
            q = cuav_target[b, k, min(t[b], horizon - 1)]
            if not alive[b, m + k] or q < 0 or not alive[b, q]:
                continue   # a lost MUAV's slot is idled through, not reassigned
            cuav_goal(pos[b, m + k, 0], pos[b, m + k, 1], pos[b, q, 0], pos[b, q, 1], hover_r, nodes[b],
                       node_keep[b], dist[b], nxt[b], cyl[b], cyl_on[b], box[b], box_on[b], margin, floor, scratch,
                       goal)
            goals[b, m + k, 0] = goal[0]
            goals[b, m + k, 1] = goal[1]


@njit(cache=True)
def expected_lasers(pos, dirs, cyl, cyl_on, box, box_on, width, height, max_range, out):
    """Laser ranges the known map predicts at ``pos`` (B, U, 2) -> out (B, U, N)."""
    for b in range(pos.shape[0]):
        for j in range(pos.shape[1]):
            cast_lasers(pos[b, j, 0], pos[b, j, 1], dirs, cyl[b], cyl_on[b], box[b], box_on[b], width, height,
                        max_range, out[b, j])


@njit(cache=True)
def certify(pos, heading, alive, lasers, unmapped, dirs, cyl, cyl_on, box, box_on, width, height, step,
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
