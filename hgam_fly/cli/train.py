"""``hgam-fly train``, ``sweep``, ``export`` and ``curves``: learning a team (one seed, several, a
search over settings), exporting its actors, its curves."""

from __future__ import annotations

import argparse
from pathlib import Path

from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from hgam_fly.argtypes import nonneg_int, positive_float, positive_int, seed_list, team
from hgam_fly.cli.common import console, fmt_metric, out, save_json

SHIELD_STAGES = ("flight", "steering")   # hgam_fly.baselines.shield.STAGES, without importing numba here


def cmd_train(args: argparse.Namespace) -> int:
    try:
        import torch  # noqa: F401
    except ImportError:
        console.print("[red]error:[/red] training needs PyTorch: pip install 'hgam-fly[train]' "
                      "(and the torch build for your machine).")
        return 2
    import signal

    from hgam_fly.learning.config import RECIPE, SCRATCH_BUDGET, TrainConfig, apply_setting
    from hgam_fly.learning.train import train

    def stop(signum, frame):
        raise KeyboardInterrupt

    # A run started in the background (nohup ... &) inherits an ignored SIGINT: make `kill` (TERM)
    # and Ctrl-C both end it through the trainer's finally, which writes a last checkpoint.
    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    if args.ray is not None and args.seeds is None and not args.rollout_workers:
        console.print("[red]error:[/red] --ray runs several seeds (--seeds 0,1,2) or rollout workers "
                      "(--rollout-workers N); give one of them")
        return 2
    what = f"family-{Path(args.family).stem}" if args.family else args.profile
    if args.seeds is not None:
        out_dir = args.out or f"runs/{what}-{args.algo}-seeds"
    else:
        out_dir = args.out or f"runs/{what}-{args.algo}-s{args.seed}"
    tuning = {k: v for k, v in (("noise_start", args.noise_start), ("updates_per_step", args.updates_per_step))
              if v is not None}
    recipe = {} if (args.from_scratch or args.demo) else dict(RECIPE)
    budget = args.budget if args.budget is not None else recipe.pop("budget", SCRATCH_BUDGET)
    recipe.pop("budget", None)
    cfg = TrainConfig(profile=args.profile, algo=args.algo, seed=args.seed, budget=budget, out=out_dir,
                      view=args.view, team=args.uavs, layout=args.layout, family=args.family, num_envs=args.num_envs,
                      demo_policy=args.demo,
                      device=args.device, **{**recipe, **tuning})
    if args.rollout_workers:
        cfg.rollout_workers = args.rollout_workers
        cfg.ray_address = args.ray or "local"
    try:
        for item in args.set:
            apply_setting(cfg, item)
    except ValueError as exc:
        console.print(f"[red]error:[/red] --set: {exc}")
        return 2
    if args.seeds is not None:
        return _train_seeds(cfg, args, out_dir)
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

        def started(tr):
            for note in tr.budget_notes:
                console.print(f"[dim]budget of {tr.cfg.budget:,} env steps: {note}[/dim]", highlight=False)

        tr = train(cfg, resume=args.resume, progress=show, dagger_log=dagger_round, on_start=started)
        bar.update(task, completed=tr.env_steps)
    console.print(f"run folder: {out_dir} (progress.csv, checkpoint.pt); {tr.episodes} episodes, "
                  f"{tr.updates} updates, {tr.wall:.0f} s")
    return 0


