"""Rollout workers: their own episodes, the replay's layout, and a run fed by two of them on Ray."""

from __future__ import annotations

from dataclasses import asdict

import numpy as np
import pytest

pytest.importorskip("torch")

from hgam_fly.learning.config import RECIPE, TrainConfig
from hgam_fly.learning.rollouts import WORKER_EPISODE_BLOCK, RolloutWorker
from hgam_fly.learning.train import Trainer
from hgam_fly.world.layout import training_episode_seed


def small(tmp_path, **kw) -> TrainConfig:
    settings = {k: v for k, v in RECIPE.items() if k != "budget"}
    return TrainConfig(**{**settings, "budget": 3000, "num_envs": 4, "batch": 32, "buffer": 5000,
                          "validate_episodes": 2, "out": str(tmp_path / "run"), **kw})


def test_each_worker_flies_its_own_block_of_the_runs_episodes(tmp_path):
    cfg = asdict(small(tmp_path, seed=7))
    a, b = RolloutWorker(cfg, 0), RolloutWorker(cfg, 1, first_episode=100)
    assert a.env.episode_seed.tolist() == [training_episode_seed(7, WORKER_EPISODE_BLOCK + k) for k in range(4)]
    assert b.env.episode_seed.tolist() == [training_episode_seed(7, 2 * WORKER_EPISODE_BLOCK + 100 + k)
                                           for k in range(4)]
    learner = Trainer(small(tmp_path, seed=7))
    learner.env.reset()
    assert not set(learner.env.episode_seed.tolist()) & set(a.env.episode_seed.tolist())


def test_a_round_comes_back_in_the_replays_layout(tmp_path):
    cfg = small(tmp_path)
    tr = Trainer(cfg)
    worker = RolloutWorker(asdict(cfg), 0)
    got = worker.collect({k: v.detach() for k, v in tr.agent.state_dict().items()}, steps=6, noise_std=0.2)
    assert got["env_steps"] == 6 * 4
    flat = got["transitions"]
    # 3-step returns: after 6 steps, 4 transitions per world are complete
    assert flat["act"].shape == (4 * 4, tr.env.n_uav, 2) and flat["demo"].all()
    assert set(flat) == set(tr.replay.data)
    before = len(tr.replay)
    tr.replay.add(flat)
    assert len(tr.replay) == before + 16
    assert np.isfinite(flat["ret"]).all() and np.isfinite(flat["label"]).all()


@pytest.mark.slow
def test_a_run_fed_by_two_workers_on_ray(tmp_path):
    pytest.importorskip("ray")
    from hgam_fly.learning.train import train

    tr = train(small(tmp_path, rollout_workers=2, rollout_steps=10, log_every_s=0.2, start_episodes=0))
    assert tr.env_steps >= 3000 and tr.updates > 0
    assert (tmp_path / "run" / "checkpoint.pt").is_file()
