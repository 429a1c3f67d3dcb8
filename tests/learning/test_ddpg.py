"""Soft updates, one learner step, checkpoints and resume."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from hgam_fly.learning.config import TrainConfig  # noqa: E402
from hgam_fly.learning.ddpg import DdpgSettings, MultiAgentDdpg  # noqa: E402
from hgam_fly.learning.train import Trainer, train  # noqa: E402


def test_soft_update_arithmetic():
    agent = MultiAgentDdpg("hgam", {"muav": 6, "cuav": 5}, 2, 1, DdpgSettings(hidden_actor=4, hidden_critic=4))
    with torch.no_grad():
        for p in agent.actors.parameters():
            p.fill_(1.0)
        for p in agent.target_actors.parameters():
            p.fill_(0.0)
    agent.soft_update(tau=0.25)
    agent.soft_update(tau=0.25)
    # 0 -> 0.25 -> 0.25 + 0.25 * (1 - 0.25) = 0.4375
    for p in agent.target_actors.parameters():
        assert torch.allclose(p, torch.full_like(p, 0.4375))


@pytest.mark.slow
def test_checkpoint_round_trip_and_resume(tmp_path):
    cfg = TrainConfig(profile="paper-2m1c", algo="hgam", seed=3, budget=8 * 60, out=str(tmp_path / "run"),
                      num_envs=8, start_episodes=0, batch=16, buffer=2000, checkpoint_every_s=1e9,
                      log_every_s=1e9)
    first = train(cfg)
    assert (tmp_path / "run" / "checkpoint.pt").exists() and first.updates > 0
    again = Trainer(cfg)
    again.load()
    for a, b in zip(first.agent.state_dict().values(), again.agent.state_dict().values(), strict=True):
        assert torch.equal(a, b)
    assert again.env_steps == first.env_steps and len(again.replay) == len(first.replay)
    assert np.array_equal(again.replay.data["ret"], first.replay.data["ret"])
    # resume continues the counters instead of starting over
    cfg2 = TrainConfig(**{**cfg.__dict__, "budget": first.env_steps + 8 * 10})
    resumed = train(cfg2, resume=True)
    assert resumed.env_steps == first.env_steps + 8 * 10
    assert resumed.updates > first.updates


@pytest.mark.slow
def test_demonstrations_fill_the_replay_and_clone_the_teacher(tmp_path):
    tr, cfg = _demonstrated(tmp_path, seed=4, num_envs=8, buffer=20_000, demo_episodes=8, bc_updates=60)
    demo = tr.replay.data["demo"][: len(tr.replay)]
    assert demo.all() and len(tr.replay) > 1000
    assert tr.demo_steps == tr.env_steps >= 8 * 8
    # cloning moved the MUAV actor towards the teacher's actions on demonstration data
    idx = np.arange(0, len(tr.replay), 7)
    batch = {k: torch.from_numpy(v) for k, v in tr.replay.gather(idx).items()}
    obs = {k[4:]: v for k, v in batch.items() if k.startswith("obs_")}
    fresh = Trainer(cfg)
    with torch.no_grad():
        err = (tr.agent.act(obs)[:, :2] - batch["act"][:, :2]).pow(2).sum(-1).mean()
        err0 = (fresh.agent.act(obs)[:, :2] - batch["act"][:, :2]).pow(2).sum(-1).mean()
    assert err < 0.8 * err0


@pytest.mark.slow
def test_dagger_labels_every_transition_and_validation_keeps_the_best(tmp_path):
    import csv

    cfg = TrainConfig(profile="paper-2m1c", algo="hgam", seed=5, budget=20_000, out=str(tmp_path / "run"),
                      num_envs=8, batch=32, buffer=30_000, teacher="greedy-cover", dagger_rounds=1,
                      dagger_episodes=8, dagger_updates=30, critic_warmup=10, start_episodes=0, updates_per_step=0.2,
                      validate_every=4000, validate_episodes=2, checkpoint_every_s=1e9, log_every_s=1e9)
    tr = train(cfg)
    n = len(tr.replay)
    assert tr.replay.data["demo"][:n].all()
    # the first DAgger round acted with the learner half the time: there, the executed action is not the label
    differ = np.abs(tr.replay.data["act"][:n] - tr.replay.data["label"][:n]).max(axis=(1, 2)) > 0.2
    assert 0.1 < differ.mean() < 0.95
    run = tmp_path / "run"
    assert (run / "checkpoint-dagger.pt").is_file() and (run / "checkpoint-best.pt").is_file()
    rows = list(csv.DictReader(open(run / "progress.csv")))
    scores = [float(r["validation/C"]) for r in rows if r["validation/C"]]
    assert len(scores) >= 2 and all(0.0 <= c <= 1.0 for c in scores)
    assert tr.best_validation == pytest.approx(max(scores))


def test_a_per_role_imitation_weight_moves_that_roles_actor_only(tmp_path):
    tr, _ = _demonstrated(tmp_path, seed=6, num_envs=4)
    batch = {k: torch.from_numpy(v) for k, v in tr.replay.gather(np.arange(0, len(tr.replay), 5)).items()}
    w = torch.ones(len(batch["act"]))
    start = {k: v.clone() for k, v in tr.agent.state_dict().items()}

    def actors_after(bc_weight):
        tr.agent.load_state_dict(start)
        for opt in [*tr.agent.actor_opt, *tr.agent.critic_opt]:
            opt.state.clear()
        logs = tr.agent.update(batch, w, bc_weight=bc_weight)
        return logs, {r: [p.detach().clone() for p in tr.agent.actors[r].parameters()] for r in tr.agent.roles}

    logs0, plain = actors_after(0.0)
    logs1, cuav_only = actors_after((0.0, 5.0))
    assert "cuav_bc_loss" in logs1 and "muav_bc_loss" not in logs1 and "cuav_bc_loss" not in logs0
    assert all(torch.equal(a, b) for a, b in zip(plain[0], cuav_only[0], strict=True))       # MUAV: as without
    assert any(not torch.allclose(a, b) for a, b in zip(plain[1], cuav_only[1], strict=True))  # CUAV: moved
    _, same = actors_after((2.0, 2.0))
    _, scalar = actors_after(2.0)
    assert all(torch.equal(a, b) for r in tr.agent.roles for a, b in zip(same[r], scalar[r], strict=True))


def test_the_cuavs_can_discount_with_their_own_gamma(tmp_path):
    tr, _ = _demonstrated(tmp_path, seed=7, num_envs=2, ddpg=DdpgSettings(gamma_cuav=0.99))
    np.testing.assert_allclose(tr.discounts(), [0.98, 0.98, 0.99])
    disc = tr.replay.data["disc"][: len(tr.replay)]                # (N, U): 2 MUAVs, then the CUAV
    full = disc[:, 0] > 0.0
    assert full.mean() > 0.9                                       # most transitions bootstrap N = 3 steps on
    np.testing.assert_allclose(disc[full], np.broadcast_to([0.98**3, 0.98**3, 0.99**3], disc[full].shape),
                               rtol=1e-6)


def _demonstrated(tmp_path, seed: int, **kw) -> tuple[Trainer, TrainConfig]:
    """A small trainer whose replay holds greedy's demonstrations (one episode per world unless
    ``demo_episodes`` says otherwise); no cloning updates unless ``bc_updates``."""
    settings = {"num_envs": 4, "batch": 32, "buffer": 5000, "demo_episodes": 1, "bc_updates": 0, **kw}
    # the recipe's budget: nothing fitted, the demonstrations asked for are collected whole
    cfg = TrainConfig(profile="paper-2m1c", algo="hgam", seed=seed, budget=450_000, out=str(tmp_path / "run"),
                      demo_policy="greedy", start_episodes=0, checkpoint_every_s=1e9, log_every_s=1e9, **settings)
    tr = Trainer(cfg)
    tr.collect_demonstrations()
    return tr, cfg
