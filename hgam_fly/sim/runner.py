"""Run the controller-in-the-loop simulator: the fleet, one MAVLink endpoint per vehicle, a clock.

    report = run_sim(team="2m1c", realtime=True, duration_s=60)     # vehicles alone, any client flies them
    print(report.summary())

    with Simulator(fleet, SimConfig(realtime=False, tlog_dir=tmp)) as sim:   # in a test
        thread = sim.start_background()
        ...                                                          # fly it over UDP
        sim.stop(); thread.join()

One step of the loop: service the sockets until the clock lets the step start (commands and
setpoints take effect now), step the fleet by one control period, publish and deliver the team
relay, send every endpoint's due telemetry (and, in lockstep, announce the new step). See
:mod:`hgam_fly.sim.clock` for the two clocks and the lockstep protocol, and
:mod:`hgam_fly.sim.endpoint` for ports, streams and what is counted.

With a mission profile (``run_sim(profile="paper-2m1c", episode_seed=0)``, ``hgam-fly sim
--profile paper-2m1c``) the mission world (:class:`hgam_fly.mission.world.MissionWorld`) runs beside
the vehicles: they start at the mission's start positions, fenced by its walls; each step
ends with :meth:`~hgam_fly.mission.world.MissionWorld.sync` (the world steps every ``step_s`` of
simulated time), the endpoints send its payload (HGAM_MISSION_STATUS, HGAM_POIS_IN_VIEW, the team
relay's HGAM_TEAM_STATE) and laser ranges (OBSTACLE_DISTANCE), the run ends with the episode
(``SimConfig.stop_at_mission_end``) and the report carries the paper's five metrics.

Every :func:`run_sim` writes one .tlog per vehicle (``vehicle-<sysid>.tlog``) under
``tlog_dir/<run stamp>/``; ``mavlogdump.py --types LOCAL_POSITION_NED FILE`` reads them.
"""

from __future__ import annotations

import math
import select
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from hgam_fly.agent.collector import IdleCollector
from hgam_fly.errors import SimConfigError, SimError
from hgam_fly.link.tlog import TlogWriter, new_run_dir
from hgam_fly.mission.payload import LaserProvider, PayloadProvider
from hgam_fly.mission.relay import TeamRelay
from hgam_fly.sim.clock import LockstepClock, RealTimeClock
from hgam_fly.sim.endpoint import EndpointConfig, EndpointCounters, PortPlan, VehicleEndpoint
from hgam_fly.sim.fleet_api import FleetApi
from hgam_fly.sim.state_frames import StateFrameBatch

if TYPE_CHECKING:
    from hgam_fly.mission.world import MissionOutcome, MissionWorld
    from hgam_fly.profile import Profile

DEFAULT_TLOG_DIR = Path("runs") / "sim"
MAX_VEHICLES = 254         # system ids 1..254; 255 is the ground station's
REALTIME_PERIOD_S = 0.01   # 100 Hz loop: commands answered within 10 ms, streams up to 100 Hz
LOCKSTEP_PERIOD_S = 0.02   # 50 Hz: the control period agents decide at
# From this many vehicles the fast streams are packed together: below it, the kernel's one-time
# compile costs a first run more than the packing saves.
BATCH_FROM_VEHICLES = 16


