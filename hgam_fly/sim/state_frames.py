"""A large fleet's fast telemetry packed in one kernel call: LOCAL_POSITION_NED, ATTITUDE, GLOBAL_POSITION_INT.

    batch = StateFrameBatch(fleet, origin=(47.397742, 8.545594, 488.0), dialect=load_dialect())
    slot = batch.open(endpoint)                # a placeholder the endpoint queues in its datagram
    batch.add(FAST_STREAMS.index("ATTITUDE"), vehicle, seq, sysid, compid, boot_ms)
    batch.fill()                               # every placeholder gets its frames

These three streams are three quarters of what a fleet sends (30, 30 and 10 Hz per vehicle).
Built one message at a time in Python they cost a few microseconds each, which is what keeps
254 vehicles from real time on one core. Here an endpoint only reserves each frame's sequence
number in stream order and leaves a placeholder (a ``bytearray``) where the frames go in its
datagram; once every endpoint has queued its step, :meth:`StateFrameBatch.fill` packs all the
frames from the fleet's state arrays in one numba call and writes each run of frames into its
placeholder. The bytes are those :class:`hgam_fly.link.framing.FramePacker` writes for the same
values (MAVLink 2, trailing zeros stripped, CRC extra; a test compares them byte for byte), so a
client cannot tell the two paths apart. Unsigned links only: a signed endpoint packs its own.

The kernel is compiled once per install (numba's cache) and only by a simulator of at least
:data:`hgam_fly.sim.runner.SimConfig.batch_from_vehicles` vehicles; a small team packs its
frames one at a time, which is cheaper than the compile.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit

from hgam_fly.link.framing import crc16_byte
from hgam_fly.link.geodesy import EARTH_RADIUS_M

FAST_STREAMS = ("LOCAL_POSITION_NED", "ATTITUDE", "GLOBAL_POSITION_INT")
FRAME_BYTES = 40            # 10 header + 28 payload + 2 CRC: the longest of the three frames
_PAYLOAD_BYTES = 28
_UINT16_MAX = 0xFFFF


def dialect_ids(dialect: Any) -> tuple[np.ndarray, np.ndarray]:
    """(message id, CRC extra) of :data:`FAST_STREAMS`, (3,) each, from a pymavlink dialect module."""
    classes = {cls.msgname: cls for cls in dialect.mavlink_map.values()}
    return (np.array([classes[n].id for n in FAST_STREAMS], np.int64),
            np.array([classes[n].crc_extra for n in FAST_STREAMS], np.int64))


@njit(cache=True, inline="always")
def _put_u32(buf: np.ndarray, off: int, v: int) -> None:
    v &= 0xFFFFFFFF
    buf[off] = v & 0xFF
    buf[off + 1] = (v >> 8) & 0xFF
    buf[off + 2] = (v >> 16) & 0xFF
    buf[off + 3] = (v >> 24) & 0xFF


@njit(cache=True, inline="always")
def _put_u16(buf: np.ndarray, off: int, v: int) -> None:
    v &= 0xFFFF
    buf[off] = v & 0xFF
    buf[off + 1] = (v >> 8) & 0xFF


@njit(cache=True, inline="always")
def _put_f32(buf: np.ndarray, off: int, x: float, f32: np.ndarray, u32: np.ndarray) -> None:
    f32[0] = x              # rounded to the nearest float32, as struct.pack("<f") does
    _put_u32(buf, off, u32[0])


@njit(cache=True, inline="always")
def _clip_int(x: float, lo: int, hi: int, default: int) -> int:
    """The endpoint's rule: round half to even, clip; ``default`` when not finite."""
    if not math.isfinite(x):
        return default
    r = np.rint(x)
    if r < lo:
        return lo
    if r > hi:
        return hi
    return int(r)


_x25_byte = njit(cache=True, inline="always")(crc16_byte)   # the frames' checksum, one byte at a time


