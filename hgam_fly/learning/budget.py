"""A run's phases fitted into its budget of env steps.

    cfg, notes = fit_budget(cfg, episode_steps=700)   # a new TrainConfig; notes say what was scaled

``budget`` (env steps: worlds x steps) bounds the whole run, not only its RL phase. The recipe
(:data:`hgam_fly.learning.config.RECIPE`) spends its first 7 x 64 episodes of 700 steps, 314k of
its 450k env steps, imitating (DAgger); a smaller budget gets the same shape in small:

- the imitation phase (DAgger, or the demonstrations of ``--demo``) gets at most
  :data:`IMITATION_SHARE` of the budget. All ``num_envs`` worlds run at once, so a DAgger round
  is a whole number of batches of ``num_envs`` episodes: fewer episodes per round first (never
  fewer than one batch), then fewer rounds;
- the cloning and critic warm-up updates shrink with the imitation phase's env steps (the same
  updates per env step);
- a schedule longer than the whole run (the exploration noise's and the imitation
  weight's decays, the validation interval: the recipe's are made for 450k) and the episodes
  before learning starts shrink with the budget, so they span the same part of the run; a
  schedule shorter than the budget is a choice and is kept.

A budget at or above the recipe's leaves the settings as they are. :meth:`Trainer.dagger`
also stops collecting once the imitation phase has used its share, whatever the episodes' length.
"""

from __future__ import annotations

import math
from dataclasses import replace

RECIPE_BUDGET = 450_000        # the env steps the recipe's settings were made for
IMITATION_SHARE = 0.7          # the recipe's: 7 DAgger rounds x 64 episodes x 700 steps of 450k
MIN_UPDATES = 50               # cloning / warm-up updates kept however small the budget
SCHEDULES = ("noise_decay_steps", "bc_decay_steps", "validate_every")   # env steps, scaled when > the budget


def imitation_steps(cfg, episode_steps: int) -> int:
    """Env steps the imitation phase of ``cfg`` collects when every episode runs its
    ``episode_steps``: DAgger's rounds, or the demonstrations; 0 for neither."""
    per_batch = cfg.num_envs * episode_steps
    if cfg.teacher:
        return (cfg.dagger_rounds + 1) * math.ceil(cfg.dagger_episodes / cfg.num_envs) * per_batch
    if cfg.demo_policy:
        return math.ceil(cfg.demo_episodes / cfg.num_envs) * per_batch
    return 0


def imitation_cap(cfg) -> int:
    """The env steps the imitation phase may use: :data:`IMITATION_SHARE` of the budget."""
    return int(IMITATION_SHARE * cfg.budget)


def imitation_limit(cfg, episode_steps: int) -> int:
    """The env steps the imitation phase may collect: its share of a budget below the recipe's
    (even when one batch of episodes is longer); at or above it, whatever its settings ask for
    when every episode runs to the time limit (a recipe run is never cut)."""
    if cfg.budget < RECIPE_BUDGET:
        return imitation_cap(cfg)
    return max(imitation_cap(cfg), imitation_steps(cfg, episode_steps))


def fit_budget(cfg, episode_steps: int):
    """``cfg`` with its phases scaled into ``cfg.budget`` (see the module docstring), and a list of
    sentences saying what changed (empty when nothing did)."""
    if cfg.budget >= RECIPE_BUDGET:
        return cfg, []
    notes: list[str] = []
    changes: dict = {}
    per_batch = cfg.num_envs * episode_steps
    cap = imitation_cap(cfg)
    before = imitation_steps(cfg, episode_steps)
    if before > cap:
        if cfg.teacher:
            asked = math.ceil(cfg.dagger_episodes / cfg.num_envs)        # batches of episodes per round
            batches = max(1, min(asked, cap // ((cfg.dagger_rounds + 1) * per_batch)))
            rounds = cfg.dagger_rounds if (cfg.dagger_rounds + 1) * batches * per_batch <= cap \
                else max(0, cap // per_batch - 1)
            changes.update(dagger_rounds=rounds, dagger_episodes=batches * cfg.num_envs)
            notes.append(f"DAgger: {rounds + 1} round{'s' if rounds else ''} of {batches * cfg.num_envs} episodes "
                         f"(instead of {cfg.dagger_rounds + 1} of {cfg.dagger_episodes})")
        else:
            batches = max(1, cap // per_batch)
            changes.update(demo_episodes=batches * cfg.num_envs)
            notes.append(f"demonstrations: {batches * cfg.num_envs} episodes (instead of {cfg.demo_episodes})")
        after = imitation_steps(replace(cfg, **changes), episode_steps)
        share = after / before
        for name in ("dagger_updates", "critic_warmup", "bc_updates"):
            old = getattr(cfg, name)
            changes[name] = min(old, max(MIN_UPDATES, round(old * share)))
        notes.append(f"cloning and warm-up updates x {share:.3f} (dagger_updates {changes['dagger_updates']}, "
                     f"critic_warmup {changes['critic_warmup']}, bc_updates {changes['bc_updates']})")
    f = cfg.budget / RECIPE_BUDGET
    scaled = []
    for name in SCHEDULES:
        old = getattr(cfg, name)
        if old > cfg.budget:      # a schedule longer than the whole run: the recipe's, made for a larger one
            changes[name] = max(1, round(old * f))
            scaled.append(f"{name} {changes[name]}")
    start = min(cfg.start_episodes, max(1, round(cfg.start_episodes * f)))   # 0 (learn at once) stays 0
    if start != cfg.start_episodes:
        changes["start_episodes"] = start
        scaled.append(f"start_episodes {start}")
    if scaled:
        notes.append(f"schedules x {f:.3f}: {', '.join(scaled)}")
    return replace(cfg, **changes), notes


__all__ = ["IMITATION_SHARE", "MIN_UPDATES", "RECIPE_BUDGET", "fit_budget", "imitation_cap", "imitation_limit",
           "imitation_steps"]
