"""``hgam-fly eval``: policies over seeded episodes in the batched world, as the paper's tables."""

from __future__ import annotations

import argparse
import time

from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from hgam_fly.argtypes import nonneg_int, positive_int, team
from hgam_fly.cli.common import METRIC_LABELS, console, fmt_stat, out, save_json
from hgam_fly.errors import PolicyError

# The paper's Table 2 (local view) and Table 3 (global view), for reference beside ours.
PAPER_TABLES = {
    "local": {
        "greedy": {"C": 0.333, "omega": 0.374, "upsilon": 0.273, "D": 0.127, "F": 0.590},
        "maddpg": {"C": 0.630, "omega": 0.633, "upsilon": 0.333, "D": 0.429, "F": 0.957},
        "maac": {"C": 0.185, "omega": 0.222, "upsilon": 0.042, "D": 0.521, "F": 0.500},
        "hgam": {"C": 0.928, "omega": 0.929, "upsilon": 0.298, "D": 0.613, "F": 0.969},
    },
    "global": {
        "greedy": {"C": 0.333, "omega": 0.374, "upsilon": 0.273, "D": 0.127, "F": 0.590},
        "maddpg": {"C": 0.492, "omega": 0.540, "upsilon": 0.305, "D": 0.403, "F": 0.905},
        "maac": {"C": 0.285, "omega": 0.136, "upsilon": 0.023, "D": 0.000, "F": 1.000},
        "hgam": {"C": 0.582, "omega": 0.610, "upsilon": 0.422, "D": 0.370, "F": 0.989},
    },
}


WORST = 3      # episodes listed under each table: the lowest C, with their seed and ending


def worst_episodes(result, n: int = WORST) -> list[dict]:
    """The ``n`` episodes of a PolicyResult with the lowest C: seed, C, how it ended, length."""
    rows = sorted(result.episodes, key=lambda r: (r.metrics["C"], r.seed))[:n]
    return [{"seed": int(r.seed), "C": float(r.metrics["C"]), "cause": r.cause, "length": int(r.length)} for r in rows]


def _worst_cell(result) -> str:
    return ", ".join(f"{w['C']:.2f} ({w['cause']}, seed {w['seed']})" for w in worst_episodes(result))


def _results_json(results: dict) -> dict:
    return {n: {**{k: {"mean": r.summary[k]["mean"], "ci95": r.summary[k]["ci95"]} for k in METRIC_LABELS},
                "mean_length": r.extra["mean_length"], "collisions": r.extra["collisions"],
                "depletions": r.extra["depletions"], "worst": worst_episodes(r)}
            for n, r in results.items()}


def cmd_eval(args: argparse.Namespace) -> int:
    from hgam_fly.evaluation.runner import evaluate
    from hgam_fly.profile import load_profile
    from hgam_fly.registry import make_policy, policy_profile

    names = [n.strip() for n in args.policy.split(",") if n.strip()]
    if not names:
        raise PolicyError("--policy names no policy: give one or more names, e.g. --policy hgam,greedy.")
    if args.family:
        return _eval_family(args, names)
    profile = load_profile(args.profile, team=args.uavs, view=args.view, layout=args.layout)
    # each policy on the observation layout it reads (the same worlds either way)
    profiles = [policy_profile(n, profile) for n in names]
    policies = [make_policy(n, p) for n, p in zip(names, profiles, strict=True)]  # fail on a bad name first
    results = {}
    started = time.perf_counter()
    with Progress(TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
                  TimeElapsedColumn(), console=console, transient=False) as bar:
        for name, policy, own in zip(names, policies, profiles, strict=True):
            task = bar.add_task(f"{name:>8} on {profile.name}", total=args.episodes)
            results[name] = evaluate(own, policy, args.episodes, seed=args.seed, batch=args.batch,
                                     progress=lambda n, t=task: bar.update(t, completed=n), motion=args.motion)
    wall = time.perf_counter() - started

    view = profile.observation.view
    table = Table(title=f"{profile.name} ({profile.team}, {view} view, {args.motion}): {args.episodes} episodes, "
                        f"seeds {args.seed}..{args.seed + args.episodes - 1}, mean ± 95% interval")
    table.add_column("metric ↑")
    for name in names:
        table.add_column(name, justify="right")
    paper = PAPER_TABLES[view] if profile.name.startswith("paper-2m1c") and str(profile.team) == "2m1c" else {}
    paper_cols = [n for n in names if n in paper]
    for name in paper_cols:
        table.add_column(f"paper {name}", justify="right", style="dim")
    for key, label in METRIC_LABELS.items():
        row = [label] + [fmt_stat(results[n].summary[key]) for n in names]
        row += [f"{paper[n][key]:.3f}" for n in paper_cols]
        table.add_row(*row)
    table.add_row("episode length", *[f"{results[n].extra['mean_length']:.0f}" for n in names],
                  *["" for _ in paper_cols])
    table.add_row("ended by collision / depletion",
                  *[f"{results[n].extra['collisions']:.0f} / {results[n].extra['depletions']:.0f}" for n in names],
                  *["" for _ in paper_cols])
    table.add_row(f"worst {WORST}: C (ending, seed)", *[_worst_cell(results[n]) for n in names],
                  *["" for _ in paper_cols])
    out.print(table)
    console.print(f"evaluated in {wall:.1f} s")

    if args.json:
        save_json(args.json, {
            "profile": profile.name, "team": str(profile.team), "view": view,
            "episodes": args.episodes, "seed": args.seed, "wall_s": round(wall, 3),
            "results": _results_json(results),
        })
    if args.plot:
        from hgam_fly.evaluation.plot import plot_traces

        traces = [results[n].trace for n in names if results[n].trace is not None]
        path = plot_traces(traces, args.plot, title=f"{profile.name}: episode seed {args.seed}")
        console.print(f"wrote {path}")
    return 0


