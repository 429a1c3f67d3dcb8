"""One MAVLink 2 endpoint per simulated vehicle, over UDP, speaking like PX4.

    plan = PortPlan.for_team(3)                         # vehicle i -> 127.0.0.1:14540+i
    ep = VehicleEndpoint(0, fleet, plan, now_s=clock.now_s)
    ep.poll()                                           # read and answer what arrived
    ep.send_streams()                                   # telemetry due at now_s()

Ports (PX4 multi-vehicle style). Vehicle ``i`` (MAVLink system ``i + 1``, component 1) binds
its own UDP port ``bind_base_port + stride * i`` on ``bind_host`` (default 127.0.0.1) and sends
first, to ``remote_host:base_port + stride * i`` (default 127.0.0.1:14540+i, where MAVSDK
listens with ``udpin://0.0.0.0:14540``). It also streams to every address that sent it a valid
frame in the last ``peer_timeout_s`` (at most ``max_peers``), and answers a request to the
address it came from. Past ten vehicles PX4's scheme sends vehicle 10 to 14550, the port ground
stations listen on; :meth:`PortPlan.for_team` refuses plans that hit a reserved port, and for
teams over ten picks the large-team block ``15540 + i`` (bind ``16540 + i``), clear of 14550 and
of the ranges PX4 SITL uses (14540-14589, 18570+), so a simulator and SITL can run side by
side. ArduPilot SITL's convention, one block of ten ports per instance, is ``stride=10``.

What a vehicle sends (rates in :data:`DEFAULT_STREAM_HZ`, changed by MAV_CMD_SET_MESSAGE_INTERVAL;
a stream is sent at most once per call of :meth:`send_streams`, i.e. once per control period):
HEARTBEAT (also at once when the arming state or mode changes), SYS_STATUS, BATTERY_STATUS,
LOCAL_POSITION_NED, ATTITUDE, GLOBAL_POSITION_INT, HOME_POSITION, EXTENDED_SYS_STATE,
OBSTACLE_DISTANCE (with a laser provider), HGAM_MISSION_STATUS and HGAM_POIS_IN_VIEW (with a
payload provider). All vehicles share the fleet's local NED frame; its origin is the geodetic
reference ``home_lat_deg`` / ``home_lon_deg`` / ``home_alt_m`` (flat earth), from which
GLOBAL_POSITION_INT and HOME_POSITION are computed.

What it answers: COMMAND_LONG and COMMAND_INT with COMMAND_ACK (SET_MESSAGE_INTERVAL,
GET_MESSAGE_INTERVAL, REQUEST_MESSAGE and REQUEST_AUTOPILOT_CAPABILITIES here; arming, takeoff,
land, return, DO_SET_MODE and everything else by the fleet), the parameter protocol
(PARAM_REQUEST_LIST, PARAM_REQUEST_READ, PARAM_SET -> PARAM_VALUE; REAL32, and INT32 for the
fleet's integer parameters in PX4's bytewise encoding),
SET_POSITION_TARGET_LOCAL_NED (to the fleet, which validates it), TIMESYNC, PING and the lockstep
message HGAM_LOCKSTEP (see :mod:`hgam_fly.sim.clock`).

Bad input never stops a vehicle. Every datagram is parsed on its own (a frame cut short is not
glued to the next datagram); malformed, truncated, wrong-CRC and unknown frames, frames
refused by signing, messages addressed to another system or component and setpoints or
parameters the fleet refuses are dropped and counted in :class:`EndpointCounters`. A
handler that raises on some input is counted in ``handler_errors`` and logged once per message
type; the vehicle carries on.
"""

from __future__ import annotations

import logging
import math
import operator
import socket
import struct
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, fields
from typing import Any

import numpy as np

from hgam_fly.errors import SimConfigError
from hgam_fly.link.client import LOCKSTEP_GOODBYE
from hgam_fly.link.dialect import load_dialect
from hgam_fly.link.framing import IFLAG_SIGNED, MAGIC_V2, FrameDecoder, FramePacker, datagram_frames
from hgam_fly.link.geodesy import geodetic_to_ned, ned_to_geodetic
from hgam_fly.link.px4 import (
    MAV_CMD_DO_REPOSITION,
    MAV_FRAME_GLOBAL,
    MAV_FRAME_GLOBAL_INT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    MAV_FRAME_LOCAL_NED,
    TYPEMASK_POS,
    encode_custom_mode,
)
from hgam_fly.link.signing import ALLOW_UNSIGNED, setup_signing
from hgam_fly.link.tlog import TlogWriter
from hgam_fly.mission.payload import MISSION_STEP_MESSAGES, LaserProvider, PayloadProvider, SharedState
from hgam_fly.sim.fleet_api import FleetApi, VehicleSnapshot
from hgam_fly.sim.mission_protocol import MissionProtocol
from hgam_fly.sim.navigator import MISSION_STATE_COMPLETE
from hgam_fly.sim.state_frames import FAST_STREAMS, FrameRun, StateFrameBatch
from hgam_fly.sim.statustext import StatusReporter

log = logging.getLogger(__name__)

# Telemetry rates in Hz (0 = off). Close to PX4's "onboard" MAVLink mode, which offboard
# companions use: fast position and attitude for control loops, slow housekeeping.
DEFAULT_STREAM_HZ: dict[str, float] = {
    "HEARTBEAT": 1.0,            # PX4 and the MAVLink spec: 1 Hz; MAVSDK drops a link after 3 s without
    "SYS_STATUS": 2.0,
    "BATTERY_STATUS": 1.0,
    "LOCAL_POSITION_NED": 30.0,
    "ATTITUDE": 30.0,
    "GLOBAL_POSITION_INT": 10.0,
    "HOME_POSITION": 0.5,
    "EXTENDED_SYS_STATE": 2.0,
    "OBSTACLE_DISTANCE": 10.0,   # only with a laser provider
    "HGAM_MISSION_STATUS": 5.0,  # only with a payload provider
    "HGAM_POIS_IN_VIEW": 5.0,    # only with a payload provider
    "MISSION_CURRENT": 1.0,      # also at once when the current item or the mission changes
}

PX4_SITL_BASE_PORT = 14540
PX4_SITL_BIND_BASE_PORT = 14580
LARGE_TEAM_BASE_PORT = 15540
LARGE_TEAM_BIND_BASE_PORT = 16540
GCS_PORT = 14550
PX4_MAX_VEHICLES = GCS_PORT - PX4_SITL_BASE_PORT

AUTOPILOT_COMPONENT = 1
# PX4 1.15.0 release, encoded as AUTOPILOT_VERSION.flight_sw_version (major, minor, patch, type 255 = release)
FLIGHT_SW_VERSION = (1 << 24) | (15 << 16) | (0 << 8) | 255
UINT16_MAX = 0xFFFF
INT32_MAX = 2**31 - 1

# SYS_STATUS sensor bits: MAVSDK reports global/local position ok from the GPS bit being present,
# enabled and healthy, and "armable" from the health of the pre-arm check bit.
_SENSORS_ALWAYS_OK = ("SENSOR_3D_GYRO", "SENSOR_3D_ACCEL", "SENSOR_3D_MAG", "SENSOR_ABSOLUTE_PRESSURE",
                      "SENSOR_ANGULAR_RATE_CONTROL", "SENSOR_ATTITUDE_STABILIZATION", "SENSOR_YAW_POSITION",
                      "SENSOR_Z_ALTITUDE_CONTROL", "SENSOR_XY_POSITION_CONTROL", "SENSOR_MOTOR_OUTPUTS",
                      "SENSOR_BATTERY")
_SENSORS_ESTIMATOR = ("SENSOR_GPS", "AHRS")



