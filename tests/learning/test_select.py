"""``hgam-fly select``: every candidate scored on the same validation seeds, ranked by the rule."""

from __future__ import annotations

import shutil

import pytest

pytest.importorskip("torch")

from hgam_fly.errors import TrainingError
from hgam_fly.learning.config import TrainConfig
from hgam_fly.learning.select import candidates, rank_key, select_checkpoint
from hgam_fly.learning.train import Trainer


def test_the_rule_prefers_c_then_fewer_failures_then_f():
    rows = [{"C": 0.9, "collisions": 0, "depletions": 3, "F": 0.99},
            {"C": 0.9, "collisions": 1, "depletions": 0, "F": 0.90},
            {"C": 0.95, "collisions": 5, "depletions": 5, "F": 0.5},
            {"C": 0.9, "collisions": 1, "depletions": 0, "F": 0.95}]
    ranked = sorted(rows, key=rank_key)
    assert [r["C"] for r in ranked] == [0.95, 0.9, 0.9, 0.9]
    assert ranked[1]["F"] == 0.95 and ranked[2]["F"] == 0.90 and ranked[3]["depletions"] == 3


def test_the_table2_rule_takes_the_weakest_target_ratio():
    # C/0.93, omega/0.93, D/0.61, F/0.97: the first is held back by F (0.90 / 0.97 = 0.928),
    # the second by D (0.58 / 0.61 = 0.951)
    a = {"C": 0.99, "omega": 0.99, "D": 0.70, "F": 0.90, "collisions": 0, "depletions": 0}
    b = {"C": 0.94, "omega": 0.94, "D": 0.58, "F": 0.99, "collisions": 2, "depletions": 2}
    assert sorted([a, b], key=lambda r: rank_key(r, "table2"))[0] is b
    assert sorted([a, b], key=rank_key)[0] is a
    with pytest.raises(TrainingError, match="unknown checkpoint rule"):
        rank_key(a, "best")


def test_candidates_in_order_and_a_missing_run_named(tmp_path):
    for name in ("checkpoint-200000.pt", "checkpoint-50000.pt", "checkpoint-best.pt", "checkpoint.pt"):
        (tmp_path / name).write_bytes(b"")
    assert [p.name for p in candidates(tmp_path)] == ["checkpoint-50000.pt", "checkpoint-200000.pt",
                                                      "checkpoint-best.pt", "checkpoint.pt"]
    with pytest.raises(TrainingError, match="no such run folder"):
        candidates(tmp_path / "nope")


def test_selection_scores_on_validation_seeds_only(tmp_path):
    tr = Trainer(TrainConfig(profile="paper-2m1c", budget=1000, buffer=500, num_envs=2, out=str(tmp_path)))
    tr.save()
    shutil.copyfile(tmp_path / "checkpoint.pt", tmp_path / "checkpoint-500.pt")
    report = select_checkpoint([tmp_path], episodes=2)
    assert report["seeds"] == [10_000, 10_001]
    assert {r["checkpoint"] for r in report["rows"]} == {str(tmp_path / "checkpoint.pt"),
                                                         str(tmp_path / "checkpoint-500.pt")}
    # the same weights on the same seeds score the same
    assert report["rows"][0]["C"] == report["rows"][1]["C"]
    with pytest.raises(TrainingError, match=r"validation seeds 10000\.\.19999"):
        select_checkpoint([tmp_path], episodes=2, seed=0)
