"""``greedy-cover``: a stateless greedy policy, the teacher the learned actors can imitate.

It differs from the paper's :mod:`~hgam_fly.baselines.greedy` where that one keeps hidden state
or ignores energy, so that every action is a function of the UAV's observation alone (a
memoryless actor can represent it exactly):

- exploring MUAVs head for the weighted centroid of the cells of the team coverage map that no
  MUAV has been in yet, each weighted by ``(1 + distance)^-3`` (near open ground pulls hardest;
  a smooth function of the observation, which an actor can imitate), instead of a random heading
  kept for a while; where every cell has been visited they fall back to greedy's random heading;
- a MUAV below ``low_battery`` with the CUAV in view flies to it and hovers within half the
  charging radius until it is above ``full_battery``;
- the CUAV keeps charging a MUAV within its charging radius until that MUAV is above
  ``full_battery``, and otherwise heads for the MUAV with the lowest battery; with
  ``rescue_battery`` > 0 (off by default, and in the tables) it leaves the MUAV it charges when
  another one, out of its range, is below that fraction (a teacher setting, docs/learning.md).

Thresholds are fractions of the battery; they were chosen on validation seeds 10000..10099,
never on the evaluation seeds.
"""

from __future__ import annotations

import numpy as np

from hgam_fly.baselines.greedy import GreedyPolicy
from hgam_fly.baselines.steering import steer
from hgam_fly.world.observation import N_POI


class CoverPolicy(GreedyPolicy):
    name = "greedy-cover"

    def __init__(self, profile, seed: int = 0, low_battery: float = 0.2, full_battery: float = 0.6,
                 pull: float = 3.0, rescue_battery: float = 0.0, **kw):
        super().__init__(profile, seed=seed, **kw)
        self.pull = pull
        self.low, self.full, self.rescue = low_battery, full_battery, rescue_battery
        w, h, _ = profile.world.size
        self.size = np.array([w, h])
        g = profile.observation.coverage_grid
        iy, ix = np.divmod(np.arange(g * g), g)                 # coverage entry iy * g + ix
        self.cell_centres = np.stack([(ix + 0.5) * w / g, (iy + 0.5) * h / g], -1)   # (G*G, 2) units
        self.charge_r = profile.cuav.charging_radius

    def _muav(self, o: np.ndarray, graph: np.ndarray) -> np.ndarray:
        spec = self.specs["muav"]
        ranges = o[..., spec.slice("laser")] * self.view
        pois = o[..., spec.slice("pois")].reshape(*o.shape[:2], -1, N_POI)
        nearest = pois[..., 0, :2] * self.view
        seen = pois[..., 0, 3] > 0.5
        dist = np.linalg.norm(nearest, axis=-1)
        goal = np.where(seen[..., None], nearest, self._to_uncovered(o, spec))
        goal = np.where((seen & (dist <= self.hover_muav))[..., None], 0.0, goal)
        # Low battery and the CUAV in view: go to it and wait there until charged.
        battery = o[..., spec.slice("energy")][..., 0]
        cuav, cuav_seen = self.mates.nearest_cuav(o, graph)
        hungry = cuav_seen & ((battery < self.low) | ((battery < self.full)
                                                      & (np.linalg.norm(cuav, axis=-1) <= self.charge_r)))
        close = np.linalg.norm(cuav, axis=-1) <= 0.5 * self.charge_r
        goal = np.where(hungry[..., None], np.where(close[..., None], 0.0, cuav), goal)
        return steer(goal, ranges, self.dirs, self.safe)

    def _to_uncovered(self, o: np.ndarray, spec) -> np.ndarray:
        """(B, M, 2) offsets (units) to the distance-weighted centroid of the coverage cells no
        MUAV has been in; where every cell has been visited, greedy's random exploration heading."""
        pos = o[..., spec.slice("position")] * self.size
        open_ = o[..., spec.slice("coverage")] > 0.5                  # (B, M, G*G)
        offset = self.cell_centres - pos[..., None, :]                # (B, M, G*G, 2)
        weight = open_ / (1.0 + np.linalg.norm(offset, axis=-1)) ** self.pull
        goal = (offset * weight[..., None]).sum(-2) / np.maximum(weight.sum(-1, keepdims=True), 1e-12)
        return np.where(open_.any(-1)[..., None], goal, self._random_heading(o, spec))

    def _random_heading(self, o: np.ndarray, spec) -> np.ndarray:
        ranges = o[..., spec.slice("laser")] * self.view
        renew = (self._range_along(ranges, self.heading) < 2 * self.safe) | (self.age >= self.explore_steps)
        if renew.any():
            self.heading[renew] = self._draw(int(renew.sum()))
            self.age[renew] = 0
        self.age += 1
        return self.heading

    def _cuav(self, o: np.ndarray, graph: np.ndarray) -> np.ndarray:
        spec = self.specs["cuav"]
        ranges = o[..., spec.slice("laser")] * self.view
        team = self.mates.cuav_team(o, graph)
        alive = team[..., 5] > 0.5
        offset = team[..., 2:4] * self.diag                            # (B, C, M, 2) units
        dist = np.linalg.norm(offset, axis=-1)
        # Keep charging a MUAV in range until it is nearly full; else the lowest battery.
        charging = alive & (dist <= self.charge_r) & (team[..., 0] < self.full)
        # ...unless another MUAV, out of range, is below rescue_battery: that one first
        stranded = (alive & ~charging & (team[..., 0] < self.rescue)).any(-1, keepdims=True)
        key = np.where(alive, team[..., 0], np.inf) - 10.0 * (charging & ~stranded)
        pick = key.argmin(-1)
        goal = np.take_along_axis(offset, pick[..., None, None], axis=-2)[..., 0, :]
        gdist = np.take_along_axis(dist, pick[..., None], axis=-1)[..., 0]
        anyone = alive.any(-1)
        goal = np.where((~anyone | (gdist <= self.hover_cuav))[..., None], 0.0, goal)
        return steer(goal, ranges, self.dirs, self.safe)
