"""The training loop: collect with the batched env, learn with N-step prioritized replay.

    run = train(TrainConfig(profile="paper-2m1c", algo="hgam", seed=0, budget=2_000_000, out="runs/x"))

A run folder holds ``config.json``, ``progress.csv`` (one row per finished episode batch and per
log interval, self-explaining columns), TensorBoard events (when ``tensorboard`` is installed),
``checkpoint.pt`` (networks, optimizers, counters, RNG states; written atomically every
``checkpoint_every_s``) and ``replay.npz`` beside it, so ``resume=True`` continues after a kill.
"""

from __future__ import annotations

import csv
import math
import os
import shutil
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np
import torch

from hgam_fly.baselines.shield import Shield
from hgam_fly.env.batched import BatchedEnv
from hgam_fly.errors import TrainingError
from hgam_fly.jsonio import write_json
from hgam_fly.learning.algos import make_learner
from hgam_fly.learning.budget import fit_budget, imitation_limit
from hgam_fly.learning.collect import (
    discounts,
    episode_row,
    exploring_action,
    make_teacher,
    step_and_assemble,
)
from hgam_fly.learning.config import TrainConfig
from hgam_fly.learning.device import resolve_device, to_device
from hgam_fly.learning.replay import OBS_KEYS, NStepAssembler, PrioritizedReplay, obs_bundle
from hgam_fly.profile import load_profile
from hgam_fly.world.layout import VALIDATION_SEED_BASE


def imitation_weight(cfg: TrainConfig, steps: int) -> float | tuple[float, float]:
    """The imitation term's weight ``steps`` env steps after the demonstrations (or DAgger):
    ``bc_weight`` decaying linearly to ``bc_floor`` over ``bc_decay_steps``, then held; with
    ``bc_floor_cuav`` set, one weight per role (MUAV, CUAV), the CUAVs' decaying to theirs."""
    left = max(0.0, 1.0 - steps / max(cfg.bc_decay_steps, 1))
    muav = cfg.bc_floor + (cfg.bc_weight - cfg.bc_floor) * left
    if cfg.bc_floor_cuav is None:
        return muav
    return muav, cfg.bc_floor_cuav + (cfg.bc_weight - cfg.bc_floor_cuav) * left


def _bundle_shapes(env: BatchedEnv) -> dict:
    m, c, u = env.n_muav, env.n_cuav, env.n_uav
    sz = env.obs_sizes
    obs = {"muav": ((m, sz["muav"]), np.float32), "cuav": ((c, sz["cuav"]), np.float32),
           "graph": ((u, sz["slots"], sz["node"]), np.float32), "graph_mask": ((u, sz["slots"]), np.bool_),
           "alive": ((u,), np.bool_)}
    shapes = {f"obs_{k}": v for k, v in obs.items()}
    shapes.update({f"next_{k}": v for k, v in obs.items()})
    shapes.update({"act": ((u, 2), np.float32), "label": ((u, 2), np.float32), "ret": ((u,), np.float32),
                   "disc": ((u,), np.float32), "demo": ((), np.bool_)})
    return shapes


def _atomic_torch_save(obj, path: Path) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    torch.save(obj, tmp)
    os.replace(tmp, path)


