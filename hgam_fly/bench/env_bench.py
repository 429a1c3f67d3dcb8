"""Throughput and memory of the batched environment, measured side by side with VMAS.

    result = run_env_bench("paper-2m1c", num_envs=1024, steps=200)
    print(format_bench(result))

What is timed: ``steps`` calls of :meth:`BatchedEnv.step` over ``num_envs`` worlds with random
actions (uniform in [-1, 1], drawn before the clock starts), full observations and rewards, and
auto-reset on, after ``WARMUP_STEPS`` untimed steps that also absorb numba's compilation. The
anchor is VMAS's ``navigation`` scenario (3 agents, lidar, continuous actions) on the CPU with
two torch threads, stepped the same number of times over the same number of worlds in the same
process (DESIGN.md §5: ours must reach at least VMAS's figure).

Memory: ``env_memory_mib`` is the bytes of the env's own arrays (world state, step outputs,
kernel scratch) at this ``num_envs``; ``rss_mib`` is the process's peak resident set after the
env ran and before VMAS (and torch) are imported, so it includes Python, numpy and numba.
"""

from __future__ import annotations

import os
import resource
import sys
import time
from typing import Any

import numpy as np

WARMUP_STEPS = 10
VMAS_SCENARIO = "navigation"
VMAS_AGENTS = 3
VMAS_TORCH_THREADS = 2
MIB = 1024 * 1024


def run_env_bench(profile: str = "paper-2m1c", num_envs: int = 1024, steps: int = 200, with_vmas: bool = True,
                  seed: int = 0) -> dict[str, Any]:
    """Measure env-steps/s and memory of BatchedEnv (and of VMAS when importable).

    Returns a dict with keys ``env_steps_per_s``, ``num_envs``, ``steps``, ``vmas_env_steps_per_s``
    and ``ratio_vs_vmas`` (None when VMAS is not run), ``env_memory_mib``, ``rss_mib``, ``profile``
    and ``cpu_threads`` (numba's thread count, which steps our worlds).
    """
    import numba

    from hgam_fly.env.batched import BatchedEnv
    from hgam_fly.errors import EnvUsageError
    from hgam_fly.profile import load_profile

    if steps < 1:
        raise EnvUsageError(f"the benchmark needs at least 1 timed step, got steps={steps}.")
    prof = load_profile(profile)
    env = BatchedEnv(prof, num_envs=num_envs, seed=seed, auto_reset=True)
    rng = np.random.default_rng(seed)
    actions = rng.uniform(-1.0, 1.0, (WARMUP_STEPS + steps, num_envs, env.n_uav, 2))
    env.reset()
    for t in range(WARMUP_STEPS):
        env.step(actions[t])
    start = time.perf_counter()
    for t in range(WARMUP_STEPS, WARMUP_STEPS + steps):
        env.step(actions[t])
    elapsed = time.perf_counter() - start
    env_steps_per_s = num_envs * steps / elapsed
    env_memory_mib = env_array_bytes(env) / MIB
    rss_mib = peak_rss_bytes() / MIB
    del env, actions

    vmas_rate = _vmas_steps_per_s(num_envs, steps, seed) if with_vmas else None
    return {
        "env_steps_per_s": env_steps_per_s,
        "num_envs": num_envs,
        "steps": steps,
        "vmas_env_steps_per_s": vmas_rate,
        "ratio_vs_vmas": env_steps_per_s / vmas_rate if vmas_rate else None,
        "env_memory_mib": env_memory_mib,
        "rss_mib": rss_mib,
        "profile": prof.name,
        "cpu_threads": int(numba.get_num_threads()),
    }


def format_bench(result: dict[str, Any]) -> str:
    """A few aligned lines for a terminal or an issue note."""
    rows = [("hgam-fly BatchedEnv", f"{result['env_steps_per_s']:,.0f} env-steps/s")]
    if result.get("vmas_env_steps_per_s"):
        rows += [
            (f"VMAS {VMAS_SCENARIO} ({VMAS_AGENTS} agents, {VMAS_TORCH_THREADS} torch threads)",
             f"{result['vmas_env_steps_per_s']:,.0f} env-steps/s"),
            ("ratio hgam-fly / VMAS", f"{result['ratio_vs_vmas']:.2f}x"),
        ]
    else:
        rows.append(("VMAS", "not measured (vmas missing or not asked for)"))
    rows += [
        ("env arrays", f"{result['env_memory_mib']:.1f} MiB"),
        ("process peak RSS (before VMAS)", f"{result['rss_mib']:.1f} MiB"),
    ]
    width = max(len(label) for label, _ in rows)
    lines = [
        f"batched env, profile {result['profile']}, {result['num_envs']} envs x {result['steps']} steps, "
        f"{result['cpu_threads']} numba threads (os.cpu_count {os.cpu_count()})",
        *(f"  {label:<{width}}  {value:>18}" for label, value in rows),
    ]
    return "\n".join(lines)


def env_array_bytes(env) -> int:
    """Bytes held by the env's numpy arrays: state, step outputs, scratch and its own bookkeeping."""
    total = 0
    for group in (env.state, env.out, env.scratch):
        total += sum(a.nbytes for a in group if isinstance(a, np.ndarray))
    total += sum(a.nbytes for a in vars(env).values() if isinstance(a, np.ndarray))
    return total


def peak_rss_bytes() -> int:
    """The process's peak resident set size in bytes (ru_maxrss is KiB on Linux, bytes on macOS)."""
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return int(peak if sys.platform == "darwin" else peak * 1024)


def _vmas_steps_per_s(num_envs: int, steps: int, seed: int) -> float | None:
    """VMAS's rate, measured in a fresh interpreter right after ours: in this process numba's
    worker threads (still spinning after our env ran) would slow torch's and understate VMAS."""
    import json
    import subprocess

    code = (f"import json, hgam_fly.bench.env_bench as b; "
            f"print(json.dumps(b._vmas_in_process({num_envs}, {steps}, {seed})))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=900)
    if done.returncode != 0:
        raise RuntimeError(f"the VMAS benchmark process failed:\n{done.stderr[-2000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def _vmas_in_process(num_envs: int, steps: int, seed: int) -> float | None:
    try:
        import torch
        import vmas
    except ImportError:
        return None
    threads = torch.get_num_threads()
    torch.set_num_threads(VMAS_TORCH_THREADS)
    try:
        env = vmas.make_env(VMAS_SCENARIO, num_envs=num_envs, device="cpu", continuous_actions=True,
                            seed=seed, n_agents=VMAS_AGENTS)
        env.reset()
        gen = torch.Generator().manual_seed(seed)
        plan = []
        for _ in range(WARMUP_STEPS + steps):
            plan.append([
                (torch.rand(num_envs, env.get_agent_action_size(agent), generator=gen) * 2 - 1) * agent.u_range
                for agent in env.agents
            ])
        with torch.no_grad():
            for t in range(WARMUP_STEPS):
                env.step(plan[t])
            start = time.perf_counter()
            for t in range(WARMUP_STEPS, WARMUP_STEPS + steps):
                env.step(plan[t])
            elapsed = time.perf_counter() - start
        return num_envs * steps / elapsed
    finally:
        torch.set_num_threads(threads)


__all__ = ["env_array_bytes", "format_bench", "peak_rss_bytes", "run_env_bench"]