@dataclass
class SimConfig:
    """How one simulator run is clocked, addressed, secured and logged."""

    realtime: bool = True
    period_s: float | None = None          # control period; None: 0.01 s real time, 0.02 s lockstep
    seed: int = 0                           # seeds the relay (the fleet is seeded by its maker)
    base_port: int | None = None            # None: 14540 (PX4) up to 10 vehicles, 15540 beyond
    bind_base_port: int | None = None       # None: 14580 (PX4) up to 10 vehicles, 16540 beyond
    port_stride: int = 1
    bind_host: str = "127.0.0.1"
    remote_host: str = "127.0.0.1"
    extra_remotes: tuple[tuple[str, int], ...] = ()
    signing_key: bytes | None = None
    tlog_dir: Path | None = None            # None: no logs (run_sim always passes one)
    stream_hz: dict[str, float] = field(default_factory=dict)
    relay_hz: float = 10.0
    relay_latency_s: float = 0.05
    relay_jitter_s: float = 0.02
    relay_loss: float = 0.0
    lockstep_timeout_s: float = 5.0
    lockstep_beacon_s: float = 0.5
    lockstep_on_setpoint: bool = True
    lockstep_spin_s: float = 300e-6        # lockstep: poll this long before sleeping (LockstepClock.spin_s)
    max_lockstep_reads: int = 512          # lockstep: rounds of reads one service call may do
    geo_origin_deg: tuple[float, float] | None = None   # (lat, lon) of the local NED origin; None: PX4 SITL's
    stop_at_mission_end: bool = True        # with a mission world: the run ends when its episode does
    push_mission_step: bool = True          # with a mission world: each new step's lasers, PoIs and status
                                            # go out at once (VehicleEndpoint.push_mission_step)
    batch_from_vehicles: int = BATCH_FROM_VEHICLES   # fleets this large pack their fast streams in one
                                            # kernel call (hgam_fly.sim.state_frames); 0: never

    def __post_init__(self) -> None:
        if not (isinstance(self.batch_from_vehicles, int) and self.batch_from_vehicles >= 0):
            raise SimConfigError(f"batch_from_vehicles must be a whole number >= 0 (0: never), "
                                 f"got {self.batch_from_vehicles!r}.")

    def period(self) -> float:
        if self.period_s is not None:
            return self.period_s
        return REALTIME_PERIOD_S if self.realtime else LOCKSTEP_PERIOD_S


@dataclass
class SimReport:
    """What a run did: steps, time, per-vehicle link counters, loop timing, logs."""

    steps: int
    sim_time_s: float
    wall_s: float
    realtime: bool
    counters: list[dict[str, int]]
    lateness_p50_ms: float = math.nan
    lateness_p99_ms: float = math.nan
    lateness_max_ms: float = math.nan
    resyncs: int = 0
    lockstep_timeouts: int = 0
    tlogs: list[Path] = field(default_factory=list)
    ports: list[tuple[int, int]] = field(default_factory=list)   # (vehicle's own port, client port)
    mission: MissionOutcome | None = None   # with a mission world: its steps, end and metrics

    @property
    def realtime_factor(self) -> float:
        return self.sim_time_s / self.wall_s if self.wall_s > 0 else math.nan

    def summary(self) -> str:
        drops = sum(c["dropped"] for c in self.counters)
        line = (f"{self.steps} steps, {self.sim_time_s:.1f} s simulated in {self.wall_s:.1f} s "
                f"({self.realtime_factor:.1f}x real time), {drops} frames dropped")
        if self.realtime and self.steps:
            line += f", loop lateness p99 {self.lateness_p99_ms:.2f} ms"
        if not self.realtime:
            line += f", {self.lockstep_timeouts} lockstep timeouts"
        if self.mission is not None:
            line += "\n" + self.mission.summary()
        return line


