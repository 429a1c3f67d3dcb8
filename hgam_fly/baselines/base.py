"""The policy interface every baseline (and, later, every learned actor) follows.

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

from hgam_fly.errors import PolicyError


class Policy(Protocol):
    name: str

    def reset(self, env, envs: np.ndarray) -> None: ...

    def act(self, env, obs) -> np.ndarray: ...


def policy_names() -> tuple[str, ...]:
    return ("greedy", "greedy-cover", "planner", "random")


def make_policy(name: str, profile) -> Policy:
    """A policy by name or path.

    ``greedy``, ``planner``, ``random``; a learned algorithm's name (``hgam``) for the policy shipped
    in ``policies/<profile>-<name>/``; an exported folder (with ``manifest.json``); or a training run
    folder / checkpoint file (its actors, run in eager mode).
    """
    if name == "greedy":
        from hgam_fly.baselines.greedy import GreedyPolicy

        return GreedyPolicy(profile)
    if name == "greedy-cover":
        from hgam_fly.baselines.cover import CoverPolicy

        return CoverPolicy(profile)
    if name == "planner":
        from hgam_fly.baselines.planner import PlannerPolicy

        return PlannerPolicy(profile)
    if name == "random":
        return RandomPolicy(profile)
    from pathlib import Path

    from hgam_fly.runtime.actors import ActorPolicy, shipped_policy_dir

    shipped = shipped_policy_dir(name, profile)
    if shipped is not None:
        return ActorPolicy(shipped, profile, name=name)
    path = Path(name)
    if (path / "manifest.json").is_file():
        return ActorPolicy(path, profile)
    if path.exists():
        from hgam_fly.learning.policy import CheckpointPolicy

        return CheckpointPolicy(path, profile)
    raise PolicyError(
        f"Unknown policy {name!r} for profile {profile.name!r}. Non-learned policies: {', '.join(policy_names())}; "
        f"learned ones by name when policies/{profile.name}-<name>/ is shipped, or by path to an exported folder "
        "or a training run."
    )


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
