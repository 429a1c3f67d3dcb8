"""The planner's plan: :class:`MissionPlan` (one world's routes, dwells and charging schedule) and
:class:`MissionPlanner`, which makes one from an initial layout through the stages (map, stops,
tours, rehearsal and schedule).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hgam_fly.baselines.planner.execution import rehearse_flights
from hgam_fly.baselines.planner.navmap import distance_matrix, nav_graph, nav_nodes, plan_route
from hgam_fly.baselines.planner.stops import greedy_cover
from hgam_fly.baselines.planner.tours import improve, nearest_neighbour, path_cost, refine
from hgam_fly.errors import PolicyError
from hgam_fly.world.geometry import (
    beam_directions,
)
from hgam_fly.world.layout import points_clearance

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
    battery (T + 1, M): the rehearsal's predicted batteries; muav_path (T + 1, M, 2) and
    cuav_path (T + 1, C, 2) its positions.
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
    cuav_path: np.ndarray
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


class MissionPlanner:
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
        w.nodes, w.node_keep = nav_nodes(w.cyl, w.cyl_on, w.box, w.box_on, (self.clearance, self.tight),
                                          self.width, self.height)
        w.node_dist, w.node_next = nav_graph(w.nodes, w.node_keep, w.cyl, w.cyl_on, w.box, w.box_on,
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
            tour = improve(nearest_neighbour(m, np.arange(first, first + n_s, dtype=np.int64), dmat), dmat, True)[1:]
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
            dwell, leg, target, battery, muav_path, finish, _, cuav_path = self._fly(w, (routes, is_stop), True,
                                                                                   hysteresis)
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
            cuav_path=_freeze(cuav_path),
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
            dmat, routed = distance_matrix(pts, margins, w.nodes, w.node_keep, w.node_dist,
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
            seq = improve(np.concatenate([[j], parts[j]]).astype(np.int64), dmat, False)[1:]
            est[j] = (path_cost(np.concatenate([[j], seq]).astype(np.int64), dmat, False) / self.step
                      + est_dwell[seq - first].sum())
            path = np.ascontiguousarray(np.concatenate([w.start[j][None], stops[seq - first]]))
            path_keep = np.concatenate([[self.tight], keep[seq - first]])
            path_reach = np.concatenate([[self.cover_r], reach[seq - first]])
            own = np.full(len(planned), -1, np.int64)
            for k, s in enumerate(seq - first):
                own[owner == s] = k + 1
            path = refine(path, path_keep, own, poi_pos, path_reach, self.width, self.height,
                           w.cyl, w.cyl_on, w.box, w.box_on, 4)
            wps, flags, n_unrouted = self._expand(w, path, path_keep)
            routes.append(wps)
            is_stop.append(flags)
            unrouted += n_unrouted
            stop_pois.append(tuple(_freeze(planned[owner == s]) for s in seq - first))
        return routes, is_stop, stop_pois, est, unrouted

    def _fly(self, w: _World, routes_flags, with_cuav: bool, hysteresis: float = 0.0):
        """Rehearse the routes ``(routes, is_stop, ...)`` (see :func:`rehearse_flights`)."""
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
        return rehearse_flights(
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
        chosen, level, owner = greedy_cover(cand, gap, np.ascontiguousarray(pois), needs, reaches)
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
        if len(tour) == 0:          # nothing left to collect (a re-plan late in a mission)
            return [tour.copy() for _ in range(m)]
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
            d, k = plan_route(path[i - 1, 0], path[i - 1, 1], path[i, 0], path[i, 1], w.nodes, w.node_keep, w.node_dist,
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
