"""MAAC: squashed-Gaussian log-probabilities, the attention critic's symmetries and masks, one update,
soft updates, and the learner factory."""

from __future__ import annotations

import math

import pytest

torch = pytest.importorskip("torch")

from hgam_fly.learning.algos import ALGOS, explores_by_sampling, make_learner  # noqa: E402
from hgam_fly.learning.ddpg import MultiAgentDdpg  # noqa: E402
from hgam_fly.learning.maac import AttentionCritic, GaussianActor, Maac, MaacSettings, squashed_log_prob  # noqa: E402

SIZES = {"muav": 6, "cuav": 5}
SMALL = MaacSettings(hidden_actor=16, hidden_critic=16, heads=4)


def _bundle(k: int, m: int = 2, c: int = 1, seed: int = 0) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    u = m + c
    return {"muav": torch.randn(k, m, SIZES["muav"], generator=g),
            "cuav": torch.randn(k, c, SIZES["cuav"], generator=g),
            "graph": torch.randn(k, u, 2, 9, generator=g), "graph_mask": torch.ones(k, u, 2, dtype=torch.bool),
            "alive": torch.ones(k, u, dtype=torch.bool)}


def _batch(k: int, m: int = 2, c: int = 1, seed: int = 0) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed + 100)
    obs, nxt = _bundle(k, m, c, seed), _bundle(k, m, c, seed + 1)
    batch = {**{f"obs_{n}": v for n, v in obs.items()}, **{f"next_{n}": v for n, v in nxt.items()}}
    batch["act"] = torch.rand(k, m + c, 2, generator=g) * 2 - 1
    batch["ret"] = torch.randn(k, m + c, generator=g)
    batch["disc"] = torch.full((k, batch["ret"].shape[1]), 0.98**3)
    batch["disc"][::4] = 0.0   # some terminations
    return batch


def test_squashed_log_prob_matches_a_hand_computation_in_1d():
    # u = 0.5 drawn from N(0.2, 0.5^2): log N = -0.5 (0.3 / 0.5)^2 - log 0.5 - 0.5 log(2 pi) = -0.405792
    # tanh(0.5) = 0.462117, log(1 - 0.462117^2) = log(0.786448) = -0.240229, so log pi(a) = -0.165563
    u, mean, log_std = torch.tensor([0.5]), torch.tensor([0.2]), torch.tensor([math.log(0.5)])
    assert float(squashed_log_prob(u, mean, log_std)) == pytest.approx(-0.165563, abs=1e-5)
    # far into the tails the stable form stays finite where log(1 - tanh(u)^2) would be log(0)
    assert torch.isfinite(squashed_log_prob(torch.tensor([30.0]), torch.tensor([30.0]), torch.tensor([0.0])))


def test_squashed_density_integrates_to_one_over_the_action_interval():
    u = torch.linspace(-12, 12, 200_001, dtype=torch.float64)
    mean, log_std = torch.tensor(0.7, dtype=torch.float64), torch.tensor(math.log(1.3), dtype=torch.float64)
    a = torch.tanh(u)
    density = squashed_log_prob(u.unsqueeze(-1), mean, log_std.expand(1)).exp()
    assert float(torch.trapezoid(density, a)) == pytest.approx(1.0, abs=1e-4)


def test_actions_stay_in_bounds_and_act_is_deterministic():
    torch.manual_seed(0)
    agent = Maac("maac", SIZES, 2, 1, SMALL)
    with torch.no_grad():
        for p in agent.actors.parameters():
            p.mul_(50.0)   # saturate the tanh
    bundle = _bundle(64)
    explored = agent.explore(bundle)
    det = agent.act(bundle)
    assert explored.shape == det.shape == (64, 3, 2)
    assert explored.abs().max() <= 1.0 and det.abs().max() <= 1.0
    fresh = Maac("maac", SIZES, 2, 1, SMALL)
    assert torch.equal(fresh.act(bundle), fresh.act(bundle))
    assert not torch.equal(fresh.explore(bundle), fresh.explore(bundle))
    # the actor's forward (what export sees) is the deterministic action
    actor = agent.actors[0]
    obs = bundle["muav"].reshape(-1, SIZES["muav"])
    assert torch.equal(actor(obs, bundle["graph"][:, :2].reshape(-1, 2, 9), bundle["graph_mask"][:, :2].reshape(-1, 2)),
                       det[:, :2].reshape(-1, 2))


def test_sample_log_prob_is_the_squashed_gaussian_of_the_drawn_action():
    torch.manual_seed(1)
    actor = GaussianActor(4, hidden=8)
    obs = torch.randn(5, 4)
    torch.manual_seed(2)
    a, logp = actor.sample(obs)
    mean, log_std = actor.dist_params(obs)
    u = torch.atanh(a.double().clamp(-1 + 1e-12, 1 - 1e-12))
    assert torch.allclose(logp.double(), squashed_log_prob(u, mean.double(), log_std.double()), atol=1e-3)


def _critic(m: int = 2, c: int = 1) -> AttentionCritic:
    torch.manual_seed(3)
    return AttentionCritic(SIZES["muav"], SIZES["cuav"], m, c, hidden=16, heads=4)


def test_swapping_two_muavs_swaps_their_q_and_changes_nothing_else():
    critic = _critic()
    b = _batch(8)
    om, oc, act, alive = b["obs_muav"], b["obs_cuav"], b["act"], b["obs_alive"]
    q, _ = critic(om, oc, act, alive)
    perm = [1, 0, 2]
    q_sw, _ = critic(om[:, [1, 0]], oc, act[:, perm], alive[:, perm])
    assert torch.allclose(q_sw, q[:, perm], atol=1e-6)


