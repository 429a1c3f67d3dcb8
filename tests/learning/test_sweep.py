"""Sweep files validated with the field named; a tiny sweep on a local Ray instance."""

from __future__ import annotations

import csv
import json

import pytest

from hgam_fly.errors import SweepFileError
from hgam_fly.learning.sweep import default_settings, load_sweep, trial_config, verdict

GOOD = """
profile: paper-2m1c
budget: 40000
trials: 4
space:
  noise_start: {uniform: [0.05, 0.5]}
  bc_floor: {choice: [0.0, 0.1]}
"""


def write(tmp_path, text: str):
    path = tmp_path / "sweep.yaml"
    path.write_text(text)
    return path


def test_a_good_file_loads_and_its_default_is_the_recipes(tmp_path):
    sweep = load_sweep(write(tmp_path, GOOD))
    assert sweep.trials == 4 and set(sweep.space) == {"noise_start", "bc_floor"}
    assert default_settings(sweep) == {"noise_start": 0.2, "bc_floor": 0.1}     # the recipe's values
    cfg = trial_config(sweep, {"noise_start": 0.3}, out=str(tmp_path / "t"))
    assert (cfg.noise_start, cfg.bc_floor, cfg.teacher) == (0.3, 0.1, "greedy-cover")
    assert cfg.validate_every == 40000 // 4 and cfg.budget == 40000


@pytest.mark.parametrize("change, field, words", [
    ("budget: 40000", "budget", "required field is missing"),
    ("  noise_start: {uniform: [0.05, 0.5]}", "space.noise_start", "exactly one"),
    ("trials: 4", "trials", "greater than or equal to 1"),
])
def test_bad_fields_are_named(tmp_path, change, field, words):
    replacement = {"budget: 40000": "", "  noise_start: {uniform: [0.05, 0.5]}": "  noise_start: {}",
                   "trials: 4": "trials: 0"}[change]
    with pytest.raises(SweepFileError) as err:
        load_sweep(write(tmp_path, GOOD.replace(change, replacement)))
    text = str(err.value)
    assert str(tmp_path / "sweep.yaml") in text and f"'{field}'" in text and words in text


def test_an_unknown_setting_is_named_with_the_known_ones(tmp_path):
    known = r"space\.noise_strat: unknown setting 'noise_strat'; known: .*noise_start"
    with pytest.raises(SweepFileError, match=known):
        load_sweep(write(tmp_path, GOOD.replace("noise_start:", "noise_strat:")))


def test_a_setting_the_sweep_owns_is_refused(tmp_path):
    with pytest.raises(SweepFileError, match=r"space\.budget: is set by the sweep itself"):
        load_sweep(write(tmp_path, GOOD + "  budget: {choice: [1000, 2000]}\n"))


def test_not_yaml_and_missing(tmp_path):
    with pytest.raises(SweepFileError, match="is not valid YAML"):
        load_sweep(write(tmp_path, "space: [unclosed"))
    with pytest.raises(SweepFileError, match="no such sweep file"):
        load_sweep(tmp_path / "nope.yaml")


def test_the_verdict_compares_the_best_with_the_default():
    rows = [{"best_validation_C": 0.9, "default": False}, {"best_validation_C": 0.8, "default": True}]
    assert verdict(rows).startswith("the best trial beats the default on validation C: 0.900 against 0.800")
    assert "no trial beat the default" in verdict([rows[1], {"best_validation_C": 0.7, "default": False}])


@pytest.mark.slow
def test_a_tiny_sweep_on_local_ray_writes_its_leaderboard(tmp_path):
    pytest.importorskip("ray")
    pytest.importorskip("optuna")
    from hgam_fly.learning.sweep import run_sweep

    sweep = load_sweep(write(tmp_path, """
profile: paper-2m1c
budget: 3000
trials: 2
num_envs: 4
validations: 1
validation_episodes: 2
early_stopping: null
base: {batch: 32}
space:
  noise_start: {uniform: [0.05, 0.5]}
"""))
    rows = run_sweep(sweep, tmp_path / "out", ray="local")
    assert len(rows) == 2 and sum(r["default"] for r in rows) == 1
    assert all(r["validations"] >= 1 and 0.0 <= r["best_validation_C"] <= 1.0 and not r["error"] for r in rows)
    board = list(csv.DictReader(open(tmp_path / "out" / "leaderboard.csv")))
    assert [float(r["best_validation_C"]) for r in board] == sorted((r["best_validation_C"] for r in rows),
                                                                    reverse=True)
    assert "Verdict:" in (tmp_path / "out" / "leaderboard.md").read_text()
    assert json.loads((tmp_path / "out" / "sweep.json").read_text())["verdict"] == verdict(rows)
    assert (tmp_path / "out" / "best" / "checkpoint.pt").is_file()
