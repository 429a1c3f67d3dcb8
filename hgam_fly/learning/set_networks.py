"""Team-size-agnostic networks: actors over a masked set of neighbour nodes, one graph critic.

Shapes: ``B`` batch, ``S`` node slots (any number; absent ones masked), ``Dn`` node features
(:data:`hgam_fly.world.observation.NODE_FEATURES`), ``M``/``C`` MUAV/CUAV slots of a world
(absent UAVs are not ``alive``), ``U = M + C``, ``H`` hidden width. Role 0 is MUAV, 1 is CUAV.

- :class:`SetActor` (one per role, shared by every UAV of that role): the UAV's own observation
  and every other UAV it knows of, each a node typed by role (from the node's ``is_muav`` /
  ``is_cuav`` features). ``neighbours`` picks how the set enters:

  - ``attention`` (HGAM, paper §4.2): the UAV's node queries itself and every present neighbour,
    ``g = sum_v alpha_v W h_v`` with ``alpha = softmax_v LeakyReLU(a_dst . W h_self + a_src . W h_v)``;
  - ``mean``: the mean of ``W h_v`` over the present neighbours (0 without any);
  - ``flat``: MADDPG's MLP over the node slots concatenated, so it needs exactly ``slots`` of them;
  - ``none``: no neighbour input.

  The set is reduced by softmax or mean over its present slots, so the outputs do not depend on
  how many padded slots follow, nor on the order of the nodes (``flat`` excepted).
- :class:`GraphCritic` (one for the whole team): every UAV slot is a node with features
  ``concat(o_u, a_u)`` through an encoder of its type; every node attends to itself and to every
  alive node; a head per type gives ``Q_u`` for every UAV (B, U). Swapping two UAVs of the same
  type swaps their Q values and changes nothing else. :meth:`GraphCritic.q_own_action` evaluates
  each UAV's Q with its own action replaced and the others' as given, in one pass (MADDPG's
  policy gradient for all UAVs at once).

Written for TorchScript: plain tensors, no Python containers in ``forward``.
"""

from __future__ import annotations

import torch
from torch import nn

from hgam_fly.learning.networks import mlp

ACTOR_NEIGHBOURS = ("attention", "mean", "flat", "none")
NODE_IS_MUAV = 8      # index of ``is_muav`` in NODE_FEATURES (checked in the tests)
NODE_IS_CUAV = 9


