"""``hgam-fly bench ...``: the benchmarks, commands that print figures (and write them as JSON)."""

from __future__ import annotations

import argparse

from hgam_fly.argtypes import fraction, nonneg_float, nonneg_int, positive_float, positive_int, seed_list
from hgam_fly.cli.common import console, out, save_json


def cmd_bench_env(args: argparse.Namespace) -> int:
    from hgam_fly.bench.env_bench import format_bench, run_env_bench

    result = run_env_bench(profile=args.profile, num_envs=args.num_envs, steps=args.steps,
                           with_vmas=not args.no_vmas, seed=args.seed)
    out.print(format_bench(result))
    if args.json:
        save_json(args.json, result)
    return 0


def cmd_bench_learner(args: argparse.Namespace) -> int:
    from hgam_fly.bench.learner_bench import format_learner_bench, run_learner_bench, with_reference

    # all: the set-layout learners, the slots-layout HGAM learner they replace, and MAAC (slots only)
    runs = ([("hgam", args.layout), ("hgam", "slots"), ("maddpg", args.layout), ("maac", "slots")]
            if args.algo == "all" else [(args.algo, "slots" if args.algo == "maac" else args.layout)])
    results = {}
    for algo, layout in runs:
        key = algo if layout == args.layout or algo == "maac" else f"{algo}-{layout}"

        def run(algo=algo, layout=layout):
            return run_learner_bench(algo=algo, batch=args.batch, updates=args.updates, profile=args.profile,
                                     layout=layout, device=args.device)

        results[key] = run() if args.no_reference else with_reference(run)
        out.print(format_learner_bench(results[key]))
    if args.json:
        save_json(args.json, results)
    return 0


def cmd_bench_rollouts(args: argparse.Namespace) -> int:
    from hgam_fly.bench.rollout_bench import format_rollout_bench, run_rollout_bench

    result = run_rollout_bench(workers=tuple(args.workers), seconds=args.seconds, profile=args.profile,
                               num_envs=args.num_envs)
    out.print(format_rollout_bench(result))
    if args.json:
        save_json(args.json, result)
    return 0


def cmd_bench_agent(args: argparse.Namespace) -> int:
    from hgam_fly.bench.agent_bench import format_agent_bench, run_agent_bench

    results = []
    for policy in args.policy.split(","):
        result = run_agent_bench(policy=policy, profile=args.profile, seed=args.seed, mission=args.mission,
                                 steps=args.steps, cpu=args.cpu, idle_s=args.idle_ms / 1e3)
        out.print(format_agent_bench(result), highlight=False, markup=False, soft_wrap=True)
        results.append(result)
    if args.json:
        save_json(args.json, results[0] if len(results) == 1 else results)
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
        save_json(args.json, results)
    return 0


def _progress(line: str) -> None:
    console.print(f"  {line}", highlight=False)


def cmd_bench_gap(args: argparse.Namespace) -> int:
    from hgam_fly.bench.gap_bench import format_gap_bench, run_gap_bench

    result = run_gap_bench(policy=args.policy, profile=args.profile, episodes=args.episodes, seed=args.seed,
                           progress=_progress, decompose=not args.no_decompose)
    out.print(format_gap_bench(result), highlight=False, markup=False, soft_wrap=True)
    if args.json:
        save_json(args.json, result)
    return 0


def cmd_bench_relay(args: argparse.Namespace) -> int:
    from hgam_fly.bench.relay_bench import format_relay_bench, run_relay_bench

    result = run_relay_bench(range(args.seed, args.seed + args.seeds), policy=args.policy, profile=args.profile,
                             loss=args.loss, latency_s=args.latency, progress=_progress)
    out.print(format_relay_bench(result), highlight=False, markup=False, soft_wrap=True)
    if args.json:
        save_json(args.json, result)
    return 0


def _kill(text: str) -> tuple[int, int]:
    agent, sep, step = text.partition("@")
    try:
        if not sep:
            raise ValueError
        return int(agent), int(step)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not AGENT@STEP, e.g. 2@200 (kill agent 2 at step 200)") from None


def cmd_bench_team(args: argparse.Namespace) -> int:
    from hgam_fly.bench.team_bench import format_team_bench, run_team_bench

    result = run_team_bench(policy=args.policy, profile=args.profile, episodes=args.episodes, seed=args.seed,
                            loss=args.loss, latency_s=args.latency, kill=dict(args.kill) or None,
                            with_sim=not args.no_sim, progress=_progress)
    out.print(format_team_bench(result), highlight=False, markup=False, soft_wrap=True)
    if args.json:
        save_json(args.json, result)
    return 0


