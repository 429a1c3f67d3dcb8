"""Networks: HGAM's heterogeneous graph attention actor and critic, and the MLPs of MADDPG.

Shapes: ``B`` batch, ``M``/``C`` MUAVs/CUAVs, ``U = M + C``, ``Dm``/``Dc`` observation sizes,
``Dn`` neighbour-feature size, ``H`` hidden width. Role index 0 is MUAV, 1 is CUAV.

HGAM (paper §4.2): each node's raw features go through an encoder of its type (MUAV and CUAV
features differ) plus a learned type embedding; one dense graph attention layer aggregates the
neighbours,

    g_u = sum_v alpha_uv W h_v,   alpha_uv = softmax_v LeakyReLU(a_src . W h_v + a_dst . W h_u),

over the neighbours that exist (masked) *and the node itself*, so a node with no neighbour in
view attends to itself and nothing is ever NaN; an MLP head takes ``[h_u, g_u]``.

- Actor (local graph): nodes are the UAV itself (its observation) and the closest MUAV and the
  closest CUAV in view (their shared states, :data:`hgam_fly.world.observation.NEIGHBOUR_FEATURES`).
  Output ``tanh`` heading in ``[-1, 1]^2``. All UAVs of one role share one actor.
- Critic (global graph): nodes are all UAVs with features ``concat(o_u, a_u)``; every node attends
  to every alive node. One critic per role gives ``Q`` for each UAV of that role. Attention is
  permutation-equivariant, so two UAVs of the same type swapping places swap their Q values and
  change nothing else.

Written for TorchScript: plain tensors, no Python containers in ``forward``.
"""

from __future__ import annotations

import torch
from torch import nn


def mlp(sizes: list[int], out_act: nn.Module | None = None) -> nn.Sequential:
    """Linear layers with LeakyReLU between them (the paper's hidden activation)."""
    layers: list[nn.Module] = []
    for i in range(len(sizes) - 1):
        layers.append(nn.Linear(sizes[i], sizes[i + 1]))
        if i < len(sizes) - 2:
            layers.append(nn.LeakyReLU(0.01))
    if out_act is not None:
        layers.append(out_act)
    return nn.Sequential(*layers)


class GraphAttention(nn.Module):
    """One dense graph attention layer over a few nodes.

    forward(h (B, N, H), adj (B, Q, N) bool, start: int) -> (B, Q, H): the aggregates of the
    query nodes ``start .. start + Q - 1``, with adj[b, q, v] = "query q attends to node v".
    The caller guarantees every query attends to itself.
    """

    def __init__(self, hidden: int):
        super().__init__()
        self.w = nn.Linear(hidden, hidden, bias=False)
        self.a_src = nn.Parameter(torch.randn(hidden) / hidden**0.5)
        self.a_dst = nn.Parameter(torch.randn(hidden) / hidden**0.5)

    def forward(self, h: torch.Tensor, adj: torch.Tensor, start: int) -> torch.Tensor:
        wh = self.w(h)                                                       # (B, N, H)
        src = (wh * self.a_src).sum(-1)                                      # (B, N) neighbour term
        q = adj.shape[1]
        dst = (wh[:, start : start + q] * self.a_dst).sum(-1)                # (B, Q) query term
        e = nn.functional.leaky_relu(dst.unsqueeze(-1) + src.unsqueeze(-2), 0.2)  # (B, Q, N)
        alpha = torch.softmax(e.masked_fill(~adj, float("-inf")), dim=-1)
        return alpha @ wh


