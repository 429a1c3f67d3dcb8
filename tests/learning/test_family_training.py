"""A short training across a two-team family beats random on both teams (slow: a few minutes)."""

from __future__ import annotations

import pytest

pytest.importorskip("torch")

from hgam_fly.baselines.base import RandomPolicy
from hgam_fly.evaluation.runner import evaluate
from hgam_fly.learning.config import TrainConfig, recipe_settings
from hgam_fly.learning.policy import CheckpointPolicy
from hgam_fly.learning.train import train
from hgam_fly.profile import load_profile

FAMILY = """
name: two-teams
base: paper-2m1c
teams: {muavs: [1, 2], cuavs: [1, 1]}
pois: {count: [80, 100]}
obstacles: {cylinders: [2, 3], boxes: [2, 3]}
workspace: {side: [15.0, 16.0]}
"""


@pytest.mark.slow
def test_a_short_family_training_beats_random_on_both_teams(tmp_path):
    family = tmp_path / "two-teams.yaml"
    family.write_text(FAMILY)
    cfg = TrainConfig(family=str(family), algo="hgam", seed=0, budget=30_000, num_envs=8, out=str(tmp_path / "run"),
                      validate_episodes=4, **recipe_settings())
    tr = train(cfg)
    assert tr.env_steps >= 30_000 and tr.updates > 0
    for team in ("1m1c", "2m1c"):
        profile = load_profile("paper-2m1c", team=team, layout="set")
        learned = evaluate(profile, CheckpointPolicy(tmp_path / "run", profile), 8, seed=10_000, trace_first=False)
        rand = evaluate(profile, RandomPolicy(profile, seed=0), 8, seed=10_000, trace_first=False)
        assert learned.summary["C"]["mean"] > rand.summary["C"]["mean"] + 0.2, team
