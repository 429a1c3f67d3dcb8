"""Run a policy for N seeded episodes and collect the paper's metrics.

Evaluation episode ``i`` of a run with seed ``S`` uses episode seed ``S + i`` (always below
``2**32``, so never a training episode; see :mod:`hgam_fly.world.layout`). Episodes run in
batches of up to ``batch`` worlds; the result does not depend on the batch size.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from hgam_fly.env.batched import BatchedEnv, EpisodeRecord
from hgam_fly.errors import EnvUsageError
from hgam_fly.evaluation.trace import EpisodeTrace, TraceRecorder
from hgam_fly.profile import Profile
from hgam_fly.world.layout import TRAINING_SEED_BASE
from hgam_fly.world.metrics import summarize


@dataclass
class PolicyResult:
    policy: str
    episodes: list[EpisodeRecord]
    summary: dict[str, dict[str, float]]
    trace: EpisodeTrace | None = None
    extra: dict[str, float] = field(default_factory=dict)


def evaluate(profile: Profile, policy, episodes: int, seed: int = 0, batch: int = 100,
             trace_first: bool = True, progress: Callable[[int], None] | None = None,
             motion: str = "kinematic") -> PolicyResult:
    """Run ``policy`` on episodes ``seed .. seed + episodes - 1``; ``progress(n)`` after each batch.
    ``motion`` picks the motion model (``kinematic`` or ``multirotor``)."""
    if seed < 0 or seed + episodes > TRAINING_SEED_BASE:
        raise EnvUsageError(f"evaluation seeds must lie in [0, 2**32); got {seed}..{seed + episodes - 1}.")
    records: list[EpisodeRecord] = []
    trace = None
    done_count = 0
    for start in range(0, episodes, batch):
        seeds = np.arange(seed + start, seed + min(start + batch, episodes), dtype=np.int64)
        env = BatchedEnv(profile, num_envs=len(seeds), seed=seed, auto_reset=False, motion=motion)
        obs = env.reset(seeds=seeds)
        policy.reset(env, np.arange(len(seeds)))
        recorder = TraceRecorder(env, 0) if (trace_first and start == 0) else None
        batch_records: list[EpisodeRecord] = []
        while not env.done.all():
            result = env.step(policy.act(env, obs))
            obs = result.obs
            batch_records.extend(result.episodes)
            if recorder is not None:
                recorder.record(result)
        if recorder is not None:
            trace = recorder.finish(getattr(policy, "name", "policy"))
        batch_records.sort(key=lambda r: r.seed)
        records.extend(batch_records)
        done_count += len(seeds)
        if progress is not None:
            progress(done_count)
    return _result(getattr(policy, "name", "policy"), records, trace)


def evaluate_family(family, policy, episodes: int, seed: int = 0, batch: int = 100,
                    progress: Callable[[int], None] | None = None) -> PolicyResult:
    """Run ``policy`` (a batch policy of the family's padded team, e.g. a learner, or a
    :class:`~hgam_fly.env.family.FamilyPolicy` around a baseline) on episodes ``seed .. seed +
    episodes - 1`` of ``family``: episode ``s`` flies the mission drawn from ``s``
    (:func:`~hgam_fly.env.family.mission_rng`) with episode seed ``s``."""
    from hgam_fly.env.family import FamilyEnv

    if seed < 0 or seed + episodes > TRAINING_SEED_BASE:
        raise EnvUsageError(f"evaluation seeds must lie in [0, 2**32); got {seed}..{seed + episodes - 1}.")
    records: list[EpisodeRecord] = []
    for start in range(0, episodes, batch):
        seeds = np.arange(seed + start, seed + min(start + batch, episodes), dtype=np.int64)
        env = FamilyEnv(family, seed=0, fixed_seeds=seeds)
        obs = env.reset()
        policy.reset(env, np.arange(len(seeds)))
        found: list[EpisodeRecord] = []
        while not env.done.all():
            result = env.step(policy.act(env, obs))
            obs = result.obs
            found.extend(result.episodes)
        for r in found:
            r.env = int(r.env)
        found.sort(key=lambda r: r.seed)
        records.extend(found)
        if progress is not None:
            progress(len(records))
    return _result(getattr(policy, "name", "policy"), records, None)


def _result(name: str, records: list[EpisodeRecord], trace) -> PolicyResult:
    summary = summarize([r.metrics for r in records])
    causes = [r.cause for r in records]
    extra = {
        "mean_length": float(np.mean([r.length for r in records])),
        "collisions": float(causes.count("collision")),
        "depletions": float(causes.count("depleted")),
    }
    return PolicyResult(name, records, summary, trace, extra)
