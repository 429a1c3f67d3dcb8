"""The batched fast streams: the bytes of one frame at a time, and the same datagrams from a fleet."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hgam_fly.errors import SimConfigError
from hgam_fly.link.dialect import load_dialect
from hgam_fly.link.framing import FramePacker
from hgam_fly.link.geodesy import ned_to_geodetic
from hgam_fly.link.px4 import MAV_CMD_COMPONENT_ARM_DISARM, MAV_CMD_NAV_TAKEOFF
from hgam_fly.link.tlog import read_tlog
from hgam_fly.sim.endpoint import _boot_ms, _clip_int
from hgam_fly.sim.fleet import Fleet
from hgam_fly.sim.runner import SimConfig, Simulator
from hgam_fly.sim.state_frames import FAST_STREAMS, StateFrameBatch
from tests.sim.fakes import free_base_port

ORIGIN = (47.397742, 8.545594, 488.0)


class _Arrays:
    """A fleet of nothing but the state arrays the batch reads."""

    def __init__(self, pos, vel, att, rates, home):
        self.arrays = (pos, vel, att, rates, home)

    def state_arrays(self):
        return self.arrays


class _Sink:
    def __init__(self):
        self.runs = []

    def account_frames(self, run):
        self.runs.append(run)


def _expected(packer: FramePacker, kind: int, now: float, pos, vel, att, rates, home) -> bytes:
    """What the endpoint's one-at-a-time builders send for the same state."""
    name = FAST_STREAMS[kind]
    if name == "LOCAL_POSITION_NED":
        return packer.pack(name, _boot_ms(now), *pos, *vel)
    if name == "ATTITUDE":
        return packer.pack(name, _boot_ms(now), *att, *rates)
    lat, lon, alt = ned_to_geodetic(pos, ORIGIN)
    yaw = att[2]
    hdg = _clip_int(math.degrees(yaw) % 360.0 * 100.0, 0, 35999, 0xFFFF) if math.isfinite(yaw) else 0xFFFF
    return packer.pack(name, _boot_ms(now), _clip_int(lat * 1e7, -900000000, 900000000, 0),
                       _clip_int(lon * 1e7, -1800000000, 1800000000, 0), _clip_int(alt * 1000.0, -2**31, 2**31 - 1, 0),
                       _clip_int((home[2] - pos[2]) * 1000.0, -2**31, 2**31 - 1, 0),
                       *(_clip_int(v * 100.0, -32768, 32767, 0) for v in vel), hdg)


def test_batched_frames_are_the_bytes_of_the_packer_frame_by_frame():
    m = load_dialect()
    rng = np.random.default_rng(5)
    v = 40
    pos = rng.normal(0, 300, (v, 3))
    vel = rng.normal(0, 8, (v, 3))
    att = rng.uniform(-4, 4, (v, 3))
    rates = rng.normal(0, 1, (v, 3))
    home = rng.normal(0, 5, (v, 3))
    # the edges: all zero (trailing zeros stripped to one byte), yaw -0.0, NaN and inf yaw,
    # speeds past int16, a point far out (lat/lon clipped)
    pos[0] = vel[0] = att[0] = rates[0] = home[0] = 0.0
    att[1, 2] = -0.0
    att[2, 2] = math.nan
    att[3, 2] = -math.inf
    vel[4] = (400.0, -400.0, 0.005)
    pos[5] = (1e10, -1e10, 3.0)
    att[6, 2] = -2 * math.pi
    batch = StateFrameBatch(_Arrays(pos, vel, att, rates, home), ORIGIN, m)
    sink = _Sink()
    ref = m.MAVLink(None, srcSystem=0, srcComponent=1)
    expected = []
    now = 12.3456
    for i in range(v):
        batch.open(sink)
        ref.srcSystem = i + 1
        for kind in range(len(FAST_STREAMS)):
            seq = (7 * i + kind) & 0xFF
            ref.seq = seq
            expected.append(_expected(FramePacker(ref), kind, now, pos[i].tolist(), vel[i].tolist(),
                                      att[i].tolist(), rates[i].tolist(), home[i].tolist()))
            batch.add(kind, i, seq, i + 1, 1, _boot_ms(now))
    batch.fill()
    assert not batch.pending
    frames = [f for run in sink.runs for f in run.frames()]
    assert len(frames) == len(expected)
    for got, want in zip(frames, expected, strict=True):
        assert got == want
    assert len(expected[0]) == 10 + 4 + 2 + 0 or expected[0][1] >= 1    # stripped, never empty
    msg = m.MAVLink(None).decode(bytearray(frames[3 * 4 + 2]))          # vehicle 4's GLOBAL_POSITION_INT
    assert (msg.vx, msg.vy, msg.vz) == (32767, -32768, 0)
    assert m.MAVLink(None).decode(bytearray(frames[3 * 2 + 2])).hdg == 0xFFFF   # NaN yaw: unknown heading


