"""The policy interface every baseline and learned actor follows, and the random floor.

Names are resolved by :mod:`hgam_fly.registry`.

A policy acts on a whole batch at once:

    policy.reset(env, envs)        # episodes just started in worlds `envs` (int64 indices)
    actions = policy.act(env, obs) # (B, U, 2) headings in [-1, 1]

``act`` receives the env so that privileged policies (the pre-planned ``planner``, which plans
from the full initial layout) can read ``env.state``; decentralized ones (``greedy``) use only
``obs``, the same observations a flying agent computes.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np


class Policy(Protocol):
    name: str

    def reset(self, env, envs: np.ndarray) -> None: ...

    def act(self, env, obs) -> np.ndarray: ...


class RandomPolicy:
    """Uniform random headings: the floor every other policy must clear."""

    name = "random"

    def __init__(self, profile, seed: int = 0):
        self.n_uav = profile.team.size
        self.rng = np.random.default_rng(seed)

    def reset(self, env, envs: np.ndarray) -> None:
        pass

    def act(self, env, obs) -> np.ndarray:
        return self.rng.uniform(-1.0, 1.0, (env.num_envs, self.n_uav, 2))