class Trainer:
    def __init__(self, cfg: TrainConfig):
        self.out = Path(cfg.out)
        self.out.mkdir(parents=True, exist_ok=True)
        self.family = None
        if cfg.family:
            from hgam_fly.family import load_family

            self.family = load_family(cfg.family)
            self.profile = self.family.padded_profile()
        else:
            self.profile = load_profile(cfg.profile, team=cfg.team, view=cfg.view, layout=cfg.layout)
        # the budget bounds the whole run: the imitation phase and the schedules scaled into it
        self.episode_steps = self.profile.world.max_steps
        cfg, self.budget_notes = fit_budget(cfg, self.episode_steps)
        self.cfg = cfg
        torch.manual_seed(cfg.seed)
        if self.family is not None:
            from hgam_fly.env.family import FamilyEnv

            if cfg.rollout_workers or cfg.demo_policy:
                raise TrainingError("a family run collects in its own process with DAgger from its teacher; "
                                    "drop --rollout-workers and --demo.")
            self.env = FamilyEnv(self.family, num_envs=cfg.num_envs, seed=cfg.seed)
        else:
            self.env = BatchedEnv(self.profile, num_envs=cfg.num_envs, seed=cfg.seed)
        self.device = resolve_device(cfg.device)
        self.agent = make_learner(cfg.algo, self.env.obs_sizes, self.env.n_muav, self.env.n_cuav, cfg.ddpg,
                                  cfg.maac, layout=self.env.layout).to(self.device)
        self.replay = PrioritizedReplay(cfg.buffer, _bundle_shapes(self.env), roles=len(self.agent.roles),
                                        alpha=cfg.alpha, seed=cfg.seed)
        self.nstep = self._nstep()
        self.rng = np.random.default_rng(cfg.seed + 1)
        self.env_steps = 0
        self.updates = 0
        self.episodes = 0
        self.wall = 0.0
        self.demo_steps = 0
        # the imitation phase (demonstrations or DAgger) resumes by round: a kill in it loses one round at most
        self.dagger_rounds_done = 0
        self.imitation_done = False
        self.best_validation = float("-inf")
        self.recent: list[dict] = []
        self.shield = Shield.from_profile(self.profile) if cfg.shield else None
        if self.family is not None and cfg.teacher:
            from hgam_fly.env.family import FamilyPolicy

            self.teacher = FamilyPolicy(lambda p: make_teacher(cfg, p), name=cfg.teacher)
        else:
            self.teacher = make_teacher(cfg, self.profile)
        if self.teacher is not None:
            self.teacher.reset(self.env, np.arange(self.env.num_envs))

    # --- acting ------------------------------------------------------------------------
    def noise_std(self) -> float:
        c = self.cfg
        frac = min(self.env_steps / max(c.noise_decay_steps, 1), 1.0)
        return c.noise_start + (c.noise_end - c.noise_start) * frac

    def act(self, obs) -> np.ndarray:
        return exploring_action(self.agent, obs, self.rng, self.noise_std())

    def collect_step(self, obs, action: np.ndarray, demo: bool = False, label: np.ndarray | None = None):
        """Step the env with ``action``, store the N-step transitions that became complete (flagged
        ``demo`` or not, with ``label`` (B, U, 2), a teacher's action at ``obs``, when given), count
        the env steps; returns the StepResult."""
        res, ready = step_and_assemble(self, obs, action, demo, label)
        if ready is not None:
            self.replay.add(ready)
        self.env_steps += self.cfg.num_envs
        return res

    def discounts(self) -> np.ndarray:
        return discounts(self.cfg, self.env.n_muav, self.env.n_cuav)

    def _nstep(self) -> NStepAssembler:
        return NStepAssembler(self.cfg.n_step, self.discounts())

    def teacher_label(self, obs) -> np.ndarray | None:
        """The teacher's actions (B, U, 2) at ``obs``, or None without a teacher."""
        return None if self.teacher is None else self.teacher.act(self.env, obs)

    # --- learning ----------------------------------------------------------------------
    def learn(self) -> dict[str, float]:
        c = self.cfg
        beta = c.beta0 + (1.0 - c.beta0) * min(self.env_steps / max(c.budget, 1), 1.0)
        role_tree = self.updates % len(self.agent.roles)
        idx, w = self.replay.sample(c.batch, role_tree, beta)
        batch = to_device(self.replay.gather(idx), self.device)
        res = self.agent.update(batch, torch.from_numpy(w).to(self.device), **self._bc_kwargs())
        logs: dict[str, float] = {}
        self._reprioritize(idx, res)
        logs.update({f"losses/{k}": v for k, v in res.items()})
        if c.target_every_episodes == 0:
            self.agent.soft_update()
        self.updates += 1
        return logs

    def _reprioritize(self, idx: np.ndarray, res: dict) -> None:
        """New PER priorities of the sampled ``idx`` from an update's per-role |TD| (popped from
        ``res``, so what is left are the losses to log)."""
        for role in self.agent.roles:
            name = "muav" if role == 0 else "cuav"
            self.replay.update_priorities(idx, res.pop(f"{name}_td_abs").cpu().numpy(), role)

    def _bc_kwargs(self) -> dict:
        c = self.cfg
        if not (c.demo_policy or c.teacher) or not hasattr(self.agent, "clone_step"):
            return {}
        return {"bc_weight": imitation_weight(c, self.env_steps - self.demo_steps)}

    # --- a queryable teacher: DAgger ------------------------------------------------------
    def dagger(self, log=None, checkpoint=None) -> None:
        """Imitation before RL (Ross et al., 2011): round r acts with the learner's deterministic
        actor in a share ``1 - 2^-r`` of the worlds' steps and with the teacher elsewhere, labels
        every visited observation with the teacher's action, then clones all labels so far
        (``dagger_updates`` steps, uniform over the replay) while the critics evaluate; ends with
        ``critic_warmup`` critic-only updates on the learner's own behaviour. ``checkpoint()`` is
        called after each round; a resumed run starts at the round after the last one done."""
        c = self.cfg
        limit = self._imitation_limit()
        obs = self.env.reset()
        self.teacher.reset(self.env, np.arange(self.env.num_envs))
        wall0, t0 = self.wall, time.perf_counter()
        for r in range(self.dagger_rounds_done, c.dagger_rounds + 1):
            share = 1.0 - 0.5**r
            done = 0
            while done < c.dagger_episodes and self.env_steps < limit:
                label = self.teacher_label(obs)
                student = self._deterministic(obs)
                use = self.rng.random(self.env.num_envs) < share
                action = np.where(use[:, None, None], student, label)
                action = np.clip(action + self.rng.normal(0.0, c.demo_noise, action.shape), -1.0, 1.0)
                res = self.collect_step(obs, action, demo=True, label=label)
                obs = res.obs
                done += len(res.episodes)
                for ep in res.episodes:
                    self.episodes += 1
                    self.recent.append(episode_row(ep, self.env.n_muav, self.env.n_cuav))
            self.wall = wall0 + time.perf_counter() - t0
            if log is not None and self.recent:
                log(self, r, share)
            if r < c.dagger_rounds:
                for _ in range(c.dagger_updates):
                    idx = self.replay.rng.integers(0, len(self.replay), c.batch)
                    batch = to_device(self.replay.gather(idx), self.device)
                    self.agent.clone_step(batch, lr=c.bc_lr)
                    self.agent.update(batch, torch.ones(c.batch, device=self.device), train_actor=False)
                    self.agent.soft_update()
            self.dagger_rounds_done = r + 1
            self.wall = wall0 + time.perf_counter() - t0
            if checkpoint is not None:
                checkpoint()
        for i in range(c.critic_warmup):
            idx, w = self.replay.sample(c.batch, i % len(self.agent.roles), c.beta0)
            batch = to_device(self.replay.gather(idx), self.device)
            res = self.agent.update(batch, torch.from_numpy(w).to(self.device), train_actor=False)
            self._reprioritize(idx, res)
            self.agent.soft_update()
        self.demo_steps = self.env_steps
        self.nstep = self._nstep()   # the RL phase starts fresh episodes
        self.wall = wall0 + time.perf_counter() - t0

    def _imitation_limit(self) -> int:
        return imitation_limit(self.cfg, self.episode_steps)

    def validate(self) -> dict[str, float]:
        """Metrics of the deterministic, shielded actors on the validation episodes."""
        from hgam_fly.evaluation.runner import evaluate

        c = self.cfg
        if self.family is not None:
            from hgam_fly.evaluation.runner import evaluate_family

            res = evaluate_family(self.family, _LivePolicy(self), c.validate_episodes, seed=VALIDATION_SEED_BASE)
        else:
            res = evaluate(self.profile, _LivePolicy(self), c.validate_episodes, seed=VALIDATION_SEED_BASE,
                           trace_first=False)
        return {f"validation/{k}": float(res.summary[k]["mean"]) for k in ("C", "omega", "upsilon", "D", "F")}

    def _deterministic(self, obs) -> np.ndarray:
        bundle = to_device(dict(zip(OBS_KEYS, obs_bundle(obs), strict=True)), self.device)
        with torch.no_grad():
            return self.agent.act(bundle).cpu().numpy().astype(np.float64)

    # --- demonstrations ----------------------------------------------------------------
    def collect_demonstrations(self) -> None:
        """Fill the replay with the demonstrator's episodes (flagged ``demo``), then warm the
        actors up by behaviour cloning and the critics by evaluating the cloned policy."""
        from hgam_fly.registry import make_policy

        c = self.cfg
        teacher = make_policy(c.demo_policy, self.profile)
        obs = self.env.reset()
        teacher.reset(self.env, np.arange(self.env.num_envs))
        done = 0
        limit = self._imitation_limit()
        while done < c.demo_episodes and self.env_steps < limit:
            action = teacher.act(self.env, obs)
            moving = np.linalg.norm(action, axis=-1, keepdims=True) > 0
            action = np.clip(action + moving * self.rng.normal(0.0, c.demo_noise, action.shape), -1.0, 1.0)
            res = self.collect_step(obs, action, demo=True)
            if res.final is not None:
                teacher.reset(self.env, res.final_envs)
            obs = res.obs
            done += len(res.episodes)
            for ep in res.episodes:
                self.episodes += 1
                self.recent.append(episode_row(ep, self.env.n_muav, self.env.n_cuav))
        self.demo_steps = self.env_steps
        self.nstep = self._nstep()   # the RL phase starts fresh episodes
        for i in range(c.bc_updates):
            idx, w = self.replay.sample(c.batch, i % len(self.agent.roles), c.beta0)
            batch = to_device(self.replay.gather(idx), self.device)
            self.agent.clone_step(batch, lr=c.bc_lr)
            res = self.agent.update(batch, torch.from_numpy(w).to(self.device), train_actor=False)
            self._reprioritize(idx, res)
            self.agent.soft_update()

    # --- checkpoints -------------------------------------------------------------------
    def save(self) -> None:
        state = {
            "config": asdict(self.cfg), "agent": self.agent.state_dict(),
            "actor_opt": [o.state_dict() for o in self.agent.actor_opt],
            "critic_opt": [o.state_dict() for o in self.agent.critic_opt],
            "counters": {"env_steps": self.env_steps, "updates": self.updates, "episodes": self.episodes,
                         "wall": self.wall, "env_started": self.env._started, "demo_steps": self.demo_steps,
                         "dagger_rounds_done": self.dagger_rounds_done, "imitation_done": self.imitation_done,
                         "best_validation": self.best_validation},
            "recent": self.recent[-100:],
            "rng": {"np": self.rng.bit_generator.state, "torch": torch.get_rng_state(),
                    "replay": self.replay.rng.bit_generator.state},
            "replay_meta": {"cursor": self.replay.cursor, "count": self.replay.count,
                            "max_priority": self.replay.max_priority},
        }
        tmp = self.out / "replay.tmp.npz"
        np.savez(tmp, **self.replay.data, **{f"tree{r}": t.tree for r, t in enumerate(self.replay.trees)})
        os.replace(tmp, self.out / "replay.npz")
        _atomic_torch_save(state, self.out / "checkpoint.pt")

    def load(self) -> None:
        state = torch.load(self.out / "checkpoint.pt", weights_only=False, map_location=self.device)
        self.agent.load_state_dict(state["agent"])
        for o, s in zip(self.agent.actor_opt, state["actor_opt"], strict=True):
            o.load_state_dict(s)
        for o, s in zip(self.agent.critic_opt, state["critic_opt"], strict=True):
            o.load_state_dict(s)
        cnt = state["counters"]
        self.recent = list(state.get("recent", []))
        self.env_steps, self.updates = cnt["env_steps"], cnt["updates"]
        self.episodes, self.wall = cnt["episodes"], cnt["wall"]
        self.demo_steps = cnt.get("demo_steps", 0)
        self.dagger_rounds_done = cnt.get("dagger_rounds_done", 0)
        # a checkpoint from before the phase was resumable: any progress meant it was over
        self.imitation_done = cnt.get("imitation_done", self.env_steps > 0)
        self.best_validation = cnt.get("best_validation", float("-inf"))
        self.rng.bit_generator.state = state["rng"]["np"]
        torch.set_rng_state(state["rng"]["torch"])
        self.replay.rng.bit_generator.state = state["rng"]["replay"]
        meta = state["replay_meta"]
        self.replay.cursor, self.replay.count = meta["cursor"], meta["count"]
        self.replay.max_priority = meta["max_priority"]
        replay_file = self.out / "replay.npz"
        if replay_file.exists():
            with np.load(replay_file) as data:
                for k in self.replay.data:
                    saved = data[k]
                    if k == "disc" and saved.ndim == 1:     # replays before per-UAV discounts
                        saved = saved[:, None]
                    self.replay.data[k][...] = saved
                for r, t in enumerate(self.replay.trees):
                    t.tree[...] = data[f"tree{r}"]
        else:
            # A checkpoint carried without its replay (it is large and not committed): learning
            # resumes once the buffer holds a batch again.
            self.replay.cursor, self.replay.count = 0, 0
            self.replay.max_priority = [1.0] * len(self.replay.trees)
        # The interrupted episodes are not resumed: the env starts fresh episodes, further along
        # the run's seed stream so they are new ones.
        self.env._started = cnt["env_started"]


