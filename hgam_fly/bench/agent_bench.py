"""Per-decision latency of the flying agents: perception + policy + safety layer.

    result = run_agent_bench(policy="greedy")                 # in-process, one core (default)
    print(format_agent_bench(result))
    result = run_agent_bench(policy="greedy", mission=True)   # one whole mission over MAVLink

Two ways to measure, both timing :meth:`hgam_fly.agent.agent.Agent.decide` (from the perception it
holds to the certified velocity: the world's encoder, the policy, the CBF-QP):

- **one core** (default): this process pins itself to one CPU (``cpu``), one thread each for
  numba and torch, and flies one agent per UAV through a mission in process, with no MAVLink
  and no simulator: every step each agent's perception takes what its vehicle would send
  (LOCAL_POSITION_NED, the mission payload and laser scan, its mates' HGAM_TEAM_STATE) from a
  :class:`~hgam_fly.mission.world.MissionWorld`, the agent decides, and each UAV moves by its
  certified velocity for one step (kinematic). This is the figure the latency target is set on (p99 on one
  core); it is the decision alone, nothing else runs on that core but what the machine runs.
  Python's collector runs between decisions, as in flight (:mod:`hgam_fly.agent.collector`).
- **mission** (``mission=True``): ``hgam-fly sim``'s whole mission, one agent process per UAV
  beside the simulator, lockstep; each agent's own report (decisions timed in flight, sharing
  the cores with the simulator and the other agents).

``policy``: ``greedy``, ``random``, an exported actor folder, or ``hgam``: the shipped HGAM policy
if there is one, else actors exported here from the source tree's committed HGAM checkpoint
(``checkpoints/hgam-paper-2m1c-s0``, not a trained policy: the figure is the network's cost,
the same architecture a trained one has), else a tiny training run exported (same architecture).
"""

from __future__ import annotations

import math
import os
import time
from pathlib import Path
from typing import Any

import numpy as np

from hgam_fly.errors import HgamFlyError

WARMUP_STEPS = 5          # decisions left out of the figures (first calls into numba, torch, qpOASES)
BENCH_DIR = Path("runs") / "bench-agent"
CHECKPOINT = Path("checkpoints") / "hgam-paper-2m1c-s0"


class _Msg:
    """A decoded-MAVLink-like message: its fields as attributes and ``get_type()``."""

    def __init__(self, kind: str, **fields: Any):
        self._kind = kind
        self.__dict__.update(fields)

    def get_type(self) -> str:
        return self._kind


def resolve_policy(policy: str, profile_name: str, out_dir: Path = BENCH_DIR) -> tuple[str, str]:
    """The policy spec the agents load and a note on what it is. ``hgam`` without a shipped
    policy becomes an exported folder (see the module docstring)."""
    if policy != "hgam":
        return policy, ""
    from hgam_fly.profile import load_profile
    from hgam_fly.runtime.actors import shipped_policy_dir

    profile = load_profile(profile_name)
    shipped = shipped_policy_dir("hgam", profile)
    if shipped is not None:
        return str(shipped), f"shipped HGAM policy {shipped}"
    folder = out_dir / f"{profile.name}-hgam-actors"
    if (folder / "manifest.json").is_file():
        try:
            from hgam_fly.runtime.actors import load_actors

            load_actors(folder, profile)
            return str(folder), f"HGAM actors exported earlier by this bench ({folder}; no trained policy is shipped)"
        except HgamFlyError:
            pass
    try:
        from hgam_fly.learning.export import export_actors
    except ImportError as err:
        raise HgamFlyError("`--policy hgam` needs a shipped HGAM policy or the training extra to export one "
                           f"(pip install '.[train]'): {err}") from None
    if (CHECKPOINT / "checkpoint.pt").is_file() and profile.name == "paper-2m1c":
        export_actors(CHECKPOINT, folder, parity_samples=200)
        return str(folder), (f"HGAM actors exported from {CHECKPOINT} (an unfinished training run, not a trained "
                             "policy: the architecture's cost)")
    from hgam_fly.learning.config import TrainConfig
    from hgam_fly.learning.train import train

    run = out_dir / f"{profile.name}-hgam-tiny-run"
    train(TrainConfig(profile=profile_name, algo="hgam", seed=0, budget=8 * 40, out=str(run), num_envs=8,
                      start_episodes=0, batch=16, buffer=1000, checkpoint_every_s=1e9, log_every_s=1e9))
    export_actors(run, folder, parity_samples=200)
    return str(folder), f"HGAM actors of a tiny training run ({run}; untrained: the architecture's cost)"


def _pin(cpu: int | None) -> int | None:
    if cpu is None or not hasattr(os, "sched_setaffinity"):
        return None
    available = sorted(os.sched_getaffinity(0))
    cpu = cpu if cpu in available else available[-1]
    os.sched_setaffinity(0, {cpu})
    return cpu


