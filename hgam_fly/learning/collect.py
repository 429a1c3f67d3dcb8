"""Acting and collecting, as the learner's own env and a rollout worker both do them.

    action = exploring_action(agent, obs, rng, noise_std)        # (B, U, 2), exploration added
    res, flat = step_and_assemble(collector, obs, action, demo=False, label=None)
    replay.add(flat)                                             # the N-step transitions completed

A collector is anything with ``cfg`` (a :class:`~hgam_fly.learning.config.TrainConfig`), ``env``
(a :class:`~hgam_fly.env.batched.BatchedEnv`), ``shield``, ``teacher`` and ``nstep``: the
:class:`~hgam_fly.learning.train.Trainer`, or a :class:`~hgam_fly.learning.rollouts.RolloutWorker`.
"""

from __future__ import annotations

import numpy as np
import torch

from hgam_fly.learning.algos import explores_by_sampling
from hgam_fly.learning.config import TrainConfig
from hgam_fly.learning.device import module_device, to_device
from hgam_fly.learning.replay import OBS_KEYS, obs_bundle


def shaped_reward(reward: np.ndarray, depleted: np.ndarray, p_depleted: float,
                  p_depleted_cuav: float = 0.0) -> np.ndarray:
    """The reward (B, U) the learner stores: the env's, less ``p_depleted`` for each MUAV that
    ran dry this step (``depleted`` (B, M) bool, MUAVs first) and less ``p_depleted_cuav`` for
    every CUAV of a world where one did; a new array."""
    out = reward.copy()
    m = depleted.shape[1]
    out[:, :m] -= p_depleted * depleted
    out[:, m:] -= p_depleted_cuav * depleted.any(1)[:, None]
    return out


def make_teacher(cfg: TrainConfig, profile):
    """The stateless policy ``cfg.teacher`` names (None without one), for DAgger and the labels."""
    if not cfg.teacher:
        return None
    from hgam_fly.registry import make_policy

    if cfg.teacher_rescue_battery:
        from hgam_fly.baselines.cover import CoverPolicy

        if cfg.teacher != CoverPolicy.name:
            raise ValueError(f"teacher_rescue_battery is a setting of the {CoverPolicy.name} teacher, "
                             f"not of {cfg.teacher!r}; drop it or use --set teacher={CoverPolicy.name}.")
        return CoverPolicy(profile, rescue_battery=cfg.teacher_rescue_battery)
    return make_policy(cfg.teacher, profile)


def exploring_action(agent, obs, rng: np.random.Generator, noise_std: float) -> np.ndarray:
    """The actors' actions (B, U, 2) at ``obs`` with exploration: Gaussian noise of ``noise_std``
    on the deterministic actors (DDPG), or MAAC's own sampling."""
    bundle = to_device(dict(zip(OBS_KEYS, obs_bundle(obs), strict=True)), module_device(agent))
    with torch.no_grad():
        if explores_by_sampling(agent):       # MAAC samples its own stochastic policy
            return agent.explore(bundle).cpu().numpy().astype(np.float64)
        a = agent.act(bundle).cpu().numpy().astype(np.float64)
    a += rng.normal(0.0, noise_std, a.shape)
    return np.clip(a, -1.0, 1.0)


def step_and_assemble(c, obs, action: np.ndarray, demo: bool, label: np.ndarray | None):
    """One batched step of ``c.env`` with ``action`` (behind ``c.shield``), the N-step transitions it
    completed (``c.nstep``), flattened for the replay (None if none); ``c`` is a Trainer or a
    rollout worker (``cfg``, ``env``, ``shield``, ``teacher``, ``nstep``). Returns (StepResult, flat)."""
    before = obs_bundle(obs)
    # The replay keeps the actor's own action; the shield is part of the world it acts on.
    res = c.env.step(action if c.shield is None or (demo and c.teacher is None) else c.shield.team(obs, action))
    after = obs_bundle(res.obs)
    if res.final is not None:
        # Where an episode ended, the transition's next observation is its last one.
        after = tuple(a.copy() for a in after)
        for a, f in zip(after, obs_bundle(res.final), strict=True):
            a[res.final_envs] = f
    lab = None if label is None else label.astype(np.float32)
    reward = res.reward
    if c.cfg.p_depleted or c.cfg.p_depleted_cuav:
        reward = shaped_reward(reward, res.info["depleted"], c.cfg.p_depleted, c.cfg.p_depleted_cuav)
    ready = c.nstep.push(before, action.astype(np.float32), reward, res.terminated, res.truncated, after, label=lab)
    if c.teacher is not None and res.final is not None:
        c.teacher.reset(c.env, res.final_envs)
    return res, (_flatten(ready, demo=demo) if ready else None)


def discounts(cfg: TrainConfig, n_muav: int, n_cuav: int) -> np.ndarray:
    """Each UAV's discount (U,): ``ddpg.gamma``, the CUAVs' ``ddpg.gamma_cuav`` when set."""
    d = cfg.ddpg
    cuav = d.gamma if d.gamma_cuav is None else d.gamma_cuav
    return np.array([d.gamma] * n_muav + [cuav] * n_cuav)


def _flatten(transitions: list[dict], demo: bool = False) -> dict[str, np.ndarray]:
    out: dict[str, list] = {}
    for t in transitions:
        for key, arrs in (("obs", t["obs"]), ("next", t["next_obs"])):
            for name, a in zip(OBS_KEYS, arrs, strict=True):
                out.setdefault(f"{key}_{name}", []).append(a)
        for name in ("act", "label", "ret", "disc"):
            out.setdefault(name, []).append(t[name])
        out.setdefault("demo", []).append(np.full(len(t["disc"]), demo))
    return {k: np.concatenate(v) for k, v in out.items()}


def episode_row(ep, n_muav: int, n_cuav: int) -> dict:
    """One ended episode's row for the progress log: its metrics, length and mean returns by role."""
    # (a family's worlds pad their returns with NaN where the mission's team has no UAV)
    return {**ep.metrics, "length": ep.length, "ret_m": float(np.nanmean(ep.returns[:n_muav])),
            "ret_c": float(np.nanmean(ep.returns[n_muav:])) if n_cuav and np.isfinite(ep.returns[n_muav:]).any()
            else 0.0}