class Simulator:
    """The fleet behind one endpoint per vehicle, stepped by a real-time or lockstep clock.

    ``mission``: a :class:`~hgam_fly.mission.world.MissionWorld` synced after every fleet step; it
    also provides the payload and the lasers unless ``payload`` / ``lasers`` are given."""

    def __init__(self, fleet: FleetApi, config: SimConfig | None = None, *, payload: PayloadProvider | None = None,
                 lasers: LaserProvider | None = None, epoch_us: int | None = None,
                 mission: MissionWorld | None = None) -> None:
        self.fleet = fleet
        self.config = cfg = config or SimConfig()
        n = fleet.n_vehicles
        if not 1 <= n <= MAX_VEHICLES:
            raise SimConfigError(
                f"a fleet of {n} vehicles cannot fly: MAVLink system ids are 1..255 and 255 is the ground "
                f"station's, so vehicle i is system i + 1 for at most {MAX_VEHICLES} vehicles.")
        self.mission = mission
        if mission is not None:
            if mission.n_uav != n:
                raise SimConfigError(
                    f"the mission's team {mission.profile.team} has {mission.n_uav} UAVs but the fleet has {n} "
                    "vehicles; give both the same team.")
            payload = payload if payload is not None else mission.payload_provider()
            lasers = lasers if lasers is not None else mission.laser_provider()
        period = cfg.period()
        self.clock = RealTimeClock(period) if cfg.realtime else LockstepClock(period, cfg.lockstep_timeout_s,
                                                                                  cfg.lockstep_beacon_s,
                                                                                  cfg.lockstep_spin_s)
        self.ports = PortPlan.for_team(n, cfg.base_port, cfg.bind_base_port, cfg.port_stride,
                                       remote_host=cfg.remote_host, bind_host=cfg.bind_host)
        self.epoch_us = int(time.time() * 1e6) if epoch_us is None else int(epoch_us)
        self.tlogs: list[TlogWriter] = []
        if cfg.tlog_dir is not None:
            self.tlogs = [TlogWriter(Path(cfg.tlog_dir) / f"vehicle-{i + 1}.tlog") for i in range(n)]
        geo = {} if cfg.geo_origin_deg is None else {"home_lat_deg": cfg.geo_origin_deg[0],
                                                       "home_lon_deg": cfg.geo_origin_deg[1]}
        ep_cfg = EndpointConfig(stream_hz=dict(cfg.stream_hz), signing_key=cfg.signing_key,
                                extra_remotes=tuple(cfg.extra_remotes), **geo)
        self.endpoints: list[VehicleEndpoint] = []
        try:
            for i in range(n):
                ep = VehicleEndpoint(i, fleet, self.ports, now_s=self.clock.now_s, config=ep_cfg,
                                     tlog=self.tlogs[i] if self.tlogs else None, epoch_us=self.epoch_us,
                                     payload=payload, lasers=lasers)
                ep.lockstep_on_setpoint = cfg.lockstep_on_setpoint
                self.endpoints.append(ep)
        except Exception:
            self.close()
            raise
        self.batch: StateFrameBatch | None = None
        if cfg.batch_from_vehicles and n >= cfg.batch_from_vehicles and hasattr(fleet, "state_arrays"):
            self.batch = StateFrameBatch(fleet, self.endpoints[0].origin, self.endpoints[0].dialect)
            if not any([ep.attach_batch(self.batch) for ep in self.endpoints]):
                self.batch = None
        self.payload = payload
        self.relay = (TeamRelay(n, cfg.relay_latency_s, cfg.relay_jitter_s, cfg.relay_loss, seed=cfg.seed)
                      if payload is not None else None)
        self._relay_every = max(1, round(1.0 / (cfg.relay_hz * period))) if cfg.relay_hz > 0 else 0
        self._stop = threading.Event()
        self._started = False
        self._socks = [ep.sock for ep in self.endpoints]
        self._by_fd = {ep.sock.fileno(): ep for ep in self.endpoints}
        # Lockstep waits on epoll where the platform has it: its cost does not grow with the fleet
        # (select's does: 2 us for 3 sockets, 34 us for 254), and its timeouts, whole milliseconds,
        # are zero or long there. Real time keeps select, whose waits end to the microsecond.
        self._epoll = select.epoll() if not cfg.realtime and hasattr(select, "epoll") else None
        if self._epoll is not None:
            for fd in self._by_fd:
                self._epoll.register(fd, select.EPOLLIN)
        self._waited = list(self.endpoints)     # lockstep waits for these vehicles' clients
        self._mission_mark: tuple[bool, int] = (False, -1)   # (started, step) last pushed

    # ---------------------------------------------------------------- ClockHost

    def service(self, timeout_s: float) -> None:
        """Wait up to ``timeout_s`` for input on any vehicle's socket and handle all of it."""
        wait = max(timeout_s, 0.0)
        # Real time: each readable socket is read until it is empty. Lockstep, where a client
        # sends about one datagram per step: one datagram per readable socket, then look again
        # without waiting until none is readable, which costs less than the read that comes back
        # empty.
        most = None if self.clock.realtime else 1
        by_fd = self._by_fd
        for _ in range(1 if most is None else self.config.max_lockstep_reads):
            try:
                if self._epoll is not None:
                    readable = [fd for fd, _ in self._epoll.poll(wait)]
                else:
                    readable = [sock.fileno() for sock in select.select(self._socks, [], [], wait)[0]]
            except (OSError, ValueError):  # a socket closed under us by close() from another thread
                self._stop.set()
                return
            if not readable:
                return
            for fd in readable:
                by_fd[fd].poll(most)
            wait = 0.0

    def all_ready(self) -> bool:
        return all(ep.lockstep_ready or ep.client_gone for ep in self._waited)

    def timed_out(self) -> None:
        """A lockstep wait ran out: the clients that had been answering and did not answer now are
        gone (until they answer again), so the clock does not wait a whole timeout for them at every
        later step. A vehicle whose client has never answered is still waited for: its client may
        be starting up."""
        for ep in self._waited:
            if not ep.lockstep_ready and ep.counters.lockstep_acks > 0:
                ep.client_gone = True

    def release(self, i: int) -> None:
        """Lockstep no longer waits for vehicle ``i``'s client (it is gone; thread-safe): the
        vehicle flies on as its autopilot decides (an offboard vehicle: Hold after COM_OF_LOSS_T)
        and the other vehicles' clients keep the clock."""
        self._waited = [ep for ep in self._waited if ep.index != i]

    def beacon(self) -> None:
        for ep in self.endpoints:
            ep.send_lockstep_beacon(self.clock.period_s)
            ep.flush()

    def stop_requested(self) -> bool:
        return self._stop.is_set()

    # ---------------------------------------------------------------- running

    def stop(self) -> None:
        """Ask a running loop to end after the current step (thread-safe)."""
        self._stop.set()

    def _emit(self) -> None:
        step = self.clock.step
        if self.relay is not None and self.payload is not None:
            t = self.clock.sim_time_s
            if self._relay_every and step % self._relay_every == 0:
                for i in range(self.fleet.n_vehicles):
                    state = self.payload.shared_state(i, t)
                    if state is not None:
                        self.relay.publish(state, t)
            for j, state in self.relay.deliver(t):
                self.endpoints[j].send_team_state(state)
        push = False
        if self.mission is not None and self.config.push_mission_step:
            mark = (self.mission.started_s is not None, self.mission.step)
            push = mark[0] and mark != self._mission_mark
            self._mission_mark = mark
        lockstep = not self.clock.realtime
        # Each vehicle's frames of the step leave in one datagram per destination. Without a batch
        # they leave as soon as they are built, so the first vehicle's client works while the
        # next vehicle's telemetry is built; a batch fills every vehicle's frames at once, after
        # all have queued theirs.
        each = self.batch is None
        for ep in self.endpoints:
            if push:
                ep.push_mission_step()
            ep.send_streams()
            if lockstep:
                ep.announce_lockstep(step, self.clock.period_s)
            if each:
                ep.flush()
        if not each:
            for ep in self.endpoints:
                ep.flush()

    def start(self) -> None:
        """Start the clock and send the first telemetry (step 0). :meth:`run` calls it; a test
        that drives the simulator by hand calls it once, then :meth:`service` and :meth:`tick`."""
        if self._started:
            raise SimError("a Simulator runs once; build a new one for another run.")
        self._started = True
        self.clock.start()
        if self.mission is not None:
            self.mission.sync(self.fleet)       # the mission clock starts with the vehicles where they are
        self._emit()

    def tick(self) -> None:
        """One step without waiting: the fleet advances one period, then the step's telemetry."""
        self.fleet.step(self.clock.period_s)
        self.clock.advance()
        if self.mission is not None:
            self.mission.sync(self.fleet)
        self._emit()

    def run(self, duration_s: float | None = None, max_wall_s: float | None = None,
            progress: Callable[[Simulator], None] | None = None, progress_every_s: float = 1.0) -> SimReport:
        """Run until ``duration_s`` of simulated time, ``max_wall_s`` of wall time or :meth:`stop`."""
        period = self.clock.period_s
        max_steps = round(duration_s / period) if duration_s is not None else 2**62
        # Python's collector runs right after each step's datagrams have left, never inside a step:
        # an old collection left to itself stalls a 254-vehicle loop for tens of milliseconds.
        collector = IdleCollector()
        collector.start()
        wall0 = time.perf_counter()
        next_progress = wall0 + progress_every_s
        self.start()
        try:
            while self.clock.step < max_steps and not self._stop.is_set():
                self.clock.wait(self)
                if self._stop.is_set():
                    break
                self.tick()
                collector.idle()
                if self.mission is not None and self.config.stop_at_mission_end and self.mission.episode_done:
                    break
                now = time.perf_counter()
                if max_wall_s is not None and now - wall0 >= max_wall_s:
                    break
                if progress is not None and now >= next_progress:
                    progress(self)
                    next_progress = now + progress_every_s
        except KeyboardInterrupt:
            pass  # Ctrl-C ends a run like stop(): the report and the logs are still wanted
        finally:
            collector.stop()
            for t in self.tlogs:
                t.flush()
        return self.report(time.perf_counter() - wall0)

    def start_background(self, duration_s: float | None = None, max_wall_s: float | None = None) -> threading.Thread:
        """Run in a daemon thread (for tests and notebooks); :meth:`stop` then ``join`` it."""
        self.result: SimReport | None = None

        def target() -> None:
            self.result = self.run(duration_s=duration_s, max_wall_s=max_wall_s)

        thread = threading.Thread(target=target, name="hgam-sim", daemon=True)
        thread.start()
        return thread

    def report(self, wall_s: float) -> SimReport:
        lat = np.asarray(getattr(self.clock, "lateness_s", ()), dtype=float)
        rep = SimReport(
            steps=self.clock.step, sim_time_s=self.clock.sim_time_s, wall_s=wall_s, realtime=self.clock.realtime,
            counters=[ep.counters.as_dict() for ep in self.endpoints],
            tlogs=[t.path for t in self.tlogs], ports=[(ep.bound[1], ep.remote[1]) for ep in self.endpoints],
            mission=self.mission.outcome() if self.mission is not None else None)
        if lat.size:
            rep.lateness_p50_ms, rep.lateness_p99_ms, rep.lateness_max_ms = (
                float(np.percentile(lat, 50)) * 1e3, float(np.percentile(lat, 99)) * 1e3, float(lat.max()) * 1e3)
        rep.resyncs = getattr(self.clock, "resyncs", 0)
        rep.lockstep_timeouts = getattr(self.clock, "timeouts", 0)
        return rep

    def total_counters(self) -> EndpointCounters:
        total = EndpointCounters()
        for ep in self.endpoints:
            total.add(ep.counters)
        return total

    def close(self) -> None:
        for ep in self.endpoints:
            ep.close()
        for t in self.tlogs:
            t.close()
        if getattr(self, "_epoll", None) is not None:
            self._epoll.close()

    def __enter__(self) -> Simulator:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()
        self.close()


