"""The sim-to-loop gap: one policy, the same seeds, in the batched env and over MAVLink.

    result = run_gap_bench(policy="greedy", episodes=20)     # seeds 0..19
    print(format_gap_bench(result))

    hgam-fly bench gap --episodes 20

``eval`` is :func:`hgam_fly.evaluation.runner.evaluate` (what ``hgam-fly eval`` runs: the batched
env, kinematic motion, the policy acting on all UAVs at once); ``sim`` is
:func:`hgam_fly.sim.team.fly_mission` per seed (what ``hgam-fly sim`` runs: PX4-like vehicles
in lockstep, one agent process per UAV flying the policy through the safety layer). Both use
episode seeds ``seed .. seed + episodes - 1``, i.e. the same layouts. The gap of a metric is
``(sim mean - eval mean) / eval mean``; the issue's target is within 5% for C and D.

Between the two, ``decompose`` adds the batched env with the agents' safety layer in front of
every UAV (:class:`~hgam_fly.bench.safety_bench.BatchedSafetyLayer`), kinematic and multirotor
motion: where the gap comes from (the filter's limits, the vehicle's dynamics, or the MAVLink
loop itself: perception, tracking, timing).
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable
from typing import Any

from hgam_fly.world.metrics import METRICS, summarize

LABELS = {"C": "C", "omega": "ω", "upsilon": "υ", "D": "D", "F": "F"}


def run_gap_bench(policy: str = "greedy", profile: str = "paper-2m1c", episodes: int = 20, seed: int = 0,
                  tlog_dir: str = "runs/bench-gap", progress: Callable[[str], None] | None = None,
                  decompose: bool = True) -> dict[str, Any]:
    from hgam_fly.evaluation.runner import evaluate
    from hgam_fly.profile import load_profile
    from hgam_fly.registry import make_policy
    from hgam_fly.sim.team import fly_mission

    prof = load_profile(profile)
    t0 = time.perf_counter()
    ev = evaluate(prof, make_policy(policy, prof), episodes, seed=seed, trace_first=False)
    eval_wall = time.perf_counter() - t0
    eval_rows = [{"seed": r.seed, "steps": r.length, "cause": r.cause, **r.metrics} for r in ev.episodes]
    steps = {}
    if decompose:
        for motion in ("kinematic", "multirotor"):
            steps[f"batched {motion} + safety"] = evaluate_with_safety(prof, policy, episodes, seed, motion)
    sim_rows = []
    t0 = time.perf_counter()
    for k in range(episodes):
        res = fly_mission(profile, policy=policy, seed=seed + k, lockstep=True, tlog_dir=tlog_dir)
        interventions = sum((a or {}).get("interventions", 0) for a in res.agents)
        decisions = sum((a or {}).get("decisions", 0) for a in res.agents)
        sim_rows.append({"seed": seed + k, "steps": res.steps, "cause": res.cause, **res.metrics,
                         "wall_s": res.wall_s, "interventions": interventions, "decisions": decisions,
                         "run_dir": str(res.run_dir)})
        if progress is not None:
            progress(f"sim seed {seed + k}: {res.steps} steps, {res.cause}, C {res.metrics['C']:.3f} "
                     f"D {res.metrics['D']:.3f} ({res.wall_s:.0f} s)")
    sim_wall = time.perf_counter() - t0
    tables = {"eval": summarize(eval_rows), "sim": summarize(sim_rows),
              **{name: summarize(rows) for name, rows in steps.items()}}
    gap = {}
    for name in METRICS:
        e, s = tables["eval"][name]["mean"], tables["sim"][name]["mean"]
        gap[name] = (s - e) / e if e and math.isfinite(e) and math.isfinite(s) else math.nan
    return {"policy": policy, "profile": prof.name, "episodes": episodes, "seed": seed, "eval": eval_rows,
            "sim": sim_rows, "batched": steps, "tables": tables, "gap": gap, "eval_wall_s": eval_wall,
            "sim_wall_s": sim_wall, "load_avg_1m": os.getloadavg()[0]}


def evaluate_with_safety(profile, policy: str, episodes: int, seed: int, motion: str) -> list[dict[str, Any]]:
    """``policy`` in the batched env (``motion``) on seeds ``seed ..``, every UAV's action through
    the agents' safety layer; one row per episode (seed, steps, cause, metrics)."""
    import numpy as np

    from hgam_fly.bench.safety_bench import BatchedSafetyLayer
    from hgam_fly.env.batched import BatchedEnv
    from hgam_fly.registry import make_policy

    env = BatchedEnv(profile, num_envs=episodes, seed=seed, motion=motion, auto_reset=False)
    obs = env.reset(seeds=np.arange(seed, seed + episodes, dtype=np.int64))
    pol = make_policy(policy, profile)
    pol.reset(env, np.arange(episodes))
    layer = BatchedSafetyLayer(env, motion)
    records = []
    while not env.done.all():
        result = env.step(layer(pol.act(env, obs)))
        obs = result.obs
        records += result.episodes
    records.sort(key=lambda r: r.seed)
    return [{"seed": r.seed, "steps": r.length, "cause": r.cause, **r.metrics} for r in records]