@njit(cache=True)
def pack_state_frames(kind: np.ndarray, vehicle: np.ndarray, seq: np.ndarray, sysid: np.ndarray,
                      compid: np.ndarray, boot_ms: np.ndarray, pos: np.ndarray, vel: np.ndarray,
                      att: np.ndarray, rates: np.ndarray, home: np.ndarray, origin: np.ndarray,
                      msg_id: np.ndarray, crc_extra: np.ndarray, out: np.ndarray, offsets: np.ndarray) -> None:
    """Frame ``r`` of the ``R`` requests (kind: index into :data:`FAST_STREAMS`) into ``out`` from
    ``offsets[r]``; ``offsets`` (R + 1,) gets the running ends. State arrays are the fleet's (V, 3),
    ``origin`` (4,) is (lat_deg, lon_deg, alt_m AMSL) of the local frame and the metres of one radian
    of longitude there, as :func:`hgam_fly.link.geodesy.ned_to_geodetic` computes them."""
    f32 = np.zeros(1, np.float32)
    u32 = f32.view(np.uint32)
    pay = np.zeros(_PAYLOAD_BYTES, np.uint8)
    deg = 180.0 / math.pi                   # math.degrees' factor
    off = 0
    offsets[0] = 0
    for r in range(kind.shape[0]):
        v = vehicle[r]
        k = kind[r]
        _put_u32(pay, 0, boot_ms[r])
        if k == 0:                          # LOCAL_POSITION_NED: x y z vx vy vz, float32
            for j in range(3):
                _put_f32(pay, 4 + 4 * j, pos[v, j], f32, u32)
                _put_f32(pay, 16 + 4 * j, vel[v, j], f32, u32)
        elif k == 1:                        # ATTITUDE: roll pitch yaw and their rates, float32
            for j in range(3):
                _put_f32(pay, 4 + 4 * j, att[v, j], f32, u32)
                _put_f32(pay, 16 + 4 * j, rates[v, j], f32, u32)
        else:                               # GLOBAL_POSITION_INT
            # ned_to_geodetic's expressions, in its order of operations (the same last bits)
            lat = origin[0] + (pos[v, 0] / EARTH_RADIUS_M) * deg
            lon = origin[1] + (pos[v, 1] / origin[3]) * deg
            alt = origin[2] - pos[v, 2]
            rel = home[v, 2] - pos[v, 2]
            _put_u32(pay, 4, _clip_int(lat * 1e7, -900000000, 900000000, 0))
            _put_u32(pay, 8, _clip_int(lon * 1e7, -1800000000, 1800000000, 0))
            _put_u32(pay, 12, _clip_int(alt * 1000.0, -2**31, 2**31 - 1, 0))
            _put_u32(pay, 16, _clip_int(rel * 1000.0, -2**31, 2**31 - 1, 0))
            for j in range(3):
                _put_u16(pay, 20 + 2 * j, _clip_int(vel[v, j] * 100.0, -32768, 32767, 0))
            yaw = att[v, 2]
            hdg = _UINT16_MAX
            if math.isfinite(yaw):
                hdg = _clip_int((yaw * deg) % 360.0 * 100.0, 0, 35999, _UINT16_MAX)   # numba's % is Python's
            _put_u16(pay, 26, hdg)
        n = _PAYLOAD_BYTES                  # MAVLink 2 strips trailing zeros, keeping one byte
        while n > 1 and pay[n - 1] == 0:
            n -= 1
        out[off] = 0xFD
        out[off + 1] = n
        out[off + 2] = 0
        out[off + 3] = 0
        out[off + 4] = seq[r] & 0xFF
        out[off + 5] = sysid[r] & 0xFF
        out[off + 6] = compid[r] & 0xFF
        mid = msg_id[k]
        out[off + 7] = mid & 0xFF
        out[off + 8] = (mid >> 8) & 0xFF
        out[off + 9] = (mid >> 16) & 0xFF
        out[off + 10:off + 10 + n] = pay[:n]
        crc = 0xFFFF
        for b in range(off + 1, off + 10 + n):
            crc = _x25_byte(crc, out[b])
        _put_u16(out, off + 10 + n, _x25_byte(crc, crc_extra[k]))
        off += 12 + n
        offsets[r + 1] = off


