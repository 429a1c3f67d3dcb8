"""hgam-fly: learn and fly real-time coordination of mission and charging UAV teams.

    hgam-fly sim --uavs 2m1c                 # the whole mission over MAVLink, one agent per UAV
    hgam-fly eval --profile paper-2m1c --policy greedy,planner --episodes 100 --seed 0
    hgam-fly train --profile paper-2m1c --algo hgam --seed 0
    hgam-fly export --checkpoint runs/RUN --out policies/paper-2m1c-hgam
    hgam-fly sim --no-agents --uavs 2m1c     # the vehicles alone, for any MAVLink client
    hgam-fly fly --connect udpin://0.0.0.0:14540 --role muav --index 0 --arm   # PX4 SITL or a real vehicle
    hgam-fly bench env|sim|learner|agent|safety|gap|relay
    hgam-fly profiles

Errors we raise on purpose (:class:`hgam_fly.errors.HgamFlyError`) are printed as one sentence
and exit with status 2; anything else is a bug and keeps its traceback.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from hgam_fly.errors import HgamFlyError

console = Console(stderr=True)
out = Console()

METRIC_LABELS = {"C": "C", "omega": "ω", "upsilon": "υ", "D": "D", "F": "F"}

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


def write_json(path: str, obj, default=None) -> None:
    """Write ``obj`` as indented JSON at ``path`` (folders made as needed; NaN kept as NaN)."""
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    Path(path).write_text(json.dumps(obj, indent=2, allow_nan=True, default=default) + "\n")


def _fmt(stat: dict) -> str:
    mean, ci = stat["mean"], stat["ci95"]
    if math.isnan(mean):
        return "n/a"
    return f"{mean:.3f}" if math.isnan(ci) else f"{mean:.3f} ± {ci:.3f}"


def cmd_eval(args: argparse.Namespace) -> int:
    from hgam_fly.baselines import make_policy
    from hgam_fly.evaluation.runner import evaluate
    from hgam_fly.profile import load_profile

    profile = load_profile(args.profile, team=args.uavs, view=args.view)
    names = [n.strip() for n in args.policy.split(",") if n.strip()]
    policies = [make_policy(n, profile) for n in names]  # fail on a bad name before running
    results = {}
    started = time.perf_counter()
    with Progress(TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
                  TimeElapsedColumn(), console=console, transient=False) as bar:
        for name, policy in zip(names, policies, strict=True):
            task = bar.add_task(f"{name:>8} on {profile.name}", total=args.episodes)
            results[name] = evaluate(profile, policy, args.episodes, seed=args.seed, batch=args.batch,
                                     progress=lambda n, t=task: bar.update(t, completed=n), motion=args.motion)
    wall = time.perf_counter() - started

    view = profile.observation.view
    table = Table(title=f"{profile.name} ({profile.team}, {view} view, {args.motion}): {args.episodes} episodes, "
                        f"seeds {args.seed}..{args.seed + args.episodes - 1}, mean ± 95% interval")
    table.add_column("metric ↑")
    for name in names:
        table.add_column(name, justify="right")
    paper = PAPER_TABLES[view] if profile.name.startswith("paper-2m1c") else {}
    paper_cols = [n for n in names if n in paper]
    for name in paper_cols:
        table.add_column(f"paper {name}", justify="right", style="dim")
    for key, label in METRIC_LABELS.items():
        row = [label] + [_fmt(results[n].summary[key]) for n in names]
        row += [f"{paper[n][key]:.3f}" for n in paper_cols]
        table.add_row(*row)
    table.add_row("episode length", *[f"{results[n].extra['mean_length']:.0f}" for n in names],
                  *["" for _ in paper_cols])
    table.add_row("ended by collision / depletion",
                  *[f"{results[n].extra['collisions']:.0f} / {results[n].extra['depletions']:.0f}" for n in names],
                  *["" for _ in paper_cols])
    out.print(table)
    console.print(f"evaluated in {wall:.1f} s")

    if args.json:
        payload = {
            "profile": profile.name, "team": str(profile.team), "view": view,
            "episodes": args.episodes, "seed": args.seed, "wall_s": round(wall, 3),
            "results": {
                n: {**{k: {"mean": r.summary[k]["mean"], "ci95": r.summary[k]["ci95"]} for k in METRIC_LABELS},
                    "mean_length": r.extra["mean_length"], "collisions": r.extra["collisions"],
                    "depletions": r.extra["depletions"]}
                for n, r in results.items()
            },
        }
        write_json(args.json, payload)
        console.print(f"wrote {args.json}")
    if args.plot:
        from hgam_fly.evaluation.plot import plot_traces

        traces = [results[n].trace for n in names if results[n].trace is not None]
        path = plot_traces(traces, args.plot, title=f"{profile.name}: episode seed {args.seed}")
        console.print(f"wrote {path}")
    return 0


def cmd_train(args: argparse.Namespace) -> int:
    try:
        import torch  # noqa: F401
    except ImportError:
        console.print("[red]error:[/red] training needs PyTorch: pip install 'hgam-fly[train]' "
                      "(and the torch build for your machine).")
        return 2
    import signal

    from hgam_fly.learning.train import RECIPE, SCRATCH_BUDGET, TrainConfig, apply_setting, train

    def stop(signum, frame):
        raise KeyboardInterrupt

    # A run started in the background (nohup ... &) inherits an ignored SIGINT: make `kill` (TERM)
    # and Ctrl-C both end it through the trainer's finally, which writes a last checkpoint.
    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    out_dir = args.out or f"runs/{args.profile}-{args.algo}-s{args.seed}"
    tuning = {k: v for k, v in (("noise_start", args.noise_start), ("updates_per_step", args.updates_per_step))
              if v is not None}
    recipe = {} if (args.from_scratch or args.demo) else dict(RECIPE)
    budget = args.budget if args.budget is not None else recipe.pop("budget", SCRATCH_BUDGET)
    recipe.pop("budget", None)
    cfg = TrainConfig(profile=args.profile, algo=args.algo, seed=args.seed, budget=budget, out=out_dir,
                      view=args.view, team=args.uavs, num_envs=args.num_envs, demo_policy=args.demo,
                      **{**recipe, **tuning})
    try:
        for item in args.set:
            apply_setting(cfg, item)
    except ValueError as exc:
        console.print(f"[red]error:[/red] --set: {exc}")
        return 2
    with Progress(TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
                  TextColumn("{task.fields[status]}"), TimeElapsedColumn(), console=console) as bar:
        task = bar.add_task(f"{args.algo} on {args.profile}", total=budget, status="collecting")

        def show(tr, row):
            bar.update(task, completed=tr.env_steps, status=(
                f"C {row['charts/C']:.3f}  len {row['charts/episode_length']:.0f}  "
                f"R_muav {row['charts/return_muav']:.1f}  R_cuav {row['charts/return_cuav']:.1f}  "
                f"ep {tr.episodes}  upd {tr.updates}"))
            if "validation/C" in row:
                console.print(f"validation at {tr.env_steps} env steps ({tr.wall / 60:.1f} min): deterministic C "
                              f"{row['validation/C']:.3f}  D {row['validation/D']:.3f}  F {row['validation/F']:.3f}"
                              f"  (best {tr.best_validation:.3f})")

        def dagger_round(tr, r, share):
            row = tr.recent
            c_mean = sum(x["C"] for x in row) / max(len(row), 1)
            bar.update(task, completed=tr.env_steps, status=f"DAgger round {r}: C {c_mean:.3f}")
            console.print(f"DAgger round {r}: learner acts in {share:.0%} of steps, C {c_mean:.3f} "
                          f"over {len(row)} episodes, {tr.env_steps} env steps")

        tr = train(cfg, resume=args.resume, progress=show, dagger_log=dagger_round)
        bar.update(task, completed=tr.env_steps)
    console.print(f"run folder: {out_dir} (progress.csv, checkpoint.pt); {tr.episodes} episodes, "
                  f"{tr.updates} updates, {tr.wall:.0f} s")
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    from hgam_fly.learning.export import export_actors

    manifest = export_actors(args.checkpoint, args.out, profile_name=args.profile, parity_samples=args.samples)
    out.print(f"exported {', '.join(manifest['files'])} and manifest.json to {args.out}")
    out.print(f"parity: max |eager - scripted| = {manifest['parity_max_abs_diff']:.2e} over "
              f"{manifest['parity_samples']} recorded observations (tolerance 1e-05)")
    return 0


def cmd_bench_env(args: argparse.Namespace) -> int:
    from hgam_fly.bench.env_bench import format_bench, run_env_bench

    result = run_env_bench(profile=args.profile, num_envs=args.num_envs, steps=args.steps,
                           with_vmas=not args.no_vmas, seed=args.seed)
    out.print(format_bench(result))
    if args.json:
        write_json(args.json, result)
        console.print(f"wrote {args.json}")
    return 0


def cmd_bench_learner(args: argparse.Namespace) -> int:
    from hgam_fly.bench.learner_bench import format_learner_bench, run_learner_bench

    algos = ("hgam", "maddpg", "maac") if args.algo == "all" else (args.algo,)
    results = {}
    for algo in algos:
        results[algo] = run_learner_bench(algo=algo, batch=args.batch, updates=args.updates, profile=args.profile)
        out.print(format_learner_bench(results[algo]))
    if args.json:
        write_json(args.json, results)
    return 0


def cmd_bench_agent(args: argparse.Namespace) -> int:
    from hgam_fly.bench.agent_bench import format_agent_bench, run_agent_bench

    results = []
    for policy in args.policy.split(","):
        result = run_agent_bench(policy=policy, profile=args.profile, seed=args.seed, mission=args.mission,
                                 steps=args.steps, cpu=args.cpu, idle_s=args.idle_ms / 1e3)
        out.print(format_agent_bench(result), highlight=False, markup=False, soft_wrap=True)
        results.append(result)
    result = results[0] if len(results) == 1 else results
    if args.json:
        write_json(args.json, result)
    return 0


def cmd_bench_safety(args: argparse.Namespace) -> int:
    from hgam_fly.bench.safety_bench import format_safety_bench, run_safety_bench

    results = []
    for motion in args.motion.split(","):
        result = run_safety_bench(episodes=args.episodes, motion=motion, profile=args.profile, seed=args.seed,
                                  batch=args.batch, hold_steps=args.hold_steps)
        out.print(format_safety_bench(result), highlight=False, markup=False, soft_wrap=True)
        results.append(result)
    if args.json:
        write_json(args.json, results)
    return 0


def cmd_bench_gap(args: argparse.Namespace) -> int:
    from hgam_fly.bench.gap_bench import format_gap_bench, run_gap_bench

    result = run_gap_bench(policy=args.policy, profile=args.profile, episodes=args.episodes, seed=args.seed,
                           progress=lambda line: console.print(f"  {line}", highlight=False),
                           decompose=not args.no_decompose)
    out.print(format_gap_bench(result), highlight=False, markup=False, soft_wrap=True)
    if args.json:
        write_json(args.json, result)
    return 0


def cmd_bench_relay(args: argparse.Namespace) -> int:
    from hgam_fly.bench.relay_bench import format_relay_bench, run_relay_bench

    result = run_relay_bench(range(args.seed, args.seed + args.seeds), policy=args.policy, profile=args.profile,
                             loss=args.loss, latency_s=args.latency,
                             progress=lambda line: console.print(f"  {line}", highlight=False))
    out.print(format_relay_bench(result), highlight=False, markup=False, soft_wrap=True)
    if args.json:
        write_json(args.json, result)
    return 0


def cmd_curves(args: argparse.Namespace) -> int:
    from hgam_fly.learning.curves import plot_training_curves

    path = plot_training_curves(args.runs, args.out, labels=args.labels.split(",") if args.labels else None)
    console.print(f"wrote {path}")
    return 0


def cmd_sim(args: argparse.Namespace) -> int:
    """``hgam-fly sim``: with ``--no-agents`` the vehicles alone; otherwise the whole mission flown
    over MAVLink by one agent process per UAV (lockstep unless ``--realtime``)."""
    if args.no_agents:
        if args.relay_loss is not None or args.relay_latency is not None:
            raise HgamFlyError("--relay-loss and --relay-latency degrade the team relay between flying agents; "
                               "drop them with --no-agents (the vehicles alone keep the nominal relay).")
        from hgam_fly.sim.runner import cmd_sim as run

        return run(args)
    from hgam_fly.agent.launcher import AgentLauncher

    AgentLauncher().prepare()   # the agents' fork server loads their modules while this process loads its own
    from hgam_fly.agent.team import fly_mission
    from hgam_fly.profile import load_profile

    profile_name = args.profile or "paper-2m1c"
    profile = load_profile(profile_name)
    if args.uavs is not None and args.uavs.replace(" ", "").lower() != str(profile.team):
        raise HgamFlyError(f"--uavs {args.uavs}: profile {profile.name!r} flies {profile.team}; flying agents for "
                           "another team needs a profile of that team (pass --profile FILE).")
    policy = args.policy
    if policy is None:
        from hgam_fly.runtime.actors import shipped_policy_dir

        policy = "hgam" if shipped_policy_dir("hgam", profile) is not None else "greedy"
        if policy == "greedy":
            console.print("[yellow]no trained HGAM policy is shipped for this profile yet: flying the greedy "
                          "baseline[/yellow]")
    summaries = []
    for episode in range(args.episodes):
        seed = args.seed + episode
        console.print(f"[bold]{profile.name}[/bold] episode seed {seed}: {profile.team} team, policy {policy}, "
                      f"{'real time' if args.realtime else 'lockstep'}; starting vehicles and agents ...")

        def progress(sim) -> None:
            if sim.mission is not None:
                console.print(f"  {sim.mission.status()}", highlight=False)

        relay = {k: v for k, v in (("relay_loss", args.relay_loss), ("relay_latency_s", args.relay_latency))
                 if v is not None}
        result = fly_mission(profile_name, policy=policy, seed=seed, lockstep=not args.realtime, **relay,
                             tlog_dir=args.tlog_dir, world=args.world, airframe=args.airframe, progress=progress)
        m = result.metrics
        out.print(f"episode seed {seed}: {result.steps}/{result.max_steps} steps, {result.cause or 'ended'}; "
                  + "  ".join(f"{METRIC_LABELS[k]} {m[k]:.3f}" for k in METRIC_LABELS)
                  + f"  ({result.wall_s:.1f} s wall, flight {result.flight_wall_s:.1f} s)")
        if result.trace is not None:
            from hgam_fly.evaluation.plot import plot_traces

            path = plot_traces([result.trace], result.run_dir / "trajectory.png",
                               title=f"{profile.name} over MAVLink: {policy}, episode seed {seed}")
            console.print(f"  run folder {result.run_dir}: metrics.json, trajectory.png, one .tlog per vehicle "
                          f"({path.name})")
        summaries.append({"seed": seed, "steps": result.steps, "cause": result.cause, "metrics": m,
                          "wall_s": result.wall_s, "run_dir": str(result.run_dir)})
    if args.json:
        from hgam_fly.world.metrics import summarize

        payload = {"profile": profile.name, "policy": policy, "episodes": summaries,
                   "summary": summarize([e["metrics"] for e in summaries])}
        write_json(args.json, payload)
        console.print(f"wrote {args.json}")
    return 0


def cmd_agent(args: argparse.Namespace) -> int:
    from hgam_fly.agent.cli import cmd_agent as run

    return run(args)


def cmd_fly(args: argparse.Namespace) -> int:
    from hgam_fly.agent.cli import cmd_fly as run

    return run(args)


def cmd_bench_sim(args: argparse.Namespace) -> int:
    from hgam_fly.bench.link_bench import format_link_bench, run_link_bench
    from hgam_fly.bench.sim_bench import format_sim_bench, run_fleet_bench, step_response

    fleet = run_fleet_bench(n_vehicles=args.vehicles, seconds=args.seconds)
    step = step_response()
    out.print(format_sim_bench(fleet, step))
    link = run_link_bench(fuzz_frames=args.fuzz_frames, lockstep_steps=args.lockstep_steps,
                          realtime_s=args.realtime_s, n_vehicles=args.vehicles)
    out.print(format_link_bench(link))
    if args.json:
        payload = {"fleet": fleet, "step_response": {k: v for k, v in step.items() if not hasattr(v, "tolist")},
                   **link}
        write_json(args.json, payload, default=float)
    return 0


def cmd_profiles(args: argparse.Namespace) -> int:
    from hgam_fly.profile import load_profile
    from hgam_fly.resources import shipped_profiles

    table = Table(title="shipped mission profiles")
    for col in ("name", "team", "view", "workspace", "PoIs", "steps", "events", "description"):
        table.add_column(col)
    for name in shipped_profiles():
        p = load_profile(name)
        w, h, z = p.world.size
        table.add_row(name, str(p.team), p.observation.view, f"{w:g}x{h:g}x{z:g}", str(p.pois.count),
                      str(p.world.max_steps), str(len(p.events)), p.description)
    out.print(table)
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="hgam-fly", description=__doc__.split("\n")[0],
                                     epilog="\n".join(__doc__.split("\n")[2:10]),
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)

    ev = sub.add_parser("eval", help="evaluate policies over seeded episodes (the paper's tables)")
    ev.add_argument("--profile", default="paper-2m1c", help="shipped profile name or path to a YAML file")
    ev.add_argument("--policy", default="greedy,planner", help="comma-separated policy names")
    ev.add_argument("--episodes", type=int, default=100)
    ev.add_argument("--seed", type=int, default=0, help="first episode seed; episode i uses seed+i")
    ev.add_argument("--view", choices=("local", "global"), default=None, help="override the profile's view")
    ev.add_argument("--uavs", default=None, metavar="TEAM", help="team override, e.g. 2m1c or 4m2c")
    ev.add_argument("--batch", type=int, default=100, help="episodes run side by side")
    ev.add_argument("--motion", choices=("kinematic", "multirotor"), default="kinematic",
                    help="motion model: the paper's fixed steps, or the simulator's multirotor dynamics")
    ev.add_argument("--json", default=None, metavar="FILE", help="write the results as JSON")
    ev.add_argument("--plot", default=None, metavar="FILE", help="draw the first episode of each policy (PNG)")
    ev.set_defaults(func=cmd_eval)

    tr = sub.add_parser("train", help="train HGAM or a learned baseline in the batched env")
    tr.add_argument("--profile", default="paper-2m1c")
    tr.add_argument("--algo", choices=("hgam", "maddpg", "maac"), default="hgam")
    tr.add_argument("--seed", type=int, default=0)
    tr.add_argument("--budget", type=int, default=None,
                    help="env steps to collect (worlds x steps); default 450k (the recipe), 2M --from-scratch")
    tr.add_argument("--out", default=None, help="run folder (default runs/PROFILE-ALGO-sSEED)")
    tr.add_argument("--view", choices=("local", "global"), default=None)
    tr.add_argument("--uavs", default=None, metavar="TEAM")
    tr.add_argument("--num-envs", type=int, default=16)
    tr.add_argument("--resume", action="store_true", help="continue from the run folder's last checkpoint")
    tr.add_argument("--noise-start", type=float, default=None,
                    help="exploration noise (std of the Gaussian on the heading) at the start, decaying to 0.05 "
                         "(default 0.5)")
    tr.add_argument("--updates-per-step", type=float, default=None,
                    help="learner updates per batched env step (default 1)")
    tr.add_argument("--demo", choices=("greedy", "planner"), default=None,
                    help="start from demonstrations of a baseline (behaviour cloning, then RL; see docs/learning.md)")
    tr.add_argument("--from-scratch", action="store_true",
                    help="pure RL from random actors, without the recipe's DAgger warm start from the greedy-cover "
                         "teacher and its imitation term (see docs/learning.md)")
    tr.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                    help="any other training setting, e.g. --set bc_floor=0.1 --set ddpg.lr_actor=5e-5 "
                         "(fields of hgam_fly.learning.train.TrainConfig; repeatable)")
    tr.set_defaults(func=cmd_train)

    ex = sub.add_parser("export", help="turn a training run's actors into TorchScript files and a manifest")
    ex.add_argument("--checkpoint", required=True, help="run folder or checkpoint.pt")
    ex.add_argument("--out", required=True, help="folder to write muav.pt, cuav.pt, manifest.json")
    ex.add_argument("--profile", default=None, help="profile (default: the run's)")
    ex.add_argument("--samples", type=int, default=10_000, help="recorded observations for the parity check")
    ex.set_defaults(func=cmd_export)

    bench = sub.add_parser("bench", help="benchmarks that print figures")
    bsub = bench.add_subparsers(dest="what", required=True)
    be = bsub.add_parser("env", help="batched env throughput, side by side with VMAS navigation")
    be.add_argument("--profile", default="paper-2m1c")
    be.add_argument("--num-envs", type=int, default=1024)
    be.add_argument("--steps", type=int, default=200)
    be.add_argument("--seed", type=int, default=0)
    be.add_argument("--no-vmas", action="store_true", help="skip the VMAS comparison")
    be.add_argument("--json", default=None, metavar="FILE")
    be.set_defaults(func=cmd_bench_env)

    bl = bsub.add_parser("learner", help="learner updates per second and where the time goes")
    bl.add_argument("--algo", choices=("hgam", "maddpg", "maac", "all"), default="hgam")
    bl.add_argument("--profile", default="paper-2m1c")
    bl.add_argument("--batch", type=int, default=128)
    bl.add_argument("--updates", type=int, default=200)
    bl.add_argument("--json", default=None, metavar="FILE")
    bl.set_defaults(func=cmd_bench_learner)

    ba = bsub.add_parser("agent", help="agent decision latency (perception + policy + safety), one core or a mission")
    ba.add_argument("--policy", default="greedy", metavar="greedy|hgam|PATH[,...]",
                    help="comma-separated: greedy, random, hgam (shipped, else exported from the committed checkpoint) "
                         "or an exported actor folder")
    ba.add_argument("--profile", default="paper-2m1c")
    ba.add_argument("--seed", type=int, default=0)
    ba.add_argument("--steps", type=int, default=700, help="mission steps of the one-core run")
    ba.add_argument("--cpu", type=int, default=1, help="the CPU the one-core run pins itself to")
    ba.add_argument("--idle-ms", type=float, default=2.0,
                    help="one-core run: wait this long before each decision, as an agent blocks on its link "
                         "(0: back to back, caches warm)")
    ba.add_argument("--mission", action="store_true",
                    help="time the decisions inside one whole mission over MAVLink (agents beside the simulator)")
    ba.add_argument("--json", default=None, metavar="FILE")
    ba.set_defaults(func=cmd_bench_agent)

    bsf = bsub.add_parser("safety", help="collisions of random flyers with the safety layer off and on (batched world)")
    bsf.add_argument("--episodes", type=int, default=200)
    bsf.add_argument("--motion", default="kinematic,multirotor", metavar="kinematic|multirotor[,...]",
                     help="the batched world's motion model(s)")
    bsf.add_argument("--hold-steps", type=int, default=1,
                     help="hold each random action this many steps (1: a new draw every step)")
    bsf.add_argument("--profile", default="paper-2m1c")
    bsf.add_argument("--seed", type=int, default=0, help="first episode seed")
    bsf.add_argument("--batch", type=int, default=50, help="episodes run side by side")
    bsf.add_argument("--json", default=None, metavar="FILE")
    bsf.set_defaults(func=cmd_bench_safety)

    bg = bsub.add_parser("gap", help="the sim-to-loop gap: eval and sim of one policy on the same seeds")
    bg.add_argument("--policy", default="greedy")
    bg.add_argument("--profile", default="paper-2m1c")
    bg.add_argument("--episodes", type=int, default=20)
    bg.add_argument("--seed", type=int, default=0, help="first episode seed")
    bg.add_argument("--no-decompose", action="store_true",
                    help="skip the batched runs with the safety layer (where the gap comes from)")
    bg.add_argument("--json", default=None, metavar="FILE")
    bg.set_defaults(func=cmd_bench_gap)

    br = bsub.add_parser("relay", help="the team relay degraded: the same seeds flown nominal and lossy/late")
    br.add_argument("--seeds", type=int, default=5, help="episode seeds --seed .. --seed+N-1")
    br.add_argument("--seed", type=int, default=0, help="first episode seed")
    br.add_argument("--policy", default="greedy")
    br.add_argument("--profile", default="paper-2m1c")
    br.add_argument("--loss", type=float, default=0.3, help="fraction of relay copies lost")
    br.add_argument("--latency", type=float, default=0.3, help="relay latency, seconds")
    br.add_argument("--json", default=None, metavar="FILE")
    br.set_defaults(func=cmd_bench_relay)

    cu = sub.add_parser("curves", help="training curves of run folders (C, episode length, reward; paper Fig. 6)")
    cu.add_argument("runs", nargs="+", help="run folders written by `hgam-fly train`")
    cu.add_argument("--out", required=True, help="PNG to write")
    cu.add_argument("--labels", default=None, help="comma-separated labels (default: each run's algorithm)")
    cu.set_defaults(func=cmd_curves)

    bs = bsub.add_parser("sim", help="simulator figures: step response, fleet speed, lockstep, jitter, fuzz")
    bs.add_argument("--vehicles", type=int, default=64)
    bs.add_argument("--seconds", type=float, default=10.0, help="simulated seconds of the fleet benchmark")
    bs.add_argument("--fuzz-frames", type=int, default=100_000)
    bs.add_argument("--lockstep-steps", type=int, default=3000)
    bs.add_argument("--realtime-s", type=float, default=10.0)
    bs.add_argument("--json", default=None, metavar="FILE")
    bs.set_defaults(func=cmd_bench_sim)

    sm = sub.add_parser("sim", help="the multirotor simulator: one PX4-style MAVLink endpoint per UAV")
    from hgam_fly.sim.runner import add_sim_arguments

    add_sim_arguments(sm)
    sm.add_argument("--policy", default=None, metavar="greedy|random|hgam|PATH",
                    help="the agents' policy (default: the shipped HGAM policy, else greedy)")
    sm.add_argument("--episodes", type=int, default=1, help="missions to fly, seeds --seed, --seed+1, ...")
    sm.add_argument("--realtime", action="store_true", help="fly in real time instead of lockstep")
    sm.add_argument("--relay-loss", type=float, default=None, metavar="FRACTION",
                    help="fraction of team-relay copies lost (default: the simulator's nominal relay, no loss)")
    sm.add_argument("--relay-latency", type=float, default=None, metavar="SECONDS",
                    help="team-relay latency (default: the simulator's nominal 50 ms)")
    sm.add_argument("--json", default=None, metavar="FILE", help="write every episode's metrics as JSON")
    sm.set_defaults(func=cmd_sim)

    ag = sub.add_parser("agent", help="one flying agent: perception, policy, safety layer, MAVLink setpoints")
    from hgam_fly.agent.cli import add_agent_arguments

    add_agent_arguments(ag)
    ag.set_defaults(func=cmd_agent)

    fl = sub.add_parser("fly", help="the agent against an external autopilot (PX4 SITL or real), shadow mission")
    from hgam_fly.agent.cli import add_fly_arguments

    add_fly_arguments(fl)
    fl.set_defaults(func=cmd_fly)

    pr = sub.add_parser("profiles", help="list the shipped mission profiles")
    pr.set_defaults(func=cmd_profiles)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except HgamFlyError as err:
        console.print(f"[red]error:[/red] {err}")
        return 2
    except KeyboardInterrupt:
        console.print("interrupted")
        return 130


if __name__ == "__main__":
    sys.exit(main())
