"""One flying agent per UAV: start-up, then perception -> observation -> policy -> safety -> setpoint.

    agent = Agent(AgentConfig(connect="udpin://127.0.0.1:14540", index=0, profile="paper-2m1c",
                              policy="greedy", lockstep=True))
    report = agent.run()          # returns when the mission ends, the link is lost or Ctrl-C

Start-up, one step after the other, each bounded by ``startup_timeout_s`` of vehicle time:
heartbeat and health (SYS_STATUS: GPS and pre-arm bits healthy, a position) -> arm -> takeoff
(to MIS_TAKEOFF_ALT) -> setpoints streaming -> OFFBOARD -> climb to the UAV's altitude layer
(the z of the setpoint; climbing in OFFBOARD at MPC_Z_VEL_MAX_UP is twice as fast as the
Takeoff mode's MPC_TKO_SPEED) -> the mission. On its layer the agent holds it until the
vehicle's HGAM_MISSION_STATUS stream says the mission runs (beside our simulator the mission
clock starts once the whole team is on its layers, :class:`~hgam_fly.mission.world.MissionWorld`'s
``on_station_m``), then decides every step.

Each decision (once per mission step, ``step_s`` of vehicle time): the agent asks the vehicle for
its fresh HGAM_MISSION_STATUS, HGAM_POIS_IN_VIEW (a MUAV) and OBSTACLE_DISTANCE
(MAV_CMD_REQUEST_MESSAGE), so that it sees the world as the world's last step left it; then
:class:`~hgam_fly.agent.perception.Perception` (team mates from the relay's HGAM_TEAM_STATE,
predicted to now by their Kalman filters, :mod:`hgam_fly.agent.tracking`, for the observation
and for the safety filter's separation alike) -> the world's encoder -> the policy -> heading
and step fraction (:func:`hgam_fly.dynamics.kinematic.headings`) x the mission speed
(``step_length`` units per ``step_s``, 5.2 m/s in the ``paper`` world) -> the safety filter
(:class:`hgam_fly.safety.cbf.SafetyFilter`, in metres and seconds in the mission frame's axes:
x east, y north; v_max the mission speed, a_max the vehicle's MPC_ACC_HOR, r_safe the UAV radius
plus ``safety_margin_m``, walls the world's workspace, dt one mission step, the time a command is
held) -> a SET_POSITION_TARGET_LOCAL_NED with north/east velocity and the layer's z.

Clocks. **Lockstep** (``lockstep=True``, see :mod:`hgam_fly.sim.clock`): the agent answers every
HGAM_LOCKSTEP announcement with one setpoint, which counts as done; vehicle time is the
announcement's ``time_usec``. **Real time**: setpoints stream at ``setpoint_hz`` (>= 20 Hz, as
MAVSDK) of wall time; vehicle time is the last LOCAL_POSITION_NED's ``time_boot_ms`` plus the wall
time since it arrived. Decisions happen at ``t0 + k * step_s``, ``t0`` the mission's start as
the statuses imply (``time - step * step_s``, the smallest seen). A step's perception: the
simulator pushes each new step's OBSTACLE_DISTANCE, HGAM_POIS_IN_VIEW and HGAM_MISSION_STATUS
together (:meth:`~hgam_fly.sim.endpoint.VehicleEndpoint.push_mission_step`), so the agent decides
as soon as a status of a new step arrives with lasers and PoIs no older than it; otherwise (a
vehicle that does not push) it requests the three (MAV_CMD_REQUEST_MESSAGE) at the step's time.

Ctrl-C (or SIGTERM, see ``__main__``), a link silent for ``link_timeout_s`` wall seconds, the end
of the mission or ``max_wall_s``: the agent commands Hold, then Land (short, bounded tries), and
returns its :class:`AgentReport` (decisions, safety interventions and fallbacks, decision latency).

Subclasses change the mission source and what is sent through a few hooks: ``_perceive``
(which messages reach the perception), ``_poll_mission`` (the step to decide, or None),
``_keep_offboard``, ``_on_decision``, ``_send_setpoint`` and ``_shutdown``;
:class:`hgam_fly.agent.fly.FlyAgent` (``hgam-fly fly``) is the one there is.
"""

from __future__ import annotations

import logging
import math
import os
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hgam_fly.agent.collector import IdleCollector
from hgam_fly.agent.perception import Perception, TrackingNoise
from hgam_fly.agent.policy import load_agent_policy
from hgam_fly.dynamics.airframe import load_airframe, load_world_scale
from hgam_fly.errors import HgamFlyError, LinkError, LinkTimeoutError
from hgam_fly.jsonio import write_json
from hgam_fly.link.client import FRAME_LOCAL_NED, VehicleLink
from hgam_fly.link.px4 import MAV_MODE_FLAG_SAFETY_ARMED, PX4_AUTO_SUB, PX4_MAIN
from hgam_fly.mission.payload import MISSION_STEP_MESSAGES
from hgam_fly.profile import load_profile
from hgam_fly.registry import default_policy, policy_profile
from hgam_fly.safety.cbf import SafetyFilter, SafetyState, mission_safety_params

