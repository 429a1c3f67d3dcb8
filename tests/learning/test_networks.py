"""HGAM networks: masks, attention over what exists, permutation properties."""

from __future__ import annotations

import pytest

torch = pytest.importorskip("torch")

from hgam_fly.learning.networks import GraphAttention, HgamActor, HgamCritic  # noqa: E402
from hgam_fly.world.observation import N_NBR  # noqa: E402


def test_actor_with_no_neighbour_in_view_is_finite_and_ignores_absent_features():
    torch.manual_seed(0)
    actor = HgamActor(obs_dim=10, nbr_dim=N_NBR, role=0, hidden=16)
    obs = torch.randn(4, 10)
    mask = torch.zeros(4, 2, dtype=torch.bool)
    a1 = actor(obs, torch.zeros(4, 2, N_NBR), mask)
    # Garbage in the masked neighbour slots must not change the action: attention skips them.
    a2 = actor(obs, 1e6 * torch.randn(4, 2, N_NBR), mask)
    assert torch.isfinite(a1).all()
    assert torch.allclose(a1, a2)
    assert (a1.abs() <= 1).all()


def test_actor_attends_only_to_present_neighbours():
    torch.manual_seed(1)
    actor = HgamActor(obs_dim=6, nbr_dim=N_NBR, role=1, hidden=8)
    obs = torch.randn(3, 6)
    nbr = torch.randn(3, 2, N_NBR)
    only_muav = torch.tensor([[True, False]] * 3)
    changed = nbr.clone()
    changed[:, 1] = torch.randn(3, N_NBR) * 50       # the absent CUAV slot changes
    assert torch.allclose(actor(obs, nbr, only_muav), actor(obs, changed, only_muav))
    changed_present = nbr.clone()
    changed_present[:, 0] += 5.0                     # the present MUAV slot changes
    assert not torch.allclose(actor(obs, nbr, only_muav), actor(obs, changed_present, only_muav))


def test_graph_attention_weights_sum_to_one_over_allowed_nodes():
    torch.manual_seed(2)
    gat = GraphAttention(4)
    h = torch.randn(2, 3, 4)
    adj = torch.tensor([[[True, False, True]], [[True, True, True]]])
    g = gat(h, adj, 0)
    # With only node 0 allowed the aggregate is W h_0 exactly.
    alone = gat(h, torch.tensor([[[True, False, False]]] * 2), 0)
    assert torch.allclose(alone[:, 0], gat.w(h)[:, 0], atol=1e-6)
    assert g.shape == (2, 1, 4) and torch.isfinite(g).all()


@pytest.mark.parametrize("role", [0, 1])
def test_critic_unchanged_when_two_uavs_of_one_type_swap(role):
    torch.manual_seed(3)
    m, c, dm, dc = 3, 2, 7, 5
    critic = HgamCritic(dm, dc, m, c, role, hidden=16)
    obs_m, obs_c = torch.randn(4, m, dm), torch.randn(4, c, dc)
    act = torch.rand(4, m + c, 2) * 2 - 1
    alive = torch.ones(4, m + c, dtype=torch.bool)
    q = critic(obs_m, obs_c, act, alive)
    # swap MUAVs 0 and 2 (their observations and actions)
    pm = torch.tensor([2, 1, 0])
    act_s = act.clone()
    act_s[:, :m] = act[:, pm]
    q_swap = critic(obs_m[:, pm], obs_c, act_s, alive)
    if role == 0:
        assert torch.allclose(q_swap, q[:, pm], atol=1e-5)   # the Q values swap with them
    else:
        assert torch.allclose(q_swap, q, atol=1e-5)          # the CUAVs' Q values do not change


def test_critic_ignores_lost_uavs():
    torch.manual_seed(4)
    critic = HgamCritic(6, 4, 2, 1, 0, hidden=8)
    obs_m, obs_c, act = torch.randn(2, 2, 6), torch.randn(2, 1, 4), torch.randn(2, 3, 2)
    alive = torch.tensor([[True, True, False]] * 2)
    q1 = critic(obs_m, obs_c, act, alive)
    q2 = critic(obs_m, obs_c * 100, act, alive)   # the lost CUAV's stale data changes
    assert torch.allclose(q1, q2)