@dataclass(frozen=True)
class PortPlan:
    """Which UDP ports the vehicles bind and send to (see the module docstring)."""

    base_port: int = PX4_SITL_BASE_PORT
    bind_base_port: int = PX4_SITL_BIND_BASE_PORT   # 0: let the OS choose each vehicle's port
    stride: int = 1
    remote_host: str = "127.0.0.1"
    bind_host: str = "127.0.0.1"
    reserved: tuple[int, ...] = (GCS_PORT,)

    @classmethod
    def for_team(cls, n_vehicles: int, base_port: int | None = None, bind_base_port: int | None = None,
                 stride: int = 1, **kw: Any) -> PortPlan:
        """PX4's ports for up to 10 vehicles, the large-team block beyond; explicit ports win."""
        large = n_vehicles * stride > PX4_MAX_VEHICLES and base_port is None
        if base_port is None:
            base_port = LARGE_TEAM_BASE_PORT if large else PX4_SITL_BASE_PORT
        if bind_base_port is None:
            bind_base_port = LARGE_TEAM_BIND_BASE_PORT if large else base_port + (
                PX4_SITL_BIND_BASE_PORT - PX4_SITL_BASE_PORT)
        plan = cls(base_port=base_port, bind_base_port=bind_base_port, stride=stride, **kw)
        plan.check(n_vehicles)
        return plan

    def remote(self, i: int) -> tuple[str, int]:
        return self.remote_host, self.base_port + self.stride * i

    def bind(self, i: int) -> tuple[str, int]:
        return self.bind_host, (self.bind_base_port + self.stride * i) if self.bind_base_port else 0

    def check(self, n_vehicles: int) -> None:
        """Raise :class:`SimConfigError` if the plan reuses a port or hits a reserved one."""
        if self.stride < 1:
            raise SimConfigError(f"the port stride must be >= 1, got {self.stride}.")
        remotes = [self.remote(i)[1] for i in range(n_vehicles)]
        binds = [self.bind(i)[1] for i in range(n_vehicles)] if self.bind_base_port else []
        for name, ports in (("remote", remotes), ("bind", binds)):
            bad = [p for p in ports if not 1024 <= p <= 65535]
            if bad:
                raise SimConfigError(f"{name} port {bad[0]} is outside 1024..65535; choose another base port.")
        hit = sorted(set(remotes + binds) & set(self.reserved))
        if hit:
            first = (remotes + binds).index(hit[0]) % n_vehicles
            raise SimConfigError(
                f"vehicle {first} would use port {hit[0]}, which is reserved for ground stations. {n_vehicles} "
                f"vehicles from base port {self.base_port} reach it; large teams use a block clear of it, e.g. "
                f"--base-port {LARGE_TEAM_BASE_PORT} --bind-base-port {LARGE_TEAM_BIND_BASE_PORT}.")
        if len(set(remotes)) != len(remotes) or len(set(binds)) != len(binds):
            raise SimConfigError(f"port stride {self.stride} gives two vehicles the same port.")
        overlap = set(remotes) & set(binds) if self.remote_host == self.bind_host else set()
        if overlap:
            raise SimConfigError(
                f"port {min(overlap)} is both a vehicle's own port and another's client port; move "
                f"--bind-base-port ({self.bind_base_port}) away from --base-port ({self.base_port}).")


@dataclass
class EndpointConfig:
    """Settings shared by every vehicle's endpoint."""

    stream_hz: dict[str, float] = field(default_factory=lambda: dict(DEFAULT_STREAM_HZ))
    # Geodetic origin of the shared local NED frame; the runner takes it from the sim world file
    # (sim/worlds/*.yaml). These defaults are PX4 SITL's home (Zurich). None: the fleet's
    # origin_alt_amsl_m, which MAV_CMD_NAV_TAKEOFF's AMSL param7 is read against.
    home_lat_deg: float = 47.397742
    home_lon_deg: float = 8.545594
    home_alt_m: float | None = None
    signing_key: bytes | None = None
    allow_unsigned: tuple[str, ...] = ALLOW_UNSIGNED
    extra_remotes: tuple[tuple[str, int], ...] = ()   # e.g. a ground station at 127.0.0.1:14550
    max_datagrams_per_poll: int = 512                 # bounds the work one poll can do
    params_per_call: int = 64                         # PARAM_VALUEs sent per send_streams during a list
    max_peers: int = 4
    peer_timeout_s: float = 10.0                      # wall seconds
    rcvbuf_bytes: int = 1 << 20                       # room for a burst (fuzzing, 64 vehicles)
    max_datagram_bytes: int = 1472                    # frames per datagram up to one Ethernet MTU

    def __post_init__(self) -> None:
        unknown = sorted(set(self.stream_hz) - set(DEFAULT_STREAM_HZ))
        if unknown:
            raise SimConfigError(
                f"unknown stream {unknown[0]!r}; streams are {', '.join(DEFAULT_STREAM_HZ)}.")
        for name, hz in self.stream_hz.items():
            if not (math.isfinite(hz) and hz >= 0.0):
                raise SimConfigError(f"stream {name} rate must be a finite number of Hz >= 0, got {hz}.")
        self.stream_hz = {**DEFAULT_STREAM_HZ, **self.stream_hz}


@dataclass
class EndpointCounters:
    """What one vehicle's endpoint received, refused and sent. ``dropped`` sums the refusals."""

    rx_datagrams: int = 0
    rx_bytes: int = 0
    rx_messages: int = 0           # valid frames decoded (and accepted by signing)
    rx_bad_prefix: int = 0         # junk bytes between frames
    rx_bad_crc: int = 0
    rx_truncated: int = 0          # a datagram ending inside a frame
    rx_malformed: int = 0          # bad header or length, undecodable payload
    rx_unknown_msgid: int = 0
    rx_unsigned_rejected: int = 0  # unsigned frame while signing is on
    rx_bad_signature: int = 0      # signed, but wrong key, replayed or stale
    rx_other_target: int = 0       # addressed to another system or component
    rx_loopback: int = 0           # carrying our own system id
    rx_ignored: int = 0            # valid messages a vehicle does not act on
    commands: int = 0
    commands_unsupported: int = 0
    setpoints_accepted: int = 0
    setpoints_rejected: int = 0    # the fleet refused them (NaN/inf, out of range, bad frame)
    params_rejected: int = 0       # unknown name, non-finite value, or refused by the fleet
    handler_errors: int = 0        # a handler raised on some input (logged once per type)
    lockstep_acks: int = 0
    lockstep_goodbyes: int = 0
    lockstep_holds: int = 0        # answers that held the client's setpoints for later steps
    tx_messages: int = 0
    tx_datagrams: int = 0
    tx_bytes: int = 0
    tx_errors: int = 0

    @property
    def dropped(self) -> int:
        return (self.rx_bad_prefix + self.rx_bad_crc + self.rx_truncated + self.rx_malformed
                + self.rx_unknown_msgid + self.rx_unsigned_rejected + self.rx_bad_signature
                + self.rx_other_target + self.rx_loopback + self.setpoints_rejected + self.params_rejected)

    def as_dict(self) -> dict[str, int]:
        return {**asdict(self), "dropped": self.dropped}

    def add(self, other: EndpointCounters) -> None:
        for f in fields(self):
            setattr(self, f.name, getattr(self, f.name) + getattr(other, f.name))


def int32_to_wire(value: float) -> float:
    """PX4's bytewise encoding: an INT32 parameter travels as the float with the same four bytes."""
    iv = _clip_int(value, -2**31, 2**31 - 1, 0)
    return struct.unpack("<f", struct.pack("<i", iv))[0]


def wire_to_int32(wire: float) -> float:
    try:
        return float(struct.unpack("<i", struct.pack("<f", wire))[0])
    except (OverflowError, struct.error):
        return math.nan


def _clip_int(x: float, lo: int, hi: int, default: int) -> int:
    if not math.isfinite(x):
        return default
    return int(min(max(round(x), lo), hi))


_SETPOINT_FIELDS = ("target_system", "target_component", "coordinate_frame", "type_mask", "x", "y", "z",
                    "vx", "vy", "vz", "afx", "afy", "afz", "yaw", "yaw_rate")


def _boot_ms(now_s: float) -> int:
    """time_boot_ms of a message stamped ``now_s`` seconds after boot (wraps as uint32)."""
    return int(now_s * 1000.0) & 0xFFFFFFFF


def ranges_cm(ranges_m: np.ndarray, max_cm: int) -> list[int]:
    """OBSTACLE_DISTANCE's 72 ``distances`` from up to 72 ranges (m): whole centimetres (rounded
    half to even) clipped to [0, max_cm]; max_cm + 1 (free) at or past max_cm and for a range
    that is not finite; UINT16_MAX (unused) after the last range. One numpy pass, as a scan
    goes out ten times a second per vehicle."""
    cm = np.round(np.asarray(ranges_m, dtype=np.float64).ravel()[:72] * 100.0)
    free = ~np.isfinite(cm) | (cm >= max_cm)
    out = np.where(free, max_cm + 1, np.maximum(cm, 0.0)).astype(np.int64).tolist()
    return out + [UINT16_MAX] * (72 - len(out))