def cmd_bench_sim(args: argparse.Namespace) -> int:
    from hgam_fly.bench.host import REFERENCE_ITERATIONS, python_reference_ms
    from hgam_fly.bench.link_bench import format_link_bench, run_link_bench
    from hgam_fly.bench.sim_bench import format_sim_bench, run_fleet_bench, step_response
    from hgam_fly.errors import SimConfigError
    from hgam_fly.sim.runner import MAX_VEHICLES

    if args.vehicles > MAX_VEHICLES:
        raise SimConfigError(f"--vehicles {args.vehicles}: MAVLink system ids are 1..255 and 255 is the ground "
                             f"station's, so at most {MAX_VEHICLES} vehicles fly; give --vehicles {MAX_VEHICLES} "
                             "or fewer.")

    host_before = python_reference_ms()
    fleet = run_fleet_bench(n_vehicles=args.vehicles, seconds=args.seconds)
    step = step_response()
    out.print(format_sim_bench(fleet, step))
    link = run_link_bench(fuzz_frames=args.fuzz_frames, lockstep_steps=args.lockstep_steps,
                          realtime_s=args.realtime_s, n_vehicles=args.vehicles, mission=not args.no_mission,
                          repeats=args.repeats)
    out.print(format_link_bench(link))
    host = {"reference_ms_before": host_before, "reference_ms_after": python_reference_ms(),
            "reference_iterations": REFERENCE_ITERATIONS}
    out.print(f"host: the fixed Python loop took {host['reference_ms_before']:.0f} ms before, "
              f"{host['reference_ms_after']:.0f} ms after (the figures above scale with it)")
    if args.json:
        save_json(args.json, {"fleet": fleet, "step_response": {k: v for k, v in step.items()
                                                                 if not hasattr(v, "tolist")}, **link, "host": host})
    return 0


