"""Multi-agent DDPG with centralized critics: HGAM (graph attention) and MADDPG (MLPs).

CTDE as in paper §4.3: one actor per role (shared by every UAV of that role) acts on local
observations; one critic per role sees every UAV's observation and action. For each role:

    y   = R^(N) + gamma^h * Q'_role(o', mu'(o'))        (no bootstrap after a termination)
    L_Q = mean_i  w_i * (y - Q_role(o, a))^2            (w: PER importance weights)
    L_mu = -mean  Q_role(o, a with the role's actions replaced by mu_role(o))

(one batch per update for every role, drawn from the PER tree of role ``update % roles``, as
Algorithm 1 draws from tree ``m_{t % U}``), then soft target updates
``theta' <- tau theta + (1 - tau) theta'`` (every update, or every ``target_every_episodes``
episodes as in the paper's Algorithm 1) and new priorities
``|y - Q|`` averaged over the role's UAVs.

Batches are dicts of tensors: ``obs_*``/``next_*`` bundles (muav (K, M, Dm), cuav (K, C, Dc),
graph (K, U, 2, Dn), graph_mask (K, U, 2), alive (K, U)), act (K, U, 2), ret (K, U), disc (K, U).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import torch
from torch import nn

from hgam_fly.learning.networks import HgamActor, HgamCritic, MlpActor, MlpCritic
from hgam_fly.world.observation import N_NBR


@dataclass
class DdpgSettings:
    lr_actor: float = 1e-4
    lr_critic: float = 1e-3
    gamma: float = 0.98
    gamma_cuav: float | None = None     # the CUAVs' own discount (None: gamma), every algo
    tau: float = 0.01
    hidden_actor: int = 64
    hidden_critic: int = 128
    grad_clip: float = 10.0
    action_l2: float = 1e-3      # keeps tanh pre-activations off saturation
    # how an HGAM actor of the set layout reduces its node set: attention (the paper's), mean, none
    set_encoder: str = "attention"


def build_networks(algo: str, sizes: dict[str, int], n_muav: int, n_cuav: int, s: DdpgSettings):
    """Actors and critics for ``algo`` ('hgam' or 'maddpg'): lists indexed by role."""
    dm, dc = sizes["muav"], sizes["cuav"]
    roles = [0, 1] if n_cuav > 0 else [0]
    if algo == "hgam":
        actors = [HgamActor(dm if r == 0 else dc, N_NBR, r, s.hidden_actor) for r in roles]
        critics = [HgamCritic(dm, dc, n_muav, n_cuav, r, s.hidden_critic) for r in roles]
    elif algo == "maddpg":
        actors = [MlpActor(dm if r == 0 else dc, s.hidden_actor) for r in roles]
        critics = [MlpCritic(dm, dc, n_muav, n_cuav, r, s.hidden_critic) for r in roles]
    else:
        raise ValueError(f"unknown algorithm {algo!r}; expected 'hgam' or 'maddpg'")
    return actors, critics


_ROLE_NAMES = ("muav", "cuav")


def role_bc_weight(bc_weight: float | tuple[float, ...], role: int) -> float:
    """The imitation weight of ``role`` (0 MUAV, 1 CUAV): ``bc_weight`` itself, or its entry
    ``role`` when given one weight per role."""
    return float(bc_weight[role]) if isinstance(bc_weight, tuple) else float(bc_weight)


def _bc_loss(pi: torch.Tensor, act: torch.Tensor, alive: torch.Tensor, demo: torch.Tensor) -> torch.Tensor:
    """Mean |pi - a|^2 over the alive UAVs (K, n) of demonstration transitions (K,); ``act`` is
    the demonstrator's (or teacher's) action."""
    m = alive * demo.float().unsqueeze(-1)
    err = (pi - act).pow(2).sum(-1)
    return (err * m).sum() / m.sum().clamp_min(1.0)


def clone_actors(learner, batch: dict[str, torch.Tensor], lr: float | None = None) -> dict[str, float]:
    """One behaviour-cloning step of every actor of ``learner`` (anything with ``act``,
    ``roles``, ``role_slice``, ``actors`` and ``actor_opt``) on the batch's labels, at learning
    rate ``lr`` (the optimizers' own when None)."""
    obs = {k[4:]: v for k, v in batch.items() if k.startswith("obs_")}
    pi_all = learner.act(obs)
    logs = {}
    total = torch.zeros(())
    for role in learner.roles:
        sl = learner.role_slice(role)
        bc = _bc_loss(pi_all[:, sl], batch["label"][:, sl], obs["alive"][:, sl].float(), batch["demo"])
        total = total + bc
        logs[f"{_ROLE_NAMES[role]}_bc_loss"] = float(bc.detach())
    for opt in learner.actor_opt:
        opt.zero_grad(set_to_none=True)
    total.backward()
    for role in learner.roles:
        opt = learner.actor_opt[role]
        saved = [g["lr"] for g in opt.param_groups]
        if lr is not None:
            for g in opt.param_groups:
                g["lr"] = lr
        opt.step()
        for g, value in zip(opt.param_groups, saved, strict=True):
            g["lr"] = value
    return logs


class RoleActors:
    """What the DDPG learners share: ``actors`` / ``target_actors`` (one per role), ``n_muav`` /
    ``n_cuav`` UAV slots, MUAVs first."""

    @property
    def roles(self) -> list[int]:
        return list(range(len(self.actors)))

    def role_slice(self, role: int) -> slice:
        return slice(0, self.n_muav) if role == 0 else slice(self.n_muav, self.n_muav + self.n_cuav)

    def act(self, bundle: dict[str, torch.Tensor], target: bool = False) -> torch.Tensor:
        """Actions (K, U, 2) of every UAV slot from an observation bundle (local graphs (K, U, S, Dn))."""
        actors = self.target_actors if target else self.actors
        out = []
        for role in self.roles:
            obs = bundle["muav"] if role == 0 else bundle["cuav"]
            k, n, d = obs.shape
            sl = self.role_slice(role)
            nodes = bundle["graph"][:, sl]
            s, dn = nodes.shape[2], nodes.shape[3]
            # contiguous: a Linear on a strided (K n, S, Dn) view runs as a batched product
            out.append(actors[role](obs.reshape(k * n, d), nodes.reshape(k * n, s, dn).contiguous(),
                                    bundle["graph_mask"][:, sl].reshape(k * n, s)).reshape(k, n, 2))
        return torch.cat(out, dim=1)


class MultiAgentDdpg(RoleActors, nn.Module):
    """Actors, critics, their targets and optimizers for one team."""

    def __init__(self, algo: str, sizes: dict[str, int], n_muav: int, n_cuav: int, settings: DdpgSettings):
        super().__init__()
        self.algo = algo
        self.s = settings
        self.n_muav, self.n_cuav = n_muav, n_cuav
        actors, critics = build_networks(algo, sizes, n_muav, n_cuav, settings)
        self.actors = nn.ModuleList(actors)
        self.critics = nn.ModuleList(critics)
        self.target_actors = copy.deepcopy(self.actors).requires_grad_(False)
        self.target_critics = copy.deepcopy(self.critics).requires_grad_(False)
        self.actor_opt = [torch.optim.Adam(a.parameters(), lr=settings.lr_actor, foreach=True) for a in self.actors]
        self.critic_opt = [torch.optim.Adam(c.parameters(), lr=settings.lr_critic, foreach=True) for c in self.critics]

    def update(self, batch: dict[str, torch.Tensor], weights: torch.Tensor,
               bc_weight: float | tuple[float, ...] = 0.0, train_actor: bool = True,
               train_critic: bool = True) -> dict[str, float | torch.Tensor]:
        """One critic step and one actor step for every role on one batch (Algorithm 1 samples one
        batch per step for all UAVs). Returns losses and, per role, |TD| per sample (K,).

        ``bc_weight > 0`` adds a behaviour-cloning term on the batch's demonstration transitions
        (``batch["demo"]`` (K,) bool): ``bc_weight * mean|Q| * |mu(o) - label|^2`` (``label``: the
        demonstrator's action, or a queried teacher's at ``o``), scaled by
        the critic's own magnitude as in TD3+BC so the weight means the same at any reward scale;
        a tuple gives each role its own weight (MUAV, CUAV).
        ``train_actor=False`` / ``train_critic=False`` skip that half (warm-up phases)."""
        obs = {k[4:]: v for k, v in batch.items() if k.startswith("obs_")}
        nxt = {k[5:]: v for k, v in batch.items() if k.startswith("next_")}
        with torch.no_grad():
            a_next = self.act(nxt, target=True)
        logs: dict[str, float | torch.Tensor] = {}
        critic_loss = torch.zeros(())
        alive = {}
        for role in self.roles:
            sl = self.role_slice(role)
            alive_r = obs["alive"][:, sl].float()
            alive[role] = alive_r
            with torch.no_grad():
                q_next = self.target_critics[role](nxt["muav"], nxt["cuav"], a_next, nxt["alive"])
                y = batch["ret"][:, sl] + batch["disc"][:, sl] * q_next
            q = self.critics[role](obs["muav"], obs["cuav"], batch["act"], obs["alive"])
            td = (y - q) * alive_r
            denom = alive_r.sum().clamp_min(1.0)
            loss = (weights.unsqueeze(-1) * td.pow(2)).sum() / denom
            critic_loss = critic_loss + loss
            name = _ROLE_NAMES[role]
            logs[f"{name}_critic_loss"] = float(loss.detach())
            logs[f"{name}_q_mean"] = float((q.detach() * alive_r).sum() / denom)
            logs[f"{name}_td_abs"] = td.detach().abs().sum(-1) / alive_r.sum(-1).clamp_min(1.0)
        if train_critic:
            for opt in self.critic_opt:
                opt.zero_grad(set_to_none=True)
            critic_loss.backward()
            for role in self.roles:
                nn.utils.clip_grad_norm_(self.critics[role].parameters(), self.s.grad_clip)
                self.critic_opt[role].step()
        if not train_actor:
            return logs

        pi_all = self.act(obs)
        demo = batch.get("demo")
        actor_loss = torch.zeros(())
        for role in self.roles:
            sl = self.role_slice(role)
            act = batch["act"].clone()
            act[:, sl] = pi_all[:, sl]
            q_pi = self.critics[role](obs["muav"], obs["cuav"], act, obs["alive"])
            denom = alive[role].sum().clamp_min(1.0)
            loss = -(q_pi * alive[role]).sum() / denom + self.s.action_l2 * pi_all[:, sl].pow(2).mean()
            w_bc = role_bc_weight(bc_weight, role)
            if w_bc > 0.0 and demo is not None and bool(demo.any()):
                bc = _bc_loss(pi_all[:, sl], batch["label"][:, sl], alive[role], demo)
                scale = (q_pi.detach().abs() * alive[role]).sum() / denom
                loss = loss + w_bc * scale.clamp_min(1.0) * bc
                logs[f"{_ROLE_NAMES[role]}_bc_loss"] = float(bc.detach())
            actor_loss = actor_loss + loss
            logs[f"{_ROLE_NAMES[role]}_actor_loss"] = float(loss.detach())
        for opt in self.actor_opt:
            opt.zero_grad(set_to_none=True)
        actor_loss.backward()
        for role in self.roles:
            nn.utils.clip_grad_norm_(self.actors[role].parameters(), self.s.grad_clip)
            self.actor_opt[role].step()
        return logs

    def clone_step(self, batch: dict[str, torch.Tensor], lr: float | None = None) -> dict[str, float]:
        """One behaviour-cloning step of every actor on the batch's demonstration actions, at
        learning rate ``lr`` (the actors' own when None)."""
        return clone_actors(self, batch, lr)

    @torch.no_grad()
    def soft_update(self, tau: float | None = None) -> None:
        tau = self.s.tau if tau is None else tau
        for net, tgt in ((self.actors, self.target_actors), (self.critics, self.target_critics)):
            for p, tp in zip(net.parameters(), tgt.parameters(), strict=True):
                tp.mul_(1.0 - tau).add_(p, alpha=tau)
