"""The planner re-planning at every event from the world's full state: ``planner-replan``, a privileged teacher.

    policy = ReplanningPlanner(profile)         # hgam-fly eval --policy planner-replan
    policy.reset(env, envs); actions = policy.act(env, obs)

It is :class:`~hgam_fly.baselines.planner.PlannerPolicy`, with one change: whenever a world
changes in a way its plan did not know (new PoIs appear, an obstacle pops up, a UAV is lost), the
mission is planned again from that world's state at that moment (every UAV where it is, the data
left in every active PoI, the obstacles now standing, the batteries now), for the team still
flying. The new CUAV schedule starts at the current step. It reads ``env.state``, which no UAV can
sense, so it is an upper bound for what a pre-planned route could do with perfect knowledge and
instant re-planning, not a policy a team could fly; it is the reference the learned generalist is
reported beside. Wind and team-link dropouts change nothing it plans from: its flight steers
from the true positions.
"""

from __future__ import annotations

import numpy as np

from hgam_fly.baselines.planner.plan import MissionPlan, MissionPlanner
from hgam_fly.baselines.planner.policy import PlannerPolicy


class ReplanningPlanner(PlannerPolicy):
    """``planner-replan`` (see the module docstring)."""

    def __init__(self, profile, **kw) -> None:
        super().__init__(profile, **kw)
        self._kw = kw
        self._signature: dict[int, tuple] = {}
        self._last_t: dict[int, int] = {}
        self._reduced: dict[str, MissionPlanner] = {}
        self.replans = 0

    def reset(self, env, envs: np.ndarray) -> None:
        super().reset(env, envs)
        for b in np.asarray(envs, dtype=np.int64):
            self._signature[int(b)] = self._sign(env.state, int(b))
            self._last_t[int(b)] = int(env.state.t[b])

    def act(self, env, obs) -> np.ndarray:
        if self._b != env.num_envs:
            self.reset(env, np.arange(env.num_envs))
        s = env.state
        for b in range(env.num_envs):
            t = int(s.t[b])
            if t < self._last_t.get(b, 0):       # a new episode began (an env that resets itself)
                self.reset(env, np.array([b]))
                continue
            self._last_t[b] = t
            sig = self._sign(s, b)
            if sig != self._signature.get(b):
                self._signature[b] = sig
                self._replan(env, b)
        return super().act(env, obs)

    @staticmethod
    def _sign(s, b: int) -> tuple:
        """What a plan depends on and an event changes: active PoIs, obstacles, who is flying."""
        return (int(s.poi_on[b].sum()), int(s.cyl_on[b].sum()), int(s.box_on[b].sum()),
                tuple(bool(a) for a in s.alive[b]))

    def _planner_for(self, muavs: int, cuavs: int) -> MissionPlanner:
        if (muavs, cuavs) == (self.m, self.c):
            return self
        key = f"{muavs}m{cuavs}c"
        if key not in self._reduced:
            # the plan is for the static layout of now: no events (they may name UAVs now lost)
            self._reduced[key] = MissionPlanner(self.profile.without_events().with_team(key), **self._kw)
        return self._reduced[key]

    def _replan(self, env, b: int) -> None:
        s = env.state
        alive = np.asarray(s.alive[b], bool)
        muavs = np.flatnonzero(alive[: self.m])
        cuavs = self.m + np.flatnonzero(alive[self.m:])
        if len(muavs) == 0:
            return
        planner = self._planner_for(len(muavs), len(cuavs))
        rows = np.concatenate([muavs, cuavs])
        data = np.where(s.poi_on[b], s.poi_data[b], 0.0)
        plan = planner.plan(s.pos[b][rows], s.poi_pos[b], data, s.poi_on[b] & (data > 0), s.cyl[b], s.cyl_on[b],
                            s.box[b], s.box_on[b], s.e_rem[b][muavs])
        self.replans += 1
        self._load_partial(b, plan, s, muavs, cuavs, int(s.t[b]))

    def _load_partial(self, b: int, plan: MissionPlan, s, muavs: np.ndarray, cuavs: np.ndarray, t0: int) -> None:
        """Load ``plan`` (made for the flying team ``muavs`` + ``cuavs``) into world ``b``'s rows, its
        schedule starting at step ``t0``; a lost UAV keeps an empty route."""
        self._load_routes(b, plan, muavs)
        if self.c:
            self.cuav_target[b] = -1
            horizon = self.cuav_target.shape[2]
            for k, ci in enumerate(cuavs):
                sched = plan.cuav_target[k, : max(horizon - t0, 0)]
                self.cuav_target[b, ci - self.m, t0: t0 + len(sched)] = np.where(sched >= 0, muavs[sched], -1)
        self._load_map(b, plan, s)