# SET_POSITION_TARGET_LOCAL_NED: north/east velocity and down position used; x/y position, vz,
# accelerations, yaw and yaw rate ignored (bits 1, 2, 32, 64, 128, 256, 1024, 2048)
TYPE_MASK_VEL_XY_POS_Z = 0x1 | 0x2 | 0x20 | 0x40 | 0x80 | 0x100 | 0x400 | 0x800
PHASES = ("connect", "healthy", "armed", "takeoff", "streaming", "offboard", "mission", "ended")
_CONNECT, _HEALTHY, _ARMED, _TAKEOFF, _STREAMING, _OFFBOARD, _MISSION, _ENDED = PHASES
log = logging.getLogger(__name__)
STREAM_BEFORE_OFFBOARD_S = 0.3    # vehicle seconds of setpoints before asking for OFFBOARD (PX4 wants a stream)


def _status_of(heartbeat: Any) -> tuple[int, int]:
    """(armed flag, custom mode) of a HEARTBEAT: what a lockstep hold lasts through."""
    return int(heartbeat.base_mode) & MAV_MODE_FLAG_SAFETY_ARMED, int(heartbeat.custom_mode)


class AgentError(HgamFlyError):
    """The agent cannot start or fly (bad option, the vehicle refuses start-up)."""


class _Stop(Exception):
    """Ends the flight loop with a reason (mission over, time limit)."""

    def __init__(self, reason: str):
        super().__init__(reason)
        self.reason = reason


def parse_connect(url: str) -> tuple[str, int]:
    """``udpin://HOST:PORT`` -> (host, port): the UDP address the agent listens on (the vehicle sends first)."""
    scheme, sep, rest = url.partition("://")
    host, _, port = rest.rpartition(":")
    if not sep or scheme != "udpin" or not port.isdigit():
        raise AgentError(f"--connect {url!r} is not udpin://HOST:PORT, e.g. udpin://127.0.0.1:14540 "
                         "(the agent listens there; vehicle i sends to port 14540 + i).")
    return host or "0.0.0.0", int(port)


def layer_altitudes(profile) -> np.ndarray:
    """(U,) each UAV's altitude layer in units: spread evenly over ``world.altitude``, as
    :class:`hgam_fly.env.batched.BatchedEnv` places them (a test checks they agree)."""
    n = profile.team.size
    lo, hi = profile.world.altitude
    return np.linspace(lo, hi, n) if n > 1 else np.array([lo])


def command_velocity(ax: float, ay: float, hover_below: float, full_step: float,
                     speed_m_s: float) -> tuple[float, float]:
    """The velocity (east, north) m/s an action ``(ax, ay)`` asks for: its heading and step
    fraction (:func:`hgam_fly.dynamics.kinematic.headings`, the world's rule, computed here on two
    floats because numpy's per-call cost on a (2,) array is most of its time) times the mission
    speed. ``tests/agent/test_policy.py`` checks it gives what ``headings`` gives."""
    ax, ay = min(max(ax, -1.0), 1.0), min(max(ay, -1.0), 1.0)
    norm = math.sqrt(ax * ax + ay * ay)
    frac = min(max((norm - hover_below) / (full_step - hover_below), 0.0), 1.0)
    if frac <= 0.0:
        return 0.0, 0.0
    m, step = max(norm, 1e-12), frac * speed_m_s
    return ax / m * step, ay / m * step


@dataclass
class AgentConfig:
    """How one agent connects, what it flies and its limits (times: wall s unless *vehicle*)."""

    connect: str = "udpin://127.0.0.1:14540"
    index: int = 0
    role: str | None = None                  # "muav" / "cuav"; None: from the index (MUAVs first)
    profile: str = "paper-2m1c"
    policy: str | None = None                # None: the shipped HGAM for the profile, else greedy
    lockstep: bool = False
    # lockstep: between decisions, hold the setpoint (HGAM_LOCKSTEP.hold_until_step) so that the
    # clock does not wait for this agent at every period; the same trajectories either way
    lockstep_hold: bool = True
    world: str = "paper"
    airframe: str = "sih-quad"               # limits used when the vehicle does not answer a parameter read
    seed: int = 0
    setpoint_hz: float = 25.0                # real time: setpoint stream rate
    safety_margin_m: float | None = None     # added to the UAV radius; None: one mission step of travel
    safety: bool = True
    # team mates' Kalman filters (perception.TrackingNoise): None -> the airframe's MPC_ACC_HOR
    track_accel_std_m_s2: float | None = None
    track_pos_std_m: float = 0.1             # noise of a mate's report (its own estimate)
    track_vel_std_m_s: float = 0.1
    track_max_predict_s: float = 1.0         # the longest a silent mate is extrapolated
    startup_timeout_s: float = 120.0         # vehicle seconds for the whole start-up
    link_timeout_s: float = 3.0              # no frame from the vehicle for this long: the link is lost
    command_timeout_s: float = 0.5
    max_wall_s: float | None = None
    report_path: Path | None = None
    # every decision's input and output (mission step, observation, local graph and mask, action,
    # velocity before and after the safety filter) saved here as .npz at the end; None: not kept
    decision_log: Path | None = None


