"""Multi-agent DDPG over a masked team: set actors per role and one graph critic for all UAVs.

The learner of the team-size-agnostic layout (observation ``layout: set``): every world of a
batch has ``M`` MUAV and ``C`` CUAV slots, absent or lost UAVs are not ``alive`` and count for
nothing. Actors (:class:`~hgam_fly.learning.set_networks.SetActor`, one per role) act on their
own observation and the set of UAVs they know of; one critic
(:class:`~hgam_fly.learning.set_networks.GraphCritic`) values every UAV in one pass. One update,
on one batch of ``K`` transitions for every role (paper Algorithm 1):

    y_u  = R_u + disc_u * Q'_u(o', mu'(o'))                          (disc 0 after a termination)
    L_Q  = sum_role  sum_k w_k sum_{u in role} alive_ku (y_ku - Q_u(o_k, a_k))^2 / sum alive(role)
    L_mu = sum_role -mean_{alive u in role} Q_u(o, a with a_u replaced by mu(o_u))   (+ BC, + L2)

Both gradients are taken at the same critic parameters: the critic's node embeddings of the
stored actions serve the TD loss and, held fixed, the other UAVs' nodes in the policy loss
(:meth:`~hgam_fly.learning.set_networks.GraphCritic.q_own_action`), so each UAV's actor follows
its own Q with the others' actions as stored, as MADDPG's does, in one critic pass instead of one
per role. The policy loss is backpropagated into the actors only (``backward(inputs=...)``).
Targets: Polyak ``theta' <- tau theta + (1 - tau) theta'``; priorities ``|y - Q|`` averaged over
the role's alive UAVs.

Batches as :class:`hgam_fly.learning.ddpg.MultiAgentDdpg`'s, with ``graph`` (K, U, S, Dn) and
``graph_mask`` (K, U, S) the node sets.
"""

from __future__ import annotations

import copy

import torch
from torch import nn

from hgam_fly.learning.ddpg import _ROLE_NAMES, DdpgSettings, RoleActors, _bc_loss, clone_actors, role_bc_weight
from hgam_fly.learning.set_networks import GraphCritic, SetActor