def train(cfg: TrainConfig, resume: bool = False, progress=None, dagger_log=None, on_start=None) -> Trainer:
    """Run (or resume) a training run; ``on_start(trainer)`` is called once it is built (its
    ``cfg`` fitted into the budget, ``budget_notes`` saying how), ``progress(trainer, row)`` at
    each log and ``dagger_log(trainer, round, share)`` after each DAgger round."""
    # One intra-op thread: these small networks gain nothing from two, and two spin against the
    # env's numba workers for the same cores.
    torch.set_num_threads(1)
    tr = Trainer(cfg)
    cfg = tr.cfg           # as fitted into its budget
    if on_start is not None:
        on_start(tr)
    if resume and (tr.out / "checkpoint.pt").exists():
        tr.load()
    write_json(tr.out / "config.json", asdict(cfg))
    writer = _tensorboard(tr.out)
    csv_path = tr.out / "progress.csv"
    fields = ["env_steps", "updates", "episodes", "wall_s", "charts/C", "charts/omega", "charts/upsilon", "charts/D",
              "charts/F", "charts/episode_length", "charts/return_muav", "charts/return_cuav", "charts/noise_std",
              "losses/muav_critic_loss", "losses/muav_actor_loss", "losses/cuav_critic_loss", "losses/cuav_actor_loss",
              "losses/muav_q_mean", "losses/cuav_q_mean", "losses/muav_alpha", "losses/cuav_alpha",
              "losses/muav_entropy", "losses/cuav_entropy", "losses/attention_logit_sq",
              "losses/muav_bc_loss", "losses/cuav_bc_loss",
              "validation/C", "validation/omega", "validation/upsilon", "validation/D", "validation/F"]
    new_file = not csv_path.exists() or not resume
    fh = open(csv_path, "w" if new_file else "a", newline="")
    log = csv.DictWriter(fh, fieldnames=fields, extrasaction="ignore")
    if new_file:
        log.writeheader()
    def validate_now(losses: dict) -> None:
        """Validate, log, checkpoint; keep checkpoint-best.pt for the best validation C."""
        scores = tr.validate()
        log.writerow({"env_steps": tr.env_steps, "updates": tr.updates, "episodes": tr.episodes,
                      "wall_s": round(tr.wall, 1), **scores})
        fh.flush()
        if writer is not None:
            for k, v in scores.items():
                writer.add_scalar(k, v, tr.env_steps)
        better = scores["validation/C"] > tr.best_validation
        if better:
            tr.best_validation = scores["validation/C"]
        if progress is not None:
            progress(tr, {**_row(tr, losses), **scores})
        tr.save()
        if better:
            shutil.copyfile(tr.out / "checkpoint.pt", tr.out / "checkpoint-best.pt")
        if cfg.keep_validated:   # candidates to choose from on more validation episodes afterwards
            shutil.copyfile(tr.out / "checkpoint.pt", tr.out / f"checkpoint-{tr.env_steps}.pt")

    def round_done(t, r, share):
        t.recent = t.recent[-cfg.dagger_episodes:]       # this round's episodes only
        log.writerow(_row(t, {}))
        fh.flush()
        if dagger_log is not None:
            dagger_log(t, r, share)

    pool = None
    try:
        # everything inside: a kill (Ctrl-C, SIGTERM) anywhere ends in the finally's checkpoint
        if cfg.demo_policy and not tr.imitation_done:
            tr.collect_demonstrations()
            tr.imitation_done = True
            tr.save()
        if cfg.teacher and not tr.imitation_done:
            tr.dagger(log=round_done, checkpoint=tr.save)
            tr.imitation_done = True
            # tr.recent keeps the last round's episodes (the learner's, 98% of steps): cleared, the first
            # rows of the RL phase would average only the episodes that ended first, the short ones.
            if cfg.validate_every:
                validate_now({})
            tr.save()
            # The imitation-only actors, kept to compare with what RL makes of them.
            shutil.copyfile(tr.out / "checkpoint.pt", tr.out / "checkpoint-dagger.pt")
        if cfg.rollout_workers:
            from hgam_fly.learning.rollouts import RolloutPool

            pool = RolloutPool(tr, cfg.rollout_workers, cfg.rollout_steps, cfg.ray_address)
        else:
            obs = tr.env.reset()
        last_ckpt = last_log = time.perf_counter()
        start_wall = time.perf_counter() - tr.wall
        losses: dict[str, float] = {}
        debt = 0.0
        next_validation = ((tr.env_steps // cfg.validate_every + 1) * cfg.validate_every
                           if cfg.validate_every else None)
        while tr.env_steps < cfg.budget:
            if pool is None:
                action = tr.act(obs)
                res = tr.collect_step(obs, action, demo=tr.teacher is not None, label=tr.teacher_label(obs))
                obs = res.obs
                rows, batched = [episode_row(ep, tr.env.n_muav, tr.env.n_cuav) for ep in res.episodes], 1.0
            else:
                rows, batched = pool.collect(tr)
            for row in rows:
                tr.episodes += 1
                tr.recent.append(row)
            if tr.episodes >= cfg.start_episodes and len(tr.replay) >= cfg.batch:
                debt += cfg.updates_per_step * batched
                while debt >= 1.0:
                    losses = tr.learn()
                    debt -= 1.0
                    if cfg.target_every_episodes and tr.episodes % cfg.target_every_episodes == 0:
                        tr.agent.soft_update()
            now = time.perf_counter()
            tr.wall = now - start_wall
            if now - last_log >= cfg.log_every_s and tr.recent:
                row = _row(tr, losses)
                log.writerow(row)
                fh.flush()
                if writer is not None:
                    for k, v in row.items():
                        if "/" in k and isinstance(v, float) and math.isfinite(v):
                            writer.add_scalar(k, v, tr.env_steps)
                if progress is not None:
                    progress(tr, row)
                tr.recent = tr.recent[-200:]
                last_log = now
            if next_validation is not None and tr.env_steps >= next_validation:
                next_validation += cfg.validate_every
                validate_now(losses)
                last_ckpt = time.perf_counter()
            if now - last_ckpt >= cfg.checkpoint_every_s:
                tr.save()
                last_ckpt = now
    finally:
        tr.save()
        if pool is not None:
            pool.close()
        fh.close()
        if writer is not None:
            writer.close()
    return tr


class _LivePolicy:
    """A trainer's current actors as a batched-env policy: deterministic, behind the shield."""

    name = "learner"

    def __init__(self, trainer: Trainer):
        self.tr = trainer

    def reset(self, env, envs) -> None:
        pass

    def act(self, env, obs) -> np.ndarray:
        a = self.tr._deterministic(obs)
        return a if self.tr.shield is None else self.tr.shield.team(obs, a)


def _row(tr: Trainer, losses: dict[str, float]) -> dict:
    recent = tr.recent[-100:]
    def mean(k):
        vals = [r[k] for r in recent if not (isinstance(r[k], float) and math.isnan(r[k]))]
        return float(np.mean(vals)) if vals else float("nan")
    return {"env_steps": tr.env_steps, "updates": tr.updates, "episodes": tr.episodes, "wall_s": round(tr.wall, 1),
            "charts/C": mean("C"), "charts/omega": mean("omega"), "charts/upsilon": mean("upsilon"),
            "charts/D": mean("D"), "charts/F": mean("F"), "charts/episode_length": mean("length"),
            "charts/return_muav": mean("ret_m"), "charts/return_cuav": mean("ret_c"),
            "charts/noise_std": tr.noise_std(), **losses}


def _tensorboard(out: Path):
    try:
        from torch.utils.tensorboard import SummaryWriter
    except Exception:  # tensorboard is optional: the CSV log always exists
        return None
    return SummaryWriter(str(out / "tb"))
