"""A whole mission over MAVLink: the simulator with the mission world, one agent OS process per UAV.

    result = fly_mission("paper-2m1c", policy="greedy", seed=0, lockstep=True)
    print(result.summary())            # steps, end, C, omega, upsilon, D, F, wall time
    result.tlogs                       # one .tlog per vehicle

The runner starts one agent process for each UAV (``python -m hgam_fly.agent``'s ``main``,
forked from a fork server that has imported the agent once, see
:mod:`hgam_fly.agent.launcher`; vehicle ``i`` sends to the agent's port ``base_port + i``),
builds, while they start, the :class:`~hgam_fly.mission.world.MissionWorld` (episode ``seed``;
its clock starts once every vehicle is within NAV_MC_ALT_RAD of its altitude layer, so take-off
and climb are not counted against ``max_steps``, as in the batched env's episodes) and the fleet
at its start positions on the ground inside its walls, binds every vehicle's endpoint, waits
until every agent has bound its port and warmed up (the ``ready:`` line of its log), and only
then starts the simulator's clock in a thread. It returns when the episode ends (or
``max_wall_s``). An agent process that exits while the mission runs (it crashed, or
``kill_at_step`` killed it with SIGKILL, which leaves it no time to command anything) is
released from the lockstep clock (:meth:`Simulator.release`): its vehicle, no longer streaming
setpoints, goes to Hold after COM_OF_LOSS_T (PX4's offboard-loss failsafe) and the others fly
on. ``relay_latency_s`` / ``relay_jitter_s`` / ``relay_loss`` set the team relay
(:class:`~hgam_fly.mission.relay.TeamRelay`; default the simulator's nominal link).

Whatever happens (an agent failing to start, an exception, Ctrl-C), the ``finally`` stops the
clock, asks each agent to stop (SIGTERM: Hold, Land, exit), kills any that do not exit within
``stop_timeout_s`` and waits for every child: no process is left behind. At the mission's end
the agents first have :data:`END_GRACE_S` to see the last step and exit by themselves, the
vehicles answering their Hold and Land.

Everything a run leaves goes to ``tlog_dir/<stamp>/``: ``vehicle-<sysid>.tlog``,
``agent-<i>.log`` (its stderr), ``agent-<i>.json`` (its report: decisions, safety
interventions, fallbacks, decision latency p50/p99) and, with ``log_decisions``,
``decisions-<i>.npz`` (every decision's observation and action).
"""

from __future__ import annotations

import gc
import json
import math
import signal
import subprocess
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from hgam_fly.agent.cli import READY
from hgam_fly.agent.launcher import AgentLauncher, ForkedAgent
from hgam_fly.agent.warmup import compile_shared, need
from hgam_fly.compiling import collector_paused
from hgam_fly.errors import SimError
from hgam_fly.jsonio import write_json
from hgam_fly.link.px4 import mode_name
from hgam_fly.sim.fleet import Fleet
from hgam_fly.sim.runner import DEFAULT_TLOG_DIR, SimConfig, SimReport, Simulator, make_fleet

FLY_PERIOD_S = 0.05   # lockstep control period: setpoints at 20 Hz of vehicle time (MAVSDK's rate), 10 per mission step
AGENT_WAIT_NOTE_S = 2.0   # say why the start-up waits once the agents take longer than this
END_GRACE_S = 5.0   # at the mission's end, how long the agents have to exit by themselves before SIGTERM


class TeamError(SimError):
    """The team could not be started (an agent did not come up) or flown."""


@dataclass
class TeamResult:
    """What one mission flown by agents gave."""

    metrics: dict[str, float]
    steps: int
    max_steps: int
    ended: bool
    cause: str
    wall_s: float                      # the whole call: start-up, flight, shutdown
    flight_wall_s: float               # the simulator's clock running
    sim_time_s: float
    lockstep_timeouts: int
    tlogs: list[Path]
    run_dir: Path
    agents: list[dict] = field(default_factory=list)         # each agent's report (None if it wrote none)
    exit_codes: list[int | None] = field(default_factory=list)
    pids: list[int] = field(default_factory=list)             # the agent processes (all reaped on return)
    sim: SimReport | None = None
    trace: object | None = None        # the flown episode (EpisodeTrace) for its trajectory figure
    # agents killed on purpose (kill_at_step): index -> mission step, sim time and NED position then
    killed: dict[int, dict] = field(default_factory=dict)
    final_vehicles: list[dict] = field(default_factory=list)   # each vehicle at the end: mode, armed, ...
    relay: dict[str, int] = field(default_factory=dict)         # the team relay's counters

    @property
    def realtime_factor(self) -> float:
        return self.sim_time_s / self.flight_wall_s if self.flight_wall_s > 0 else math.nan

    def summary(self) -> str:
        values = "  ".join(f"{k} {v:.3f}" for k, v in self.metrics.items())
        return (f"{self.steps}/{self.max_steps} steps ({self.cause}) | {values} | {self.sim_time_s:.0f} s flown in "
                f"{self.flight_wall_s:.1f} s wall ({self.realtime_factor:.1f}x real time), {self.wall_s:.1f} s in all, "
                f"{self.lockstep_timeouts} lockstep timeouts")


