"""Policy names to policies: the one place where ``hgam``, ``greedy`` or a folder path is resolved.

    source = resolve("hgam", profile)       # what a name means (a baseline, an actor folder, a checkpoint)
    profile = policy_profile("hgam", profile)   # in the observation layout the policy reads
    policy = make_policy("hgam", profile)   # a batch policy, (B, U, 2) headings, for eval and training
    default_policy(profile)                 # what ``sim``, ``fly`` and ``agent`` fly when none is named

A name is, in this order: a baseline (``greedy``, ``greedy-cover``, ``planner``, ``planner-replan``
(privileged: it reads the world's state), ``random``); a learned policy shipped as
``policies/<profile>-<name>/``; the path of an exported folder (with
``manifest.json``); the path of a training run folder or checkpoint file. The flying agent builds
its own one-UAV policies from :func:`resolve` (:mod:`hgam_fly.agent.policy`); batch policies come
from :func:`make_policy`. This module sits above baselines, runtime and learning, and imports the
training code (torch) only for a checkpoint.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from hgam_fly.errors import PolicyError

BASELINES = ("greedy", "greedy-cover", "planner", "planner-replan", "random")
DEFAULT_LEARNED = "hgam"
FALLBACK = "greedy"


@dataclass(frozen=True)
class PolicySource:
    """What a policy name stands for: ``kind`` "baseline" (``name`` is one of :data:`BASELINES`),
    "actors" (an exported folder at ``path``) or "checkpoint" (a training run or checkpoint at ``path``)."""

    kind: Literal["baseline", "actors", "checkpoint"]
    name: str
    path: Path | None = None
    shipped: bool = False          # a shipped policy's name: runs under that name, not its manifest's algo


def policy_names() -> tuple[str, ...]:
    """The non-learned policies, always available."""
    return BASELINES


def resolve(name: str, profile) -> PolicySource:
    """What ``name`` means for ``profile`` (see the module docstring); PolicyError naming the
    accepted forms when it means nothing."""
    from hgam_fly.runtime.actors import shipped_policy_dir

    if name in BASELINES:
        return PolicySource("baseline", name)
    shipped = shipped_policy_dir(name, profile)
    if shipped is not None:
        return PolicySource("actors", name, shipped, shipped=True)
    path = Path(name)
    if (path / "manifest.json").is_file():
        return PolicySource("actors", name, path)
    if path.exists():
        return PolicySource("checkpoint", name, path)
    raise PolicyError(
        f"Unknown policy {name!r} for profile {profile.name!r}. Non-learned policies: {', '.join(BASELINES)}; "
        f"learned ones by name when policies/{profile.name}-<name>/ is shipped, or by path to an exported folder "
        "or a training run."
    )


def policy_profile(name: str, profile):
    """``profile`` in the observation layout the policy ``name`` reads: the set layout for a
    set-layout actor folder or training run, the profile itself otherwise. The worlds do not
    depend on the layout, so policies on either layout fly the same episodes."""
    import json

    source = resolve(name, profile)
    layout = None
    if source.kind == "actors":
        layout = json.loads((source.path / "manifest.json").read_text()).get("layout", "slots")
    elif source.kind == "checkpoint":
        run = source.path if source.path.is_dir() else source.path.parent
        cfg_file = run / "config.json"
        if cfg_file.is_file():
            cfg = json.loads(cfg_file.read_text())
            layout = cfg.get("layout") or ("set" if cfg.get("family") else None)
    if layout is None or layout == profile.observation.layout:
        return profile
    return profile.with_layout(layout)


def default_policy(profile) -> str:
    """The shipped HGAM policy for ``profile`` when there is one, else the greedy baseline."""
    from hgam_fly.runtime.actors import shipped_policy_dir

    return DEFAULT_LEARNED if shipped_policy_dir(DEFAULT_LEARNED, profile) is not None else FALLBACK


def make_policy(name: str, profile):
    """A batch policy (:class:`hgam_fly.baselines.base.Policy`) by name or path."""
    source = resolve(name, profile)
    if source.kind == "baseline":
        return _baseline(source.name, profile)
    if source.kind == "actors":
        from hgam_fly.runtime.actors import ActorPolicy

        return ActorPolicy(source.path, profile, name=name if source.shipped else None)
    from hgam_fly.learning.policy import CheckpointPolicy

    return CheckpointPolicy(source.path, profile)


def _baseline(name: str, profile):
    if name == "greedy":
        from hgam_fly.baselines.greedy import GreedyPolicy

        return GreedyPolicy(profile)
    if name == "greedy-cover":
        from hgam_fly.baselines.cover import CoverPolicy

        return CoverPolicy(profile)
    if name == "planner":
        from hgam_fly.baselines.planner import PlannerPolicy

        return PlannerPolicy(profile)
    if name == "planner-replan":
        from hgam_fly.baselines.planner.replan import ReplanningPlanner

        return ReplanningPlanner(profile)
    from hgam_fly.baselines.base import RandomPolicy

    return RandomPolicy(profile)