def make_fleet(team: str = "2m1c", airframe: str | Path = "sih-quad", world: str | Path = "paper", *,
               starts_ned_m: np.ndarray | None = None, geofence_ned_m: np.ndarray | None = None) -> FleetApi:
    """The real fleet (``hgam_fly.sim.fleet.Fleet``) for a team string such as ``"2m1c"``, the NED
    origin at the world file's altitude. ``starts_ned_m`` (V, 3) NED metres: where the vehicles
    start (default: the fleet's start row at the origin); ``geofence_ned_m`` (6,): the fence box
    (default none). A mission world gives both: :meth:`MissionWorld.start_ned_m` and
    :attr:`MissionWorld.geofence_ned_m`."""
    from hgam_fly.dynamics.airframe import load_world_scale
    from hgam_fly.profile import parse_team
    from hgam_fly.sim.fleet import Fleet

    scale = load_world_scale(world)
    # Compile (or load from numba's cache) the dynamics kernels on a throw-away vehicle first: on a
    # fresh install that takes seconds, which must not fall inside a running clock where clients
    # would take the silence for a lost link.
    Fleet(1, airframe=airframe, origin_alt_amsl_m=scale.origin.alt_amsl_m).step(0.02)
    return Fleet(parse_team(team).size, airframe=airframe, origin_alt_amsl_m=scale.origin.alt_amsl_m,
                 start_ned_m=starts_ned_m, geofence_ned_m=geofence_ned_m)