def add_commands(sub) -> None:
    bench = sub.add_parser("bench", help="benchmarks that print figures")
    bsub = bench.add_subparsers(dest="what", required=True)
    be = bsub.add_parser("env", help="batched env throughput, side by side with VMAS navigation")
    be.add_argument("--profile", default="paper-2m1c")
    be.add_argument("--num-envs", type=positive_int, default=1024)
    be.add_argument("--steps", type=positive_int, default=200)
    be.add_argument("--seed", type=nonneg_int, default=0)
    be.add_argument("--no-vmas", action="store_true", help="skip the VMAS comparison")
    be.add_argument("--json", default=None, metavar="FILE")
    be.set_defaults(func=cmd_bench_env)

    bl = bsub.add_parser("learner", help="learner updates per second and where the time goes")
    bl.add_argument("--algo", choices=("hgam", "maddpg", "maac", "all"), default="hgam")
    bl.add_argument("--profile", default="paper-2m1c")
    bl.add_argument("--batch", type=positive_int, default=256)
    bl.add_argument("--updates", type=positive_int, default=200)
    bl.add_argument("--layout", choices=("set", "slots"), default="set",
                    help="observation layout: set (the team-size-agnostic learner, default) or slots (MAAC: always)")
    bl.add_argument("--device", default="cpu", metavar="cpu|cuda[:N]|auto")
    bl.add_argument("--no-reference", action="store_true",
                    help="skip the fixed torch workload timed beside the learner (its speed normalises machines)")
    bl.add_argument("--json", default=None, metavar="FILE")
    bl.set_defaults(func=cmd_bench_learner)

    ba = bsub.add_parser("agent", help="agent decision latency (perception + policy + safety), one core or a mission")
    ba.add_argument("--policy", default="greedy", metavar="greedy|hgam|PATH[,...]",
                    help="comma-separated: greedy, random, hgam (shipped, else exported from the committed checkpoint) "
                         "or an exported actor folder")
    ba.add_argument("--profile", default="paper-2m1c")
    ba.add_argument("--seed", type=nonneg_int, default=0)
    ba.add_argument("--steps", type=positive_int, default=700, help="mission steps of the one-core run")
    ba.add_argument("--cpu", type=nonneg_int, default=1, help="the CPU the one-core run pins itself to")
    ba.add_argument("--idle-ms", type=nonneg_float, default=2.0,
                    help="one-core run: wait this long before each decision, as an agent blocks on its link "
                         "(0: back to back, caches warm)")
    ba.add_argument("--mission", action="store_true",
                    help="time the decisions inside one whole mission over MAVLink (agents beside the simulator)")
    ba.add_argument("--json", default=None, metavar="FILE")
    ba.set_defaults(func=cmd_bench_agent)

    bro = bsub.add_parser("rollouts", help="env steps per second of 1, 2, 4 Ray rollout workers against one process")
    bro.add_argument("--workers", type=seed_list, default=[1, 2, 4], metavar="N,N,...",
                     help="worker counts to time (default 1,2,4)")
    bro.add_argument("--seconds", type=positive_float, default=20.0, help="collection timed per figure")
    bro.add_argument("--profile", default="paper-2m1c")
    bro.add_argument("--num-envs", type=positive_int, default=16, help="worlds per worker and in the one process")
    bro.add_argument("--json", default=None, metavar="FILE")
    bro.set_defaults(func=cmd_bench_rollouts)

    bsf = bsub.add_parser("safety", help="collisions of random flyers with the safety layer off and on (batched world)")
    bsf.add_argument("--episodes", type=positive_int, default=200)
    bsf.add_argument("--motion", default="kinematic,multirotor", metavar="kinematic|multirotor[,...]",
                     help="the batched world's motion model(s)")
    bsf.add_argument("--hold-steps", type=positive_int, default=1,
                     help="hold each random action this many steps (1: a new draw every step)")
    bsf.add_argument("--profile", default="paper-2m1c")
    bsf.add_argument("--seed", type=nonneg_int, default=0, help="first episode seed")
    bsf.add_argument("--batch", type=positive_int, default=50, help="episodes run side by side")
    bsf.add_argument("--json", default=None, metavar="FILE")
    bsf.set_defaults(func=cmd_bench_safety)

    bg = bsub.add_parser("gap", help="the sim-to-loop gap: eval and sim of one policy on the same seeds")
    bg.add_argument("--policy", default="greedy")
    bg.add_argument("--profile", default="paper-2m1c")
    bg.add_argument("--episodes", type=positive_int, default=20)
    bg.add_argument("--seed", type=nonneg_int, default=0, help="first episode seed")
    bg.add_argument("--no-decompose", action="store_true",
                    help="skip the batched runs with the safety layer (where the gap comes from)")
    bg.add_argument("--json", default=None, metavar="FILE")
    bg.set_defaults(func=cmd_bench_gap)

    br = bsub.add_parser("relay", help="the team relay degraded: the same seeds flown nominal and lossy/late")
    br.add_argument("--seeds", type=positive_int, default=5, help="episode seeds --seed .. --seed+N-1")
    br.add_argument("--seed", type=nonneg_int, default=0, help="first episode seed")
    br.add_argument("--policy", default="greedy")
    br.add_argument("--profile", default="paper-2m1c")
    br.add_argument("--loss", type=fraction, default=0.3, help="fraction of relay copies lost")
    br.add_argument("--latency", type=nonneg_float, default=0.3, help="relay latency, seconds")
    br.add_argument("--json", default=None, metavar="FILE")
    br.set_defaults(func=cmd_bench_relay)

    bt = bsub.add_parser("team", help="fly --team against the vehicles alone vs the same agents beside the simulator")
    bt.add_argument("--policy", default="hgam")
    bt.add_argument("--profile", default="paper-2m1c")
    bt.add_argument("--episodes", type=positive_int, default=20)
    bt.add_argument("--seed", type=nonneg_int, default=0, help="first episode seed")
    bt.add_argument("--loss", type=fraction, default=0.0, help="fraction of team-link reports lost")
    bt.add_argument("--latency", type=nonneg_float, default=0.0, help="team-link latency, vehicle seconds")
    bt.add_argument("--kill", type=_kill, action="append", default=[], metavar="AGENT@STEP",
                    help="SIGKILL that agent once the team reaches that step (a multiple of 50)")
    bt.add_argument("--no-sim", action="store_true", help="skip the hgam-fly sim runs beside them")
    bt.add_argument("--json", default=None, metavar="FILE")
    bt.set_defaults(func=cmd_bench_team)

    bs = bsub.add_parser("sim", help="simulator figures: step response, fleet speed, lockstep, jitter, fuzz")
    bs.add_argument("--vehicles", type=positive_int, default=64)
    bs.add_argument("--seconds", type=positive_float, default=10.0, help="simulated seconds of the fleet benchmark")
    bs.add_argument("--fuzz-frames", type=nonneg_int, default=100_000)
    bs.add_argument("--lockstep-steps", type=positive_int, default=3000)
    bs.add_argument("--realtime-s", type=positive_float, default=10.0)
    bs.add_argument("--no-mission", action="store_true",
                    help="skip the whole mission with agents (hgam-fly sim --uavs 2m1c, timed)")
    bs.add_argument("--repeats", type=positive_int, default=3,
                    help="runs of the lockstep team and of the mission; the median is the figure")
    bs.add_argument("--json", default=None, metavar="FILE")
    bs.set_defaults(func=cmd_bench_sim)