def _feed(agent, world, now_s: float, ned: np.ndarray, vel: np.ndarray) -> None:
    """Hand agent ``i`` what its vehicle would send at ``now_s`` (module docstring)."""
    i, per = agent.config.index, agent.perception
    per.handle(_Msg("LOCAL_POSITION_NED", x=ned[i, 0], y=ned[i, 1], z=ned[i, 2], vx=vel[i, 0], vy=vel[i, 1],
                    vz=vel[i, 2], time_boot_ms=round(now_s * 1000)))
    per.take_payload(world.payload(i))
    per.take_laser_scan(world.laser_scan(i), now_s)
    for j in range(world.n_uav):
        if j == i:
            continue
        s = world.shared_state(j, now_s)
        per.handle(_Msg("HGAM_TEAM_STATE", time_usec=round(now_s * 1e6), x=s.pos[0], y=s.pos[1], z=s.pos[2],
                        vx=s.vel_xy[0], vy=s.vel_xy[1], battery=s.battery, energy_remaining=s.energy_remaining,
                        energy_charged=s.energy_charged, mate_system=j + 1, role=s.role, alive=int(s.alive)))


def run_one_core_bench(policy: str = "greedy", profile: str = "paper-2m1c", seed: int = 0, steps: int = 700,
                       cpu: int | None = 1, idle_s: float = 0.002) -> dict[str, Any]:
    """Decision latency in process on one core (see the module docstring). ``idle_s``: the
    agent waits this long before each decision, as a flying agent blocks on its link between
    decisions (0: decide back to back). The process's CPU affinity and thread counts are
    restored on return."""
    import numba

    spec, note = resolve_policy(policy, profile)
    affinity = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else None
    threads = numba.get_num_threads()
    torch_threads = None
    try:
        pinned = _pin(cpu)
        numba.set_num_threads(1)
        if spec not in ("greedy", "random"):
            import torch

            torch_threads = torch.get_num_threads()
            torch.set_num_threads(1)
        result = _fly_in_process(spec, profile, seed, steps, idle_s)
    finally:
        numba.set_num_threads(threads)
        if torch_threads is not None:
            import torch

            torch.set_num_threads(torch_threads)
        if affinity is not None and cpu is not None:
            os.sched_setaffinity(0, affinity)
    return {"mode": "one core", "policy": policy, "policy_note": note, "profile": profile, "seed": seed,
            "cpu": pinned, **result}


def _fly_in_process(spec: str, profile: str, seed: int, steps: int, idle_s: float) -> dict[str, Any]:
    from hgam_fly.agent.agent import Agent, AgentConfig
    from hgam_fly.agent.collector import IdleCollector
    from hgam_fly.mission.world import MissionWorld

    load0 = os.getloadavg()[0]
    first = Agent(AgentConfig(index=0, profile=profile, policy=spec, seed=seed))
    agents = [first] + [Agent(AgentConfig(index=i, profile=profile, policy=spec, seed=seed))
                        for i in range(1, first.profile.team.size)]
    for a in agents:
        a.acc_hor_m_s2 = float(a.airframe.autopilot.MPC_ACC_HOR)
        a.safety = a._make_safety()
    world = MissionWorld(first.profile, seed, world=first.scale)
    ned = world.start_ned_m(airborne=True)
    vel = np.zeros_like(ned)
    world.update(0.0, ned, vel)
    step_s = world.step_s
    lat: list[list[float]] = [[] for _ in agents]
    parts: list[list[tuple]] = [[] for _ in agents]
    solves = [0] * len(agents)
    collector = IdleCollector()      # as a flying agent runs Python's collector: between decisions
    collector.start()
    wall0 = time.perf_counter()
    for k in range(1, steps + 1):
        now_s = k * step_s
        for i, a in enumerate(agents):
            if not world.alive(i):
                vel[i, :2] = 0.0
                continue
            _feed(a, world, now_s, ned, vel)
            if idle_s > 0:
                time.sleep(idle_s)
            n_before = len(a._latency)
            solved0 = a.safety.solves
            v_ne = a.decide(now_s)
            if k > WARMUP_STEPS:
                lat[i].append(a._latency[n_before])
                parts[i].append(a._latency_parts[n_before])
                solves[i] += a.safety.solves - solved0
            vel[i, :2] = v_ne
            collector.idle()
        ned[:, :2] += vel[:, :2] * step_s
        world.update(now_s, ned, vel)
        if world.episode_done:
            break
    wall = time.perf_counter() - wall0
    collector.stop()
    rows = []
    for i, a in enumerate(agents):
        if not lat[i]:
            continue
        ms = np.asarray(lat[i]) * 1e3
        pm = np.asarray(parts[i]) * 1e3
        rows.append({"index": i, "role": a.role, "decisions": len(ms),
                     "p50_ms": float(np.percentile(ms, 50)), "p99_ms": float(np.percentile(ms, 99)),
                     "max_ms": float(ms.max()),
                     "parts_p50_ms": {n: float(np.percentile(pm[:, c], 50)) for c, n in enumerate(PARTS)},
                     "parts_p99_ms": {n: float(np.percentile(pm[:, c], 99)) for c, n in enumerate(PARTS)},
                     "qp_solved_share": solves[i] / len(ms),
                     "safety_interventions": a.report.interventions, "safety_fallbacks": a.report.fallbacks,
                     "safety_binding": dict(a.report.binding)})
    every = np.concatenate([np.asarray(x) for x in lat if x]) * 1e3
    return {"steps": world.step, "cause": world.outcome().cause, "wall_s": wall, "idle_s": idle_s,
            "load_avg_1m_before": load0, "load_avg_1m_after": os.getloadavg()[0],
            "p50_ms": float(np.percentile(every, 50)), "p99_ms": float(np.percentile(every, 99)),
            "max_ms": float(every.max()), "agents": rows}