def _train_seeds(cfg, args: argparse.Namespace, out_dir: str) -> int:
    """``--seeds``: one run per seed (Ray tasks with ``--ray``), one progress line each, a summary."""
    from hgam_fly.learning.seeds import run_seeds

    where = "one after another in this process" if args.ray is None else f"as Ray tasks ({args.ray})"
    console.print(f"{len(args.seeds)} seeds of {args.algo} on {args.profile}, {cfg.budget:,} env steps each, {where}; "
                  f"run folders {out_dir}/seed-<s>/")
    with Progress(TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
                  TextColumn("{task.fields[status]}"), TimeElapsedColumn(), console=console) as bar:
        tasks = {s: bar.add_task(f"seed {s}", total=cfg.budget, status="waiting") for s in args.seeds}

        def show(statuses: dict[int, dict]) -> None:
            for s, st in statuses.items():
                c = st.get("C")
                status = st.get("phase", "waiting") + (f"  C {c:.3f}" if isinstance(c, float) else "")
                bar.update(tasks[s], completed=st.get("env_steps", 0), status=status)

        summary = run_seeds(cfg, args.seeds, out_dir, ray=args.ray, resume=args.resume, show=show,
                            cpus_per_seed=args.cpus_per_seed)
    for s, rec in summary["seeds"].items():
        out.print(f"seed {s}: validation C {rec['C']:.3f}  ω {rec['omega']:.3f}  υ {rec['upsilon']:.3f}  "
                  f"D {fmt_metric(rec['D'])}  F {rec['F']:.3f}  "
                  f"({rec['env_steps']:,} env steps, {rec['wall_s']:.0f} s)")
    console.print(f"summary: {out_dir}/summary.json")
    return 0


def cmd_sweep(args: argparse.Namespace) -> int:
    from hgam_fly.learning.sweep import load_sweep, run_sweep, verdict

    sweep = load_sweep(args.file)           # a bad file fails here, before Ray starts
    out_dir = args.out or f"runs/sweep-{Path(args.file).stem}"
    console.print(f"sweep {args.file}: {sweep.trials} trials of {sweep.algo} on {sweep.profile}, "
                  f"{sweep.budget:,} env steps each, {len(sweep.space)} settings searched "
                  f"({', '.join(sweep.space)}), {sweep.search} search, on Ray ({args.ray}); {out_dir}/")
    rows = run_sweep(sweep, out_dir, ray=args.ray,
                     show=lambda line: console.print(f"  {line}", highlight=False))
    for k, r in enumerate(rows[:10], 1):
        settings = ", ".join(f"{n} {r[f'set:{n}']}" for n in sweep.space)
        out.print(f"{k:2d}. {fmt_metric(r['best_validation_C'])}  {settings}"
                  f"{'  (default)' if r['default'] else ''}{'  (stopped early)' if r['stopped_early'] else ''}")
    out.print(verdict(rows))
    console.print(f"leaderboard: {out_dir}/leaderboard.md and .csv; best trial's run folder: {out_dir}/best/")
    if args.json:
        save_json(args.json, {"sweep": sweep.model_dump(), "verdict": verdict(rows), "leaderboard": rows})
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    from hgam_fly.learning.export import export_actors

    manifest = export_actors(args.checkpoint, args.out, profile_name=args.profile, parity_samples=args.samples,
                             max_uavs=args.max_uavs, shield=args.shield)
    out.print(f"exported {', '.join(manifest['files'])} and manifest.json to {args.out}")
    out.print(f"parity: max |eager - scripted| = {manifest['parity_max_abs_diff']:.2e} over "
              f"{manifest['parity_samples']} recorded observations (tolerance 1e-05)")
    return 0


def cmd_select(args: argparse.Namespace) -> int:
    from rich.table import Table

    from hgam_fly.learning.select import candidates, select_checkpoint

    total = sum(len(candidates(Path(r))) for r in args.runs)
    with Progress(TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
                  TimeElapsedColumn(), console=console, transient=False) as bar:
        task = bar.add_task(f"checkpoints on {args.validation_episodes} validation episodes", total=total)
        report = select_checkpoint(args.runs, episodes=args.validation_episodes, seed=args.seed, rule=args.rule,
                                   shield=args.shield,
                                   progress=lambda done, _t, _row: bar.update(task, completed=done))
    lo, hi = report["seeds"]
    how = ("highest C, then fewest failed missions, then highest F" if args.rule == "c" else
           "largest min(C / 0.93, ω / 0.93, D / 0.61, F / 0.97)")
    table = Table(title=f"checkpoints ranked on validation seeds {lo}..{hi}: {how}")
    for col in ("checkpoint", "env steps", "C", "F", "D", "collisions / depletions"):
        table.add_column(col, justify="left" if col == "checkpoint" else "right")
    for row in report["rows"]:
        path = Path(row["checkpoint"])
        # run/checkpoint: the whole path would be cut short in the column
        table.add_row(f"{path.parent.name}/{path.name}", f"{row['env_steps']:,}",
                      f"{row['C']:.3f} ± {row['C_ci95']:.3f}",
                      f"{row['F']:.3f}", f"{row['D']:.3f}", f"{row['collisions']} / {row['depletions']}")
    out.print(table)
    best = report["best"]
    out.print(f"selected: {best['checkpoint']} (C {best['C']:.3f})")
    if args.json:
        save_json(args.json, report)
    if args.export:
        from hgam_fly.learning.export import export_actors

        export_actors(best["checkpoint"], args.export, max_uavs=args.max_uavs, shield=args.shield)
        out.print(f"exported it to {args.export}")
    return 0