def _take_off(fleet: Fleet) -> None:
    """Every other vehicle arms and takes off, behind the endpoints' backs (no command reaches them):
    their mode and arming change, which the next telemetry must report (HEARTBEAT, STATUSTEXT)."""
    for i in range(0, fleet.n_vehicles, 2):
        fleet.command_long(i, MAV_CMD_COMPONENT_ARM_DISARM, (1.0, 0, 0, 0, 0, 0, 0))
        fleet.command_long(i, MAV_CMD_NAV_TAKEOFF, (-1.0, 0, 0, math.nan, math.nan, math.nan, 5.0 + i))


class _NoArrays(Fleet):
    """A fleet without state arrays: every stream is built from a snapshot."""

    def __getattribute__(self, name):
        if name == "state_arrays":
            raise AttributeError(name)
        return super().__getattribute__(name)


def _datagrams(batch_from: int, tmp_path, n: int = 16, steps: int = 120,
               fleet_type: type = Fleet, wind: np.ndarray | None = None) -> tuple[list, list, list]:
    """Every datagram each vehicle sent over ``steps`` lockstep-timed steps, its tlog and its
    counters (empty when the batch was not used)."""
    base = free_base_port(n)
    cfg = SimConfig(realtime=False, period_s=0.01, base_port=base, bind_base_port=base + 2000,
                    batch_from_vehicles=batch_from, tlog_dir=tmp_path / f"{batch_from}-{fleet_type.__name__}")
    sent: list[list[bytes]] = [[] for _ in range(n)]
    fleet = fleet_type(n, start_ned_m=np.array([[5.0 * i, 0.0, 0.0] for i in range(n)]), wind=wind)
    with Simulator(fleet, cfg) as sim:
        for ep in sim.endpoints:
            ep._sendto = lambda data, addr, i=ep.index, send=ep._sendto: (sent[i].append(bytes(data)), send(data, addr))
        sim.start()
        for k in range(steps):
            if k == 30:
                _take_off(fleet)
            sim.tick()
        batched = [ep.counters.as_dict() for ep in sim.endpoints] if sim.batch is not None else []
        for t in sim.tlogs:
            t.flush()
        logs = [[(stamp - sim.epoch_us, m.get_msgbuf()) for stamp, m in read_tlog(t.path)] for t in sim.tlogs]
    return sent, logs, batched


def test_a_fleet_sends_the_same_datagrams_batched_or_not(tmp_path):
    one_by_one, logs_one, _ = _datagrams(0, tmp_path)
    together, logs_together, counters = _datagrams(16, tmp_path)
    assert counters
    assert sum(map(len, together)) > 16 * 100          # the streams ran
    assert together == one_by_one
    assert logs_together == logs_one
    for c, sent, log in zip(counters, together, logs_together, strict=True):
        assert c["tx_messages"] == len(log) and c["tx_bytes"] == sum(len(f) for _, f in log)
        assert c["tx_datagrams"] == len(sent) and c["tx_errors"] == 0
    m = load_dialect()
    names = {m.MAVLink(None).decode(bytearray(f)).get_type() for d in together[0] for f in _split(d)}
    assert {"LOCAL_POSITION_NED", "ATTITUDE", "GLOBAL_POSITION_INT", "HEARTBEAT", "STATUSTEXT"} <= names


def test_streams_read_from_the_state_arrays_are_the_bytes_of_a_snapshot(tmp_path):
    # in a side wind the flying vehicles lean and turn: every field of the fast streams moves
    wind = np.array([1.5, -2.0, 0.0])
    from_arrays, logs_arrays, _ = _datagrams(0, tmp_path, n=3, steps=300, wind=wind)
    from_snapshots, logs_snapshots, _ = _datagrams(0, tmp_path, n=3, steps=300, fleet_type=_NoArrays, wind=wind)
    assert sum(map(len, from_arrays)) > 3 * 100
    assert from_arrays == from_snapshots
    assert logs_arrays == logs_snapshots


def _split(datagram: bytes) -> list[bytes]:
    from hgam_fly.link.framing import split_frames

    return [f for kind, f in split_frames(datagram) if kind == "frame"]


def test_small_fleets_and_signed_links_pack_one_frame_at_a_time():
    base = free_base_port(3)
    with Simulator(Fleet(3), SimConfig(base_port=base, bind_base_port=base + 2000)) as sim:
        assert sim.batch is None
    base = free_base_port(16)
    with Simulator(Fleet(16), SimConfig(base_port=base, bind_base_port=base + 2000, signing_key=b"k" * 32)) as sim:
        assert sim.batch is None


@pytest.mark.parametrize("bad", [-1, 2.5, "16"])
def test_the_batch_threshold_is_checked(bad):
    with pytest.raises(SimConfigError, match="batch_from_vehicles"):
        SimConfig(batch_from_vehicles=bad)