class VehicleEndpoint:
    """The MAVLink side of vehicle ``index``: a UDP socket, a pymavlink parser, streams, counters."""

    def __init__(self, index: int, fleet: FleetApi, ports: PortPlan, *, now_s: Callable[[], float],
                 config: EndpointConfig | None = None, tlog: TlogWriter | None = None, epoch_us: int | None = None,
                 payload: PayloadProvider | None = None, lasers: LaserProvider | None = None) -> None:
        self.index = index
        self.sysid = index + 1
        self.fleet = fleet
        self.config = config or EndpointConfig()
        self.counters = EndpointCounters()
        self.now_s = now_s
        self.tlog = tlog
        self.epoch_us = int(time.time() * 1e6) if epoch_us is None else int(epoch_us)
        self.payload = payload
        self.lasers = lasers
        self.remote = ports.remote(index)
        self.origin_alt_m = (float(getattr(fleet, "origin_alt_amsl_m", 0.0)) if self.config.home_alt_m is None
                             else float(self.config.home_alt_m))
        self._origin = (self.config.home_lat_deg, self.config.home_lon_deg, self.origin_alt_m)
        self._m = load_dialect()
        self.mav = self._m.MAVLink(None, srcSystem=self.sysid, srcComponent=AUTOPILOT_COMPONENT)
        self.mav.robust_parsing = True
        if self.config.signing_key is not None:
            setup_signing(self.mav, self.config.signing_key, allow_unsigned=self.config.allow_unsigned,
                          link_id=self.index & 0xFF)
        self._packer = FramePacker(self.mav)
        self._packers = self._packer.packers     # name -> bound packer, filled on first use
        self._decoder = FrameDecoder(self.mav)
        self._outbox: dict[tuple, list[bytes | bytearray]] = {}
        self._dests: list[tuple] | None = None
        self._batch: StateFrameBatch | None = None     # packs the fast streams of a large fleet
        # the fleet's live state arrays, if it has them: the fast streams read them (no snapshot)
        self._arrays: Callable[[], tuple[np.ndarray, ...]] | None = (
            fleet.state_arrays if hasattr(fleet, "state_arrays") and hasattr(fleet, "status_key") else None)
        self._status_key: tuple | None = None
        self._tlog_queue: list[bytes | FrameRun] = []    # with a batch: frames to log at flush

        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, self.config.rcvbuf_bytes)
            self.sock.bind(ports.bind(index))
        except OSError as err:
            self.sock.close()
            raise SimConfigError(
                f"vehicle {index} cannot bind UDP {ports.bind(index)[0]}:{ports.bind(index)[1]} ({err.strerror}); "
                "another simulator or SITL may hold it: choose another --bind-base-port.") from None
        self.sock.setblocking(False)
        self.bound = self.sock.getsockname()

        m = self._m
        self._stream_ids = {name: getattr(m, f"MAVLINK_MSG_ID_{name}") for name in DEFAULT_STREAM_HZ}
        self._stream_by_id = {v: k for k, v in self._stream_ids.items()}
        self._interval_s: dict[str, float | None] = {}
        for name, hz in self.config.stream_hz.items():
            self._interval_s[name] = (1.0 / hz) if hz > 0 else None
        if lasers is None:
            self._interval_s["OBSTACLE_DISTANCE"] = None
        if payload is None:
            self._interval_s["HGAM_MISSION_STATUS"] = None
            self._interval_s["HGAM_POIS_IN_VIEW"] = None
        self.has_missions = hasattr(fleet, "mission_progress")   # a fleet with a navigator
        if not self.has_missions:
            self._interval_s["MISSION_CURRENT"] = None
        self._default_interval_s = dict(self._interval_s)
        # Streams start at staggered phases (the first HEARTBEAT at once, so clients find the
        # vehicle) so that a large team's messages spread over the loop's steps instead of all
        # falling due in the same one; deterministic in the vehicle index.
        phase = (index * 0.6180339887) % 1.0
        self._next_due: dict[str, float] = {
            name: 0.0 if name == "HEARTBEAT" or iv is None else phase * iv for name, iv in self._interval_s.items()}
        hb = self._interval_s["HEARTBEAT"]
        self._hb_phase_s: float | None = phase * hb if hb is not None and phase > 0 else None
        self._sensor_bits = (sum(getattr(m, f"MAV_SYS_STATUS_{n}") for n in _SENSORS_ALWAYS_OK),
                             sum(getattr(m, f"MAV_SYS_STATUS_{n}") for n in _SENSORS_ESTIMATOR),
                             m.MAV_SYS_STATUS_PREARM_CHECK)
        self._builders: dict[str, Callable[[VehicleSnapshot, float], list[Any]]] = {
            "HEARTBEAT": self._heartbeat, "SYS_STATUS": self._sys_status, "BATTERY_STATUS": self._battery_status,
            "LOCAL_POSITION_NED": self._local_position, "ATTITUDE": self._attitude,
            "GLOBAL_POSITION_INT": self._global_position, "HOME_POSITION": self._home_position,
            "EXTENDED_SYS_STATE": self._extended_sys_state, "OBSTACLE_DISTANCE": self._obstacle_distance,
            "HGAM_MISSION_STATUS": self._mission_status, "HGAM_POIS_IN_VIEW": self._pois_in_view,
            "MISSION_CURRENT": self._mission_current,
        }
        self._handlers: dict[int, Callable[[Any, tuple], None]] = {
            m.MAVLINK_MSG_ID_HEARTBEAT: self._on_heartbeat,
            m.MAVLINK_MSG_ID_COMMAND_LONG: self._on_command_long,
            m.MAVLINK_MSG_ID_COMMAND_INT: self._on_command_int,
            m.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED: self._on_setpoint,
            m.MAVLINK_MSG_ID_PARAM_REQUEST_LIST: self._on_param_request_list,
            m.MAVLINK_MSG_ID_PARAM_REQUEST_READ: self._on_param_request_read,
            m.MAVLINK_MSG_ID_PARAM_SET: self._on_param_set,
            m.MAVLINK_MSG_ID_TIMESYNC: self._on_timesync,
            m.MAVLINK_MSG_ID_PING: self._on_ping,
            m.MAVLINK_MSG_ID_HGAM_LOCKSTEP: self._on_lockstep,
            m.MAVLINK_MSG_ID_SET_POSITION_TARGET_GLOBAL_INT: self._on_global_setpoint,
        }
        # The message that comes every control period is handled from its field values alone
        # (FrameDecoder.fields: no message object); the same handler takes the decoded message's.
        sp = m.MAVLink_set_position_target_local_ned_message
        self._setpoint_values = operator.itemgetter(*(sp.fieldnames.index(n) for n in _SETPOINT_FIELDS))
        self._setpoint_names = sp.fieldnames
        self._field_handlers: dict[int, tuple[str, Callable[[tuple, tuple], None]]] = {
            m.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED: (sp.msgname, self._on_setpoint_values)}
        self.status = StatusReporter(self._statustext)
        # the mission protocol (upload, download, clear, current item) over the fleet's navigator
        self.mission = MissionProtocol(fleet, index, send=self._send_message, to_ne=self._to_ne,
                                       say=self.status.say)
        for name in ("MISSION_COUNT", "MISSION_ITEM", "MISSION_ITEM_INT", "MISSION_REQUEST", "MISSION_REQUEST_INT",
                     "MISSION_REQUEST_LIST", "MISSION_ACK", "MISSION_CLEAR_ALL", "MISSION_SET_CURRENT"):
            if self.has_missions:
                self._handlers[getattr(m, f"MAVLINK_MSG_ID_{name}")] = self._on_mission
        self._reached_repeats = 0      # MISSION_ITEM_REACHED of the last item again, at 1 Hz (PX4: 10 times)
        self._reached_last = -1
        self._reached_next_s = math.inf
        self._mission_key: tuple | None = None
        self._peers: dict[tuple, float] = {}
        self._param_names: list[str] = list(fleet.param_names())
        self._param_queue: list[int] = []
        self._last_hb_key: tuple | None = None
        self._logged_errors: set[str] = set()
        # The streams that are on, and the earliest time one is due; a command may have changed the
        # arming state or mode (answered by an immediate HEARTBEAT at the next send_streams).
        self._update_earliest_due()
        self._state_dirty = True
        # lockstep: the step announced last, and whether this vehicle's client is done with it
        self.lockstep_step = -1
        self.lockstep_ready = False
        self.lockstep_on_setpoint = True
        # a client's hold (HGAM_LOCKSTEP.hold_until_step): done through that step unless the
        # vehicle's arming state or mode changes; -1: none
        self.lockstep_hold_until = -1
        self._hold_status: tuple | None = None
        # the client said goodbye, or was silent through a whole lockstep timeout: not waited for
        # until it answers again
        self.client_gone = False
        self._beacon_period_s = math.nan
        self._beacon_period_us = 0

    # ------------------------------------------------------------------ lifecycle

    def fileno(self) -> int:
        return self.sock.fileno()

    def close(self) -> None:
        self.sock.close()

    # ------------------------------------------------------------------ sending

    def _now_us(self) -> int:
        return round(self.now_s() * 1e6)

    def _destinations(self) -> list[tuple]:
        dests = [self.remote, *self.config.extra_remotes]
        if self._peers:
            wall = time.monotonic()
            for addr, seen in list(self._peers.items()):
                if wall - seen > self.config.peer_timeout_s:
                    del self._peers[addr]
                elif addr not in dests:
                    dests.append(addr)
        return dests

    def _pack(self, name: str, *args: Any) -> bytes | None:
        """The frame of one message (signed if signing is on); None, counted, if a value does not fit."""
        try:
            return (self._packers.get(name) or self._packer.packer(name))(*args)
        except (struct.error, TypeError, ValueError, OverflowError) as err:  # a bug upstream, not input
            self.counters.tx_errors += 1
            self._log_once(f"pack {name}", err)
            return None

    def send(self, frame: bytes | None, to: tuple | None = None) -> None:
        """Log ``frame`` and queue it for ``to`` (default: every stream destination); :meth:`flush`
        sends the queue, several frames per datagram as PX4 does."""
        if frame is None:
            return
        c = self.counters
        c.tx_messages += 1
        c.tx_bytes += len(frame)
        if self.tlog is not None:
            if self._batch is None:
                self.tlog.write(self.epoch_us + self._now_us(), frame)
            else:
                self._tlog_queue.append(frame)      # logged at flush, in order with the batch's frames
        self._queue(frame, to)

    def _queue(self, frame: bytes | bytearray, to: tuple | None) -> None:
        outbox = self._outbox
        if to is not None:
            outbox.setdefault(to, []).append(frame)
            return
        dests = self._dests
        if dests is None:
            dests = self._dests = self._destinations()   # once per flush cycle, not per frame
        for addr in dests:
            queued = outbox.get(addr)
            if queued is None:
                outbox[addr] = [frame]
            else:
                queued.append(frame)

    def attach_batch(self, batch: StateFrameBatch) -> bool:
        """Pack this vehicle's fast streams with ``batch`` (False, and nothing changes, when the
        link is signed or the fleet has no ``state_arrays`` / ``status_key``)."""
        if self.mav.signing.sign_outgoing or not (hasattr(self.fleet, "state_arrays")
                                                  and hasattr(self.fleet, "status_key")):
            return False
        self._batch = batch
        return True

    def account_frames(self, run: FrameRun) -> None:
        """The batch filled a run of frames."""
        self.counters.tx_bytes += len(run)

    def _write_tlog_queue(self) -> None:
        stamp = self.epoch_us + self._now_us()
        for item in self._tlog_queue:
            if isinstance(item, FrameRun):
                for frame in item.frames():
                    self.tlog.write(stamp, frame)
            else:
                self.tlog.write(stamp, item)
        self._tlog_queue.clear()

    def flush(self) -> None:
        """Send the queued frames: one datagram per destination, split at ``max_datagram_bytes``."""
        if self._batch is not None:
            if self._batch.pending:
                self._batch.fill()      # every endpoint's placeholders, once per step
            if self._tlog_queue:
                self._write_tlog_queue()
        self._dests = None
        if not self._outbox:
            return
        limit = self.config.max_datagram_bytes
        for addr, frames in self._outbox.items():
            if sum(map(len, frames)) <= limit:     # the usual case: everything fits one datagram
                self._sendto(b"".join(frames), addr)
                continue
            chunk: list[bytes] = []
            size = 0
            for frame in frames:
                if chunk and size + len(frame) > limit:
                    self._sendto(b"".join(chunk), addr)
                    chunk, size = [], 0
                chunk.append(frame)
                size += len(frame)
            if chunk:
                self._sendto(b"".join(chunk), addr)
        self._outbox.clear()

    def _sendto(self, data: bytes, addr: tuple) -> None:
        try:
            self.sock.sendto(data, addr)
            self.counters.tx_datagrams += 1
        except OSError:
            # a full socket buffer or an unreachable address must not stop the vehicle
            self.counters.tx_errors += 1

    def send_streams(self) -> None:
        """Send every stream due at ``now_s()`` (each at most once), queued PARAM_VALUEs, and an
        immediate HEARTBEAT when the arming state or mode changed; the mission protocol's
        re-requests, reached items and MISSION_CURRENT when it changed. The fast streams
        (:data:`~hgam_fly.sim.state_frames.FAST_STREAMS`) go first in the datagram, then the others."""
        now = self.now_s()
        due_by = now + 1e-9
        mission = self.mission
        if mission.items or mission.busy or mission.changed:
            self._mission_events(now)
        if self._earliest_due > due_by and not self._state_dirty:
            if self._param_queue:
                self._send_param_batch()
            return  # nothing due: skip the snapshot (the fleet's costliest call for us)
        snap = None
        # A fleet with state arrays needs no snapshot for the fast streams: one is taken only
        # when a slow stream is due, a command came, or the arming state, mode or failsafe changed.
        key = self.fleet.status_key(self.index) if self._arrays is not None else None
        if key is None or self._state_dirty or key != self._status_key:
            self._status_key = key
            snap = self.fleet.snapshot(self.index)
            if (snap.armed, snap.main_mode, snap.sub_mode) != self._last_hb_key \
                    and self._interval_s["HEARTBEAT"] is not None:
                self._next_due["HEARTBEAT"] = now
                self._earliest_slow = now
            self.status.vehicle(snap)
        self._state_dirty = False
        if self._earliest_fast <= due_by:
            if self._arrays is not None and self._batch is None:
                self._earliest_fast = self._send_fast_due(now)
            else:
                self._earliest_fast, snap = self._send_due(self._fast_on, now, snap)
        if self._earliest_slow <= due_by:
            self._earliest_slow, snap = self._send_due(self._slow_on, now, snap)
        self._earliest_due = min(self._earliest_fast, self._earliest_slow)
        if self._param_queue:
            self._send_param_batch()

    def _send_due(self, streams: list[tuple], now: float, snap: VehicleSnapshot | None) -> tuple[float, Any]:
        """Send the due ones of ``streams`` (name, interval, builder, fast index); returns the earliest
        time one of them is due next, and the snapshot (taken here if needed and not given)."""
        due_by = now + 1e-9
        next_due = self._next_due
        batch = self._batch
        earliest = math.inf
        slot = None                 # the batch's placeholder for this call's fast frames
        for name, interval, builder, fast in streams:
            due = next_due[name]
            if due <= due_by:
                nxt = due + interval
                # never burst to catch up: a late stream resumes its rate from now
                next_due[name] = nxt if nxt > now else now + interval
                if batch is not None and fast >= 0:
                    if slot is None:
                        slot = batch.open(self)
                        self._queue(slot, None)
                        if self.tlog is not None:
                            self._tlog_queue.append(slot)
                    mav = self.mav
                    batch.add(fast, self.index, mav.seq, mav.srcSystem, mav.srcComponent, _boot_ms(now))
                    mav.seq = (mav.seq + 1) & 0xFF
                    self.counters.tx_messages += 1
                else:
                    if snap is None:
                        snap = self.fleet.snapshot(self.index)
                    try:
                        msgs = builder(snap, now)
                    except Exception as err:
                        self.counters.tx_errors += 1
                        self._log_once(f"stream {name}", err)
                        msgs = None
                    if msgs is not None:
                        for frame in msgs:
                            self.send(frame)
                        if name == "HEARTBEAT":
                            self._last_hb_key = (snap.armed, snap.main_mode, snap.sub_mode)
                            if self._hb_phase_s is not None:   # after the first, heartbeats keep the vehicle's phase
                                next_due[name] = max(self._hb_phase_s, now + 1e-6)
                                self._hb_phase_s = None
                due = next_due[name]
            if due < earliest:
                earliest = due
        return earliest, snap

    def _update_earliest_due(self) -> None:
        """The streams that are on (fast, then the others, each in DEFAULT_STREAM_HZ order, with their
        builders) and the earliest time one is due; again after every rate change."""
        on = [(name, iv, self._builders[name], FAST_STREAMS.index(name) if name in FAST_STREAMS else -1)
              for name, iv in self._interval_s.items() if iv is not None]
        self._fast_on = [s for s in on if s[3] >= 0]
        self._slow_on = [s for s in on if s[3] < 0]
        self._earliest_fast = min((self._next_due[s[0]] for s in self._fast_on), default=math.inf)
        self._earliest_slow = min((self._next_due[s[0]] for s in self._slow_on), default=math.inf)
        self._earliest_due = min(self._earliest_fast, self._earliest_slow)

    def _send_param_batch(self) -> None:
        batch, self._param_queue = (self._param_queue[:self.config.params_per_call],
                                    self._param_queue[self.config.params_per_call:])
        for idx in batch:
            self._send_param(idx, None)

    def send_now(self, name: str, to: tuple | None = None) -> bool:
        """Send one stream's message at once (MAV_CMD_REQUEST_MESSAGE); False if there is none."""
        builder = self._builders.get(name)
        if builder is None:
            return False
        snap = self.fleet.snapshot(self.index)
        frames = builder(snap, self.now_s())
        for frame in frames:
            self.send(frame, to)
        return bool(frames)

    def push_mission_step(self) -> None:
        """A new mission step: send its OBSTACLE_DISTANCE, HGAM_POIS_IN_VIEW and, last,
        HGAM_MISSION_STATUS now (one stamp, the same datagram as the step's telemetry). A client
        that sees a status of a new step holds that step's lasers and PoIs already, so it can
        decide without requesting them (three round trips per decision fewer)."""
        snap = self.fleet.snapshot(self.index)
        now = self.now_s()
        for name in MISSION_STEP_MESSAGES:
            for frame in self._builders[name](snap, now):
                self.send(frame)

    def send_team_state(self, state: SharedState) -> None:
        """Deliver a team mate's shared state (from the relay) as HGAM_TEAM_STATE."""
        self.send(self._pack("HGAM_TEAM_STATE",
            _clip_int(state.time_s * 1e6, 0, 2**63 - 1, 0), float(state.pos[0]), float(state.pos[1]),
            float(state.pos[2]), float(state.vel_xy[0]), float(state.vel_xy[1]), float(state.battery),
            float(state.energy_remaining), float(state.energy_charged), (state.vehicle + 1) & 0xFF,
            int(state.role) & 0xFF, 1 if state.alive else 0))

    def announce_lockstep(self, step: int, period_s: float) -> None:
        """Start lockstep step ``step``: tell the clients, wait for them to be done with it."""
        self.lockstep_step = step
        self.lockstep_ready = False
        if self.lockstep_hold_until >= step:
            if self.fleet.status_key(self.index)[:3] == self._hold_status:
                self.lockstep_ready = True      # held: the client's setpoint stands through this step
            else:
                # armed or mode changed (the HEARTBEAT sent with this step tells the client, which
                # ends its hold too): wait for the client again
                self.lockstep_hold_until = -1
        self.send_lockstep_beacon(period_s)

    def send_lockstep_beacon(self, period_s: float) -> None:
        if period_s != self._beacon_period_s:    # the period is the same every step: convert it once
            self._beacon_period_s = period_s
            self._beacon_period_us = _clip_int(period_s * 1e6, 0, 0xFFFFFFFF, 0)
        self.send(self._pack("HGAM_LOCKSTEP", round(self.now_s() * 1e6), self.lockstep_step & 0xFFFFFFFF,
                             self._beacon_period_us, 0))

    # ------------------------------------------------------------------ stream builders

    def _heartbeat(self, s: VehicleSnapshot, now: float) -> list[Any]:
        m = self._m
        base_mode = m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (m.MAV_MODE_FLAG_SAFETY_ARMED if s.armed else 0)
        if s.failsafe:
            status = m.MAV_STATE_CRITICAL
        else:
            status = m.MAV_STATE_ACTIVE if s.armed else m.MAV_STATE_STANDBY
        return [self._pack("HEARTBEAT", m.MAV_TYPE_QUADROTOR, m.MAV_AUTOPILOT_PX4, base_mode,
                                          encode_custom_mode(s.main_mode, s.sub_mode), status, 3)]

    def _sys_status(self, s: VehicleSnapshot, now: float) -> list[Any]:
        always, estimator, prearm = self._sensor_bits
        present = always | estimator | prearm
        health = always | (estimator if s.healthy else 0) | (prearm if s.armable else 0)
        c = self.counters
        errors = c.rx_bad_crc + c.rx_truncated + c.rx_malformed + c.rx_bad_prefix
        return [self._pack("SYS_STATUS",
            present, present, health, 0,
            _clip_int(s.battery_voltage_v * 1000.0, 0, UINT16_MAX - 1, UINT16_MAX),
            _clip_int(s.battery_current_a * 100.0, -1, 32767, -1),
            _clip_int(s.battery_remaining * 100.0, 0, 100, -1),
            0, min(errors, UINT16_MAX), 0, 0, 0, 0)]

    def _battery_status(self, s: VehicleSnapshot, now: float) -> list[Any]:
        m = self._m
        pct = _clip_int(s.battery_remaining * 100.0, 0, 100, -1)
        if pct < 0:
            charge = m.MAV_BATTERY_CHARGE_STATE_UNDEFINED
        elif pct <= 7:
            charge = m.MAV_BATTERY_CHARGE_STATE_CRITICAL
        elif pct <= 15:
            charge = m.MAV_BATTERY_CHARGE_STATE_LOW
        else:
            charge = m.MAV_BATTERY_CHARGE_STATE_OK
        voltages = [_clip_int(s.battery_voltage_v * 1000.0, 0, UINT16_MAX - 1, UINT16_MAX)] + [UINT16_MAX] * 9
        return [self._pack("BATTERY_STATUS",
            0, m.MAV_BATTERY_FUNCTION_ALL, m.MAV_BATTERY_TYPE_LIPO, 32767, voltages,
            _clip_int(s.battery_current_a * 100.0, -1, 32767, -1), -1, -1, pct, 0, charge, [0, 0, 0, 0], 0, 0)]

    def _local_position(self, s: VehicleSnapshot, now: float) -> list[Any]:
        return [self._local_position_of(s.pos_ned_m, s.vel_ned_m_s, now)]

    def _local_position_of(self, pos: np.ndarray, vel: np.ndarray, now: float) -> bytes | None:
        return self._pack("LOCAL_POSITION_NED", _boot_ms(now), *pos.tolist(), *vel.tolist())

    def _attitude(self, s: VehicleSnapshot, now: float) -> list[Any]:
        return [self._attitude_of(s.att_rpy_rad, s.rates_rad_s, now)]

    def _attitude_of(self, att: np.ndarray, rates: np.ndarray, now: float) -> bytes | None:
        return self._pack("ATTITUDE", _boot_ms(now), *att.tolist(), *rates.tolist())

    def _send_fast_due(self, now: float) -> float:
        """Send the due fast streams (LOCAL_POSITION_NED, ATTITUDE, GLOBAL_POSITION_INT, in that
        order) of a fleet with state arrays and no batch, packed straight from the arrays (no
        snapshot): the work of every control period. Returns the earliest time one is due next."""
        due_by = now + 1e-9
        next_due = self._next_due
        earliest = math.inf
        pos, vel, att, rates, home = self._arrays()
        i = self.index
        for name, interval, _, fast in self._fast_on:
            due = next_due[name]
            if due <= due_by:
                nxt = due + interval
                # never burst to catch up: a late stream resumes its rate from now
                due = next_due[name] = nxt if nxt > now else now + interval
                if fast == 0:
                    self.send(self._local_position_of(pos[i], vel[i], now))
                elif fast == 1:
                    self.send(self._attitude_of(att[i], rates[i], now))
                else:
                    try:
                        frames = self._global_position_of(pos[i], vel[i], float(att[i, 2]), float(home[i, 2]), now)
                    except Exception as err:
                        self.counters.tx_errors += 1
                        self._log_once(f"stream {name}", err)
                        frames = []
                    for frame in frames:
                        self.send(frame)
            if due < earliest:
                earliest = due
        return earliest

    @property
    def origin(self) -> tuple[float, float, float]:
        """(lat_deg, lon_deg, alt_m AMSL) of the shared local NED frame's origin."""
        return self._origin

    @property
    def dialect(self) -> Any:
        """The pymavlink dialect module the endpoint speaks."""
        return self._m

    def ned_to_geodetic(self, ned: np.ndarray) -> tuple[float, float, float]:
        """(lat_deg, lon_deg, alt_m AMSL) of a point of the shared local NED frame (flat earth)."""
        return ned_to_geodetic(ned, self._origin)

    def geodetic_to_ned(self, lat_deg: float, lon_deg: float, alt_m: float) -> np.ndarray:
        """The inverse of :meth:`ned_to_geodetic` (alt_m AMSL); NaN in, NaN out, per coordinate."""
        return np.array(geodetic_to_ned(lat_deg, lon_deg, alt_m, self._origin))

    def _reposition(self, msg: Any, params: tuple[float, ...]) -> int:
        """MAV_CMD_DO_REPOSITION as COMMAND_INT (x, y degE7, frame global or global relative-altitude)
        or COMMAND_LONG (params 5, 6 degrees, altitude AMSL): Hold at that point."""
        lat, lon, alt = params[4], params[5], params[6]
        if msg.get_type() == "COMMAND_INT":
            frame = int(msg.frame)
            if frame not in (MAV_FRAME_GLOBAL, MAV_FRAME_GLOBAL_INT, MAV_FRAME_GLOBAL_RELATIVE_ALT,
                             MAV_FRAME_GLOBAL_RELATIVE_ALT_INT):
                return self._m.MAV_RESULT_UNSUPPORTED
            # INT32_MAX: "keep the current coordinate", as NaN does in COMMAND_LONG
            lat, lon = (lat / 1e7 if lat != INT32_MAX else math.nan), (lon / 1e7 if lon != INT32_MAX else math.nan)
            if frame in (MAV_FRAME_GLOBAL_RELATIVE_ALT, MAV_FRAME_GLOBAL_RELATIVE_ALT_INT) and math.isfinite(alt):
                alt = self.origin_alt_m - float(self.fleet.snapshot(self.index).home_ned_m[2]) + alt
        if not all(math.isnan(v) or (math.isfinite(v) and lo <= v <= hi)
                   for v, lo, hi in ((lat, -90.0, 90.0), (lon, -180.0, 180.0), (alt, -1000.0, 1e5))):
            return self._m.MAV_RESULT_DENIED
        target = self.geodetic_to_ned(lat, lon, alt)
        yaw = math.radians(params[3]) if math.isfinite(params[3]) else math.nan
        return int(self.fleet.reposition(self.index, target, yaw))

    def _global_position(self, s: VehicleSnapshot, now: float) -> list[Any]:
        return self._global_position_of(s.pos_ned_m, s.vel_ned_m_s, float(s.att_rpy_rad[2]), float(s.home_ned_m[2]),
                                        now)

    def _global_position_of(self, pos_ned_m: np.ndarray, vel_ned_m_s: np.ndarray, yaw: float, home_down_m: float,
                            now: float) -> list[Any]:
        pos = pos_ned_m.tolist()
        lat, lon, alt = ned_to_geodetic(pos, self._origin)
        rel = home_down_m - pos[2]
        v = vel_ned_m_s.tolist()
        hdg = _clip_int(math.degrees(yaw) % 360.0 * 100.0, 0, 35999, UINT16_MAX) if math.isfinite(yaw) else UINT16_MAX
        return [self._pack("GLOBAL_POSITION_INT",
            _boot_ms(now), _clip_int(lat * 1e7, -900000000, 900000000, 0),
            _clip_int(lon * 1e7, -1800000000, 1800000000, 0), _clip_int(alt * 1000.0, -2**31, 2**31 - 1, 0),
            _clip_int(rel * 1000.0, -2**31, 2**31 - 1, 0), _clip_int(v[0] * 100.0, -32768, 32767, 0),
            _clip_int(v[1] * 100.0, -32768, 32767, 0), _clip_int(v[2] * 100.0, -32768, 32767, 0), hdg)]

    def _home_position(self, s: VehicleSnapshot, now: float) -> list[Any]:
        h = s.home_ned_m
        lat, lon, alt = self.ned_to_geodetic(h)
        return [self._pack("HOME_POSITION",
            _clip_int(lat * 1e7, -900000000, 900000000, 0), _clip_int(lon * 1e7, -1800000000, 1800000000, 0),
            _clip_int(alt * 1000.0, -2**31, 2**31 - 1, 0), float(h[0]), float(h[1]), float(h[2]),
            [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, round(now * 1e6))]

    def _extended_sys_state(self, s: VehicleSnapshot, now: float) -> list[Any]:
        return [self._pack("EXTENDED_SYS_STATE", self._m.MAV_VTOL_STATE_UNDEFINED, int(s.landed_state) & 0xFF)]

    def _obstacle_distance(self, s: VehicleSnapshot, now: float) -> list[Any]:
        if self.lasers is None:
            return []
        scan = self.lasers(self.index, now)
        if scan is None:
            return []
        max_cm = _clip_int(scan.max_m * 100.0, 1, UINT16_MAX - 2, 4000)
        return [self._pack("OBSTACLE_DISTANCE",
            round(now * 1e6), self._m.MAV_DISTANCE_SENSOR_LASER, ranges_cm(scan.ranges_m, max_cm), 0,
            _clip_int(scan.min_m * 100.0, 0, UINT16_MAX, 0), max_cm, float(scan.increment_deg),
            float(scan.angle_offset_deg), int(scan.frame) & 0xFF)]

    def _mission_status(self, s: VehicleSnapshot, now: float) -> list[Any]:
        if self.payload is None:
            return []
        p = self.payload.payload(self.index, now)
        if p is None:
            return []
        partner = (p.charge_partner + 1) if p.charge_partner >= 0 else 0
        return [self._pack("HGAM_MISSION_STATUS",
            round(now * 1e6), int(p.step) & 0xFFFFFFFF, float(p.pos_xy[0]), float(p.pos_xy[1]),
            float(p.data_collected), float(p.energy_remaining), float(p.energy_charged), float(p.energy_consumed),
            float(p.charge_rate), min(len(p.pois), UINT16_MAX), int(p.role) & 0xFF, int(p.charging_state) & 0xFF,
            partner & 0xFF, 1 if p.alive else 0)]

    def _pois_in_view(self, s: VehicleSnapshot, now: float) -> list[Any]:
        if self.payload is None:
            return []
        p = self.payload.payload(self.index, now)
        if p is None:
            return []
        pois, total, out, per = p.pois, len(p.pois), [], 12
        stamp = round(now * 1e6)
        all_ids = [int(x) & 0xFFFF for x in np.asarray(pois.ids).tolist()]
        all_xs, all_ys = np.asarray(pois.pos, dtype=np.float64)[:, :2].T.tolist() if total else ([], [])
        all_rem = np.asarray(pois.remaining, dtype=np.float64).tolist()
        for off in range(0, max(total, 1), per):
            n = min(per, total - off)
            pad = per - n
            ids = all_ids[off:off + n] + [UINT16_MAX] * pad
            xs = all_xs[off:off + n] + [0.0] * pad
            ys = all_ys[off:off + n] + [0.0] * pad
            rem = all_rem[off:off + n] + [0.0] * pad
            out.append(self._pack("HGAM_POIS_IN_VIEW", stamp, ids, xs, ys, rem, min(total, UINT16_MAX),
                                                         off, max(n, 0)))
        return out

    # ------------------------------------------------------------------ receiving

    def poll(self, max_datagrams: int | None = None) -> int:
        """Read and handle the datagrams waiting on the socket (at most ``max_datagrams``, by default
        ``max_datagrams_per_poll``), then send the answers. Returns how many datagrams were read."""
        n = 0
        try:
            for _ in range(self.config.max_datagrams_per_poll if max_datagrams is None else max_datagrams):
                try:
                    data, addr = self.sock.recvfrom(65535)
                except (BlockingIOError, InterruptedError):
                    break
                except OSError:
                    # e.g. an ICMP error reported on the socket: the vehicle keeps going
                    self.counters.tx_errors += 1
                    continue
                n += 1
                self.handle_datagram(data, addr)
        finally:
            self.flush()
        return n

    def handle_datagram(self, data: bytes, addr: tuple) -> None:
        """Cut one datagram into frames and act on every valid message (answers are queued)."""
        c = self.counters
        c.rx_datagrams += 1
        c.rx_bytes += len(data)
        fast_decode, decode, fields = self._decoder.decode, self.mav.decode, self._decoder.fields
        for kind, chunk in datagram_frames(data):
            if kind == "junk":
                c.rx_bad_prefix += 1
                continue
            if kind == "truncated":
                c.rx_truncated += 1
                continue
            if chunk[0] == MAGIC_V2:
                if chunk[2] & ~IFLAG_SIGNED:
                    c.rx_malformed += 1  # an incompatibility flag we do not know: MAVLink says drop it
                    continue
                fast = self._field_handlers.get(chunk[7] | (chunk[8] << 8) | (chunk[9] << 16))
                if fast is not None:
                    values = fields(chunk)
                    if values is not None:
                        if self._accept(chunk[5], chunk, addr):
                            self._run(fast[0], fast[1], values, addr)
                        continue
            try:
                msg = fast_decode(chunk)
                if msg is None:   # signed, damaged, or a message with arrays: pymavlink's checks decide
                    msg = decode(bytearray(chunk))
            except self._m.MAVError as err:
                self._count_bad(str(err), chunk)
                continue
            except Exception:  # anything else pymavlink raises on hostile bytes
                c.rx_malformed += 1
                continue
            self._dispatch(msg, addr)

    def _count_bad(self, reason: str, chunk: bytes) -> None:
        c = self.counters
        if "CRC" in reason:
            c.rx_bad_crc += 1
        elif "signature" in reason:
            if chunk[0] == MAGIC_V2 and chunk[2] & IFLAG_SIGNED:
                c.rx_bad_signature += 1
            else:
                c.rx_unsigned_rejected += 1
        else:
            c.rx_malformed += 1

    def _dispatch(self, msg: Any, addr: tuple) -> None:
        mtype = msg.get_type()
        if mtype.startswith("UNKNOWN"):
            self.counters.rx_unknown_msgid += 1
            return
        if not self._accept(msg.get_srcSystem(), msg.get_msgbuf(), addr):
            return
        handler = self._handlers.get(msg.get_msgId())
        if handler is None:
            self.counters.rx_ignored += 1
            return
        self._run(mtype, handler, msg, addr)

    def _accept(self, src_system: int, frame: bytes | bytearray, addr: tuple) -> bool:
        """Count and log a valid message from ``addr``; False (counted) for one of our own."""
        c = self.counters
        if src_system == self.sysid:
            c.rx_loopback += 1
            return False
        c.rx_messages += 1
        if self.tlog is not None:
            self.tlog.write(self.epoch_us + self._now_us(), bytes(frame))
        self._note_peer(addr)
        return True

    def _run(self, mtype: str, handler: Callable[[Any, tuple], None], arg: Any, addr: tuple) -> None:
        try:
            handler(arg, addr)
        except Exception as err:
            self.counters.handler_errors += 1
            self._log_once(f"handle {mtype}", err)

    def _log_once(self, what: str, err: BaseException) -> None:
        if what not in self._logged_errors:
            self._logged_errors.add(what)
            log.error("vehicle %d: %s failed (%s: %s); counted, the vehicle goes on", self.index, what,
                      type(err).__name__, err)

    def _note_peer(self, addr: tuple) -> None:
        if addr == self.remote:
            return
        if addr not in self._peers and len(self._peers) >= self.config.max_peers:
            oldest = min(self._peers, key=self._peers.__getitem__)
            del self._peers[oldest]
        self._peers[addr] = time.monotonic()

    def _for_me(self, target_system: int, target_component: int) -> bool:
        if target_system not in (0, self.sysid) or target_component not in (0, AUTOPILOT_COMPONENT):
            self.counters.rx_other_target += 1
            return False
        return True

    def _on_heartbeat(self, msg: Any, addr: tuple) -> None:
        pass  # the peer is noted; a vehicle does not track its ground stations' heartbeats

    def _reply_to(self, msg: Any) -> tuple[int, int]:
        return msg.get_srcSystem(), msg.get_srcComponent()

    def _on_command_long(self, msg: Any, addr: tuple) -> None:
        if not self._for_me(msg.target_system, msg.target_component):
            return
        params = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)
        self._command(msg, int(msg.command), params, addr)

    def _on_command_int(self, msg: Any, addr: tuple) -> None:
        if not self._for_me(msg.target_system, msg.target_component):
            return
        # x, y are integers (degE7 or local units by frame); the fleet reads them as MAV_CMD params 5, 6
        params = (msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y), msg.z)
        self._command(msg, int(msg.command), params, addr)

    def _command(self, msg: Any, command: int, params: tuple[float, ...], addr: tuple) -> None:
        m = self._m
        self.counters.commands += 1
        after: Callable[[], None] | None = None
        if command == m.MAV_CMD_SET_MESSAGE_INTERVAL:
            result = self._set_interval(params[0], params[1])
        elif command == m.MAV_CMD_GET_MESSAGE_INTERVAL:
            name = self._stream_for_id(params[0])
            result = m.MAV_RESULT_ACCEPTED if name else m.MAV_RESULT_DENIED
            if name:
                iv = self._interval_s[name]
                us = -1 if iv is None else _clip_int(iv * 1e6, 1, INT32_MAX, -1)
                after = lambda: self.send(self._pack("MESSAGE_INTERVAL", self._stream_ids[name], us), addr)  # noqa: E731
        elif command == m.MAV_CMD_REQUEST_MESSAGE:
            result, after = self._request_message(params[0], addr)
        elif command == MAV_CMD_DO_REPOSITION:
            self._state_dirty = True
            result = self._reposition(msg, params)
        elif command == m.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            ok = math.isfinite(params[0]) and int(params[0]) == 1
            result = m.MAV_RESULT_ACCEPTED if ok else m.MAV_RESULT_DENIED
            after = (lambda: self.send(self._autopilot_version(), addr)) if ok else None
        else:
            self._state_dirty = True
            try:
                result = int(self.fleet.command_long(self.index, command, tuple(float(p) for p in params)))
            except Exception as err:
                self.counters.handler_errors += 1
                self._log_once(f"fleet command {command}", err)
                result = m.MAV_RESULT_FAILED
            if not 0 <= result <= 255:
                result = m.MAV_RESULT_FAILED
        if result == m.MAV_RESULT_UNSUPPORTED:
            self.counters.commands_unsupported += 1
        if result != m.MAV_RESULT_ACCEPTED:
            self.status.refused(command, result)
        sysid, compid = self._reply_to(msg)
        self.send(self._pack("COMMAND_ACK", command & 0xFFFF, result, 0, 0, sysid, compid), addr)
        if after is not None:
            after()

    def _stream_for_id(self, msg_id: float) -> str | None:
        if not math.isfinite(msg_id):
            return None
        return self._stream_by_id.get(int(msg_id))

    def _set_interval(self, msg_id: float, interval_us: float) -> int:
        m = self._m
        name = self._stream_for_id(msg_id)
        if name is None or not math.isfinite(interval_us) or interval_us > INT32_MAX:
            return m.MAV_RESULT_DENIED  # MESSAGE_INTERVAL reports intervals as int32 microseconds
        if name in ("OBSTACLE_DISTANCE",) and self.lasers is None:
            return m.MAV_RESULT_DENIED
        if name.startswith("HGAM_") and self.payload is None:
            return m.MAV_RESULT_DENIED
        if interval_us < 0:
            self._interval_s[name] = None
        elif interval_us == 0:
            self._interval_s[name] = self._default_interval_s[name]
        else:
            self._interval_s[name] = interval_us * 1e-6
            self._next_due[name] = min(self._next_due[name], self.now_s() + interval_us * 1e-6)
        self._update_earliest_due()
        return m.MAV_RESULT_ACCEPTED

    def _request_message(self, msg_id: float, addr: tuple) -> tuple[int, Callable[[], None] | None]:
        m = self._m
        if not math.isfinite(msg_id):
            return m.MAV_RESULT_DENIED, None
        mid = int(msg_id)
        if mid == m.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            return m.MAV_RESULT_ACCEPTED, lambda: self.send(self._autopilot_version(), addr)
        name = self._stream_by_id.get(mid)
        if name is None or (name == "OBSTACLE_DISTANCE" and self.lasers is None) or (
                name.startswith("HGAM_") and self.payload is None):
            return m.MAV_RESULT_DENIED, None
        return m.MAV_RESULT_ACCEPTED, lambda: self.send_now(name, addr)

    def _autopilot_version(self) -> Any:
        m = self._m
        # what this vehicle has, of what PX4 claims (PX4 also claims FTP, attitude and actuator
        # targets, flight termination, fence and rally plans; it does not claim global setpoints)
        caps = sum(getattr(m, f"MAV_PROTOCOL_CAPABILITY_{name}") for name in (
            "MISSION_FLOAT", "PARAM_FLOAT", "MISSION_INT", "COMMAND_INT", "PARAM_ENCODE_BYTEWISE",
            "SET_POSITION_TARGET_LOCAL_NED", "SET_POSITION_TARGET_GLOBAL_INT", "MAVLINK2"))
        return self._pack("AUTOPILOT_VERSION", caps, FLIGHT_SW_VERSION, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8,
                                                 0, 0, self.sysid, [0] * 18)

    def _on_setpoint(self, msg: Any, addr: tuple) -> None:
        self._on_setpoint_values(tuple(getattr(msg, n) for n in self._setpoint_names), addr)

    def _on_setpoint_values(self, values: tuple, addr: tuple) -> None:
        """SET_POSITION_TARGET_LOCAL_NED from its field values (in the message class's field order)."""
        ts, tc, frame, mask, x, y, z, vx, vy, vz, afx, afy, afz, yaw, yaw_rate = self._setpoint_values(values)
        if not self._for_me(ts, tc):
            return
        ok = self.fleet.set_position_target_local_ned(self.index, int(frame), int(mask), (x, y, z), (vx, vy, vz),
                                                      (afx, afy, afz), float(yaw), float(yaw_rate))
        self._setpoint_taken(ok)

    def _setpoint_taken(self, ok: bool) -> None:
        """Count a setpoint; in lockstep a setpoint also says the client is done with the step."""
        if ok:
            self.counters.setpoints_accepted += 1
        else:
            self.counters.setpoints_rejected += 1
        if self.lockstep_on_setpoint:
            self.lockstep_ready = True
            self.client_gone = False

    def _on_global_setpoint(self, msg: Any, addr: tuple) -> None:
        """SET_POSITION_TARGET_GLOBAL_INT: as PX4, the position counts only when all of x, y, z are
        used; lat/lon degE7 and the altitude (AMSL, or above home) become the local NED setpoint.
        Velocities and accelerations are NED."""
        if not self._for_me(msg.target_system, msg.target_component):
            return
        mask, frame = int(msg.type_mask), int(msg.coordinate_frame)
        pos = (math.nan, math.nan, math.nan)
        pos_bits = TYPEMASK_POS[0] | TYPEMASK_POS[1] | TYPEMASK_POS[2]
        if not mask & pos_bits:
            if frame not in (MAV_FRAME_GLOBAL_INT, MAV_FRAME_GLOBAL_RELATIVE_ALT_INT):
                self.counters.setpoints_rejected += 1
                return
            alt = float(msg.alt)
            if frame == MAV_FRAME_GLOBAL_RELATIVE_ALT_INT:
                alt += self.origin_alt_m - float(self.fleet.snapshot(self.index).home_ned_m[2])
            pos = tuple(self.geodetic_to_ned(msg.lat_int / 1e7, msg.lon_int / 1e7, alt).tolist())
        ok = self.fleet.set_position_target_local_ned(
            self.index, MAV_FRAME_LOCAL_NED, mask | (pos_bits if mask & pos_bits else 0), pos,
            (msg.vx, msg.vy, msg.vz), (msg.afx, msg.afy, msg.afz), float(msg.yaw), float(msg.yaw_rate))
        self._setpoint_taken(ok)

    # ------------------------------------------------------------------ missions
    def _send_message(self, name: str, *fields: Any, to: tuple | None = None) -> None:
        self.send(self._pack(name, *fields), to)

    def _statustext(self, severity: int, text: str) -> None:
        self.send(self._pack("STATUSTEXT", severity, text.encode("ascii", "replace"), 0, 0))

    def _to_ne(self, lat_deg: float, lon_deg: float) -> tuple[float, float]:
        ned = self.geodetic_to_ned(lat_deg, lon_deg, self.origin_alt_m)
        return float(ned[0]), float(ned[1])

    def _on_mission(self, msg: Any, addr: tuple) -> None:
        if not self._for_me(msg.target_system, msg.target_component):
            return
        self.mission.handle(msg, addr)

    def _mission_events(self, now: float) -> None:
        """Re-requests and timeouts of a transfer; MISSION_ITEM_REACHED for every reached item (the
        last one again at 1 Hz, ten times, as PX4); MISSION_CURRENT at once when it changed."""
        mission = self.mission
        mission.poll()
        reached = self.fleet.pop_reached(self.index)
        for seq in reached:
            self.send(self._pack("MISSION_ITEM_REACHED", seq))
        if reached:
            self._reached_last, self._reached_repeats, self._reached_next_s = reached[-1], 10, now + 1.0
        elif self._reached_repeats and now >= self._reached_next_s:
            self.send(self._pack("MISSION_ITEM_REACHED", self._reached_last))
            self._reached_repeats -= 1
            self._reached_next_s = now + 1.0
        key = self.fleet.mission_progress(self.index)
        if key != self._mission_key or mission.changed:
            if self._mission_key is not None and key[2] == MISSION_STATE_COMPLETE != self._mission_key[2]:
                self.status.say(6, "Mission finished")
            self._mission_key = key
            mission.changed = False
            if self._interval_s["MISSION_CURRENT"] is not None:
                self.send_now("MISSION_CURRENT")

    def _mission_current(self, s: VehicleSnapshot, now: float) -> list[Any]:
        seq, total, state = self.fleet.mission_progress(self.index)
        return [self._pack("MISSION_CURRENT", min(seq, UINT16_MAX), total if total else UINT16_MAX, state, 0)]

    def _send_param(self, idx: int, to: tuple | None) -> bool:
        if not 0 <= idx < len(self._param_names):
            return False
        name = self._param_names[idx]
        value = self.fleet.get_param(self.index, name)
        if value is None:
            return False
        m = self._m
        if self.fleet.param_type(name) == m.MAV_PARAM_TYPE_INT32:
            wire, ptype = int32_to_wire(value), m.MAV_PARAM_TYPE_INT32
        else:
            wire, ptype = float(value), m.MAV_PARAM_TYPE_REAL32
        self.send(self._pack("PARAM_VALUE", name.encode("ascii", "replace")[:16], wire, ptype,
                             len(self._param_names), idx), to)
        return True

    def _on_param_request_list(self, msg: Any, addr: tuple) -> None:
        if not self._for_me(msg.target_system, msg.target_component):
            return
        self._param_names = list(self.fleet.param_names())
        self._param_queue = list(range(len(self._param_names)))

    def _param_index(self, name: str) -> int:
        try:
            return self._param_names.index(name)
        except ValueError:
            return -1

    def _on_param_request_read(self, msg: Any, addr: tuple) -> None:
        if not self._for_me(msg.target_system, msg.target_component):
            return
        idx = int(msg.param_index) if msg.param_index >= 0 else self._param_index(str(msg.param_id))
        if not self._send_param(idx, addr):
            self.counters.params_rejected += 1

    def _on_param_set(self, msg: Any, addr: tuple) -> None:
        if not self._for_me(msg.target_system, msg.target_component):
            return
        name = str(msg.param_id)
        idx = self._param_index(name)
        is_int = idx >= 0 and self.fleet.param_type(name) == self._m.MAV_PARAM_TYPE_INT32
        value = wire_to_int32(msg.param_value) if is_int else float(msg.param_value)
        if idx < 0 or not math.isfinite(value) or not self.fleet.set_param(self.index, name, value):
            self.counters.params_rejected += 1
        if idx >= 0:
            self._send_param(idx, addr)  # PX4 answers with the value now in force, changed or not

    def _on_timesync(self, msg: Any, addr: tuple) -> None:
        if msg.tc1 == 0:
            self.send(self._pack("TIMESYNC", self._now_us() * 1000, msg.ts1), addr)

    def _on_ping(self, msg: Any, addr: tuple) -> None:
        if msg.target_system == 0 and msg.target_component == 0:
            sysid, compid = self._reply_to(msg)
            self.send(self._pack("PING", msg.time_usec, msg.seq, sysid, compid), addr)

    def _on_lockstep(self, msg: Any, addr: tuple) -> None:
        if msg.target_system not in (0, self.sysid):
            self.counters.rx_other_target += 1
            return
        self.counters.lockstep_acks += 1
        if msg.step == LOCKSTEP_GOODBYE:
            self.client_gone = True            # the clock stops waiting for this client at once
            self.counters.lockstep_goodbyes += 1
            return
        self.client_gone = False               # (back after a goodbye or a silence)
        if msg.step >= self.lockstep_step >= 0:
            self.lockstep_ready = True
        until = int(getattr(msg, "hold_until_step", 0))
        if until > msg.step and self._take_hold(int(msg.step), until):
            # A client answers a step with its setpoint, then with the hold: when the setpoint
            # alone let the clock go on, the hold comes during the next step, which it covers.
            self.lockstep_ready = True

    def _take_hold(self, step: int, until: int) -> bool:
        """A client done with ``step`` whose setpoints stand through ``until``: not waited for
        until then, at most half of COM_OF_LOSS_T after ``step`` (the vehicle keeps offboard
        without new setpoints that long), and only while its arming state and mode (what its
        HEARTBEAT shows) stay as they are now.
        Returns whether the hold was taken and covers the step announced now."""
        self.lockstep_hold_until = -1
        if not hasattr(self.fleet, "status_key") or not self._beacon_period_s > 0:
            return False
        loss_s = self.fleet.get_param(self.index, "COM_OF_LOSS_T")
        if loss_s is None or not loss_s > 0:
            return False
        self.lockstep_hold_until = min(until, step + int(0.5 * loss_s / self._beacon_period_s))
        self._hold_status = self.fleet.status_key(self.index)[:3]
        self.counters.lockstep_holds += 1
        return self.lockstep_hold_until >= self.lockstep_step >= 0