class FrameRun(bytearray):
    """A placeholder in an endpoint's datagram: empty until :meth:`StateFrameBatch.fill` writes its
    frames into it; ``ends`` are the frames' end offsets within it."""

    ends: list[int]

    def frames(self) -> list[bytes]:
        starts = [0, *self.ends[:-1]]
        return [bytes(self[a:b]) for a, b in zip(starts, self.ends, strict=True)]


class StateFrameBatch:
    """The fast frames every endpoint asked for in one step, packed together (see the module docstring).

    ``fleet`` must have ``state_arrays()`` -> (pos, vel, att, rates, home), each (V, 3) float64,
    read when :meth:`fill` runs (the state the step's other frames were built from)."""

    def __init__(self, fleet: Any, origin: tuple[float, float, float], dialect: Any) -> None:
        self.fleet = fleet
        lat0, lon0, alt0 = origin
        self.origin = np.array([lat0, lon0, alt0, EARTH_RADIUS_M * math.cos(math.radians(lat0))], np.float64)
        self.msg_id, self.crc_extra = dialect_ids(dialect)
        self._clear()
        self._pack()        # compiles (or loads from numba's cache) now, not in the first step of a run

    def _pack(self) -> tuple[bytes, list[int]]:
        n = len(self._kind)
        pos, vel, att, rates, home = self.fleet.state_arrays()
        out = np.empty(n * FRAME_BYTES, np.uint8)
        offsets = np.empty(n + 1, np.int64)
        pack_state_frames(np.array(self._kind, np.int64), np.array(self._vehicle, np.int64),
                          np.array(self._seq, np.int64), np.array(self._sysid, np.int64),
                          np.array(self._compid, np.int64), np.array(self._boot, np.int64),
                          pos, vel, att, rates, home, self.origin, self.msg_id, self.crc_extra, out, offsets)
        return out.tobytes(), offsets.tolist()

    def _clear(self) -> None:
        self._kind: list[int] = []
        self._vehicle: list[int] = []
        self._seq: list[int] = []
        self._sysid: list[int] = []
        self._compid: list[int] = []
        self._boot: list[int] = []
        self._runs: list[tuple[Any, FrameRun, int]] = []     # (endpoint, placeholder, first request)

    @property
    def pending(self) -> bool:
        return bool(self._runs)

    def open(self, endpoint: Any) -> FrameRun:
        """A new run of frames for ``endpoint``: the placeholder it queues where they go."""
        slot = FrameRun()
        self._runs.append((endpoint, slot, len(self._kind)))
        return slot

    def add(self, kind: int, vehicle: int, seq: int, sysid: int, compid: int, boot_ms: int) -> None:
        """One frame of the run opened last."""
        self._kind.append(kind)
        self._vehicle.append(vehicle)
        self._seq.append(seq)
        self._sysid.append(sysid)
        self._compid.append(compid)
        self._boot.append(boot_ms)

    def fill(self) -> None:
        """Pack every requested frame and write each run into its placeholder; each endpoint then
        accounts its frames with ``endpoint.account_frames(run)``."""
        if not self._runs:
            return
        n = len(self._kind)
        data, ends = self._pack()
        runs = self._runs
        for j, (endpoint, slot, first) in enumerate(runs):
            last = runs[j + 1][2] if j + 1 < len(runs) else n
            start = ends[first]
            slot[:] = data[start:ends[last]]
            slot.ends = [e - start for e in ends[first + 1:last + 1]]
            endpoint.account_frames(slot)
        self._clear()
