"""Several training seeds of one recipe as one command, in this process or as Ray tasks.

    summary = run_seeds(cfg, seeds=[0, 1, 2], out="runs/hgam-3", ray="local")

Each seed is an ordinary training run (:func:`hgam_fly.learning.train.train`) in ``out/seed-<s>/``
(checkpoints, ``progress.csv``, TensorBoard), with its own seed: its networks' initialisation
and its training episode stream (seeds >= 2^32, :func:`hgam_fly.world.layout.training_episode_seed`).
A seed that finishes validates its final actors on the validation episodes and writes
``final.json``; ``out/summary.json`` gathers them:

    {"seeds": {"0": {"C": ..., "omega": ..., "upsilon": ..., "D": ..., "F": ..., "env_steps": ..., "wall_s": ...}}}

While a seed runs, ``out/seed-<s>/status.json`` says how far it is (env steps, phase, last C);
the driver reads those files to draw one progress line per seed, so it works for a seed on any
node that sees ``out``. With ``resume``, a seed with its ``final.json`` is done and kept, the
others continue from their last checkpoint.

Where they run:

- ``ray=None``: one after another in this process.
- ``ray="local"``: a Ray instance on this machine, one task per seed, all at once. On a machine
  with fewer cores than seeds each task asks for a share of a core, as the same runs started
  side by side by hand would share them.
- ``ray="auto"`` (the cluster of ``RAY_ADDRESS``) or ``"host:port"`` / ``"ray://host:port"``:
  one task per seed on the cluster, one core each. ``out`` must then be a path every node sees
  (a shared filesystem): the first task checks that it can read a file the driver wrote there.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

from hgam_fly.errors import SeedsError
from hgam_fly.jsonio import write_json

METRICS = ("C", "omega", "upsilon", "D", "F")
FINAL, STATUS, SUMMARY, PROBE = "final.json", "status.json", "summary.json", ".hgam-fly-probe"
POLL_S = 1.0


def seed_dir(out: str | Path, seed: int) -> Path:
    return Path(out) / f"seed-{seed}"


def seed_config(cfg, seed: int, out: str | Path):
    """``cfg`` for one seed: its seed and its run folder (absolute, as a Ray worker may start elsewhere)."""
    return replace(cfg, seed=int(seed), out=str(seed_dir(Path(out).resolve(), seed)))


def train_seed(cfg_dict: dict, resume: bool, probe: str | None = None,
               on_status: Callable[[], None] | None = None) -> dict:
    """Train one seed from its config (a dict, as it travels to a Ray worker) to its budget, then
    validate its final actors and write ``final.json``; returns that record. ``on_status()`` is
    called after each status the seed writes (in this process)."""
    from hgam_fly.learning.config import TrainConfig, config_from_dict
    from hgam_fly.learning.train import train

    cfg: TrainConfig = config_from_dict(cfg_dict)
    run_dir = Path(cfg.out)
    if probe is not None and not Path(probe).exists():
        raise SeedsError(f"this node ({os.uname().nodename}) cannot see {probe}: give --out a folder on a "
                         "filesystem every node of the cluster shares.")
    run_dir.mkdir(parents=True, exist_ok=True)

    def _write_status(where: Path, **fields: Any) -> None:
        write_json(where / STATUS, {**fields, "time": time.time()})
        if on_status is not None:
            on_status()

    def started(tr) -> None:
        _write_status(run_dir, env_steps=tr.env_steps, budget=tr.cfg.budget, phase="starting")

    def progress(tr, row) -> None:
        _write_status(run_dir, env_steps=tr.env_steps, budget=tr.cfg.budget, phase="rl",
                      C=row.get("validation/C", row.get("charts/C")), episodes=tr.episodes, updates=tr.updates)

    def dagger_round(tr, r, share) -> None:
        rows = tr.recent
        c = sum(x["C"] for x in rows) / max(len(rows), 1)
        _write_status(run_dir, env_steps=tr.env_steps, budget=tr.cfg.budget, phase=f"DAgger round {r}", C=c,
                      episodes=tr.episodes, updates=tr.updates)

    t0 = time.perf_counter()
    tr = train(cfg, resume=resume, progress=progress, dagger_log=dagger_round, on_start=started)
    if tr.env_steps < tr.cfg.budget:
        raise SeedsError(f"seed {cfg.seed} stopped at {tr.env_steps} of {tr.cfg.budget} env steps")
    _write_status(run_dir, env_steps=tr.env_steps, budget=tr.cfg.budget, phase="validating")
    scores = tr.validate()
    record = {**{k: scores[f"validation/{k}"] for k in METRICS}, "env_steps": tr.env_steps,
              "wall_s": round(tr.wall, 1), "validation_episodes": tr.cfg.validate_episodes,
              "this_call_wall_s": round(time.perf_counter() - t0, 1)}
    write_json(run_dir / FINAL, record)
    _write_status(run_dir, env_steps=tr.env_steps, budget=tr.cfg.budget, phase="done", C=record["C"])
    return record


def read_json(path: Path) -> dict | None:
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return None


def run_seeds(cfg, seeds: list[int], out: str | Path, ray: str | None = None, resume: bool = False,
              show: Callable[[dict[int, dict]], None] | None = None, cpus_per_seed: float | None = None) -> dict:
    """Train ``seeds`` of ``cfg``'s recipe into ``out/seed-<s>/`` and write ``out/summary.json``;
    returns the summary. ``show(statuses)`` is called about once a second with each seed's
    status (see the module docstring)."""
    if len(set(seeds)) != len(seeds) or not seeds:
        raise SeedsError(f"--seeds takes distinct seeds, e.g. 0,1,2; got {seeds}")
    out = Path(out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    done: dict[int, dict] = {}
    todo: list[int] = []
    for s in seeds:
        final = read_json(seed_dir(out, s) / FINAL) if resume else None
        if final is not None:
            done[s] = final
        else:
            if not resume:
                (seed_dir(out, s) / FINAL).unlink(missing_ok=True)
            todo.append(s)
    configs = {s: asdict(seed_config(cfg, s, out)) for s in todo}

    def statuses() -> dict[int, dict]:
        got = {}
        for s in seeds:
            st = read_json(seed_dir(out, s) / STATUS) or {}
            if s in done:
                st = {**st, "phase": "done", "C": done[s]["C"], "env_steps": done[s]["env_steps"]}
            got[s] = st
        return got

    if ray is None:
        for s in todo:    # in this thread, so that Ctrl-C / SIGTERM reach the trainer's last checkpoint
            done[s] = train_seed(configs[s], resume, on_status=None if show is None else lambda: show(statuses()))
    else:
        done.update(_run_on_ray(configs, resume, ray, out, statuses, show, cpus_per_seed))
    summary = {"seeds": {str(s): done[s] for s in seeds},
               "config": {k: v for k, v in asdict(cfg).items() if k not in ("seed", "out")}}
    write_json(out / SUMMARY, summary)
    if show is not None:
        show(statuses())
    return summary


def ray_init_args(address: str, threads_per_task: int = 1) -> dict:
    """``ray.init`` arguments for ``--ray ADDRESS``: ``local`` starts an instance here, ``auto``
    joins ``RAY_ADDRESS``'s cluster, anything else is a cluster's address. Every task's numba
    runs ``threads_per_task`` threads: a run's env parallelises over the cores it sees, and
    several runs each spinning up a thread per core on the same cores spend half their time in
    the kernel, taking turns (numba's threads spin while they wait)."""
    job = {"log_to_driver": False, "runtime_env": {"env_vars": {"NUMBA_NUM_THREADS": str(max(1, threads_per_task)),
                                                               "OMP_NUM_THREADS": str(max(1, threads_per_task))}}}
    if address == "local":
        return {"num_cpus": max(os.cpu_count() or 1, 1), "include_dashboard": False, **job}
    if address == "auto":
        return {"address": "auto", **job}
    return {"address": address, **job}


def core_share(ray, tasks: int, address: str) -> float:
    """The cores each of ``tasks`` Ray tasks asks for: on a local instance with fewer cores than
    tasks a share of one, so that all run at once (as runs started side by side would share the
    cores); on a cluster one each."""
    if address != "local":
        return 1.0
    return min(1.0, float(ray.cluster_resources().get("CPU", 1.0)) / tasks)


def import_ray():
    try:
        import ray
    except ImportError:
        raise SeedsError("--ray needs Ray: pip install 'hgam-fly[ray]' (or pip install 'ray[tune]')") from None
    return ray


def _run_on_ray(configs: dict[int, dict], resume: bool, address: str, out: Path, statuses, show,
                cpus_per_seed: float | None) -> dict[int, dict]:
    ray = import_ray()
    if not configs:
        return {}
    started_here = not ray.is_initialized()
    if started_here:
        per_task = (os.cpu_count() or 1) // len(configs) if address == "local" else int(cpus_per_seed or 1)
        try:
            ray.init(**ray_init_args(address, threads_per_task=max(1, per_task)))
        except Exception as exc:         # ConnectionError, RuntimeError: which address, and why
            raise SeedsError(f"could not start or join Ray at {address!r}: {exc}") from exc
    try:
        cpus = cpus_per_seed if cpus_per_seed is not None else core_share(ray, len(configs), address)
        probe = None
        if address != "local":
            probe = out / PROBE
            probe.write_text("written by the driver; a seed's task reads it to check it sees this folder\n")
        task = ray.remote(train_seed).options(num_cpus=cpus, max_retries=0)
        pending = {s: task.remote(c, resume, str(probe) if probe else None) for s, c in configs.items()}
        results: dict[int, dict] = {}
        while pending:
            ready, _ = ray.wait(list(pending.values()), num_returns=len(pending), timeout=POLL_S)
            for s, ref in list(pending.items()):
                if ref in ready:
                    try:
                        results[s] = ray.get(ref)
                    except ray.exceptions.RayTaskError as exc:
                        raise SeedsError(f"seed {s} failed on Ray: {exc.cause if exc.cause else exc}") from exc
                    del pending[s]
            if show is not None:
                show(statuses())
        return results
    finally:
        if started_here:
            ray.shutdown()


__all__ = ["SeedsError", "run_seeds", "seed_dir", "train_seed"]