def _stop_children(procs: list[subprocess.Popen | ForkedAgent], timeout_s: float) -> list[int | None]:
    """SIGTERM every child still running, wait up to ``timeout_s`` in all, kill the rest, reap all."""
    for proc in procs:
        if proc.poll() is None:
            try:
                proc.send_signal(signal.SIGTERM)
            except OSError:
                pass
    deadline = time.monotonic() + timeout_s
    for proc in procs:
        try:
            proc.wait(max(deadline - time.monotonic(), 0.01))
        except subprocess.TimeoutExpired:
            proc.kill()
    for proc in procs:
        try:
            proc.wait(5.0)
        except subprocess.TimeoutExpired:   # pragma: no cover - a process that survives SIGKILL
            pass
    return [proc.returncode for proc in procs]


def _let_agents_end(sim: Simulator, procs: list[subprocess.Popen | ForkedAgent], grace_s: float) -> None:
    """At the mission's end, up to ``grace_s`` for the agents to exit by themselves (each sees the
    last step, commands Hold and Land, writes its report): the vehicles, their clock stopped, still
    answer commands meanwhile, as a paused SITL does."""
    deadline = time.monotonic() + grace_s
    while any(proc.poll() is None for proc in procs) and time.monotonic() < deadline:
        sim.service(0.02)


def _wait_ready(procs: list[subprocess.Popen | ForkedAgent], logs: list[Path], timeout_s: float,
                note: Callable[[str], None] | None = None) -> None:
    start = time.monotonic()
    deadline = start + timeout_s
    pending = set(range(len(procs)))
    noted = False
    while pending:
        if note is not None and not noted and time.monotonic() - start > AGENT_WAIT_NOTE_S:
            note(f"waiting for {len(pending)} agents to start (on a first run they compile their kernels) ...")
            noted = True
        for i in sorted(pending):
            if procs[i].poll() is not None:
                tail = logs[i].read_text(errors="replace")[-2000:] if logs[i].exists() else ""
                raise TeamError(f"agent {i} exited with status {procs[i].returncode} before it was ready; "
                                f"its log {logs[i]} ends with:\n{tail}")
            if logs[i].exists() and READY in logs[i].read_text(errors="replace"):
                pending.discard(i)
        if not pending:
            return
        if time.monotonic() > deadline:
            raise TeamError(f"agents {sorted(pending)} were not ready within {timeout_s} s (see their logs in "
                            f"{logs[0].parent}); the machine may be overloaded: raise agent_start_timeout_s.")
        time.sleep(0.05)