def test_a_lost_uav_does_not_change_the_others_q():
    critic = _critic()
    b = _batch(8)
    om, oc, act, alive = b["obs_muav"], b["obs_cuav"], b["act"], b["obs_alive"].clone()
    alive[:, 1] = False
    q, _ = critic(om, oc, act, alive)
    om2, act2 = om.clone(), act.clone()
    om2[:, 1] += 10.0
    act2[:, 1] = -act2[:, 1]
    q2, _ = critic(om2, oc, act2, alive)
    assert torch.allclose(q[:, [0, 2]], q2[:, [0, 2]], atol=1e-6)
    # nobody else alive: attention gives zeros, nothing is NaN
    alive[:, :] = False
    alive[:, 0] = True
    q3, reg = critic(om, oc, act, alive)
    assert torch.isfinite(q3).all() and float(reg.detach()) == 0.0


def test_with_detached_others_q_i_has_no_gradient_to_the_others_actions():
    critic = _critic()
    b = _batch(4)
    act = b["act"].clone().requires_grad_(True)
    q, _ = critic(b["obs_muav"], b["obs_cuav"], act, b["obs_alive"], detach_others=True)
    (grad,) = torch.autograd.grad(q[:, 0].sum(), act)
    assert grad[:, 0].abs().sum() > 0
    assert torch.all(grad[:, 1:] == 0)
    # otherwise UAV 0's Q does depend on the others' actions (through the attention)
    q, _ = critic(b["obs_muav"], b["obs_cuav"], act, b["obs_alive"])
    (grad,) = torch.autograd.grad(q[:, 0].sum(), act)
    assert grad[:, 1:].abs().sum() > 0


def test_one_update_changes_actors_critic_and_temperature_not_the_target():
    torch.manual_seed(4)
    agent = Maac("maac", SIZES, 2, 1, SMALL)
    before = {k: v.clone() for k, v in agent.state_dict().items()}
    logs = agent.update(_batch(32), torch.rand(32))
    after = agent.state_dict()
    changed = {k for k in before if not torch.equal(before[k], after[k])}
    assert any(k.startswith("actors.0.") for k in changed) and any(k.startswith("actors.1.") for k in changed)
    assert any(k.startswith("critics.0.") for k in changed)
    assert {"log_alpha.0", "log_alpha.1"} <= changed
    assert not any(k.startswith("target_critics.") for k in changed)
    for name in ("muav", "cuav"):
        assert logs[f"{name}_td_abs"].shape == (32,) and torch.all(logs[f"{name}_td_abs"] >= 0)
        for key in ("critic_loss", "actor_loss", "q_mean", "alpha", "entropy"):
            assert math.isfinite(logs[f"{name}_{key}"])
    # an update on a batch with a lost UAV stays finite
    batch = _batch(16, seed=5)
    batch["obs_alive"][:, 2] = False
    assert math.isfinite(agent.update(batch, torch.ones(16))["cuav_critic_loss"])


def test_fixed_temperature_stays_fixed():
    agent = Maac("maac", SIZES, 2, 1, MaacSettings(hidden_actor=8, hidden_critic=8, auto_alpha=False, init_alpha=0.2))
    agent.update(_batch(8), torch.ones(8))
    assert torch.allclose(agent.alpha(), torch.full((3,), 0.2))


def test_soft_update_arithmetic():
    agent = Maac("maac", SIZES, 2, 1, SMALL)
    with torch.no_grad():
        for p in agent.critics.parameters():
            p.fill_(1.0)
        for p in agent.target_critics.parameters():
            p.fill_(0.0)
    agent.soft_update(tau=0.25)
    agent.soft_update(tau=0.25)
    # 0 -> 0.25 -> 0.25 + 0.25 * (1 - 0.25) = 0.4375
    for p in agent.target_critics.parameters():
        assert torch.allclose(p, torch.full_like(p, 0.4375))


def test_checkpoint_state_round_trip_includes_temperatures_and_optimizers():
    torch.manual_seed(6)
    a = Maac("maac", SIZES, 2, 1, SMALL)
    a.update(_batch(8), torch.ones(8))
    b = Maac("maac", SIZES, 2, 1, SMALL)
    b.load_state_dict(a.state_dict())
    for o_b, o_a in zip(b.actor_opt + b.critic_opt, a.actor_opt + a.critic_opt, strict=True):
        o_b.load_state_dict(o_a.state_dict())
    bundle = _bundle(4)
    assert torch.equal(a.act(bundle), b.act(bundle)) and torch.equal(a.alpha(), b.alpha())


def test_team_without_cuavs():
    agent = Maac("maac", SIZES, 2, 0, SMALL)
    assert agent.roles == [0]
    logs = agent.update(_batch(8, m=2, c=0), torch.ones(8))
    assert "cuav_td_abs" not in logs and logs["muav_td_abs"].shape == (8,)


def test_make_learner_names_every_algorithm():
    assert ALGOS == ("hgam", "maddpg", "maac")
    for algo in ALGOS:
        agent = make_learner(algo, SIZES, 2, 1)
        assert isinstance(agent, Maac if algo == "maac" else MultiAgentDdpg)
        assert explores_by_sampling(agent) == (algo == "maac")
    with pytest.raises(ValueError, match="unknown algorithm"):
        make_learner("qmix", SIZES, 2, 1)
