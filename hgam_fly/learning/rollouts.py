"""Rollouts at scale: batched worlds spread over Ray actors that feed one learner.

    hgam-fly train --profile paper-2m1c --rollout-workers 4            # RL phase on 4 rollout actors

With ``rollout_workers`` N > 0 the RL phase collects on N :class:`RolloutWorker` actors instead
of the learner's own env. Each worker holds ``num_envs`` worlds of its own (so the run steps N x
``num_envs`` worlds), a copy of the actors, the shield and the teacher, and its own N-step
assembler; it draws its training episodes from its own block of the run's stream (episode
``(w + 1) * 2^28`` onwards for worker w, beyond the learner's), so no two workers fly the same
episode. :class:`RolloutPool` keeps one collection in flight: while the workers fly
``rollout_steps`` batched steps with the actors of the last round, the learner stores the round
before and makes its updates (``updates_per_step`` per ``num_envs`` env steps, as without
workers), so acting and learning overlap, one round apart (as Ape-X and IMPALA's actors do).

The imitation phase (DAgger, demonstrations) and validation stay in the learner's process.
Whether the workers pay depends on the cores: ``hgam-fly bench rollouts`` measures env steps per
second with 1, 2 and 4 workers against the single-process batched env.
"""

from __future__ import annotations

import time

import numpy as np

WORKER_EPISODE_BLOCK = 2**28      # training episodes per worker block of a run's stream


class RolloutWorker:
    """One rollout actor (run as ``ray.remote(RolloutWorker)``); see the module docstring."""

    def __init__(self, cfg_dict: dict, index: int, first_episode: int = 0):
        import torch

        from hgam_fly.baselines.shield import Shield
        from hgam_fly.env.batched import BatchedEnv
        from hgam_fly.learning.algos import make_learner
        from hgam_fly.learning.collect import discounts, make_teacher
        from hgam_fly.learning.config import config_from_dict
        from hgam_fly.learning.replay import NStepAssembler
        from hgam_fly.profile import load_profile

        torch.set_num_threads(1)
        self.cfg = cfg = config_from_dict(cfg_dict)
        self.index = index
        profile = load_profile(cfg.profile, team=cfg.team, view=cfg.view, layout=cfg.layout)
        self.env = BatchedEnv(profile, num_envs=cfg.num_envs, seed=cfg.seed,
                              first_episode=(index + 1) * WORKER_EPISODE_BLOCK + first_episode)
        self.agent = make_learner(cfg.algo, self.env.obs_sizes, self.env.n_muav, self.env.n_cuav, cfg.ddpg, cfg.maac,
                                  layout=self.env.layout)
        self.shield = Shield.from_profile(profile) if cfg.shield else None
        self.teacher = make_teacher(cfg, profile)
        self.nstep = NStepAssembler(cfg.n_step, discounts(cfg, self.env.n_muav, self.env.n_cuav))
        self.rng = np.random.default_rng([cfg.seed, index + 1])
        self.obs = self.env.reset()
        if self.teacher is not None:
            self.teacher.reset(self.env, np.arange(self.env.num_envs))

    def collect(self, agent_state: dict | None, steps: int, noise_std: float) -> dict:
        """Fly ``steps`` batched steps with the actors of ``agent_state`` (the learner's
        ``state_dict``; None: the ones it holds) and ``noise_std`` exploration; returns the
        transitions completed (flattened for the replay, or None), the episodes ended (their
        rows) and the env steps flown."""
        from hgam_fly.learning.collect import episode_row, exploring_action, step_and_assemble

        t0 = time.perf_counter()
        if agent_state is not None:
            self.agent.load_state_dict(agent_state)
        chunks, rows = [], []
        demo = self.teacher is not None
        for _ in range(steps):
            action = exploring_action(self.agent, self.obs, self.rng, noise_std)
            label = None if self.teacher is None else self.teacher.act(self.env, self.obs)
            res, flat = step_and_assemble(self, self.obs, action, demo, label)
            self.obs = res.obs
            if flat is not None:
                chunks.append(flat)
            rows.extend(episode_row(ep, self.env.n_muav, self.env.n_cuav) for ep in res.episodes)
        merged = {k: np.concatenate([c[k] for c in chunks]) for k in chunks[0]} if chunks else None
        return {"transitions": merged, "episodes": rows, "env_steps": steps * self.cfg.num_envs,
                "wall_s": time.perf_counter() - t0}


class RolloutPool:
    """N rollout actors on Ray feeding one :class:`~hgam_fly.learning.train.Trainer`."""

    def __init__(self, trainer, workers: int, steps: int, address: str = "local"):
        from dataclasses import asdict

        from hgam_fly.learning.seeds import core_share, import_ray, ray_init_args

        self.ray = ray = import_ray()
        self.started_here = not ray.is_initialized()
        if self.started_here:
            ray.init(**ray_init_args(address, threads_per_task=1))
        # the learner's process counts as one more task on a local instance
        actor = ray.remote(RolloutWorker).options(num_cpus=core_share(ray, workers + 1, address))
        cfg = asdict(trainer.cfg)
        # a resumed run starts every worker beyond the episodes it can have flown before
        self.workers = [actor.remote(cfg, w, trainer.episodes) for w in range(workers)]
        self.steps = steps
        self.pending = self._launch(trainer)

    def _launch(self, trainer) -> list:
        state = self.ray.put({k: v.detach().cpu() for k, v in trainer.agent.state_dict().items()})
        return [w.collect.remote(state, self.steps, trainer.noise_std()) for w in self.workers]

    def collect(self, trainer) -> tuple[list[dict], float]:
        """The round in flight into ``trainer``'s replay (its env steps counted), the next one
        launched with the current actors; returns the episodes' rows and the batched-step
        equivalents collected (env steps / ``num_envs``), for the update schedule."""
        results = self.ray.get(self.pending)
        self.pending = self._launch(trainer)
        rows: list[dict] = []
        steps = 0
        for r in results:
            if r["transitions"] is not None:
                trainer.replay.add(r["transitions"])
            rows.extend(r["episodes"])
            steps += r["env_steps"]
        trainer.env_steps += steps
        return rows, steps / trainer.cfg.num_envs

    def close(self) -> None:
        for w in self.workers:
            self.ray.kill(w)
        if self.started_here:
            self.ray.shutdown()


__all__ = ["WORKER_EPISODE_BLOCK", "RolloutPool", "RolloutWorker"]