class GraphDdpg(RoleActors, nn.Module):
    """Actors, the critic, their targets and optimizers for a team of up to ``n_muav`` MUAVs and
    ``n_cuav`` CUAVs. ``sizes``: ``muav``/``cuav`` observation sizes, ``node`` node features,
    ``slots`` node slots (only the ``flat`` actor needs it)."""

    def __init__(self, algo: str, sizes: dict[str, int], n_muav: int, n_cuav: int, settings: DdpgSettings,
                 neighbours: str = "attention"):
        super().__init__()
        self.algo = algo
        self.s = settings
        self.n_muav, self.n_cuav = n_muav, n_cuav
        roles = [0, 1] if n_cuav > 0 else [0]
        self.actors = nn.ModuleList([
            SetActor(sizes["muav"] if r == 0 else sizes["cuav"], sizes["node"], r, settings.hidden_actor,
                     neighbours, sizes.get("slots", 0)) for r in roles])
        self.critics = nn.ModuleList([GraphCritic(sizes["muav"], sizes["cuav"], n_muav, n_cuav,
                                                  settings.hidden_critic)])
        self.target_actors = copy.deepcopy(self.actors).requires_grad_(False)
        self.target_critics = copy.deepcopy(self.critics).requires_grad_(False)
        self.actor_opt = [torch.optim.Adam(a.parameters(), lr=settings.lr_actor, fused=True) for a in self.actors]
        self.critic_opt = [torch.optim.Adam(self.critics[0].parameters(), lr=settings.lr_critic, fused=True)]
        # called with a phase's name as each one ends ("target", "critic_forward", "actor_forward",
        # "critic_backward", "actor_backward", "steps"): how `hgam-fly bench learner` splits an update
        self.phase_hook = None

    def _phase(self, name: str) -> None:
        if self.phase_hook is not None:
            self.phase_hook(name)

    def update(self, batch: dict[str, torch.Tensor], weights: torch.Tensor,
               bc_weight: float | tuple[float, ...] = 0.0, train_actor: bool = True,
               train_critic: bool = True) -> dict[str, float | torch.Tensor]:
        """One critic and one actor gradient step for every role on one batch; the arguments and
        the logs as :meth:`hgam_fly.learning.ddpg.MultiAgentDdpg.update`."""
        obs = {k[4:]: v for k, v in batch.items() if k.startswith("obs_")}
        nxt = {k[5:]: v for k, v in batch.items() if k.startswith("next_")}
        critic, target = self.critics[0], self.target_critics[0]
        with torch.no_grad():
            q_next = target(nxt["muav"], nxt["cuav"], self.act(nxt, target=True), nxt["alive"])
            y = batch["ret"] + batch["disc"] * q_next
        self._phase("target")
        alive = obs["alive"].to(y.dtype)
        h_given = critic.embed(obs["muav"], obs["cuav"], batch["act"])
        q = critic.q_of(h_given, obs["alive"])
        td = (y - q) * alive
        logs: dict[str, float | torch.Tensor] = {}
        critic_loss = q.new_zeros(())
        denoms = {}
        for role in self.roles:
            sl = self.role_slice(role)
            a_r = alive[:, sl]
            denoms[role] = denom = a_r.sum().clamp_min(1.0)
            loss = (weights.unsqueeze(-1) * td[:, sl].pow(2)).sum() / denom
            critic_loss = critic_loss + loss
            name = _ROLE_NAMES[role]
            logs[f"{name}_critic_loss"] = float(loss.detach())
            logs[f"{name}_q_mean"] = float((q[:, sl].detach() * a_r).sum() / denom)
            logs[f"{name}_td_abs"] = td[:, sl].detach().abs().sum(-1) / a_r.sum(-1).clamp_min(1.0)

        self._phase("critic_forward")
        actor_loss = None
        if train_actor:
            pi_all = self.act(obs)
            h_own = critic.embed(obs["muav"], obs["cuav"], pi_all)
            q_pi = critic.q_own_action(h_own, h_given.detach(), obs["alive"])
            demo = batch.get("demo")
            actor_loss = q.new_zeros(())
            for role in self.roles:
                sl = self.role_slice(role)
                a_r = alive[:, sl]
                loss = -(q_pi[:, sl] * a_r).sum() / denoms[role] + self.s.action_l2 * pi_all[:, sl].pow(2).mean()
                w_bc = role_bc_weight(bc_weight, role)
                if w_bc > 0.0 and demo is not None and bool(demo.any()):
                    bc = _bc_loss(pi_all[:, sl], batch["label"][:, sl], a_r, demo)
                    scale = (q_pi[:, sl].detach().abs() * a_r).sum() / denoms[role]
                    loss = loss + w_bc * scale.clamp_min(1.0) * bc
                    logs[f"{_ROLE_NAMES[role]}_bc_loss"] = float(bc.detach())
                actor_loss = actor_loss + loss
                logs[f"{_ROLE_NAMES[role]}_actor_loss"] = float(loss.detach())

            self._phase("actor_forward")
        if train_critic:
            self.critic_opt[0].zero_grad(set_to_none=True)
            critic_loss.backward(inputs=list(critic.parameters()))
            self._phase("critic_backward")
        if actor_loss is not None:
            for opt in self.actor_opt:
                opt.zero_grad(set_to_none=True)
            actor_loss.backward(inputs=list(self.actors.parameters()))
            self._phase("actor_backward")
            for role in self.roles:
                nn.utils.clip_grad_norm_(self.actors[role].parameters(), self.s.grad_clip)
                self.actor_opt[role].step()
        if train_critic:
            nn.utils.clip_grad_norm_(critic.parameters(), self.s.grad_clip)
            self.critic_opt[0].step()
        self._phase("steps")
        return logs

    def clone_step(self, batch: dict[str, torch.Tensor], lr: float | None = None) -> dict[str, float]:
        """One behaviour-cloning step of every actor on the batch's labels (``lr``: the actors'
        own when None)."""
        return clone_actors(self, batch, lr)

    @torch.no_grad()
    def soft_update(self, tau: float | None = None) -> None:
        tau = self.s.tau if tau is None else tau
        for net, tgt in ((self.actors, self.target_actors), (self.critics, self.target_critics)):
            torch._foreach_lerp_(list(tgt.parameters()), list(net.parameters()), tau)


__all__ = ["GraphDdpg"]
