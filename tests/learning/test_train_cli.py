"""`hgam-fly train` end to end: a short run of the recipe beats random actions on C by far."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

pytest.importorskip("torch")


def _cli(*args: str, cwd) -> subprocess.CompletedProcess:
    env = {**os.environ, "NUMBA_NUM_THREADS": "1"}
    return subprocess.run([sys.executable, "-m", "hgam_fly.cli", *args], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=900)


@pytest.mark.slow
def test_a_short_training_run_beats_random_actions(tmp_path):
    run = tmp_path / "run"
    res = _cli("train", "--profile", "paper-2m1c", "--seed", "3", "--num-envs", "8", "--budget", "16000",
               "--out", str(run), "--set", "dagger_rounds=1", "--set", "dagger_episodes=8",
               "--set", "dagger_updates=300", "--set", "critic_warmup=50", "--set", "validate_every=0",
               "--set", "batch=64", cwd=tmp_path)
    assert res.returncode == 0, res.stderr[-2000:]
    assert (run / "checkpoint.pt").is_file() and (run / "progress.csv").is_file()
    out = tmp_path / "eval.json"
    res = _cli("eval", "--profile", "paper-2m1c", "--policy", f"{run},random", "--episodes", "10",
               "--seed", "500", "--json", str(out), cwd=tmp_path)
    assert res.returncode == 0, res.stderr[-2000:]
    results = json.loads(out.read_text())["results"]
    learned, random = results[str(run)]["C"]["mean"], results["random"]["C"]["mean"]
    # random headings collect ~0.04; a few minutes of the recipe already collect most of the data
    assert learned > random + 0.3, (learned, random)