def _cell(stat: dict) -> str:
    mean, ci = stat["mean"], stat["ci95"]
    return "n/a" if math.isnan(mean) else (f"{mean:.3f}" if math.isnan(ci) else f"{mean:.3f} ± {ci:.3f}")


def _rel(value: float, ref: float) -> str:
    return f"{(value - ref) / ref:+.1%}" if ref and math.isfinite(ref) and math.isfinite(value) else "n/a"


def _causes(rows: list[dict[str, Any]]) -> str:
    c = {k: sum(1 for x in rows if x["cause"] == k) for k in ("collision", "depleted", "time limit")}
    return f"collision {c['collision']}, depleted {c['depleted']}, time limit {c['time limit']}"


def format_gap_bench(r: dict[str, Any]) -> str:
    n, s0 = r["episodes"], r["seed"]
    lines = [f"sim-to-loop gap: {r['policy']} on {r['profile']}, seeds {s0}..{s0 + n - 1} "
             f"(eval {r['eval_wall_s']:.0f} s, sim {r['sim_wall_s']:.0f} s wall, load {r['load_avg_1m']:.1f})",
             f"  {'metric':<8}{'eval (batched env)':>22}{'sim (MAVLink loop)':>22}{'gap':>10}"]
    for name in METRICS:
        g = r["gap"][name]
        mark = "" if name not in ("C", "D") else ("  ok" if abs(g) <= 0.05 else "  > 5%")
        lines.append(f"  {LABELS[name]:<8}{_cell(r['tables']['eval'][name]):>22}{_cell(r['tables']['sim'][name]):>22}"
                     f"{g:>+10.1%}{mark}")
    batched = r.get("batched") or {}
    if batched:
        lines.append("  where it comes from (means; relative to eval):")
        for label, rows in (("eval: batched kinematic", r["eval"]), *batched.items(), ("sim: MAVLink loop", r["sim"])):
            t = summarize(rows)
            cells = "  ".join(f"{LABELS[m]} {t[m]['mean']:.3f} ({_rel(t[m]['mean'], r['tables']['eval'][m]['mean'])})"
                              for m in ("C", "D"))
            lines.append(f"    {label:<28} {cells}; {_causes(rows)}")
    for label in ("eval", "sim"):
        rows = r[label]
        causes = {c: sum(1 for x in rows if x["cause"] == c) for c in ("collision", "depleted", "time limit")}
        mean_len = sum(x["steps"] for x in rows) / max(len(rows), 1)
        lines.append(f"  {label}: mean length {mean_len:.0f} steps; ended by collision {causes['collision']}, "
                     f"depletion {causes['depleted']}, time limit {causes['time limit']}")
    dec = sum(x["decisions"] for x in r["sim"])
    if dec:
        lines.append(f"  sim: safety layer intervened on {sum(x['interventions'] for x in r['sim']) / dec:.1%} of "
                     f"{dec} decisions")
    lines.append("  per seed (C eval/sim, D eval/sim): " + "; ".join(
        f"{e['seed']}: {e['C']:.2f}/{s['C']:.2f}, {e['D']:.2f}/{s['D']:.2f}"
        for e, s in zip(r["eval"], r["sim"], strict=True)))
    return "\n".join(lines)
