"""``hgam-fly select``: the checkpoint rule as a command, on validation seeds only.

    report = select_checkpoint(["runs/a", "runs/b"], episodes=100)
    report["best"]["checkpoint"]          # the path to export

Every candidate of every run folder (``checkpoint-<env steps>.pt`` kept at each validation with
``keep_validated``, ``checkpoint-best.pt``, ``checkpoint-dagger.pt`` and the last
``checkpoint.pt``) flies the same ``episodes`` validation episodes (seeds ``seed ..``, inside the
validation range 10000-19999; a family run flies the family's missions drawn from those seeds).
Rules: ``c`` (the default) takes the highest mean C, then the fewest collision and depletion
endings, then the highest F; ``table2`` the largest ``min(C / 0.93, omega / 0.93, D / 0.61,
F / 0.97)``, Table 2's targets (the rule the paper-2m1c specialists were chosen by). Evaluation
seeds (0-9999) are refused: nothing is chosen on them.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path

import torch

from hgam_fly.errors import TrainingError
from hgam_fly.world.layout import VALIDATION_SEED_BASE

VALIDATION_SEEDS = (VALIDATION_SEED_BASE, 2 * VALIDATION_SEED_BASE)     # [10000, 20000)


def candidates(run: Path) -> list[Path]:
    """The checkpoints of a run folder to choose from, oldest first, the last one at the end."""
    run = Path(run)
    if run.is_file():
        return [run]
    if not run.is_dir():
        raise TrainingError(f"{run}: no such run folder; pass folders written by `hgam-fly train`.")
    steps = sorted(run.glob("checkpoint-[0-9]*.pt"), key=lambda p: int(re.findall(r"\d+", p.stem)[-1]))
    named = [run / n for n in ("checkpoint-dagger.pt", "checkpoint-best.pt", "checkpoint.pt") if (run / n).is_file()]
    found = [*steps, *named]
    if not found:
        raise TrainingError(f"{run}: no checkpoint here; train first (`hgam-fly train --out {run}`).")
    return found


def score_checkpoint(ckpt: Path, episodes: int, seed: int, shield: str = "flight") -> dict:
    """Validation metrics of one checkpoint: its means, endings and the env steps it had trained."""
    from hgam_fly.evaluation.runner import evaluate, evaluate_family
    from hgam_fly.learning.export import run_profile
    from hgam_fly.learning.policy import CheckpointPolicy

    state = torch.load(ckpt, weights_only=False, map_location="cpu")
    cfg = state["config"]
    profile = run_profile(cfg)
    policy = CheckpointPolicy(ckpt, profile, shield)
    if cfg.get("family"):
        from hgam_fly.family import load_family

        res = evaluate_family(load_family(cfg["family"]), policy, episodes, seed=seed)
    else:
        res = evaluate(profile, policy, episodes, seed=seed, trace_first=False)
    return {"checkpoint": str(ckpt), "env_steps": int(state.get("counters", {}).get("env_steps", 0)),
            **{k: float(res.summary[k]["mean"]) for k in ("C", "omega", "upsilon", "D", "F")},
            "C_ci95": float(res.summary["C"]["ci95"]), "collisions": int(res.extra["collisions"]),
            "depletions": int(res.extra["depletions"])}


TABLE2_TARGETS = {"C": 0.93, "omega": 0.93, "D": 0.61, "F": 0.97}
RULES = ("c", "table2")


def rank_key(row: dict, rule: str = "c") -> tuple:
    """Sort key of a scored candidate, best first (see the module docstring for the rules)."""
    failed = row["collisions"] + row["depletions"]
    if rule == "table2":
        return (-min(row[k] / t for k, t in TABLE2_TARGETS.items()), failed, -row["C"])
    if rule != "c":
        raise TrainingError(f"unknown checkpoint rule {rule!r}; rules: {', '.join(RULES)}.")
    return (-row["C"], failed, -row["F"])


def select_checkpoint(runs: list[str | Path], episodes: int = 100, seed: int = VALIDATION_SEED_BASE,
                      progress: Callable[[int, int, dict], None] | None = None, rule: str = "c",
                      shield: str = "flight") -> dict:
    """Score every candidate of ``runs`` on validation episodes ``seed .. seed + episodes - 1`` and
    rank them; ``progress(done, total, row)`` after each. Returns ``{"rows": [...], "best": row,
    "episodes", "seeds"}`` with rows in rank order. ``shield``: the stages the candidates fly with, as
    :class:`~hgam_fly.learning.policy.CheckpointPolicy` takes them."""
    # an unknown rule fails before any checkpoint is flown
    rank_key({"C": 0.0, "omega": 0.0, "D": 0.0, "F": 0.0, "collisions": 0, "depletions": 0}, rule)
    lo, hi = VALIDATION_SEEDS
    if not (lo <= seed and seed + episodes <= hi):
        raise TrainingError(f"checkpoints are chosen on validation seeds {lo}..{hi - 1}; seeds "
                            f"{seed}..{seed + episodes - 1} leave that range (evaluation seeds are for the "
                            "final table).")
    todo = [c for run in runs for c in candidates(Path(run))]
    rows = []
    for i, ckpt in enumerate(todo):
        rows.append(score_checkpoint(ckpt, episodes, seed, shield))
        if progress is not None:
            progress(i + 1, len(todo), rows[-1])
    rows.sort(key=lambda r: rank_key(r, rule))
    return {"rows": rows, "best": rows[0], "episodes": episodes, "seeds": [seed, seed + episodes - 1], "rule": rule}


__all__ = ["RULES", "VALIDATION_SEEDS", "candidates", "rank_key", "score_checkpoint", "select_checkpoint"]