@dataclass
class AgentReport:
    """What one agent did; ``latency_ms`` is perception + policy + safety per decision."""

    index: int
    role: str
    policy: str
    exit_reason: str = ""
    phase: str = _CONNECT
    decisions: int = 0
    interventions: int = 0
    intervention_m_s: float = 0.0           # summed size of the changes |v - v_cmd|, m/s
    fallbacks: int = 0
    bad_actions: int = 0
    mode_losses: int = 0
    steps_answered: int = 0
    steps_held: int = 0                      # lockstep steps answered in advance by a hold
    steps_pushed: int = 0                    # decisions on a step the vehicle pushed whole (no requests)
    last_mission_step: int = -1
    offboard_at_s: float = math.nan          # vehicle time OFFBOARD was reported
    layer_reached_at_s: float = math.nan     # vehicle time the altitude layer was reached
    layer_alt_m: float = math.nan
    alt_at_mission_m: float = math.nan
    latency_p50_ms: float = math.nan
    latency_p99_ms: float = math.nan
    latency_max_ms: float = math.nan
    # the same decisions in this process's CPU time: the wall figures less any wait for a core
    # (several processes on fewer cores, all woken by the same mission step)
    latency_cpu_p50_ms: float = math.nan
    latency_cpu_p99_ms: float = math.nan
    # p50 and p99 (ms) of each part of a decision: "perception", "policy", "safety"
    latency_parts_ms: dict[str, list[float]] = field(default_factory=dict)
    wall_s: float = 0.0
    phase_at_s: dict[str, float] = field(default_factory=dict)   # vehicle time each phase began
    fallback_status: dict[str, int] = field(default_factory=dict)  # solver status of each fallback
    # decisions on which each kind of safety constraint shaped the velocity ("obstacle", "wall",
    # "mate", "speed", "accel": the filter's info["binding"])
    binding: dict[str, int] = field(default_factory=dict)
    messages: dict[str, int] = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in asdict(self).items()}


def write_decision_log(path: Path, decisions: list[tuple]) -> None:
    """The decisions ``(step, obs, graph, mask, action, policy_ne, cmd_ne)`` as one .npz at
    ``path`` (written whole, then renamed): ``step`` (K,) mission step, ``obs`` (K, D),
    ``graph`` (K, 2, Dn), ``mask`` (K, 2), ``action`` (K, 2) the actor's output, ``policy_ne_m_s``
    and ``cmd_ne_m_s`` (K, 2) north, east m/s before and after the safety filter."""
    cols = list(zip(*decisions, strict=True))
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".part")
    with open(tmp, "wb") as f:
        np.savez(f, step=np.asarray(cols[0], np.int64), obs=np.stack(cols[1]), graph=np.stack(cols[2]),
                 mask=np.stack(cols[3]), action=np.asarray(cols[4], np.float64),
                 policy_ne_m_s=np.stack(cols[5]), cmd_ne_m_s=np.stack(cols[6]))
    os.replace(tmp, path)


