"""MAAC (Iqbal & Sha 2019, "Actor-Attention-Critic for Multi-Agent RL"), adapted to continuous actions.

Shapes: ``K`` batch, ``M``/``C`` MUAVs/CUAVs, ``U = M + C``, ``Dm``/``Dc`` observation sizes,
``H`` hidden width, ``NH`` attention heads, ``d = H / NH``. Role index 0 is MUAV, 1 is CUAV.

Actors (one per role, shared by every UAV of that role) are soft actor-critic policies on the UAV's
own observation (no graph): an MLP gives a mean and a log-std per action axis, ``u ~ N(mean, std)``
and ``a = tanh(u)``, with

    log pi(a | o) = sum_axes [ log N(u; mean, std) - log(1 - tanh(u)^2) ],
    log(1 - tanh(u)^2) = 2 (log 2 - u - softplus(-2u))       (the stable form).

``act`` (and an actor's ``forward``, which TorchScript export sees) is the deterministic
``tanh(mean)``; ``explore`` samples.

Critic (one, shared by all UAVs, as in the original; documented choice): per-role encoders
``e_i = g_role(o_i, a_i)`` (UAVs of one role share them, MUAV and CUAV inputs differ), and attention
parameters shared by every UAV, ``NH`` heads as in the paper:

    x_i = concat_h sum_{j != i, j alive} softmax_j( (W_k^h e_j) . (W_q^h e_i) / sqrt(d) ) LeakyReLU(V^h e_j)
    Q_i = f_role(e_i, x_i)

Lost UAVs (``alive`` False) are masked out of every attention (as keys and as queries) and their
TD errors are zero, so they change nobody's Q; a UAV with nobody else alive gets ``x_i = 0``.
Attention is permutation-equivariant: two UAVs of one role swapping places swap their Q values.

Update (one batch for every role, as :class:`hgam_fly.learning.ddpg.MultiAgentDdpg`):

    a' ~ pi(o'),  y_i = R_i^(N) + gamma^h (Q'_i(o', a') - alpha_role log pi(a'_i | o'_i))
    L_Q  = sum_roles mean_{i in role} w (y_i - Q_i(o, a))^2 + reg * mean(attention logits^2)
    L_pi = mean_{i in role} alpha_role log pi(a~_i | o_i) - Q_i(o, a~_i, a~_-i detached),   a~ ~ pi(o)
    L_alpha = -mean log alpha_role (log pi(a~_i | o_i) + target_entropy)        (SAC v2 tuning)

with ``R^(N)`` and ``gamma^h`` (0 after a termination) from the shared N-step replay (the entropy
bonus of the N - 1 intermediate steps is left out, as N-step SAC implementations usually do),
``w`` its importance weights, new priorities ``|y - Q|`` averaged over the role's alive UAVs. As in
SAC and unlike the original MAAC code there are no target actors; the target critic follows
``theta' <- tau theta + (1 - tau) theta'``. The other UAVs' actions in the actor loss are fresh
policy samples, as in MAAC, detached so each actor is pushed only by its own UAVs' Q.

Other departures from the original code, and why: no input BatchNorm (our observations are
normalised by construction, and batch statistics would make acting depend on the batch and the
mode); no 1/U scaling of the shared attention's gradients (Adam is invariant to it; the critic's
clip norm keeps MAAC's 10 x U); a single critic, not twin critics, as in MAAC. Deterministic
evaluation hovers where ``|tanh(mean)|`` falls below the profile's ``hover_below_norm`` while
samples would fly, so a high-entropy policy can look worse evaluated than it trained; evaluate
with ``explore`` too before calling MAAC beaten.

Batches are dicts of tensors: ``obs_*``/``next_*`` bundles (muav (K, M, Dm), cuav (K, C, Dc),
graph (K, U, 2, Dn), graph_mask (K, U, 2), alive (K, U)), act (K, U, 2), ret (K, U), disc (K, U).
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import torch
from torch import nn

from hgam_fly.learning.ddpg import _bc_loss, clone_actors, role_bc_weight
from hgam_fly.learning.networks import mlp

_ROLE_NAMES = ("muav", "cuav")
ACTION_DIM = 2
LOG_STD_MIN, LOG_STD_MAX = -5.0, 2.0
_MASKED_LOGIT = -1e9   # finite, so a row with nothing to attend to gives zeros, never NaN


@dataclass
class MaacSettings:
    """MAAC's own hyperparameters (the discount and the N-step horizon come with the batch)."""

    lr_actor: float = 3e-4        # SAC's default; MAAC's 1e-3 went with batches of 1024
    lr_critic: float = 1e-3       # MAAC's q_lr
    lr_alpha: float = 3e-4        # SAC v2 temperature step size
    tau: float = 0.01             # target critic soft update, every learner update
    hidden_actor: int = 128       # MAAC's pol_hidden_dim
    hidden_critic: int = 128      # MAAC's critic_hidden_dim
    heads: int = 4                # MAAC's attend_heads
    init_alpha: float = 0.01      # MAAC's 1 / reward_scale (reward_scale 100)
    auto_alpha: bool = True       # tune alpha towards target_entropy; False keeps init_alpha
    target_entropy: float = -float(ACTION_DIM)  # SAC's -|A|
    attention_reg: float = 1e-3   # MAAC's penalty on squared attention logits
    grad_clip_actor: float = 10.0
    grad_clip_critic: float = 10.0  # MAAC clips at 10 x agents; multiplied by U below


