"""Set actors and the graph critic: masks respected, order and padding irrelevant, any team."""

from __future__ import annotations

import pytest
import torch

from hgam_fly.learning.ddpg import DdpgSettings
from hgam_fly.learning.graph_ddpg import GraphDdpg
from hgam_fly.learning.set_networks import NODE_IS_CUAV, NODE_IS_MUAV, GraphCritic, SetActor
from hgam_fly.world.observation import N_NODE, NODE_FEATURES

DM, DC = 130, 87


def test_the_type_indices_are_the_node_features_role_one_hot():
    assert NODE_FEATURES[NODE_IS_MUAV] == "is_muav" and NODE_FEATURES[NODE_IS_CUAV] == "is_cuav"


def _nodes(b, s, present, gen):
    nodes = torch.randn(b, s, N_NODE, generator=gen)
    role = torch.randint(0, 2, (b, s), generator=gen)
    nodes[..., NODE_IS_MUAV] = (role == 0).float()
    nodes[..., NODE_IS_CUAV] = (role == 1).float()
    mask = torch.arange(s).expand(b, s) < present
    return nodes * mask.unsqueeze(-1), mask


@pytest.mark.parametrize("kind", ["attention", "mean", "none"])
def test_a_set_actor_ignores_node_order_and_padding(kind):
    gen = torch.Generator().manual_seed(0)
    actor = SetActor(DM, N_NODE, 0, 32, kind).eval()
    obs = torch.randn(6, DM, generator=gen)
    nodes, mask = _nodes(6, 3, 3, gen)
    out = actor(obs, nodes, mask)
    perm = torch.tensor([2, 0, 1])
    assert torch.allclose(actor(obs, nodes[:, perm], mask[:, perm]), out, atol=1e-6)
    padded = torch.cat([nodes, torch.randn(6, 5, N_NODE, generator=gen)], 1)   # junk behind the mask
    assert torch.allclose(actor(obs, padded, torch.cat([mask, torch.zeros(6, 5, dtype=torch.bool)], 1)),
                          out, atol=1e-6)
    assert out.abs().max() <= 1.0


def test_a_masked_node_changes_nothing_and_an_empty_set_is_finite():
    gen = torch.Generator().manual_seed(1)
    actor = SetActor(DM, N_NODE, 1, 32).eval()
    obs = torch.randn(4, DM, generator=gen)
    nodes, _ = _nodes(4, 4, 4, gen)
    none = torch.zeros(4, 4, dtype=torch.bool)
    out = actor(obs, nodes, none)
    assert torch.isfinite(out).all()
    assert torch.allclose(actor(obs, torch.randn(4, 4, N_NODE, generator=gen), none), out)


def test_the_flat_actor_needs_its_slot_count():
    with pytest.raises(ValueError, match="slots"):
        SetActor(DM, N_NODE, 0, 32, "flat")
    with pytest.raises(ValueError, match="unknown neighbour encoder"):
        SetActor(DM, N_NODE, 0, 32, "max")


def _critic_inputs(b, m, c, gen):
    return (torch.randn(b, m, DM, generator=gen), torch.randn(b, c, DC, generator=gen),
            torch.rand(b, m + c, 2, generator=gen) * 2 - 1, torch.rand(b, m + c, generator=gen) < 0.8)


def test_swapping_two_uavs_of_a_type_swaps_their_q_values():
    gen = torch.Generator().manual_seed(2)
    critic = GraphCritic(DM, DC, 3, 2, 32).eval()
    om, oc, act, alive = _critic_inputs(5, 3, 2, gen)
    q = critic(om, oc, act, alive)
    pm, pu = torch.tensor([2, 0, 1]), torch.tensor([2, 0, 1, 4, 3])      # MUAVs rotated, CUAVs swapped
    q_swapped = critic(om[:, pm], oc[:, [1, 0]], act[:, pu], alive[:, pu])
    assert torch.allclose(q_swapped, q[:, pu], atol=1e-5)


def test_q_own_action_is_each_uav_changing_only_its_own_action():
    gen = torch.Generator().manual_seed(3)
    critic = GraphCritic(DM, DC, 2, 1, 32).eval()
    om, oc, act, alive = _critic_inputs(4, 2, 1, gen)
    new = torch.rand(4, 3, 2, generator=gen) * 2 - 1
    q_own = critic.q_own_action(critic.embed(om, oc, new), critic.embed(om, oc, act), alive)
    for u in range(3):
        mixed = act.clone()
        mixed[:, u] = new[:, u]
        assert torch.allclose(q_own[:, u], critic(om, oc, mixed, alive)[:, u], atol=1e-5)
    # with nothing changed it is the plain forward
    h = critic.embed(om, oc, act)
    assert torch.allclose(critic.q_own_action(h, h, alive), critic(om, oc, act, alive), atol=1e-5)


def _batch(b, m, c, s, gen):
    def bundle(prefix):
        nodes, mask = _nodes(b * (m + c), s, s - 1, gen)
        return {f"{prefix}muav": torch.randn(b, m, DM, generator=gen),
                f"{prefix}cuav": torch.randn(b, c, DC, generator=gen),
                f"{prefix}graph": nodes.reshape(b, m + c, s, N_NODE), f"{prefix}graph_mask": mask.reshape(b, m + c, s),
                f"{prefix}alive": torch.ones(b, m + c, dtype=torch.bool)}
    u = m + c
    return {**bundle("obs_"), **bundle("next_"), "act": torch.rand(b, u, 2, generator=gen) * 2 - 1,
            "label": torch.zeros(b, u, 2), "ret": torch.randn(b, u, generator=gen),
            "disc": torch.full((b, u), 0.94), "demo": torch.zeros(b, dtype=torch.bool)}


def test_updates_on_one_batch_fit_its_returns():
    torch.manual_seed(4)
    gen = torch.Generator().manual_seed(4)
    agent = GraphDdpg("hgam", {"muav": DM, "cuav": DC, "node": N_NODE, "slots": 3}, 2, 2,
                      DdpgSettings(hidden_actor=32, hidden_critic=64))
    batch = _batch(64, 2, 2, 3, gen)
    batch["disc"].zero_()                      # y = R: the critic regresses onto fixed targets
    w = torch.ones(64)
    first = agent.update(batch, w)
    for _ in range(150):
        last = agent.update(batch, w)
    for role in ("muav", "cuav"):
        assert last[f"{role}_critic_loss"] < 0.2 * first[f"{role}_critic_loss"]
        assert last[f"{role}_td_abs"].shape == (64,)


def test_one_actor_flies_any_team():
    gen = torch.Generator().manual_seed(5)
    agent = GraphDdpg("hgam", {"muav": DM, "cuav": DC, "node": N_NODE, "slots": 8}, 6, 3, DdpgSettings())
    for m, c in ((1, 1), (2, 1), (3, 1), (4, 2), (6, 3)):
        s = m + c - 1
        nodes, mask = _nodes(m + c, s, s, gen)
        for role, n, d in ((0, m, DM), (1, c, DC)):
            out = agent.actors[role](torch.randn(n, d, generator=gen), nodes[:n], mask[:n])
            assert out.shape == (n, 2) and torch.isfinite(out).all()