class Agent:
    """One UAV's agent (see the module docstring)."""

    sends_commands = True    # False: a passive agent (``hgam-fly fly --dry-run``) that changes nothing

    def __init__(self, config: AgentConfig):
        self.config = cfg = config
        profile = load_profile(cfg.profile)
        policy_name = cfg.policy or default_policy(profile)
        # in the observation layout the policy reads (the shipped generalist reads the set layout)
        self.profile = policy_profile(policy_name, profile)
        self.scale = load_world_scale(cfg.world)
        self.airframe = load_airframe(cfg.airframe)
        p = self.profile
        m, u = p.team.muavs, p.team.size
        if not 0 <= cfg.index < u:
            raise AgentError(f"--index {cfg.index} is out of range: team {p.team} of profile {p.name!r} has "
                             f"UAVs 0..{u - 1} (MUAVs first).")
        role = "muav" if cfg.index < m else "cuav"
        if cfg.role is not None and cfg.role != role:
            raise AgentError(f"--role {cfg.role} does not fit --index {cfg.index}: in team {p.team} UAVs 0..{m - 1} "
                             f"are MUAVs and {m}..{u - 1} CUAVs, so UAV {cfg.index} is a {role.upper()}.")
        self.role = role
        self.sysid = cfg.index + 1
        accel = cfg.track_accel_std_m_s2
        noise = TrackingNoise(accel_std_m_s2=float(self.airframe.autopilot.MPC_ACC_HOR) if accel is None else accel,
                              pos_std_m=cfg.track_pos_std_m, vel_std_m_s=cfg.track_vel_std_m_s)
        self.perception = Perception(p, cfg.index, self.scale, max_predict_s=cfg.track_max_predict_s, tracking=noise)
        # (``hgam-fly fly`` names its shadow mission's layout episode_seed; the simulator's agents, seed)
        self.policy = load_agent_policy(policy_name, p, cfg.index, seed=cfg.seed + cfg.index,
                                        episode_seed=getattr(cfg, "episode_seed", cfg.seed))
        if hasattr(self.policy, "bind"):
            self.policy.bind(self.perception)
        self.unit_m, self.step_s = float(self.scale.unit_m), float(self.scale.step_s)
        self.speed_m_s = self.scale.speed_m_s(p.uav.step_length)
        self.layer_m = float(layer_altitudes(p)[cfg.index] * self.unit_m)
        self.report = AgentReport(index=cfg.index, role=role, policy=self.policy.name, layer_alt_m=self.layer_m)
        self.host, self.port = parse_connect(cfg.connect)
        self.link: VehicleLink | None = None
        self.safety: SafetyFilter | None = None
        self.phase = _CONNECT
        self._latency: list[float] = []
        self._latency_cpu: list[float] = []
        self._latency_parts: list[tuple[float, float, float]] = []   # perception, policy, safety (s)
        self._fallback_log: list[dict] = []
        self._decisions: list[tuple] | None = [] if cfg.decision_log is not None else None
        self.cmd_ne_m_s = np.zeros(2)             # the certified horizontal velocity: north, east
        self.policy_ne_m_s = np.zeros(2)          # the policy's velocity before the safety filter
        self.last_info: dict[str, Any] = {}       # the safety filter's report on the last decision
        n_beams = self.profile.sensors.laser_beams
        self._safety_state = SafetyState(pos=np.zeros(2), vel=np.zeros(2), ranges=np.zeros(n_beams))
        self._no_mates = np.zeros((0, 2))
        self._v_cmd = np.zeros(2)
        self._lockstep_step = -1                  # the lockstep step being answered
        self._hb: Any = None
        self._held: tuple[int, tuple[int, int]] | None = None   # (step, status) a hold was sent at
        self._sys_status: Any = None
        self._rx_wall = time.monotonic()
        self._pos_rx_wall = math.nan
        self._lockstep_pending: tuple[int, float] | None = None
        self._answered = -1
        self._t0_s = math.inf                     # mission start on the vehicle clock (estimate)
        self._next_poll_s = -math.inf
        self._phase_since_s = math.nan
        self._start_s = math.nan
        self._streamed = 0
        self._last_offboard_try_s = -math.inf

    # ------------------------------------------------------------------ running

    def open(self) -> None:
        """Bind the link's UDP port and warm up the hot path (the encoder's compiled code, the
        policy, the QP) so that the first decision is as fast as the others. :meth:`run` calls it
        when it has not been called."""
        if self.link is not None:
            return
        self.link = link = VehicleLink(self.port, self.host, target_system=self.sysid)
        m = link.dialect
        link.decode_only = {getattr(m, f"MAVLINK_MSG_ID_{n}") for n in (
            "HEARTBEAT", "SYS_STATUS", "EXTENDED_SYS_STATE", "LOCAL_POSITION_NED", "OBSTACLE_DISTANCE",
            "COMMAND_ACK", "PARAM_VALUE", "HGAM_MISSION_STATUS", "HGAM_POIS_IN_VIEW", "HGAM_TEAM_STATE",
            "HGAM_LOCKSTEP")}
        link.on_message(self._on_message)
        link.on_message(self._perceive)
        obs, graph, mask = self.perception.observe()
        self.policy.act(obs.copy(), graph.copy(), mask.copy())
        self.acc_hor_m_s2 = float(self.airframe.autopilot.MPC_ACC_HOR)
        self.safety = self._make_safety()
        if self.safety is not None:
            self.safety.certify(SafetyState(pos=np.zeros(2), vel=np.zeros(2), ranges=self.perception.laser),
                                np.zeros(2))

    def run(self) -> AgentReport:
        """Connect, start up, fly the mission; always ends with Hold and Land (see the module docstring)."""
        wall0 = self._wall0 = time.monotonic()
        reason = "mission ended"
        collector = IdleCollector()
        self._collector = collector
        try:
            self.open()
            self._rx_wall = time.monotonic()
            collector.start()        # from here Python's collector runs between decisions only
            if self.config.lockstep:
                self._run_lockstep()
            else:
                self._run_realtime()
        except AgentError as err:
            reason = f"refused: {err}"
            raise
        except _Stop as stop:
            reason = stop.reason
        except KeyboardInterrupt:
            reason = "interrupted"
        except LinkTimeoutError as err:
            reason = f"link lost ({err})"
        finally:
            collector.stop()
            if reason != "mission ended" and self.report.last_mission_step >= self.profile.world.max_steps - 1:
                # the last step was decided: the simulator stopping (silence, or the runner's
                # SIGTERM) is the mission's end, not a failure
                reason = "mission ended"
            self.report.exit_reason = reason
            try:
                self._shutdown()
            except KeyboardInterrupt:
                # a second Ctrl-C, or the runner's SIGTERM while Hold and Land wait for their ACKs
                # (the simulator stops at the mission's end): the report is still written
                pass
            self.report.wall_s = time.monotonic() - wall0
            self._finish_report()
        return self.report

    def _check_wall(self) -> None:
        cfg = self.config
        now = time.monotonic()
        if cfg.max_wall_s is not None and now - self._wall0 > cfg.max_wall_s:
            raise _Stop(f"time limit of {cfg.max_wall_s} s wall")
        if now - self._rx_wall > cfg.link_timeout_s:
            raise LinkTimeoutError(f"no frame from system {self.sysid} for {cfg.link_timeout_s} s")

    def _run_lockstep(self) -> None:
        link = self.link
        for _ in range(100_000_000):   # bounded: each pass waits at most 50 ms or answers a step
            self._check_wall()
            link.pump(0.05)
            pending = self._lockstep_pending
            if pending is None or pending[0] <= self._answered:
                continue
            step, now_s = pending
            self._lockstep_step = step
            self._tick(now_s)
            self._answered = step
            self.report.steps_answered += 1
            hold = self._lockstep_hold()
            if hold > step:
                self.link.lockstep_done(step, hold)
                self._answered = hold          # the steps up to it are answered by the hold
                self._held = (step, _status_of(self._hb))
                self.report.steps_held += hold - step
            self._collector.idle()

    def _lockstep_hold(self) -> int:
        """The last lockstep step through which the setpoint just sent stands (0: none). In the
        mission, with the vehicle pushing every mission step, each period until the next step only
        sends the same setpoint again; the hold ends two periods before that step can arrive (the
        agent then answers one period as usual and decides at the next)."""
        if not self.config.lockstep_hold or self.phase != _MISSION or not self.report.steps_pushed \
                or self._hb is None:
            return 0
        lock = self.link.latest.get("HGAM_LOCKSTEP")
        period_s = lock.period_us / 1e6 if lock is not None else 0.0
        if not period_s > 0.0 or not math.isfinite(self._next_poll_s):
            return 0
        return math.ceil(self._next_poll_s / period_s) - 2

    def _run_realtime(self) -> None:
        link = self.link
        period = 1.0 / max(self.config.setpoint_hz, 20.0)
        next_tick = time.monotonic()
        for _ in range(100_000_000):
            self._check_wall()
            remaining = next_tick - time.monotonic()
            link.pump(max(remaining, 0.0))
            if time.monotonic() < next_tick:
                continue
            next_tick += period
            if next_tick < time.monotonic():          # late: resume the rate from now, no burst
                next_tick = time.monotonic() + period
            if link.vehicle_addr is None or not self.perception.has_position:
                continue                              # the vehicle clock comes with its position
            self._tick(self._vehicle_now_s())
            self.report.steps_answered += 1
            self._collector.idle()

    def _vehicle_now_s(self) -> float:
        t = self.perception.position_time_s
        if not math.isfinite(t):
            return 0.0
        return t + (time.monotonic() - self._pos_rx_wall)

    # ------------------------------------------------------------------ messages

    def _perceive(self, msg: Any) -> None:
        self.perception.handle(msg)

    def _on_message(self, msg: Any) -> None:
        self._rx_wall = time.monotonic()
        kind = msg.get_type()
        if kind == "HGAM_LOCKSTEP":
            if msg.target_system == 0:
                self._lockstep_pending = (int(msg.step), msg.time_usec / 1e6)
        elif kind == "HEARTBEAT":
            self._hb = msg
            if self._held is not None and _status_of(msg) != self._held[1]:
                # armed or mode changed: the simulator ends the hold, so answer the steps again
                self._answered = min(self._answered, self._held[0])
                self._held = None
        elif kind == "SYS_STATUS":
            self._sys_status = msg
        elif kind == "LOCAL_POSITION_NED":
            self._pos_rx_wall = self._rx_wall
        elif kind == "HGAM_MISSION_STATUS":
            self._t0_s = min(self._t0_s, msg.time_usec / 1e6 - msg.step * self.step_s)

    # ------------------------------------------------------------------ one control period

    @property
    def _mode(self) -> tuple[int, int]:
        return self.link.mode if self._hb is not None else (0, 0)

    def _healthy(self) -> bool:
        s = self._sys_status
        if s is None or self._hb is None or not self.perception.has_position:
            return False
        m = self.link.dialect
        need = m.MAV_SYS_STATUS_SENSOR_GPS | m.MAV_SYS_STATUS_PREARM_CHECK
        return (s.onboard_control_sensors_health & need) == need

    def _enter(self, phase: str, now_s: float) -> None:
        self.phase = self.report.phase = phase
        self._phase_since_s = now_s
        self.report.phase_at_s[phase] = now_s

    def _tick(self, now_s: float) -> None:
        """One control period at vehicle time ``now_s``: advance the start-up or decide, then send
        the setpoint (in lockstep: the answer to the step)."""
        if math.isnan(self._start_s):
            self._start_s = now_s
            self._on_connected()
        if self.phase != _MISSION and now_s - self._start_s > self.config.startup_timeout_s:
            raise AgentError(f"system {self.sysid} did not finish start-up within {self.config.startup_timeout_s} s "
                             f"of vehicle time (stuck in phase {self.phase!r}).")
        getattr(self, f"_phase_{self.phase}")(now_s)
        self._send_setpoint()

    def _on_connected(self) -> None:
        link = self.link
        self._enter(_CONNECT, self._start_s)
        if self.config.lockstep and self._lockstep_pending is not None and self.sends_commands:
            # at short lockstep periods position telemetry comes every period
            period_s = None
            lock = link.latest.get("HGAM_LOCKSTEP")
            if lock is not None and lock.period_us > 0:
                period_s = lock.period_us / 1e6
            if period_s is not None and period_s < 1.0 / 30.0:
                link.set_message_interval("LOCAL_POSITION_NED", 1.0 / period_s, timeout_s=self.config.command_timeout_s)
        acc = self._param("MPC_ACC_HOR")
        self.takeoff_alt_m = self._param("MIS_TAKEOFF_ALT")
        self.alt_radius_m = self._param("NAV_MC_ALT_RAD")
        if acc != self.acc_hor_m_s2:
            self.acc_hor_m_s2 = acc
            self.safety = self._make_safety()

    def _param(self, name: str) -> float:
        """A parameter as the vehicle has it; the airframe file's value if it does not answer."""
        try:
            value = self.link.get_param(name, timeout_s=self.config.command_timeout_s)
            if math.isfinite(value):
                return value
        except LinkError:
            pass
        return float(getattr(self.airframe.autopilot, name))

    def _make_safety(self) -> SafetyFilter | None:
        if not self.config.safety:
            return None
        return SafetyFilter(mission_safety_params(self.profile, self.unit_m, self.step_s, self.acc_hor_m_s2,
                                                  margin_m=self.config.safety_margin_m))

    def _alt_m(self) -> float:
        return -float(self.perception.pos_ned_m[2]) if self.perception.has_position else math.nan

    def _phase_connect(self, now_s: float) -> None:
        if self._healthy():
            self._enter(_HEALTHY, now_s)

    def _phase_healthy(self, now_s: float) -> None:
        if self.link.armed:
            self._enter(_ARMED, now_s)
            return
        try:
            self.link.arm(timeout_s=self.config.command_timeout_s)
        except LinkError as err:
            if isinstance(err, LinkTimeoutError):
                raise
            return                                   # refused for now (e.g. still settling): try next period
        self._enter(_ARMED, now_s)

    def _phase_armed(self, now_s: float) -> None:
        main, sub = self._mode
        if self._alt_m() >= self.takeoff_alt_m - self.alt_radius_m:
            self._enter(_STREAMING, now_s)           # already in the air
            return
        if not (main == PX4_MAIN["AUTO"] and sub == PX4_AUTO_SUB["TAKEOFF"]):
            self.link.takeoff(timeout_s=self.config.command_timeout_s)
        self._enter(_TAKEOFF, now_s)

    def _phase_takeoff(self, now_s: float) -> None:
        if self._alt_m() >= self.takeoff_alt_m - self.alt_radius_m:
            self._enter(_STREAMING, now_s)
            self._streamed = 0

    def _phase_streaming(self, now_s: float) -> None:
        self._streamed += 1
        if now_s - self._phase_since_s < STREAM_BEFORE_OFFBOARD_S or self._streamed < 3:
            return
        self.link.set_offboard(timeout_s=self.config.command_timeout_s)
        self.report.offboard_at_s = now_s
        self._enter(_OFFBOARD, now_s)

    def _phase_offboard(self, now_s: float) -> None:
        if abs(self._alt_m() - self.layer_m) <= self.alt_radius_m and self._mode[0] == PX4_MAIN["OFFBOARD"]:
            self.report.layer_reached_at_s = now_s
            self.report.alt_at_mission_m = self._alt_m()
            self._enter(_MISSION, now_s)
            self._next_poll_s = -math.inf

    def _phase_mission(self, now_s: float) -> None:
        self._keep_offboard(now_s)
        step = self._poll_mission(now_s)
        if step is None:
            return
        if not self.perception.alive or step >= self.profile.world.max_steps:
            self.cmd_ne_m_s[:] = 0.0
            self._enter(_ENDED, now_s)
            raise _Stop("mission ended" if self.perception.alive
                        else "left the mission (collision, empty battery or loss)")
        self.report.last_mission_step = step      # the last step decided
        self.decide(now_s)
        self._on_decision(now_s, step)

    def _keep_offboard(self, now_s: float) -> None:
        if self._mode[0] != PX4_MAIN["OFFBOARD"] and now_s - self._last_offboard_try_s > 1.0:
            # a failsafe (geofence, offboard loss) took the vehicle to Hold: count it, ask again
            self.report.mode_losses += 1
            self._last_offboard_try_s = now_s
            try:
                self.link.set_offboard(timeout_s=self.config.command_timeout_s)
            except LinkError as err:
                if isinstance(err, LinkTimeoutError):
                    raise

    def _poll_mission(self, now_s: float) -> int | None:
        """The mission step the perception now holds, when it is one not decided yet; else None.
        Here the vehicle carries the mission payload: the step it pushed whole, or else ask it
        for the step's status, PoIs and lasers at the step's time (:mod:`hgam_fly.agent.fly`
        runs the mission world inside the agent instead)."""
        if not math.isfinite(self._t0_s):
            # (no HGAM_MISSION_STATUS yet: the mission clock has not started, e.g. it waits for
            # the whole team to reach its layers; a request now would go unanswered. Hold the
            # layer until the vehicle's status stream says the mission runs.)
            return None
        pushed = self.perception.step_ready(self.report.last_mission_step)
        if pushed is not None:          # the vehicle sent the new step's status, lasers and PoIs
            if not self.report.steps_pushed and self.config.lockstep and self.sends_commands:
                self._stop_pushed_streams()
            self.report.steps_pushed += 1
            self._next_poll_s = self._t0_s + (pushed + 1) * self.step_s - 1e-6
            return pushed
        if now_s < self._next_poll_s:
            return None
        link, timeout = self.link, self.config.command_timeout_s
        status = link.request_message("HGAM_MISSION_STATUS", timeout_s=timeout)
        step = int(status.step)
        if step <= self.report.last_mission_step:
            self._next_poll_s = now_s + 1e-6        # not stepped yet: ask again next period
            return None
        if self.role == "muav":
            link.request_message("HGAM_POIS_IN_VIEW", timeout_s=timeout)
        link.request_message("OBSTACLE_DISTANCE", timeout_s=timeout)
        self._next_poll_s = self._t0_s + (step + 1) * self.step_s - 1e-6
        return step

    def _stop_pushed_streams(self) -> None:
        """The vehicle pushes every step's lasers, PoIs and status: their periodic streams
        (10, 5 and 5 Hz, between steps unchanged copies) only cost both sides time; turn them off
        on this link (in lockstep only: a real-time link keeps them as a fallback)."""
        for name in MISSION_STEP_MESSAGES:
            try:
                self.link.set_message_interval(name, 0.0, timeout_s=self.config.command_timeout_s)
            except LinkError as err:
                if isinstance(err, LinkTimeoutError):
                    raise

    def _on_decision(self, now_s: float, step: int) -> None:
        """Called after each decision (a subclass logs it)."""

    def _phase_ended(self, now_s: float) -> None:
        raise _Stop("mission ended")

    # ------------------------------------------------------------------ the decision

    def decide(self, now_s: float) -> np.ndarray:
        """One decision from the current perception; sets and returns the certified velocity
        ``cmd_ne_m_s`` (2,) north, east m/s."""
        c0 = time.thread_time()
        t0 = time.perf_counter()
        obs, graph, mask = self.perception.observe(now_s)
        t1 = time.perf_counter()
        action = self.policy.act(obs, graph, mask)
        t2 = time.perf_counter()
        ax, ay = float(action[0]), float(action[1])
        if not (math.isfinite(ax) and math.isfinite(ay)):
            self.report.bad_actions += 1
            ax = ay = 0.0
        u = self.profile.uav
        ve, vn = command_velocity(ax, ay, u.hover_below_norm, u.full_step_norm, self.speed_m_s)   # (east, north) m/s
        self.policy_ne_m_s[0], self.policy_ne_m_s[1] = vn, ve
        if self.safety is not None:
            per, st, scale = self.perception, self._safety_state, self.unit_m
            np.multiply(per.pos, scale, out=st.pos)                   # mission frame: x east, y north
            # the setpoint the vehicle's velocity reference is ramping towards (east, north): the
            # acceleration limit bounds the change from it, as PX4 ramps at MPC_ACC_HOR from its
            # reference, not from the measured velocity, which lags (see SafetyState)
            st.vel[0], st.vel[1] = self.cmd_ne_m_s[1], self.cmd_ne_m_s[0]
            np.multiply(per.laser, scale, out=st.ranges)
            near = per.same_layer_mates(tolerance=2.0 * u.radius)
            if len(near):
                st.others_pos, st.others_vel = per.pred_pos[near] * scale, per.pred_vel_unit_s[near] * scale
            else:
                st.others_pos = st.others_vel = self._no_mates
            v_cmd = self._v_cmd
            v_cmd[0], v_cmd[1] = ve, vn
            v, info = self.safety.certify(st, v_cmd)
            self.last_info = info
            ve, vn = float(v[0]), float(v[1])
            if info["solved"]:
                self.report.interventions += int(info["intervened"])
                self.report.intervention_m_s += float(info["change"])
                self.report.fallbacks += int(info["fallback"])
                for kind in info["binding"]:
                    self.report.binding[kind] = self.report.binding.get(kind, 0) + 1
            if info["fallback"]:
                key = str(info.get("status", ""))
                self.report.fallback_status[key] = self.report.fallback_status.get(key, 0) + 1
                if len(self._fallback_log) < 5:
                    self._fallback_log.append({"pos": st.pos.tolist(), "setpoint": st.vel.tolist(),
                                               "vel": [per.vel_ned_m_s[1], per.vel_ned_m_s[0]],
                                               "v_cmd": v_cmd.tolist(), "min_range": float(st.ranges.min()),
                                               "status": key})
        self.cmd_ne_m_s[0], self.cmd_ne_m_s[1] = vn, ve
        t3 = time.perf_counter()
        c3 = time.thread_time()
        if self._decisions is not None:
            self._decisions.append((self.report.last_mission_step, obs.copy(), graph.copy(), mask.copy(),
                                    (ax, ay), self.policy_ne_m_s.copy(), self.cmd_ne_m_s.copy()))
        self._latency.append(t3 - t0)
        self._latency_cpu.append(c3 - c0)
        self._latency_parts.append((t1 - t0, t2 - t1, t3 - t2))
        self.report.decisions += 1
        return self.cmd_ne_m_s

    def _send_setpoint(self) -> None:
        link = self.link
        if self.phase in (_STREAMING, _OFFBOARD, _MISSION, _ENDED):
            vn, ve = (float(x) for x in self.cmd_ne_m_s) if self.phase in (_MISSION, _ENDED) else (0.0, 0.0)
            link.send_frame("SET_POSITION_TARGET_LOCAL_NED", 0, self.sysid, 1, FRAME_LOCAL_NED,
                            TYPE_MASK_VEL_XY_POS_Z, 0.0, 0.0, -self.layer_m, vn, ve, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        else:
            link.set_velocity_ned(0.0, 0.0, 0.0)

    # ------------------------------------------------------------------ the end

    def _shutdown(self) -> None:
        link = self.link
        if link is None:
            return
        if link.vehicle_addr is not None and self.phase not in (_CONNECT, _HEALTHY):
            # bounded (at most 2 s for both), but not a single short try: on a loaded machine the
            # vehicle's ACK can take longer than 0.3 s, and a Hold left unsent keeps it in OFFBOARD
            for command in (link.set_hold, link.land):
                try:
                    command(timeout_s=0.5, retries=2)
                except (LinkError, OSError):
                    pass
        if self.config.lockstep and link.vehicle_addr is not None:
            try:
                link.lockstep_goodbye()        # the simulator's clock stops waiting for this client now
            except OSError:
                pass
        link.close()

    def _finish_report(self) -> None:
        r = self.report
        if self._latency:
            lat = np.asarray(self._latency) * 1e3
            r.latency_p50_ms, r.latency_p99_ms = (float(x) for x in np.percentile(lat, [50, 99]))
            r.latency_max_ms = float(lat.max())
            cpu = np.asarray(self._latency_cpu) * 1e3
            r.latency_cpu_p50_ms, r.latency_cpu_p99_ms = (float(x) for x in np.percentile(cpu, [50, 99]))
            parts = np.asarray(self._latency_parts) * 1e3
            r.latency_parts_ms = {name: [float(x) for x in np.percentile(parts[:, k], [50, 99])]
                                  for k, name in enumerate(("perception", "policy", "safety"))}
        r.messages = dict(self.perception.counts)
        if self._fallback_log:
            log.warning("system %d: the safety filter fell back to braking %d times; the first: %s",
                        self.sysid, r.fallbacks, self._fallback_log)
        if self._decisions:
            write_decision_log(Path(self.config.decision_log), self._decisions)
        if self.config.report_path is not None:
            write_json(self.config.report_path, r.to_dict())
