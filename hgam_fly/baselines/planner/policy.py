"""The planner as a policy: :class:`PlannerPolicy` plans every world at reset and flies its plan."""

from __future__ import annotations

import numpy as np

from hgam_fly.baselines.planner.execution import act_kernel, certify, expected_lasers
from hgam_fly.baselines.planner.plan import MissionPlan, MissionPlanner
from hgam_fly.baselines.steering import steer


class PlannerPolicy(MissionPlanner):
    """The pre-planned mission as a batch policy (see :mod:`hgam_fly.baselines.planner`)."""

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
        self._load_routes(b, plan, range(self.m))
        if self.c:
            self.cuav_target[b] = plan.cuav_target
        self._load_map(b, plan, s)

    def _load_routes(self, b: int, plan: MissionPlan, rows) -> None:
        """World ``b``'s routes from ``plan``: its MUAV ``k`` is the world's MUAV ``rows[k]`` (the
        others get none); every MUAV starts at its first waypoint."""
        self.n_wp[b] = 0
        for k, j in enumerate(rows):
            n = len(plan.routes[k])
            self.n_wp[b, j] = n
            self.wps[b, j, :n] = plan.routes[k]
            self.is_stop[b, j, :n] = plan.is_stop[k]
            self.dwell_plan[b, j, :n] = plan.dwell[k]
            self.leg_plan[b, j, :n] = plan.leg_steps[k]
        self.idx[b] = 0
        self.dwelling[b] = False
        self.dwell_left[b] = 0
        self.age[b] = 0

    def _load_map(self, b: int, plan: MissionPlan, s) -> None:
        """World ``b``'s known map: the plan's navigation graph and the obstacles standing now."""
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
        act_kernel(s.pos, s.alive, s.t, self.wps, self.is_stop, self.n_wp, self.dwell_plan, self.leg_plan,
                    self.cuav_target, self.idx, self.dwelling, self.dwell_left, self.age, self.nodes, self.node_keep,
                    self.node_dist, self.node_next, self.map_cyl, self.map_cyl_on, self.map_box, self.map_box_on,
                    self.tight, self.hard_range, self.tol_stop, self.tol_via, self.t_factor, self.t_steps,
                    self.hover_r, self.goals)
        # Steer only on what the map does not explain (an obstacle that appeared), or on what is
        # dangerously close: elsewhere the plan already keeps its clearance.
        expected_lasers(s.pos, self.dirs, self.map_cyl, self.map_cyl_on, self.map_box, self.map_box_on,
                         self.width, self.height, self.view, self.expected)
        ranges = s.lasers    # each UAV's own laser ranges at the current position
        unmapped = (ranges < self.expected - 1e-6) & (ranges < self.safe)
        # While it avoids something unmapped a UAV leaves its planned corridor: then every beam
        # counts, lest it slide from the new obstacle into a known one.
        avoiding = unmapped.any(-1, keepdims=True)
        surprise = unmapped | (ranges < self.hard_range) | avoiding
        heading = steer(self.goals, np.where(surprise, ranges, self.view), self.dirs, self.safe)
        actions = np.zeros_like(heading)
        certify(s.pos, heading, s.alive, ranges, ranges < self.expected - 1e-6, self.dirs, self.map_cyl,
                 self.map_cyl_on, self.map_box, self.map_box_on, self.width, self.height, self.step,
                 self.min_clear, actions)
        return actions