class GaussianActor(nn.Module):
    """Tanh-squashed Gaussian policy of one role on the UAV's own observation.

    forward(obs (B, D), nbr, mask) -> deterministic action tanh(mean) (B, 2) (the graph inputs are
    ignored; the signature matches the other actors so export and evaluation treat all alike).
    sample(obs (B, D)) -> (action (B, 2) in (-1, 1), log_prob (B,)), reparameterized.
    """

    def __init__(self, obs_dim: int, hidden: int = 128):
        super().__init__()
        self.trunk = mlp([obs_dim, hidden, hidden])
        self.trunk.append(nn.LeakyReLU(0.01))
        self.mean = nn.Linear(hidden, ACTION_DIM)
        self.log_std = nn.Linear(hidden, ACTION_DIM)

    def dist_params(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        h = self.trunk(obs)
        # a smooth squash into [LOG_STD_MIN, LOG_STD_MAX] (as CleanRL's SAC) instead of a hard clamp
        log_std = LOG_STD_MIN + 0.5 * (LOG_STD_MAX - LOG_STD_MIN) * (torch.tanh(self.log_std(h)) + 1.0)
        return self.mean(h), log_std

    def forward(self, obs: torch.Tensor, nbr: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        # the mean alone (not dist_params), so TorchScript never compiles the std's constants
        return torch.tanh(self.mean(self.trunk(obs)))

    def sample(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        mean, log_std = self.dist_params(obs)
        u = mean + log_std.exp() * torch.randn_like(mean)
        return torch.tanh(u), squashed_log_prob(u, mean, log_std)


def squashed_log_prob(u: torch.Tensor, mean: torch.Tensor, log_std: torch.Tensor) -> torch.Tensor:
    """log density (..., ) of ``a = tanh(u)`` for ``u ~ N(mean, exp(log_std)^2)`` per axis, summed
    over the last axis."""
    gauss = -0.5 * ((u - mean) / log_std.exp()).pow(2) - log_std - 0.5 * math.log(2 * math.pi)
    log_det = 2.0 * (math.log(2.0) - u - nn.functional.softplus(-2.0 * u))   # log(1 - tanh(u)^2)
    return (gauss - log_det).sum(-1)


class AttentionCritic(nn.Module):
    """MAAC's attention critic for the whole team, with per-role encoders and heads.

    forward(obs_m (B, M, Dm), obs_c (B, C, Dc), act (B, U, 2), alive (B, U), detach_others=False)
    -> (Q (B, U), mean squared attention logit ()). With ``detach_others`` the keys and values (what
    UAV i sees of the others) are cut from the graph and only the query and head (UAV i's own part)
    carry gradients: the actor loss uses it so Q_i's gradient reaches a_i and no other UAV's action.
    """

    def __init__(self, muav_dim: int, cuav_dim: int, n_muav: int, n_cuav: int, hidden: int = 128, heads: int = 4):
        super().__init__()
        if hidden % heads:
            raise ValueError(f"the critic width {hidden} must be a multiple of the head count {heads}.")
        self.n_muav, self.n_cuav = n_muav, n_cuav
        self.heads, self.head_dim = heads, hidden // heads
        n_roles = 2 if n_cuav > 0 else 1
        dims = [muav_dim, cuav_dim][:n_roles]
        # MAAC's critic encoder is one Linear + LeakyReLU, its head Linear, LeakyReLU, Linear
        self.encoders = nn.ModuleList([nn.Sequential(nn.Linear(d + ACTION_DIM, hidden), nn.LeakyReLU(0.01))
                                       for d in dims])
        self.q_heads = nn.ModuleList([mlp([2 * hidden, hidden, 1]) for _ in dims])
        self.key = nn.Linear(hidden, hidden, bias=False)
        self.query = nn.Linear(hidden, hidden, bias=False)
        self.value = nn.Sequential(nn.Linear(hidden, hidden), nn.LeakyReLU(0.01))

    def encode(self, obs_m: torch.Tensor, obs_c: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        m = self.n_muav
        e = self.encoders[0](torch.cat([obs_m, act[:, :m]], dim=-1))
        if self.n_cuav > 0:
            e = torch.cat([e, self.encoders[1](torch.cat([obs_c, act[:, m:]], dim=-1))], dim=1)
        return e                                                                    # (B, U, H)

    def forward(self, obs_m: torch.Tensor, obs_c: torch.Tensor, act: torch.Tensor, alive: torch.Tensor,
                detach_others: bool = False) -> tuple[torch.Tensor, torch.Tensor]:
        e = self.encode(obs_m, obs_c, act)
        e_kv = e.detach() if detach_others else e
        b, u, _ = e.shape
        nh, d = self.heads, self.head_dim
        q = self.query(e).view(b, u, nh, d).transpose(1, 2)                        # (B, NH, U, d)
        k = self.key(e_kv).view(b, u, nh, d).transpose(1, 2)
        v = self.value(e_kv).view(b, u, nh, d).transpose(1, 2)
        logits = q @ k.transpose(-1, -2) / math.sqrt(d)                             # (B, NH, Ui, Uj)
        others = ~torch.eye(u, dtype=torch.bool, device=e.device)
        pairs = alive.unsqueeze(-1) & alive.unsqueeze(1) & others                    # (B, Ui, Uj)
        mask = pairs.unsqueeze(1)                                                    # (B, 1, Ui, Uj)
        weights = torch.softmax(logits.masked_fill(~mask, _MASKED_LOGIT), dim=-1) * mask
        x = (weights @ v).transpose(1, 2).reshape(b, u, nh * d)                     # (B, U, H)
        n_valid = (mask.sum() * nh).clamp_min(1)
        reg = (logits.pow(2) * mask).sum() / n_valid
        h = torch.cat([e, x], dim=-1)
        m = self.n_muav
        qv = self.q_heads[0](h[:, :m]).squeeze(-1)
        if self.n_cuav > 0:
            qv = torch.cat([qv, self.q_heads[1](h[:, m:]).squeeze(-1)], dim=1)
        return qv, reg


class Maac(nn.Module):
    """MAAC's actors, critic, target critic, temperatures and optimizers for one team.

    Same interface as :class:`hgam_fly.learning.ddpg.MultiAgentDdpg`: ``act``, ``update``,
    ``soft_update``, the lists ``actors``, ``critics``, ``target_critics``, ``actor_opt``,
    ``critic_opt`` (one critic, so the critic lists hold one entry), plus ``explore``. Each role's
    actor optimizer also steps its temperature (a second parameter group), so checkpointing the
    optimizers' state dicts saves the temperature's Adam state too.
    """

    def __init__(self, algo: str, sizes: dict[str, int], n_muav: int, n_cuav: int,
                 settings: MaacSettings | None = None):
        super().__init__()
        if algo != "maac":
            raise ValueError(f"Maac builds the 'maac' learner, not {algo!r}; use make_learner for the others.")
        s = settings if settings is not None else MaacSettings()
        self.algo = algo
        self.s = s
        self.n_muav, self.n_cuav = n_muav, n_cuav
        roles = [0, 1] if n_cuav > 0 else [0]
        dims = [sizes["muav"], sizes["cuav"]]
        self.actors = nn.ModuleList([GaussianActor(dims[r], s.hidden_actor) for r in roles])
        self.critics = nn.ModuleList([AttentionCritic(sizes["muav"], sizes["cuav"], n_muav, n_cuav,
                                                      s.hidden_critic, s.heads)])
        self.target_critics = copy.deepcopy(self.critics).requires_grad_(False)
        self.log_alpha = nn.ParameterList([
            nn.Parameter(torch.tensor(math.log(s.init_alpha)), requires_grad=s.auto_alpha) for _ in roles])
        self.actor_opt = []
        for r in roles:
            groups = [{"params": list(self.actors[r].parameters()), "lr": s.lr_actor}]
            if s.auto_alpha:
                groups.append({"params": [self.log_alpha[r]], "lr": s.lr_alpha})
            self.actor_opt.append(torch.optim.Adam(groups, foreach=True))
        self.critic_opt = [torch.optim.Adam(self.critics[0].parameters(), lr=s.lr_critic, foreach=True)]

    @property
    def roles(self) -> list[int]:
        return list(range(len(self.actors)))

    def role_slice(self, role: int) -> slice:
        return slice(0, self.n_muav) if role == 0 else slice(self.n_muav, self.n_muav + self.n_cuav)

    def alpha(self) -> torch.Tensor:
        """Temperature per UAV (U,), from its role's."""
        parts = [self.log_alpha[r].exp().expand(self.role_slice(r).stop - self.role_slice(r).start) for r in self.roles]
        return torch.cat(parts)

    def act(self, bundle: dict[str, torch.Tensor], target: bool = False) -> torch.Tensor:
        """Deterministic actions tanh(mean) (K, U, 2) for evaluation. ``target`` is accepted for the
        shared interface and ignored: MAAC here has no target actors."""
        out = []
        for role in self.roles:
            obs = bundle["muav"] if role == 0 else bundle["cuav"]
            k, n, d = obs.shape
            mean, _ = self.actors[role].dist_params(obs.reshape(k * n, d))
            out.append(torch.tanh(mean).reshape(k, n, ACTION_DIM))
        return torch.cat(out, dim=1)

    def sample(self, bundle: dict[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
        """Policy samples (K, U, 2) and their log-probabilities (K, U), with gradients."""
        acts, logps = [], []
        for role in self.roles:
            obs = bundle["muav"] if role == 0 else bundle["cuav"]
            k, n, d = obs.shape
            a, logp = self.actors[role].sample(obs.reshape(k * n, d))
            acts.append(a.reshape(k, n, ACTION_DIM))
            logps.append(logp.reshape(k, n))
        return torch.cat(acts, dim=1), torch.cat(logps, dim=1)

    @torch.no_grad()
    def explore(self, bundle: dict[str, torch.Tensor]) -> torch.Tensor:
        """Exploratory actions (K, U, 2) sampled from the policies (use instead of added noise)."""
        return self.sample(bundle)[0]

    def update(self, batch: dict[str, torch.Tensor], weights: torch.Tensor,
               bc_weight: float | tuple[float, ...] = 0.0, train_actor: bool = True,
               train_critic: bool = True) -> dict[str, float | torch.Tensor]:
        """One critic step and one actor (and temperature) step for every role on one batch.
        Returns losses, Q means, temperatures, entropies and, per role, |TD| per sample (K,).

        ``bc_weight`` (one weight, or one per role) adds the same imitation term as the DDPG learners
        (:meth:`hgam_fly.learning.ddpg.MultiAgentDdpg.update`) on the deterministic action
        ``tanh(mean)``; ``train_actor`` / ``train_critic`` skip a half (warm-up phases)."""
        obs = {k[4:]: v for k, v in batch.items() if k.startswith("obs_")}
        nxt = {k[5:]: v for k, v in batch.items() if k.startswith("next_")}
        critic, target = self.critics[0], self.target_critics[0]
        alpha = self.alpha().detach()                                               # (U,)
        with torch.no_grad():
            a_next, logp_next = self.sample(nxt)
            q_next, _ = target(nxt["muav"], nxt["cuav"], a_next, nxt["alive"])
            y = batch["ret"] + batch["disc"] * (q_next - alpha * logp_next)   # (K, U)
        q, reg = critic(obs["muav"], obs["cuav"], batch["act"], obs["alive"])
        alive = obs["alive"].float()
        td = (y - q) * alive
        logs: dict[str, float | torch.Tensor] = {}
        critic_loss = self.s.attention_reg * reg
        for role in self.roles:
            sl = self.role_slice(role)
            alive_r = alive[:, sl]
            denom = alive_r.sum().clamp_min(1.0)
            loss = (weights.unsqueeze(-1) * td[:, sl].pow(2)).sum() / denom
            critic_loss = critic_loss + loss
            name = _ROLE_NAMES[role]
            logs[f"{name}_critic_loss"] = float(loss.detach())
            logs[f"{name}_q_mean"] = float((q[:, sl].detach() * alive_r).sum() / denom)
            logs[f"{name}_td_abs"] = td[:, sl].detach().abs().sum(-1) / alive_r.sum(-1).clamp_min(1.0)
        if train_critic:
            self.critic_opt[0].zero_grad(set_to_none=True)
            critic_loss.backward()
            n_uav = self.n_muav + self.n_cuav
            nn.utils.clip_grad_norm_(critic.parameters(), self.s.grad_clip_critic * n_uav)
            self.critic_opt[0].step()
        logs["attention_logit_sq"] = float(reg.detach())
        if not train_actor:
            return logs
        demo = batch.get("demo")
        use_bc = max(role_bc_weight(bc_weight, r) for r in self.roles) > 0.0 and demo is not None \
            and bool(demo.any())
        mean_act = self.act(obs) if use_bc else None

        a_pi, logp = self.sample(obs)
        critic.requires_grad_(False)       # the actor loss needs dQ/da, not the critic's own gradients
        q_pi, _ = critic(obs["muav"], obs["cuav"], a_pi, obs["alive"], detach_others=True)
        critic.requires_grad_(True)
        total = torch.zeros(())
        for role in self.roles:
            sl = self.role_slice(role)
            alive_r = alive[:, sl]
            denom = alive_r.sum().clamp_min(1.0)
            logp_r = logp[:, sl]
            loss = ((alpha[sl] * logp_r - q_pi[:, sl]) * alive_r).sum() / denom
            total = total + loss
            name = _ROLE_NAMES[role]
            logs[f"{name}_actor_loss"] = float(loss.detach())
            logs[f"{name}_alpha"] = float(alpha[sl][0])
            logs[f"{name}_entropy"] = float(-(logp_r.detach() * alive_r).sum() / denom)
            w_bc = role_bc_weight(bc_weight, role)
            if use_bc and w_bc > 0.0:
                bc = _bc_loss(mean_act[:, sl], batch["label"][:, sl], alive_r, demo)
                scale = (q_pi[:, sl].detach().abs() * alive_r).sum() / denom
                total = total + w_bc * scale.clamp_min(1.0) * bc
                logs[f"{name}_bc_loss"] = float(bc.detach())
            if self.s.auto_alpha:
                gap = (logp_r.detach() + self.s.target_entropy) * alive_r
                total = total - self.log_alpha[role] * gap.sum() / denom
        for opt in self.actor_opt:
            opt.zero_grad(set_to_none=True)
        total.backward()
        for role in self.roles:
            nn.utils.clip_grad_norm_(self.actors[role].parameters(), self.s.grad_clip_actor)
            self.actor_opt[role].step()
        return logs

    def clone_step(self, batch: dict[str, torch.Tensor], lr: float | None = None) -> dict[str, float]:
        """One behaviour-cloning step of every actor's deterministic action on the batch's labels
        (as :meth:`hgam_fly.learning.ddpg.MultiAgentDdpg.clone_step`)."""
        return clone_actors(self, batch, lr)

    @torch.no_grad()
    def soft_update(self, tau: float | None = None) -> None:
        """theta' <- tau theta + (1 - tau) theta' for the target critic (there are no target actors)."""
        tau = self.s.tau if tau is None else tau
        for p, tp in zip(self.critics.parameters(), self.target_critics.parameters(), strict=True):
            tp.mul_(1.0 - tau).add_(p, alpha=tau)


__all__ = ["AttentionCritic", "GaussianActor", "Maac", "MaacSettings", "squashed_log_prob"]
