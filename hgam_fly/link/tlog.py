"""Telemetry logs (.tlog) of a simulator run, one file per vehicle.

The format is the one MAVProxy and QGroundControl write and pymavlink's ``mavlogdump.py``
reads: each record is an 8-byte big-endian timestamp in microseconds since the Unix epoch,
then one raw MAVLink frame. The simulator logs both directions (what the vehicle sent and the
valid frames it received), like a ground station's log of the link.

Timestamps are ``start_epoch_us + simulation time``: in real time that is wall time, in
lockstep it is the simulated time, so a replayed log runs at the simulated pace.
"""

from __future__ import annotations

import struct
from collections.abc import Iterator
from pathlib import Path

_STAMP = struct.Struct(">Q")


class TlogWriter:
    """Append MAVLink frames with their timestamps to one .tlog file."""

    def __init__(self, path: str | Path, buffer_bytes: int = 1 << 16) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._f = open(self.path, "wb", buffering=buffer_bytes)
        self.records = 0

    def write(self, timestamp_us: int, frame: bytes) -> None:
        self._f.write(_STAMP.pack(max(int(timestamp_us), 0)) + frame)
        self.records += 1

    def flush(self) -> None:
        if not self._f.closed:
            self._f.flush()

    def close(self) -> None:
        if not self._f.closed:
            self._f.close()

    def __enter__(self) -> TlogWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def read_tlog(path: str | Path, mavlink_module=None) -> Iterator[tuple[int, object]]:
    """Yield ``(timestamp_us, message)`` for every frame of a .tlog, decoded with ``mavlink_module``
    (default: the hgam dialect). Undecodable frames are skipped, as mavlogdump does."""
    if mavlink_module is None:
        from hgam_fly.link.dialect import load_dialect

        mavlink_module = load_dialect()
    mav = mavlink_module.MAVLink(None)
    mav.robust_parsing = True
    data = Path(path).read_bytes()
    pos, n = 0, len(data)
    while pos + 8 + 8 <= n:
        (stamp,) = _STAMP.unpack_from(data, pos)
        pos += 8
        magic = data[pos]
        if magic == 0xFD:
            length = 12 + data[pos + 1] + (13 if data[pos + 2] & 0x01 else 0)
        elif magic == 0xFE:
            length = 8 + data[pos + 1]
        else:
            break  # not a tlog written by us: stop rather than guess
        frame = data[pos:pos + length]
        pos += length
        msgs = mav.parse_buffer(frame) or []
        for msg in msgs:
            if msg.get_type() != "BAD_DATA" and not msg.get_type().startswith("UNKNOWN"):
                yield stamp, msg
        mav.buf, mav.buf_index = bytearray(), 0
        mav.expected_length = mavlink_module.HEADER_LEN_V1 + 2


def new_run_dir(root: str | Path) -> Path:
    """A fresh run folder ``root/YYYYmmdd-HHMMSS[-k]`` (created), for a run's tlogs and results."""
    import time

    stamp = time.strftime("%Y%m%d-%H%M%S")
    run_dir = Path(root) / stamp
    for k in range(1, 1000):
        if not run_dir.exists():
            break
        run_dir = Path(root) / f"{stamp}-{k}"
    run_dir.mkdir(parents=True)
    return run_dir
