"""A PettingZoo ``ParallelEnv`` over one mission world, for users of the PettingZoo API.

    env = make_parallel_env("paper-2m1c")           # or a Profile; team="4m2c", view="global"
    observations, infos = env.reset(seed=7)         # evaluation episode 7
    while env.agents:
        actions = {agent: policy(observations[agent]) for agent in env.agents}
        observations, rewards, terminations, truncations, infos = env.step(actions)

It wraps a :class:`~hgam_fly.env.batched.BatchedEnv` of one world (``num_envs=1``,
``auto_reset=False``), so its episodes are bit-identical to that env's: ``reset(seed=s)`` starts
episode seed ``s`` (evaluation seeds are below ``2**32``), ``reset()`` the run's next training
episode (:func:`~hgam_fly.world.layout.training_episode_seed`). ``options`` is accepted and ignored.

Agents are ``muav_0`` .. ``muav_{M-1}`` then ``cuav_0`` .. ``cuav_{C-1}``, the world's UAV order.

- ``observation_space(agent)``: ``Box`` (D,) float32 of the role's :class:`ObservationSpec` size;
  each entry's bounds come from its field (lasers, time, fractions and one-hots in ``[0, 1]``,
  offsets and velocities over their ranges in ``[-1, 1]``, cumulative energies and sector sums in
  ``[0, inf)``, positions unbounded since a UAV may overshoot a wall on the step it hits it).
- ``action_space(agent)``: ``Box(-1, 1, (2,), float32)``, a heading (see
  :mod:`hgam_fly.dynamics.kinematic`); a norm below ``uav.hover_below_norm`` hovers.

``step`` needs an action for every agent in ``env.agents``; actions for agents that are already
done are ignored. An agent leaves ``env.agents`` when it is done: all of them when the episode
terminates (collision, depleted battery) or is truncated (step limit), and a UAV on its own when a
``uav_lost`` event takes it (it is then reported ``terminated`` with ``infos[agent]["lost"]``).

``infos[agent]`` always holds ``"terms"``: the reward split by :data:`~hgam_fly.world.step.TERMS`
(the reward is their sum). On the step that ends the episode it also holds ``"episode"``:
``seed``, ``length`` (steps), ``cause`` ("collision", "depleted" or "time limit"), ``metrics``
(the paper's C, omega, upsilon, D, F) and ``return`` (this agent's undiscounted return).

gymnasium and pettingzoo are an optional extra (``pip install hgam-fly[rl-api]``); only this module
imports them.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from hgam_fly.env.batched import BatchedEnv, EpisodeRecord
from hgam_fly.errors import EnvUsageError
from hgam_fly.profile import Profile, load_profile
from hgam_fly.world.observation import NEIGHBOUR_FEATURES, POI_FEATURES, TEAM_FEATURES, ObservationSpec
from hgam_fly.world.step import TERMS

_INF = math.inf
_UNIT = (0.0, 1.0)
_SIGNED = (-1.0, 1.0)
_POSITIVE = (0.0, _INF)
_FREE = (-_INF, _INF)

# Bounds of each entry, by field; the encoders in hgam_fly.world.observation are what make them hold.
_FIELD_BOUNDS: dict[str, tuple[tuple[float, float], ...]] = {
    "position": (_FREE, _FREE),
    "velocity": (_SIGNED, _SIGNED),
    "time": (_UNIT,),
    "energy": (_UNIT, _POSITIVE, _POSITIVE),  # remaining is capped at a battery; charged, consumed add up
    "role": (_UNIT, _UNIT),
}
_REPEATED_BOUNDS: dict[str, tuple[tuple[str, ...], dict[str, tuple[float, float]]]] = {
    "neighbours": (NEIGHBOUR_FEATURES, {
        "dx": _SIGNED, "dy": _SIGNED, "dist": _UNIT, "vx": _SIGNED, "vy": _SIGNED, "battery": _UNIT,
        "is_muav": _UNIT, "is_cuav": _UNIT, "present": _UNIT,
    }),
    "pois": (POI_FEATURES, {"dx": _SIGNED, "dy": _SIGNED, "data": _UNIT, "present": _UNIT}),
    # Team offsets (over the workspace diagonal) stay below 1 only while both UAVs are inside the
    # workspace, and the radio link is not clipped to the view: dx, dy left unbounded.
    "team": (TEAM_FEATURES, {"battery": _UNIT, "charged": _POSITIVE, "dist": _POSITIVE, "alive": _UNIT}),
}
_PER_ENTRY_BOUNDS: dict[str, tuple[float, float]] = {"laser": _UNIT, "sectors": _POSITIVE, "coverage": _UNIT}


def observation_bounds(spec: ObservationSpec) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper bound of every entry of a role's observation, ``(D,)`` float32 each.

    A field or feature not listed here is left unbounded, so a new field never breaks ``contains``.
    """
    low = np.full(spec.size, -np.inf, np.float32)
    high = np.full(spec.size, np.inf, np.float32)
    for f in spec.fields:
        where = spec.slice(f.name)
        entries: list[tuple[float, float]]
        if f.name in _PER_ENTRY_BOUNDS:
            entries = [_PER_ENTRY_BOUNDS[f.name]] * f.size
        elif f.name in _FIELD_BOUNDS and len(_FIELD_BOUNDS[f.name]) == f.size:
            entries = list(_FIELD_BOUNDS[f.name])
        elif f.name in _REPEATED_BOUNDS and f.size % len(_REPEATED_BOUNDS[f.name][0]) == 0:
            features, bounds = _REPEATED_BOUNDS[f.name]
            entries = [bounds.get(name, _FREE) for name in features] * (f.size // len(features))
        else:
            entries = [_FREE] * f.size
        low[where] = [lo for lo, _ in entries]
        high[where] = [hi for _, hi in entries]
    return low, high


class HgamParallelEnv(ParallelEnv):
    """One mission world as a PettingZoo parallel env; see the module docstring."""

    metadata: dict[str, Any] = {"name": "hgam_fly_v0", "render_modes": [], "is_parallelizable": True}  # noqa: RUF012

    def __init__(self, profile: Profile, seed: int = 0, motion: str = "kinematic"):
        self.profile = profile
        self.render_mode = None
        self._env = BatchedEnv(profile, num_envs=1, seed=seed, motion=motion, auto_reset=False)
        self.n_muav, self.n_cuav = profile.team.muavs, profile.team.cuavs
        self.possible_agents = [f"muav_{i}" for i in range(self.n_muav)] + [f"cuav_{i}" for i in range(self.n_cuav)]
        self.agents: list[str] = []
        self._index = {agent: j for j, agent in enumerate(self.possible_agents)}
        self._role = {agent: agent.split("_")[0] for agent in self.possible_agents}
        role_spaces = {}
        for role, spec in self._env.specs.items():
            low, high = observation_bounds(spec)
            role_spaces[role] = spaces.Box(low, high, (spec.size,), np.float32)
        self._observation_spaces = {agent: role_spaces[self._role[agent]] for agent in self.possible_agents}
        self._action_spaces = {agent: spaces.Box(-1.0, 1.0, (2,), np.float32) for agent in self.possible_agents}
        self._obs = None

    @property
    def specs(self) -> dict[str, ObservationSpec]:
        """The observation layout of each role (``"muav"``, ``"cuav"``)."""
        return self._env.specs

    @property
    def episode_seed(self) -> int:
        """The seed of the current (or last) episode."""
        return int(self._env.episode_seed[0])

    def observation_space(self, agent: str) -> spaces.Box:
        return self._observation_spaces[self._known(agent)]

    def action_space(self, agent: str) -> spaces.Box:
        return self._action_spaces[self._known(agent)]

    def reset(self, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        """Start episode ``seed`` (an int >= 0), or the run's next training episode when None."""
        if seed is not None:
            if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
                raise EnvUsageError(f"reset(seed=...) takes a non-negative int episode seed or None, got {seed!r}.")
            self._obs = self._env.reset(seeds=[int(seed)])
        else:
            self._obs = self._env.reset()
        self.agents = list(self.possible_agents)
        return {agent: self._observe(agent) for agent in self.agents}, {agent: {} for agent in self.agents}

    def step(self, actions: dict[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        """Advance the world one step with one action (2,) in [-1, 1] per agent in ``self.agents``."""
        if not self.agents:
            raise EnvUsageError("step() was called with no agents left: the episode has ended "
                                "(or never started); call reset() first.")
        unknown = sorted(set(actions) - set(self.possible_agents))
        if unknown:
            raise EnvUsageError(f"actions name unknown agents {unknown}; the agents are {self.possible_agents}.")
        missing = [agent for agent in self.agents if agent not in actions]
        if missing:
            raise EnvUsageError(f"step() needs an action for every agent in env.agents; missing {missing}.")
        batch = np.zeros((1, len(self.possible_agents), 2))
        for agent in self.agents:
            action = np.asarray(actions[agent], dtype=np.float64)
            if action.shape != (2,):
                raise EnvUsageError(f"the action of {agent} must have shape (2,) (a heading), got {action.shape}.")
            batch[0, self._index[agent]] = action
        live = self.agents
        was_alive = self._obs.alive[0].copy()
        result = self._env.step(batch)
        self._obs = result.obs
        alive = result.obs.alive[0]
        terminated, truncated = bool(result.terminated[0]), bool(result.truncated[0])
        record: EpisodeRecord | None = result.episodes[0] if result.episodes else None

        observations, rewards, terminations, truncations, infos = {}, {}, {}, {}, {}
        for agent in live:
            j = self._index[agent]
            lost = bool(was_alive[j] and not alive[j])
            observations[agent] = self._observe(agent)
            rewards[agent] = float(result.reward[0, j])
            terminations[agent] = terminated or lost
            truncations[agent] = truncated and not lost
            info: dict[str, Any] = {"terms": dict(zip(TERMS, result.terms[0, j].tolist(), strict=True))}
            if lost:
                info["lost"] = True
            if record is not None:
                info["episode"] = {"seed": record.seed, "length": record.length, "cause": record.cause,
                                   "metrics": dict(record.metrics), "return": float(record.returns[j])}
            infos[agent] = info
        self.agents = [agent for agent in live if not (terminations[agent] or truncations[agent])]
        return observations, rewards, terminations, truncations, infos

    def render(self) -> None:
        raise NotImplementedError("hgam-fly's PettingZoo env does not render; use hgam_fly.evaluation traces.")

    def close(self) -> None:
        pass

    def _observe(self, agent: str) -> np.ndarray:
        j = self._index[agent]
        if j < self.n_muav:
            return self._obs.muav[0, j].copy()
        return self._obs.cuav[0, j - self.n_muav].copy()

    def _known(self, agent: str) -> str:
        if agent not in self._index:
            raise EnvUsageError(f"unknown agent {agent!r}; the agents are {self.possible_agents}.")
        return agent


def make_parallel_env(profile: str | Path | Profile, team: str | None = None, view: str | None = None,
                      seed: int = 0, motion: str = "kinematic") -> HgamParallelEnv:
    """A :class:`HgamParallelEnv` for a profile (a shipped name, a YAML path or a :class:`Profile`).

    ``team`` (``"4m2c"``) and ``view`` (``"local"``/``"global"``) override the profile's values;
    ``seed`` is the run seed that picks the training episodes ``reset()`` draws.
    """
    if isinstance(profile, Profile):
        if team is not None:
            profile = profile.with_team(team)
        if view is not None:
            profile = profile.with_view(view)
    else:
        profile = load_profile(profile, team=team, view=view)
    return HgamParallelEnv(profile, seed=seed, motion=motion)


__all__ = ["HgamParallelEnv", "make_parallel_env", "observation_bounds"]
