"""Rollout scaling: env steps per second of N Ray rollout workers against the single-process env.

    result = run_rollout_bench(workers=(1, 2, 4), seconds=20)
    print(format_rollout_bench(result))

What is timed is the RL phase's collection as training runs it, without the learner's updates:
the recipe's actors (untrained: the cost is the network's, not its skill) with exploration noise,
the steering shield, the greedy-cover teacher's labels, the batched env's step and the N-step
assembly.

- **single process**: :class:`~hgam_fly.learning.train.Trainer`'s own env of ``num_envs``
  worlds, stepped in this process for ``seconds``;
- **N workers**: N :class:`~hgam_fly.learning.rollouts.RolloutWorker` actors on a local Ray
  instance, ``num_envs`` worlds each, collecting rounds of ``rollout_steps`` batched steps at once
  (the transitions shipped back to this process, as to a learner) for ``seconds``.

The figure is env steps (worlds x steps) per second; the speed-up is against the single process.
On a machine with fewer cores than workers the workers share them.
"""

from __future__ import annotations

import os
import time
from typing import Any


def _config(profile: str, num_envs: int, out: str):
    from hgam_fly.learning.config import TrainConfig, recipe_settings

    return TrainConfig(profile=profile, num_envs=num_envs, out=out, buffer=20_000, **recipe_settings())


def _single_process(cfg, seconds: float) -> dict[str, float]:
    from hgam_fly.learning.train import Trainer

    tr = Trainer(cfg)
    obs = tr.env.reset()
    for _ in range(5):                                  # first calls (numba, torch) untimed
        obs = tr.collect_step(obs, tr.act(obs), demo=True, label=tr.teacher_label(obs)).obs
    steps, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        obs = tr.collect_step(obs, tr.act(obs), demo=True, label=tr.teacher_label(obs)).obs
        steps += cfg.num_envs
    wall = time.perf_counter() - t0
    return {"env_steps": steps, "wall_s": wall, "env_steps_per_s": steps / wall}


def _workers(cfg, n: int, seconds: float, rollout_steps: int) -> dict[str, float]:
    from dataclasses import asdict

    import ray

    from hgam_fly.learning.rollouts import RolloutWorker
    from hgam_fly.learning.seeds import core_share

    actor = ray.remote(RolloutWorker).options(num_cpus=core_share(ray, n, "local"))
    workers = [actor.remote(asdict(cfg), w) for w in range(n)]
    ray.get([w.collect.remote(None, 5, 0.2) for w in workers])    # start-up and first calls untimed
    steps, rounds, t0 = 0, 0, time.perf_counter()
    pending = [w.collect.remote(None, rollout_steps, 0.2) for w in workers]
    while True:
        results = ray.get(pending)
        steps += sum(r["env_steps"] for r in results)
        rounds += 1
        if time.perf_counter() - t0 >= seconds:
            break
        pending = [w.collect.remote(None, rollout_steps, 0.2) for w in workers]
    wall = time.perf_counter() - t0
    for w in workers:
        ray.kill(w)
    return {"env_steps": steps, "wall_s": wall, "env_steps_per_s": steps / wall, "rounds": rounds}


def run_rollout_bench(workers: tuple[int, ...] = (1, 2, 4), seconds: float = 20.0, profile: str = "paper-2m1c",
                      num_envs: int = 16, rollout_steps: int = 25, out: str = "runs/bench-rollouts") -> dict[str, Any]:
    """The single-process figure, then each worker count's, in one command (module docstring)."""
    import torch

    from hgam_fly.learning.seeds import import_ray, ray_init_args

    torch.set_num_threads(1)
    ray = import_ray()
    cfg = _config(profile, num_envs, out)
    single = _single_process(cfg, seconds)
    ray.init(**ray_init_args("local", threads_per_task=1))
    try:
        rows = []
        for n in workers:
            r = _workers(cfg, n, seconds, rollout_steps)
            rows.append({"workers": n, "worlds": n * num_envs, **r,
                         "speedup": r["env_steps_per_s"] / single["env_steps_per_s"]})
    finally:
        ray.shutdown()
    return {"profile": profile, "num_envs_per_worker": num_envs, "rollout_steps": rollout_steps, "seconds": seconds,
            "cores": os.cpu_count(), "single_process": single, "workers": rows}


def format_rollout_bench(result: dict[str, Any]) -> str:
    s = result["single_process"]
    lines = [f"rollouts on {result['profile']}, {result['num_envs_per_worker']} worlds per worker, "
             f"{result['cores']} cores: single process {s['env_steps_per_s']:,.0f} env steps/s"]
    for r in result["workers"]:
        lines.append(f"  {r['workers']} workers ({r['worlds']} worlds): {r['env_steps_per_s']:,.0f} env steps/s, "
                     f"x{r['speedup']:.2f}")
    return "\n".join(lines)


__all__ = ["format_rollout_bench", "run_rollout_bench"]