def fly_mission(profile: str | Path = "paper-2m1c", policy: str = "greedy", seed: int = 0, lockstep: bool = True, *,
                period_s: float | None = None, base_port: int | None = None, bind_base_port: int | None = None,
                tlog_dir: str | Path = DEFAULT_TLOG_DIR, world: str = "paper", airframe: str = "sih-quad",
                max_wall_s: float = 900.0, agent_start_timeout_s: float = 90.0, stop_timeout_s: float = 5.0,
                lockstep_timeout_s: float = 5.0, agent_args: tuple[str, ...] = (),
                progress: Callable[[Simulator], None] | None = None, progress_every_s: float = 1.0,
                python: str | None = None, launch: str | None = None, relay_latency_s: float | None = None,
                relay_jitter_s: float | None = None, relay_loss: float | None = None,
                kill_at_step: dict[int, int] | None = None, log_decisions: bool = False,
                note: Callable[[str], None] | None = None) -> TeamResult:
    """Fly one mission of ``profile`` (a shipped name or a YAML path; episode ``seed``) with one
    ``policy`` agent process per UAV; returns its metrics and logs (see the module docstring).

    ``period_s``: the simulator's control period (default :data:`FLY_PERIOD_S` in lockstep, the
    simulator's 0.01 s in real time). ``agent_args``: extra ``hgam-fly agent`` options for every
    agent. ``progress(sim)`` is called every ``progress_every_s`` wall seconds while it flies.
    ``relay_*``: the team relay (None: :class:`SimConfig`'s nominal values). ``kill_at_step``:
    ``{agent index: mission step}``, SIGKILL that agent once the mission reaches that step.
    ``launch``: how agent processes start, "fork" (from a fork server that has imported the
    agent once) or "spawn" (a fresh ``python -m hgam_fly.agent`` each); None: fork unless
    ``python`` names another interpreter (see :mod:`hgam_fly.agent.launcher`). ``log_decisions``:
    each agent saves its decisions to ``decisions-<i>.npz`` in the run folder
    (:func:`hgam_fly.agent.agent.write_decision_log`). ``note``: called with a sentence when the
    start-up waits long on the agents.
    """
    from hgam_fly.dynamics.airframe import load_airframe, load_world_scale
    from hgam_fly.link.tlog import new_run_dir
    from hgam_fly.mission.world import MissionWorld
    from hgam_fly.profile import load_profile

    wall0 = time.perf_counter()
    launcher = AgentLauncher(launch, python)
    launcher.prepare()           # the fork server loads the agent's modules while the world is built
    prof = load_profile(profile)
    team = prof.team
    n = team.size
    kills = dict(kill_at_step or {})
    for i in kills:
        if not 0 <= i < n:
            raise TeamError(f"kill_at_step names agent {i}, but the team {team} has agents 0..{n - 1}.")
    run_dir = new_run_dir(tlog_dir)
    if period_s is None and lockstep:
        period_s = FLY_PERIOD_S
    relay = {k: v for k, v in (("relay_latency_s", relay_latency_s), ("relay_jitter_s", relay_jitter_s),
                               ("relay_loss", relay_loss)) if v is not None}
    scale = load_world_scale(world)
    origin = scale.origin
    cfg = SimConfig(realtime=not lockstep, period_s=period_s, seed=seed, base_port=base_port,
                    bind_base_port=bind_base_port, tlog_dir=run_dir, lockstep_timeout_s=lockstep_timeout_s,
                    geo_origin_deg=(origin.lat_deg, origin.lon_deg), **relay)
    procs: list[subprocess.Popen | ForkedAgent] = []
    logs = [run_dir / f"agent-{i}.log" for i in range(n)]
    reports = [run_dir / f"agent-{i}.json" for i in range(n)]
    sim = None
    thread = None
    flight_wall = 0.0
    exit_codes: list[int | None] = []
    killed: dict[int, dict] = {}
    released: set[int] = set()
    try:
        # The mission clock starts once every vehicle is on its altitude layer (the agents' own
        # criterion, NAV_MC_ALT_RAD): take-off and climb are not part of the paper's episode.
        # A cold numba cache (the first run after an install): this process compiles the mission
        # world's kernels and the vehicles' autopilot while the agents' fork server compiles the
        # agents', one core each; what is left goes to whichever is free first, and each loads
        # what the other compiled for it (hgam_fly.agent.warmup).
        safety = "--no-safety" not in agent_args
        with collector_paused():     # numba's compiler garbage: one collection after the warm-up
            autopilot = load_airframe(airframe).autopilot
            mission = MissionWorld(profile, seed, world=world, on_station_m=float(autopilot.NAV_MC_ALT_RAD))
            Fleet(1, airframe=airframe)    # its first tick compiles (or loads) the autopilot
            unneeded = (*(() if safety else ("safety-filter",)), *(() if mission.n_cuav else ("encoders",)))
            compile_shared(str(profile), str(world), str(airframe), skip=unneeded)
            for name in ("dynamics", "dialect"):
                need(name, str(profile), str(world), str(airframe))
            if policy == "planner":
                # Plan once here first: that compiles the planner's kernels into numba's disk cache
                # (tens of seconds on a fresh install), which the agents then load instead of all
                # compiling them at once while the start-up clock runs.
                from hgam_fly.agent.policy import PlannerAgentPolicy

                PlannerAgentPolicy(mission.profile, 0, seed)
            fleet = make_fleet(str(team), airframe=airframe, world=world, starts_ned_m=mission.start_ned_m(),
                               geofence_ned_m=mission.geofence_ned_m)
            sim = Simulator(fleet, cfg, mission=mission)
        for i, ep in enumerate(sim.endpoints):      # each agent binds the port its vehicle sends to
            host, port = ep.remote
            argv = ["--connect", f"udpin://{host}:{port}", "--index", str(i),
                    "--profile", str(profile), "--policy", policy, "--world", str(world), "--airframe", str(airframe),
                    "--seed", str(seed), "--report", str(reports[i]), "--max-wall", str(max_wall_s),
                    *(["--lockstep"] if lockstep else []),
                    *(["--decision-log", str(run_dir / f"decisions-{i}.npz")] if log_decisions else []), *agent_args]
            procs.append(launcher.start(argv, logs[i]))
        _wait_ready(procs, logs, agent_start_timeout_s, note)
        # What start-up built (the fleet, the endpoints, the MAVLink dialect's classes) goes to the
        # permanent generation, so the collections during the flight do not walk it; numba's
        # compiler garbage is gone already (collector_paused).
        gc.freeze()
        t_fly = time.perf_counter()
        thread = sim.start_background(max_wall_s=max_wall_s)
        next_progress = time.perf_counter() + progress_every_s
        while thread.is_alive():
            thread.join(0.01 if len(killed) < len(kills) else 0.2)
            for i, at_step in kills.items():
                if i not in killed and mission.step >= at_step and procs[i].poll() is None:
                    procs[i].kill()
                    snap = sim.fleet.snapshot(i)
                    killed[i] = {"step": mission.step, "sim_time_s": float(sim.clock.sim_time_s),
                                 "pos_ned_m": snap.pos_ned_m.tolist(), "mode": mode_name(snap.main_mode, snap.sub_mode)}
            for i, proc in enumerate(procs):
                if i not in released and proc.poll() is not None:
                    sim.release(i)       # gone: the clock must not wait for it at every step
                    released.add(i)
            if all(proc.poll() is not None for proc in procs):
                sim.stop()               # nobody left to fly: end the run instead of timing out every step
            if progress is not None and time.perf_counter() >= next_progress:
                progress(sim)
                next_progress = time.perf_counter() + progress_every_s
        flight_wall = time.perf_counter() - t_fly
        if mission.episode_done:      # (not a wall-time limit: the agents would fly on)
            _let_agents_end(sim, procs, END_GRACE_S)
    finally:
        gc.unfreeze()
        if sim is not None:
            sim.stop()
        if thread is not None:
            thread.join(10.0)
        exit_codes = _stop_children(procs, stop_timeout_s)
        if sim is not None:
            sim.close()
    report: SimReport | None = getattr(sim, "result", None)
    if report is None:
        raise TeamError(f"the simulator thread did not finish; see the logs in {run_dir}.")
    outcome = report.mission
    agents = []
    for path in reports:
        try:
            agents.append(json.loads(path.read_text()))
        except (OSError, json.JSONDecodeError):
            agents.append(None)
    final = []
    for i in range(n):
        snap = sim.fleet.snapshot(i)
        final.append({"mode": mode_name(snap.main_mode, snap.sub_mode), "armed": bool(snap.armed),
                      "failsafe": snap.failsafe, "pos_ned_m": snap.pos_ned_m.tolist(),
                      "speed_m_s": float((snap.vel_ned_m_s ** 2).sum() ** 0.5), "alive": mission.alive(i)})
    result = TeamResult(
        metrics=dict(outcome.metrics), steps=outcome.steps, max_steps=outcome.max_steps, ended=outcome.ended,
        cause=outcome.cause, wall_s=time.perf_counter() - wall0, flight_wall_s=flight_wall,
        sim_time_s=report.sim_time_s, lockstep_timeouts=report.lockstep_timeouts, tlogs=list(report.tlogs),
        run_dir=run_dir, agents=agents, exit_codes=exit_codes, pids=[proc.pid for proc in procs], sim=report,
        trace=mission.trace(policy), killed=killed, final_vehicles=final,
        relay=dict(vars(sim.relay.counters)) if sim.relay is not None else {})
    write_json(run_dir / "metrics.json", (
        {"profile": str(profile), "policy": policy, "seed": seed, "lockstep": lockstep, "steps": result.steps,
         "cause": result.cause, "metrics": result.metrics, "wall_s": result.wall_s,
         "flight_wall_s": result.flight_wall_s, "sim_time_s": result.sim_time_s,
         "lockstep_timeouts": result.lockstep_timeouts, "relay": {**relay, **result.relay}, "killed": killed,
         "final_vehicles": final, "agents": agents}))
    return result