def _eval_family(args: argparse.Namespace, names: list[str]) -> int:
    """``eval --family F``: episode s flies the family mission drawn from s, every policy the same."""
    from hgam_fly.env.family import FamilyPolicy
    from hgam_fly.evaluation.runner import evaluate_family
    from hgam_fly.family import load_family
    from hgam_fly.registry import BASELINES, make_policy

    family = load_family(args.family)
    padded = family.padded_profile()
    policies = [FamilyPolicy(lambda p, n=n: make_policy(n, p), name=n) if n in BASELINES else make_policy(n, padded)
                for n in names]
    results = {}
    started = time.perf_counter()
    with Progress(TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
                  TimeElapsedColumn(), console=console, transient=False) as bar:
        for name, policy in zip(names, policies, strict=True):
            task = bar.add_task(f"{name:>8} on family {family.name}", total=args.episodes)
            results[name] = evaluate_family(family, policy, args.episodes, seed=args.seed, batch=args.batch,
                                            progress=lambda n, t=task: bar.update(t, completed=n))
    wall = time.perf_counter() - started
    table = Table(title=f"family {family.name} (teams up to {family.max_team}): {args.episodes} missions, "
                        f"seeds {args.seed}..{args.seed + args.episodes - 1}, mean ± 95% interval")
    table.add_column("metric ↑")
    for name in names:
        table.add_column(name, justify="right")
    for key, label in METRIC_LABELS.items():
        table.add_row(label, *[fmt_stat(results[n].summary[key]) for n in names])
    table.add_row("ended by collision / depletion",
                  *[f"{results[n].extra['collisions']:.0f} / {results[n].extra['depletions']:.0f}" for n in names])
    table.add_row(f"worst {WORST}: C (ending, seed)", *[_worst_cell(results[n]) for n in names])
    out.print(table)
    console.print(f"evaluated in {wall:.1f} s")
    if args.json:
        save_json(args.json, {
            "family": family.name, "episodes": args.episodes, "seed": args.seed, "wall_s": round(wall, 3),
            "results": _results_json(results),
        })
    return 0


def add_commands(sub) -> None:
    ev = sub.add_parser("eval", help="evaluate policies over seeded episodes (the paper's tables)")
    ev.add_argument("--profile", default="paper-2m1c", help="shipped profile name or path to a YAML file")
    ev.add_argument("--policy", default="greedy,planner", help="comma-separated policy names")
    ev.add_argument("--episodes", type=positive_int, default=100)
    ev.add_argument("--seed", type=nonneg_int, default=0, help="first episode seed; episode i uses seed+i")
    ev.add_argument("--view", choices=("local", "global"), default=None, help="override the profile's view")
    ev.add_argument("--uavs", type=team, default=None, metavar="TEAM", help="team override, e.g. 2m1c or 4m2c")
    ev.add_argument("--layout", choices=("slots", "set"), default=None,
                    help="observation layout of the baselines (default: the profile's; learned policies always read "
                         "their own): set lets every UAV in view count, whatever the team")
    ev.add_argument("--family", default=None, metavar="NAME|FILE",
                    help="evaluate on a mission family instead of one profile: episode s flies the mission drawn "
                         "from seed s")
    ev.add_argument("--batch", type=positive_int, default=100, help="episodes run side by side")
    ev.add_argument("--motion", choices=("kinematic", "multirotor"), default="kinematic",
                    help="motion model: the paper's fixed steps, or the simulator's multirotor dynamics")
    ev.add_argument("--json", default=None, metavar="FILE", help="write the results as JSON")
    ev.add_argument("--plot", default=None, metavar="FILE", help="draw the first episode of each policy (PNG)")
    ev.set_defaults(func=cmd_eval)
