"""The paper's Greedy baseline, decentralized: each UAV acts on its own observation only.

- A MUAV heads for the nearest PoI with data in view and hovers over it once it is within
  ``hover_fraction`` of the sensing radius, until the PoI is empty (hovering collects from every
  PoI in range and spends no movement energy). With no PoI in view it explores: it keeps a
  heading, drawn at random, and draws a new one when it runs into a wall or an obstacle or
  every ``explore_steps`` steps.
- A CUAV heads for the MUAV with the lowest battery (the "minimal heuristic" of the paper) and
  hovers once within ``hover_fraction`` of its charging radius.

Both keep off obstacles with :func:`hgam_fly.baselines.steering.steer`. Nothing here looks at
the world's arrays, so a flying agent can run this policy from the same observations.
"""

from __future__ import annotations

import numpy as np

from hgam_fly.baselines.steering import steer
from hgam_fly.baselines.team_view import TeamView
from hgam_fly.world.geometry import beam_directions
from hgam_fly.world.observation import N_POI, observation_specs


class GreedyPolicy:
    name = "greedy"

    def __init__(self, profile, seed: int = 0, hover_fraction: float = 0.5, explore_steps: int = 60):
        self.profile = profile
        self.specs = observation_specs(profile)
        self.mates = TeamView(profile)
        self.m, self.c = profile.team.muavs, profile.team.cuavs
        self.view = profile.view_range
        w, h, _ = profile.world.size
        self.diag = float(np.hypot(w, h))
        self.dirs = beam_directions(profile.sensors.laser_beams)
        self.safe = 2.5 * profile.uav.radius + profile.uav.step_length
        self.hover_muav = hover_fraction * profile.muav.sensing_radius
        self.hover_cuav = hover_fraction * profile.cuav.charging_radius
        self.explore_steps = explore_steps
        self.rng = np.random.default_rng(seed)
        self.heading: np.ndarray | None = None   # (B, M, 2) exploration headings
        self.age: np.ndarray | None = None       # (B, M) steps since the heading was drawn

    def reset(self, env, envs: np.ndarray) -> None:
        if self.heading is None or self.heading.shape[0] != env.num_envs:
            self.heading = self._draw((env.num_envs, self.m))
            self.age = np.zeros((env.num_envs, self.m), np.int64)
        self.heading[envs] = self._draw((len(envs), self.m))
        self.age[envs] = 0

    def _draw(self, shape) -> np.ndarray:
        angle = self.rng.uniform(0, 2 * np.pi, shape)
        return np.stack([np.cos(angle), np.sin(angle)], -1)

    def act(self, env, obs) -> np.ndarray:
        b = env.num_envs
        if self.heading is None or self.heading.shape[0] != b:
            self.reset(env, np.arange(b))
        actions = np.zeros((b, self.m + self.c, 2))
        actions[:, : self.m] = self._muav(obs.muav, obs.graph[:, : self.m])
        if self.c:
            actions[:, self.m :] = self._cuav(obs.cuav, obs.graph[:, self.m :])
        return actions

    def _muav(self, o: np.ndarray, graph: np.ndarray) -> np.ndarray:
        """Headings (B, M, 2) from the MUAVs' observations ``o`` (B, M, Dm) and local graphs
        ``graph`` (B, M, S, Dn)."""
        spec = self.specs["muav"]
        ranges = o[..., spec.slice("laser")] * self.view
        pois = o[..., spec.slice("pois")].reshape(*o.shape[:2], -1, N_POI)
        nearest = pois[..., 0, :2] * self.view        # (B, M, 2) offset to the nearest PoI
        seen = pois[..., 0, 3] > 0.5
        dist = np.linalg.norm(nearest, axis=-1)
        # Exploration heading: renew when blocked ahead or when it gets old.
        ahead = self._range_along(ranges, self.heading)
        renew = (ahead < 2 * self.safe) | (self.age >= self.explore_steps)
        if renew.any():
            self.heading[renew] = self._draw(int(renew.sum()))
            self.age[renew] = 0
        self.age += 1
        goal = np.where(seen[..., None], nearest, self.heading)
        goal = np.where((seen & (dist <= self.hover_muav))[..., None], 0.0, goal)
        return steer(goal, ranges, self.dirs, self.safe)

    def _cuav(self, o: np.ndarray, graph: np.ndarray) -> np.ndarray:
        """Headings (B, C, 2) from the CUAVs' observations ``o`` (B, C, Dc) and local graphs."""
        spec = self.specs["cuav"]
        ranges = o[..., spec.slice("laser")] * self.view
        team = self.mates.cuav_team(o, graph)
        battery = np.where(team[..., 5] > 0.5, team[..., 0], np.inf)   # lost MUAVs are skipped
        lowest = battery.argmin(-1)                                    # (B, C)
        pick = np.take_along_axis(team, lowest[..., None, None], axis=-2)[..., 0, :]
        goal = pick[..., 2:4] * self.diag
        anyone = np.isfinite(battery.min(-1))
        dist = np.linalg.norm(goal, axis=-1)
        goal = np.where((~anyone | (dist <= self.hover_cuav))[..., None], 0.0, goal)
        return steer(goal, ranges, self.dirs, self.safe)

    def _range_along(self, ranges: np.ndarray, heading: np.ndarray) -> np.ndarray:
        """Laser range of the beam closest to each heading, (B, M)."""
        beam = np.argmax(heading @ self.dirs.T, axis=-1)
        return np.take_along_axis(ranges, beam[..., None], axis=-1)[..., 0]
