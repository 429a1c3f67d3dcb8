"""MAVLink 2 framing on the hot path: pack frames and split datagrams without pymavlink's per-byte parser.

    packer = FramePacker(mav)                    # mav: a pymavlink MAVLink object (ids, seq, signing)
    frame = packer.pack("LOCAL_POSITION_NED", time_boot_ms, x, y, z, vx, vy, vz)
    for kind, chunk in split_frames(datagram):   # "frame", "junk" or "truncated"
        msg = mav.decode(bytearray(chunk))       # pymavlink's own checks: CRC, signature, payload

Why: a vehicle sends tens of messages per control period and a lockstep step is a few hundred
microseconds, so pymavlink's message objects and its byte-at-a-time parser state machine are
most of the cost. :meth:`FramePacker.pack` writes exactly the bytes ``MAVLink.<name>_encode(...)
.pack(mav)`` would (MAVLink 2, trailing zeros stripped, CRC extra, signature when signing is on;
a test compares them byte for byte), and :func:`split_frames` cuts a datagram into frames by
their length fields, leaving every check to pymavlink's ``decode``.
"""

from __future__ import annotations

import hashlib
import re
import struct
from collections.abc import Iterator
from typing import Any

try:
    from fastcrc.crc16 import mcrf4xx as _mcrf4xx
except ImportError:  # pragma: no cover - fastcrc comes with pymavlink
    _mcrf4xx = None

MAGIC_V2 = 0xFD
MAGIC_V1 = 0xFE
IFLAG_SIGNED = 0x01
SIGNATURE_LEN = 13
_HEADER = struct.Struct("<BBBBBBBHB")
_SIGN_TS = struct.Struct("<BQ")
_CRC = struct.Struct("<H")
_START = re.compile(b"[\xfd\xfe]")


def crc16(data: bytes, crc: int = 0xFFFF) -> int:
    """CRC-16/MCRF4XX (MAVLink's X.25 checksum)."""
    if _mcrf4xx is not None:
        return _mcrf4xx(data, crc)
    for b in data:  # pragma: no cover
        tmp = b ^ (crc & 0xFF)
        tmp = (tmp ^ (tmp << 4)) & 0xFF
        crc = (crc >> 8) ^ (tmp << 8) ^ (tmp << 3) ^ (tmp >> 4)
    return crc


class FramePacker:
    """Packs MAVLink 2 frames for one pymavlink ``MAVLink`` object (its ids, sequence and signing)."""

    def __init__(self, mav: Any) -> None:
        import sys

        self.mav = mav
        module = sys.modules[type(mav).__module__]
        self._classes = {cls.msgname: cls for cls in module.mavlink_map.values()}
        self._plans: dict[str, tuple] = {}

    def _plan(self, name: str) -> tuple:
        cls = self._classes[name]
        order = []
        defaults: list[Any] = [0] * len(cls.fieldnames)
        for j, wire_name in enumerate(cls.ordered_fieldnames):
            idx = cls.fieldnames.index(wire_name)
            alen = cls.array_lengths[j]          # array_lengths is in wire order, fieldtypes in argument order
            is_char = cls.fieldtypes[idx] == "char"
            order.append((idx, alen if (alen and not is_char) else 0))
            defaults[idx] = b"" if is_char else ([0] * alen if alen else 0)
        plan = (cls.unpacker, cls.crc_extra, cls.id, tuple(order), tuple(defaults))
        self._plans[name] = plan
        return plan

    def pack(self, name: str, *args: Any) -> bytes:
        """The frame of message ``name`` with fields ``args`` in the order of ``MAVLink.<name>_encode``;
        trailing fields left out (MAVLink 2 extensions) are zero."""
        unpacker, crc_extra, msg_id, order, defaults = self._plans.get(name) or self._plan(name)
        if len(args) < len(defaults):
            args = args + defaults[len(args):]
        flat: list[Any] = []
        for idx, alen in order:
            if alen:
                flat.extend(args[idx])
            else:
                flat.append(args[idx])
        payload = unpacker.pack(*flat)
        stripped = payload.rstrip(b"\x00") or payload[:1]
        mav = self.mav
        signing = mav.signing
        signed = signing.sign_outgoing
        header = _HEADER.pack(MAGIC_V2, len(stripped), IFLAG_SIGNED if signed else 0, 0, mav.seq, mav.srcSystem,
                              mav.srcComponent, msg_id & 0xFFFF, msg_id >> 16)
        body = header + stripped
        crc = crc16(bytes([crc_extra]), crc16(body[1:]))
        frame = body + _CRC.pack(crc)
        mav.seq = (mav.seq + 1) & 0xFF
        if signed:
            frame += _SIGN_TS.pack(signing.link_id, signing.timestamp)[:7]
            frame += hashlib.sha256(signing.secret_key + frame).digest()[:6]
            signing.timestamp += 1
        return frame


def split_frames(data: bytes) -> Iterator[tuple[str, bytes]]:
    """Cut a datagram into ``("frame", bytes)`` by the frames' length fields; bytes before a
    start marker come as one ``("junk", bytes)`` run, a frame cut short as ``("truncated", bytes)``."""
    n = len(data)
    pos = 0
    while pos < n:
        b = data[pos]
        if b == MAGIC_V2:
            if pos + 3 > n:
                yield "truncated", data[pos:]
                return
            length = 12 + data[pos + 1] + (SIGNATURE_LEN if data[pos + 2] & IFLAG_SIGNED else 0)
        elif b == MAGIC_V1:
            if pos + 2 > n:
                yield "truncated", data[pos:]
                return
            length = 8 + data[pos + 1]
        else:
            found = _START.search(data, pos)
            end = found.start() if found else n
            yield "junk", data[pos:end]
            pos = end
            continue
        if pos + length > n:
            yield "truncated", data[pos:]
            return
        yield "frame", data[pos:pos + length]
        pos += length