class HgamActor(nn.Module):
    """Local-graph actor of one role: (obs (B, D), nbr (B, 2, Dn), mask (B, 2)) -> action (B, 2)."""

    def __init__(self, obs_dim: int, nbr_dim: int, role: int, hidden: int = 64):
        super().__init__()
        self.role = role
        self.self_enc = mlp([obs_dim, hidden, hidden])
        self.muav_enc = mlp([nbr_dim, hidden, hidden])
        self.cuav_enc = mlp([nbr_dim, hidden, hidden])
        self.type_emb = nn.Parameter(torch.zeros(2, hidden))
        self.gat = GraphAttention(hidden)
        self.head = mlp([2 * hidden, hidden, 2], nn.Tanh())

    def forward(self, obs: torch.Tensor, nbr: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        h_self = self.self_enc(obs) + self.type_emb[self.role]
        h_m = self.muav_enc(nbr[:, 0]) + self.type_emb[0]
        h_c = self.cuav_enc(nbr[:, 1]) + self.type_emb[1]
        nodes = torch.stack([h_self, h_m, h_c], dim=1)                         # (B, 3, H)
        me = torch.ones_like(mask[:, :1])
        adj = torch.cat([me, mask], dim=1).unsqueeze(1)                        # (B, 1, 3)
        g = self.gat(nodes, adj, 0).squeeze(1)                                 # only node 0 asks
        return self.head(torch.cat([h_self, g], dim=-1))


class HgamCritic(nn.Module):
    """Global-graph critic of one role.

    forward(obs_m (B, M, Dm), obs_c (B, C, Dc), act (B, U, 2), alive (B, U)) -> Q (B, n_role).
    """

    def __init__(self, muav_dim: int, cuav_dim: int, n_muav: int, n_cuav: int, role: int, hidden: int = 128):
        super().__init__()
        self.n_muav = n_muav
        self.n_cuav = n_cuav
        self.role = role
        self.muav_enc = mlp([muav_dim + 2, hidden, hidden])
        self.cuav_enc = mlp([max(cuav_dim, 1) + 2, hidden, hidden])
        self.type_emb = nn.Parameter(torch.zeros(2, hidden))
        self.gat = GraphAttention(hidden)
        self.head = mlp([2 * hidden, hidden, 1])

    def forward(self, obs_m: torch.Tensor, obs_c: torch.Tensor, act: torch.Tensor, alive: torch.Tensor) -> torch.Tensor:
        m = self.n_muav
        h_m = self.muav_enc(torch.cat([obs_m, act[:, :m]], dim=-1)) + self.type_emb[0]
        if self.n_cuav > 0:
            h_c = self.cuav_enc(torch.cat([obs_c, act[:, m:]], dim=-1)) + self.type_emb[1]
            h = torch.cat([h_m, h_c], dim=1)                                   # (B, U, H)
        else:
            h = h_m
        u = h.shape[1]
        start = 0 if self.role == 0 else m
        n_q = m if self.role == 0 else self.n_cuav
        eye = torch.eye(u, dtype=torch.bool, device=h.device)[start : start + n_q].unsqueeze(0)
        adj = alive.unsqueeze(1).expand(-1, n_q, -1) | eye                    # (B, Q, U)
        g = self.gat(h, adj, start)                                           # (B, Q, H)
        return self.head(torch.cat([h[:, start : start + n_q], g], dim=-1)).squeeze(-1)


class MlpActor(nn.Module):
    """MADDPG's actor: own observation -> tanh heading. (obs (B, D)) -> (B, 2)."""

    def __init__(self, obs_dim: int, hidden: int = 64):
        super().__init__()
        self.net = mlp([obs_dim, hidden, hidden, 2], nn.Tanh())

    def forward(self, obs: torch.Tensor, nbr: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        return self.net(obs)


class MlpCritic(nn.Module):
    """MADDPG's centralized critic of one role: every observation and action, flattened, plus a
    one-hot of which UAV is asked about. Output Q (B, n_role)."""

    def __init__(self, muav_dim: int, cuav_dim: int, n_muav: int, n_cuav: int, role: int, hidden: int = 128):
        super().__init__()
        self.n_muav = n_muav
        self.n_cuav = n_cuav
        self.role = role
        n_role = n_muav if role == 0 else n_cuav
        self.n_role = n_role
        joint = n_muav * (muav_dim + 2) + n_cuav * (cuav_dim + 2)
        self.net = mlp([joint + n_role, hidden, hidden, 1])

    def forward(self, obs_m: torch.Tensor, obs_c: torch.Tensor, act: torch.Tensor, alive: torch.Tensor) -> torch.Tensor:
        b = obs_m.shape[0]
        m = self.n_muav
        joint = torch.cat([torch.cat([obs_m, act[:, :m]], -1).reshape(b, -1),
                           torch.cat([obs_c, act[:, m:]], -1).reshape(b, -1)], dim=-1)
        eye = torch.eye(self.n_role, device=obs_m.device)
        x = torch.cat([joint.unsqueeze(1).expand(-1, self.n_role, -1), eye.unsqueeze(0).expand(b, -1, -1)], -1)
        return self.net(x).squeeze(-1)
