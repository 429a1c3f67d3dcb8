"""Several seeds as one command: in process, resumed after a kill, and as Ray tasks."""

from __future__ import annotations

import csv
import json
import sys

import pytest

pytest.importorskip("torch")

from hgam_fly.errors import SeedsError
from hgam_fly.learning.config import RECIPE, TrainConfig
from hgam_fly.learning.seeds import FINAL, SUMMARY, import_ray, run_seeds, seed_dir


def tiny(**kw) -> TrainConfig:
    """The recipe at a few thousand env steps on 4 worlds (a run of ~15 s)."""
    settings = {k: v for k, v in RECIPE.items() if k != "budget"}
    return TrainConfig(**{**settings, "budget": 3000, "num_envs": 4, "batch": 32, "validate_episodes": 2,
                          "log_every_s": 0.2, **kw})


def test_a_killed_seed_resumes_where_it_stopped(tmp_path):
    out = tmp_path / "runs"
    killed = {"done": False}

    def kill_once(statuses):
        st = statuses[0]
        if not killed["done"] and st.get("phase") == "rl" and st.get("env_steps", 0) > 0:
            killed["done"] = True
            raise KeyboardInterrupt     # what SIGTERM / Ctrl-C raise in the CLI

    with pytest.raises(KeyboardInterrupt):
        run_seeds(tiny(), [0], out, show=kill_once)
    folder = seed_dir(out, 0)
    assert not (folder / FINAL).exists() and (folder / "checkpoint.pt").is_file()
    import torch

    stopped_at = torch.load(folder / "checkpoint.pt", weights_only=False)["counters"]["env_steps"]
    assert 0 < stopped_at < 3000
    summary = run_seeds(tiny(), [0], out, resume=True)
    assert summary["seeds"]["0"]["env_steps"] >= 3000
    rows = list(csv.DictReader(open(folder / "progress.csv")))
    # the imitation phase ran once: the resumed run went on from the checkpoint, not from the start
    assert sum(1 for r in rows if r["env_steps"] and int(r["env_steps"]) <= 2100 and not r["validation/C"]) <= 2
    assert int(rows[-1]["env_steps"]) >= stopped_at
    # and a finished seed is kept as it is on the next --resume
    again = run_seeds(tiny(), [0], out, resume=True)
    assert again["seeds"]["0"] == summary["seeds"]["0"]


def test_seeds_must_be_distinct(tmp_path):
    with pytest.raises(SeedsError, match="distinct"):
        run_seeds(tiny(), [1, 1], tmp_path)


def test_without_ray_the_error_says_how_to_get_it(monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)     # import ray -> ImportError
    with pytest.raises(SeedsError, match=r"pip install 'hgam-fly\[ray\]'"):
        import_ray()


@pytest.mark.slow
def test_two_seeds_on_a_local_ray_instance_match_the_same_seeds_in_process(tmp_path):
    pytest.importorskip("ray")
    on_ray = run_seeds(tiny(), [0, 1], tmp_path / "ray", ray="local")
    assert set(on_ray["seeds"]) == {"0", "1"}
    for s in (0, 1):
        assert (seed_dir(tmp_path / "ray", s) / "checkpoint.pt").is_file()
    here = run_seeds(tiny(), [0], tmp_path / "here")
    # deterministic per seed: the same metrics wherever it ran
    for k in ("C", "omega", "upsilon", "D", "F", "env_steps"):
        assert on_ray["seeds"]["0"][k] == pytest.approx(here["seeds"]["0"][k], rel=1e-9, abs=1e-12), k


@pytest.mark.slow
def test_the_command_runs_two_seeds_into_their_folders_and_the_summary(tmp_path):
    import os
    import subprocess

    out = tmp_path / "runs"
    res = subprocess.run([sys.executable, "-m", "hgam_fly.cli", "train", "--profile", "paper-2m1c", "--seeds", "0,1",
                          "--budget", "3000", "--num-envs", "4", "--out", str(out), "--set", "batch=32",
                          "--set", "validate_episodes=2"], capture_output=True, text=True, timeout=600,
                         env={**os.environ, "NUMBA_NUM_THREADS": "1"})
    assert res.returncode == 0, res.stderr[-2000:]
    assert "seed 0: validation C" in res.stdout and "seed 1: validation C" in res.stdout
    summary = json.loads((out / SUMMARY).read_text())
    assert set(summary["seeds"]) == {"0", "1"}
    for s in (0, 1):
        rec = summary["seeds"][str(s)]
        assert set(rec) >= {"C", "omega", "upsilon", "D", "F", "env_steps", "wall_s"}
        assert rec["env_steps"] >= 3000 and 0.0 <= rec["C"] <= 1.0
        folder = seed_dir(out, s)
        assert (folder / "checkpoint.pt").is_file() and (folder / "progress.csv").is_file()
        assert (folder / FINAL).is_file()
        assert json.loads((folder / "config.json").read_text())["seed"] == s
    # each seed is its own run: other networks, other training episodes
    assert summary["seeds"]["0"]["C"] != summary["seeds"]["1"]["C"]


def test_ray_without_seeds_or_workers_is_refused(tmp_path):
    import subprocess

    res = subprocess.run([sys.executable, "-m", "hgam_fly.cli", "train", "--ray", "--out", str(tmp_path)],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 2 and "--seeds" in res.stderr and "--rollout-workers" in res.stderr