def cmd_curves(args: argparse.Namespace) -> int:
    from hgam_fly.learning.curves import plot_training_curves

    path = plot_training_curves(args.runs, args.out, labels=args.labels.split(",") if args.labels else None)
    console.print(f"wrote {path}")
    return 0


def add_commands(sub) -> None:
    tr = sub.add_parser("train", help="train HGAM or a learned baseline in the batched env")
    tr.add_argument("--profile", default="paper-2m1c")
    tr.add_argument("--algo", choices=("hgam", "maddpg", "maac"), default="hgam")
    tr.add_argument("--seed", type=nonneg_int, default=0)
    tr.add_argument("--seeds", type=seed_list, default=None, metavar="S,S,...",
                    help="several runs of the same recipe, one per seed (0,1,2 or 0-4), in OUT/seed-<s>/, with "
                         "OUT/summary.json; one after another, or as Ray tasks with --ray")
    tr.add_argument("--ray", nargs="?", const="local", default=None, metavar="ADDRESS",
                    help="run --seeds as Ray tasks: local (default: a Ray instance on this machine), auto (the "
                         "cluster of RAY_ADDRESS) or HOST:PORT; needs pip install 'hgam-fly[ray]'")
    tr.add_argument("--rollout-workers", type=nonneg_int, default=0, metavar="N",
                    help="collect the RL phase on N Ray rollout actors of --num-envs worlds each, feeding this "
                         "process's learner (on Ray at --ray, default local); see hgam-fly bench rollouts")
    tr.add_argument("--cpus-per-seed", type=positive_float, default=None,
                    help="cores each seed's Ray task asks for (default: 1, or a share of this machine's cores "
                         "when --ray local has fewer than seeds)")
    tr.add_argument("--budget", type=positive_int, default=None,
                    help="env steps of the whole run (worlds x steps; the recipe's phases are fitted into a "
                         "smaller one); default 450k (the recipe), 2M --from-scratch")
    tr.add_argument("--out", default=None, help="run folder (default runs/PROFILE-ALGO-sSEED)")
    tr.add_argument("--view", choices=("local", "global"), default=None)
    tr.add_argument("--uavs", type=team, default=None, metavar="TEAM")
    tr.add_argument("--family", default=None, metavar="NAME|FILE",
                    help="train across a mission family (a shipped name such as generalist, or a family YAML): "
                         "every mission drawn anew, one policy for every team of it")
    tr.add_argument("--layout", choices=("slots", "set"), default=None,
                    help="observation layout (default: the profile's): set gives every UAV known as a node of a "
                         "masked set, so the actors fly any team")
    tr.add_argument("--num-envs", type=positive_int, default=16)
    tr.add_argument("--device", default="auto", metavar="auto|cpu|cuda[:N]",
                    help="where the learner's networks train (default auto: the GPU where torch sees one); "
                         "the worlds and rollout workers stay on the CPU")
    tr.add_argument("--resume", action="store_true",
                    help="continue from the run folder's last checkpoint (with --seeds: every unfinished seed)")
    tr.add_argument("--noise-start", type=positive_float, default=None,
                    help="exploration noise (std of the Gaussian on the heading) at the start, decaying to 0.05 "
                         "(default 0.5)")
    tr.add_argument("--updates-per-step", type=positive_float, default=None,
                    help="learner updates per batched env step (default 1)")
    tr.add_argument("--demo", choices=("greedy", "planner"), default=None,
                    help="start from demonstrations of a baseline (behaviour cloning, then RL; see docs/learning.md)")
    tr.add_argument("--from-scratch", action="store_true",
                    help="pure RL from random actors, without the recipe's DAgger warm start from the greedy-cover "
                         "teacher and its imitation term (see docs/learning.md)")
    tr.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                    help="any other training setting, e.g. --set bc_floor=0.1 --set ddpg.lr_actor=5e-5 "
                         "(fields of hgam_fly.learning.config.TrainConfig; repeatable)")
    tr.set_defaults(func=cmd_train)

    sw = sub.add_parser("sweep", help="search training settings on Ray Tune, scored on validation seeds")
    sw.add_argument("file", help="sweep file (YAML: profile, budget, trials, space; see hgam_fly.learning.sweep)")
    sw.add_argument("--ray", nargs="?", const="local", default="local", metavar="ADDRESS",
                    help="local (default: a Ray instance on this machine), auto (the cluster of RAY_ADDRESS) or "
                         "HOST:PORT; needs pip install 'hgam-fly[ray]'")
    sw.add_argument("--out", default=None, help="output folder (default runs/sweep-<file name>)")
    sw.add_argument("--json", default=None, metavar="FILE", help="also write the leaderboard and verdict here")
    sw.set_defaults(func=cmd_sweep)

    ex = sub.add_parser("export", help="turn a training run's actors into TorchScript files and a manifest")
    ex.add_argument("--checkpoint", required=True, help="run folder or checkpoint.pt")
    ex.add_argument("--out", required=True, help="folder to write muav.pt, cuav.pt, manifest.json")
    ex.add_argument("--profile", default=None, help="profile (default: the run's)")
    ex.add_argument("--samples", type=positive_int, default=10_000, help="recorded observations for the parity check")
    ex.add_argument("--max-uavs", type=positive_int, default=12,
                    help="the largest team a set-layout policy is exported for (recorded in the manifest; a larger "
                         "team is refused)")
    ex.add_argument("--shield", choices=SHIELD_STAGES, default="flight",
                    help="the action shield the policy flies with: flight (the team-link rendezvous, steering, brake "
                         "with back-off, and battery hold) or steering alone, as it trained")
    ex.set_defaults(func=cmd_export)

    se = sub.add_parser("select", help="choose the checkpoint to ship, on validation seeds only")
    se.add_argument("runs", nargs="+", help="run folders written by `hgam-fly train` (or checkpoint files)")
    se.add_argument("--validation-episodes", type=positive_int, default=100,
                    help="validation episodes every candidate flies (seeds --seed ..)")
    se.add_argument("--seed", type=nonneg_int, default=10_000,
                    help="first validation seed (the validation range is 10000..19999)")
    se.add_argument("--rule", choices=("c", "table2"), default="c",
                    help="c: highest C, then fewest failed missions, then F; table2: largest min(C/0.93, ω/0.93, "
                         "D/0.61, F/0.97)")
    se.add_argument("--json", default=None, metavar="FILE", help="write every candidate's scores and the choice")
    se.add_argument("--export", default=None, metavar="FOLDER", help="export the chosen checkpoint's actors here")
    se.add_argument("--max-uavs", type=positive_int, default=12, help="as export's, for a set-layout policy")
    se.add_argument("--shield", choices=SHIELD_STAGES, default="flight",
                    help="the action shield the candidates (and the export) fly with: flight (the team-link "
                         "rendezvous, steering, brake with back-off, and battery hold) or steering alone, as they "
                         "trained")
    se.set_defaults(func=cmd_select)

    cu = sub.add_parser("curves", help="training curves of run folders (C, episode length, reward; paper Fig. 6)")
    cu.add_argument("runs", nargs="+", help="run folders written by `hgam-fly train`")
    cu.add_argument("--out", required=True, help="PNG to write")
    cu.add_argument("--labels", default=None, help="comma-separated labels (default: each run's algorithm)")
    cu.set_defaults(func=cmd_curves)