PARTS = ("perception", "policy", "safety")


def run_mission_bench(policy: str = "greedy", profile: str = "paper-2m1c", seed: int = 0,
                      tlog_dir: str = str(BENCH_DIR)) -> dict[str, Any]:
    """Decision latency as the agents measured it during one whole mission over MAVLink."""
    from hgam_fly.sim.team import fly_mission

    spec, note = resolve_policy(policy, profile)
    load0 = os.getloadavg()[0]
    result = fly_mission(profile, policy=spec, seed=seed, lockstep=True, tlog_dir=tlog_dir)
    agents = []
    for i, rep in enumerate(result.agents):
        rep = rep or {}
        parts = rep.get("latency_parts_ms") or {}
        agents.append({"index": i, "role": rep.get("role"), "decisions": rep.get("decisions"),
                       "p50_ms": rep.get("latency_p50_ms"), "p99_ms": rep.get("latency_p99_ms"),
                       "max_ms": rep.get("latency_max_ms"),
                       "parts_p50_ms": {n: v[0] for n, v in parts.items()},
                       "parts_p99_ms": {n: v[1] for n, v in parts.items()},
                       "safety_interventions": rep.get("interventions"),
                       "safety_fallbacks": rep.get("fallbacks"), "safety_binding": rep.get("binding") or {}})
    return {"mode": "mission", "policy": policy, "policy_note": note, "profile": profile, "seed": seed,
            "steps": result.steps, "cause": result.cause, "wall_s": result.wall_s, "agents": agents,
            "load_avg_1m_before": load0, "load_avg_1m_after": os.getloadavg()[0]}


def run_agent_bench(policy: str = "greedy", profile: str = "paper-2m1c", seed: int = 0, mission: bool = False,
                    steps: int = 700, cpu: int | None = 1, idle_s: float = 0.002) -> dict[str, Any]:
    if mission:
        return run_mission_bench(policy=policy, profile=profile, seed=seed)
    return run_one_core_bench(policy=policy, profile=profile, seed=seed, steps=steps, cpu=cpu, idle_s=idle_s)


def format_agent_bench(result: dict[str, Any]) -> str:
    def ms(v):
        return "n/a" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.3f}"

    load = f"load {result['load_avg_1m_before']:.1f} -> {result['load_avg_1m_after']:.1f} (1-min average)"
    if result["mode"] == "one core":
        idle = (f"{result['idle_s'] * 1e3:g} ms idle before each decision" if result.get("idle_s")
                else "decisions back to back")
        where = (f"in process on CPU {result['cpu']}, one thread, no simulator (kinematic replay of the mission's "
                 f"MAVLink inputs), {idle}")
    else:
        where = "during one lockstep mission over MAVLink, agents and simulator sharing the machine's cores"
    lines = [f"agent decisions, perception + policy + safety ({result['policy']} on {result['profile']}, seed "
             f"{result['seed']}, {result['steps']} steps, {result['cause']}; {where}; {load}):"]
    if result.get("policy_note"):
        lines.append(f"  policy: {result['policy_note']}")
    if result["mode"] == "one core":
        lines.append(f"  all decisions: p50 {ms(result['p50_ms'])} ms, p99 {ms(result['p99_ms'])} ms, "
                     f"max {ms(result['max_ms'])} ms (target p99 <= 1 ms)")
    for a in result["agents"]:
        p50, p99 = a.get("parts_p50_ms") or {}, a.get("parts_p99_ms") or {}
        split = ", ".join(f"{n} {ms(p50.get(n))}/{ms(p99.get(n))}" for n in PARTS if n in p50)
        qp = f", QP solved on {a['qp_solved_share']:.0%} of decisions" if "qp_solved_share" in a else ""
        shaped = ", ".join(f"{k} {v}" for k, v in sorted((a.get("safety_binding") or {}).items()))
        lines.append(f"  UAV {a['index']} ({a['role']}): {a['decisions']} decisions, p50 {ms(a['p50_ms'])} ms, "
                     f"p99 {ms(a['p99_ms'])} ms, max {ms(a['max_ms'])} ms [p50/p99 ms: {split}]; safety "
                     f"interventions {a['safety_interventions']} (shaped by: {shaped or '-'}), fallbacks "
                     f"{a['safety_fallbacks']}{qp}")
    return "\n".join(lines)