def run_sim(team: str | None = None, base_port: int | None = None, realtime: bool = True,
            duration_s: float | None = None,
            signing_key: bytes | str | Path | None = None, tlog_dir: str | Path = DEFAULT_TLOG_DIR, *,
            seed: int = 0, period_s: float | None = None, bind_base_port: int | None = None, port_stride: int = 1,
            bind_host: str = "127.0.0.1", remote_host: str = "127.0.0.1",
            extra_remotes: tuple[tuple[str, int], ...] = (), stream_hz: dict[str, float] | None = None,
            max_wall_s: float | None = None, fleet: FleetApi | None = None, airframe: str | Path = "sih-quad",
            world: str | Path = "paper",
            payload: PayloadProvider | None = None, lasers: LaserProvider | None = None,
            progress: Callable[[Simulator], None] | None = None, on_start: Callable[[Simulator], None] | None = None,
            profile: str | Path | Profile | None = None, episode_seed: int = 0,
            starts_ned_m: np.ndarray | None = None,
            ) -> SimReport:
    """Start the fleet of ``team`` with one endpoint per vehicle and run it; returns the report.

    ``team``: ``"<M>m<C>c"``; default the profile's team, or ``"2m1c"`` without a profile.
    ``profile`` (a shipped name, a YAML path or a Profile): run that mission world, episode
    ``episode_seed``, beside the vehicles (``team`` overrides its team); the vehicles then start
    at the mission's start positions (``starts_ned_m`` (V, 3) NED metres overrides them) inside
    the world's walls as a geofence, and the run ends with the episode.

    ``airframe`` / ``world``: shipped names or YAML paths (``sim/airframes``, ``sim/worlds``); the
    world file gives the geodetic origin. ``signing_key``: 32 key bytes, or the path of a key file
    (:func:`hgam_fly.link.signing.load_signing_key`).
    Logs go to ``tlog_dir/<YYYYmmdd-HHMMSS>/vehicle-<sysid>.tlog``. ``fleet`` replaces the real
    fleet (tests); ``on_start`` is called once the sockets are bound, before the first step.
    """
    from hgam_fly.link.signing import load_signing_key

    key = signing_key
    if isinstance(signing_key, (str, Path)):
        key = load_signing_key(signing_key)
    from hgam_fly.dynamics.airframe import load_world_scale

    mission = None
    if profile is not None:
        from hgam_fly.mission.world import MissionWorld

        mission = MissionWorld(profile, episode_seed, world=world, team=team)
        team = str(mission.profile.team)
    team = team or "2m1c"
    if fleet is None:
        fence = mission.geofence_ned_m if mission is not None else None
        if starts_ned_m is None and mission is not None:
            starts_ned_m = mission.start_ned_m()
        fleet = make_fleet(team, airframe=airframe, world=world, starts_ned_m=starts_ned_m, geofence_ned_m=fence)
    origin = load_world_scale(world).origin
    run_dir = new_run_dir(tlog_dir)
    cfg = SimConfig(realtime=realtime, period_s=period_s, seed=seed, base_port=base_port,
                    bind_base_port=bind_base_port, port_stride=port_stride, bind_host=bind_host,
                    remote_host=remote_host, extra_remotes=tuple(extra_remotes), signing_key=key,  # type: ignore[arg-type]
                    tlog_dir=run_dir, stream_hz=dict(stream_hz or {}), geo_origin_deg=(origin.lat_deg, origin.lon_deg))
    with Simulator(fleet, cfg, payload=payload, lasers=lasers, mission=mission) as sim:
        if on_start is not None:
            on_start(sim)
        return sim.run(duration_s=duration_s, max_wall_s=max_wall_s, progress=progress)


# ---------------------------------------------------------------------------- command line