class SetActor(nn.Module):
    """forward(obs (B, D), nodes (B, S, Dn), mask (B, S) bool) -> headings (B, 2) in [-1, 1]."""

    def __init__(self, obs_dim: int, node_dim: int, role: int, hidden: int = 64,
                 neighbours: str = "attention", slots: int = 0):
        super().__init__()
        if neighbours not in ACTOR_NEIGHBOURS:
            raise ValueError(f"unknown neighbour encoder {neighbours!r}; expected one of {ACTOR_NEIGHBOURS}")
        if neighbours == "flat" and slots < 1:
            raise ValueError("the flat neighbour encoder needs the number of node slots")
        self.role = role
        self.type_at = NODE_IS_MUAV          # the node's role one-hot: features type_at, type_at + 1
        self.kind = ACTOR_NEIGHBOURS.index(neighbours)
        self.slots = slots
        self.self_enc = mlp([obs_dim, hidden, hidden])
        self.node_enc = mlp([node_dim, hidden, hidden])
        self.type_emb = nn.Parameter(torch.zeros(2, hidden))
        self.w = nn.Linear(hidden, hidden, bias=False)
        self.a_src = nn.Parameter(torch.randn(hidden) / hidden**0.5)
        self.a_dst = nn.Parameter(torch.randn(hidden) / hidden**0.5)
        self.flat = mlp([slots * node_dim, hidden]) if neighbours == "flat" else nn.Identity()
        self.head = mlp([2 * hidden, hidden, 2], nn.Tanh())

    def forward(self, obs: torch.Tensor, nodes: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        h_self = self.self_enc(obs) + self.type_emb[self.role]                      # (B, H)
        if self.kind == 3:                                                           # none
            g = torch.zeros_like(h_self)
        elif self.kind == 2:                                                         # flat
            g = self.flat((nodes * mask.unsqueeze(-1).to(nodes.dtype)).flatten(1))
        else:
            types = nodes[:, :, self.type_at : self.type_at + 2]                     # (B, S, 2) one-hot
            h_v = self.node_enc(nodes) + types @ self.type_emb                       # (B, S, H)
            wh_v = self.w(h_v)
            maskf = mask.to(h_v.dtype).unsqueeze(-1)
            if self.kind == 1:                                                       # mean
                g = (wh_v * maskf).sum(1) / maskf.sum(1).clamp_min(1.0)
            else:                                                                    # attention
                wh_s = self.w(h_self)
                dst = (wh_s * self.a_dst).sum(-1, keepdim=True)                      # (B, 1)
                e_self = nn.functional.leaky_relu(dst + (wh_s * self.a_src).sum(-1, keepdim=True), 0.2)
                e_v = nn.functional.leaky_relu(dst + (wh_v * self.a_src).sum(-1), 0.2)  # (B, S)
                e = torch.cat([e_self, e_v.masked_fill(~mask, float("-inf"))], dim=1)
                alpha = torch.softmax(e, dim=1)                                      # (B, 1 + S)
                g = alpha[:, :1] * wh_s + (alpha[:, 1:].unsqueeze(-1) * wh_v).sum(1)
        return self.head(torch.cat([h_self, g], dim=-1))


class GraphCritic(nn.Module):
    """forward(obs_m (B, M, Dm), obs_c (B, C, Dc), act (B, U, 2), alive (B, U)) -> Q (B, U)."""

    def __init__(self, muav_dim: int, cuav_dim: int, n_muav: int, n_cuav: int, hidden: int = 128):
        super().__init__()
        self.n_muav = n_muav
        self.n_cuav = n_cuav
        self.muav_enc = mlp([muav_dim + 2, hidden, hidden])
        self.cuav_enc = mlp([max(cuav_dim, 1) + 2, hidden, hidden])
        self.type_emb = nn.Parameter(torch.zeros(2, hidden))
        self.w = nn.Linear(hidden, hidden, bias=False)
        self.a_src = nn.Parameter(torch.randn(hidden) / hidden**0.5)
        self.a_dst = nn.Parameter(torch.randn(hidden) / hidden**0.5)
        self.muav_head = mlp([2 * hidden, hidden, 1])
        self.cuav_head = mlp([2 * hidden, hidden, 1])

    def embed(self, obs_m: torch.Tensor, obs_c: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        """Node embeddings (B, U, H) of every UAV slot from its observation and action."""
        m = self.n_muav
        h = self.muav_enc(torch.cat([obs_m, act[:, :m]], dim=-1)) + self.type_emb[0]
        if self.n_cuav > 0:
            h_c = self.cuav_enc(torch.cat([obs_c, act[:, m:]], dim=-1)) + self.type_emb[1]
            h = torch.cat([h, h_c], dim=1)
        return h

    def _heads(self, h: torch.Tensor, g: torch.Tensor) -> torch.Tensor:
        # one contiguous input per type: a Linear on a slice of (B, U, 2H) runs as a batched
        # product with its weight expanded B times when no gradient is taken (the target's pass)
        m = self.n_muav
        q = self.muav_head(torch.cat([h[:, :m], g[:, :m]], dim=-1)).squeeze(-1)
        if self.n_cuav > 0:
            q = torch.cat([q, self.cuav_head(torch.cat([h[:, m:], g[:, m:]], dim=-1)).squeeze(-1)], dim=1)
        return q

    def _adjacency(self, alive: torch.Tensor) -> torch.Tensor:
        u = alive.shape[1]
        eye = torch.eye(u, dtype=torch.bool, device=alive.device).unsqueeze(0)
        return alive.unsqueeze(1) | eye                                              # (B, U, U)

    def forward(self, obs_m: torch.Tensor, obs_c: torch.Tensor, act: torch.Tensor, alive: torch.Tensor) -> torch.Tensor:
        return self.q_of(self.embed(obs_m, obs_c, act), alive)

    def q_of(self, h: torch.Tensor, alive: torch.Tensor) -> torch.Tensor:
        """Q (B, U) from the node embeddings (B, U, H) of :meth:`embed`."""
        wh = self.w(h)                                                               # (B, U, H)
        e = nn.functional.leaky_relu((wh * self.a_dst).sum(-1).unsqueeze(-1)
                                     + (wh * self.a_src).sum(-1).unsqueeze(-2), 0.2)  # (B, U, U)
        alpha = torch.softmax(e.masked_fill(~self._adjacency(alive), float("-inf")), dim=-1)
        return self._heads(h, (alpha.unsqueeze(-1) * wh.unsqueeze(1)).sum(2))   # bmm is slow this small

    def q_own_action(self, h_own: torch.Tensor, h_given: torch.Tensor, alive: torch.Tensor) -> torch.Tensor:
        """Q (B, U) of every UAV u with its node embedded from its own new action (``h_own``
        (B, U, H)) and every other node from the given actions (``h_given``, held fixed): the
        value of each UAV changing only its own action, for all UAVs in one pass."""
        u = h_own.shape[1]
        eye = torch.eye(u, dtype=h_own.dtype, device=h_own.device)
        wh_own, wh_given = self.w(h_own), self.w(h_given)
        src_own = (wh_own * self.a_src).sum(-1)                                      # (B, U)
        src_given = (wh_given * self.a_src).sum(-1)
        src = src_given.unsqueeze(1) * (1.0 - eye) + torch.diag_embed(src_own)       # (B, U, U): row u, key v
        e = nn.functional.leaky_relu((wh_own * self.a_dst).sum(-1).unsqueeze(-1) + src, 0.2)
        alpha = torch.softmax(e.masked_fill(~self._adjacency(alive), float("-inf")), dim=-1)
        self_w = torch.diagonal(alpha, dim1=1, dim2=2).unsqueeze(-1)                 # (B, U, 1)
        g = ((alpha * (1.0 - eye)).unsqueeze(-1) * wh_given.unsqueeze(1)).sum(2) + self_w * wh_own
        return self._heads(h_own, g)


__all__ = ["ACTOR_NEIGHBOURS", "GraphCritic", "SetActor"]
