"""MAVLink 2 framing on the hot path: pack, split and decode frames without pymavlink's general code.

    packer = FramePacker(mav)                    # mav: a pymavlink MAVLink object (ids, seq, signing)
    frame = packer.pack("LOCAL_POSITION_NED", time_boot_ms, x, y, z, vx, vy, vz)
    decoder = FrameDecoder(mav)
    for kind, chunk in split_frames(datagram):   # "frame", "junk" or "truncated"
        msg = decoder.decode(chunk)              # the common frames, quickly
        if msg is None:                          # the rest: pymavlink's own checks and errors
            msg = mav.decode(bytearray(chunk))
    values = decoder.fields(chunk)               # or only their field values, quicker still

Why: a vehicle sends tens of messages per control period and a lockstep step is a few hundred
microseconds, so pymavlink's message objects and its byte-at-a-time parser state machine are
most of the cost. :meth:`FramePacker.pack` writes exactly the bytes ``MAVLink.<name>_encode(...)
.pack(mav)`` would (MAVLink 2, trailing zeros stripped, CRC extra, signature when signing is on;
a test compares them byte for byte), and :func:`split_frames` cuts a datagram into frames by
their length fields. :meth:`FrameDecoder.decode` gives the message ``MAVLink.decode`` gives for
the frames that need none of its general path (unsigned MAVLink 2, signing off, a known message
without array or string fields, length and CRC right; a test compares them field by field) and
None for every other frame, which the caller hands to ``MAVLink.decode`` for its checks, errors
and signature handling.
"""

from __future__ import annotations

import hashlib
import operator
import re
import struct
import sys
from collections.abc import Callable, Iterable, Iterator, Sequence
from typing import Any

MAGIC_V2 = 0xFD
MAGIC_V1 = 0xFE
IFLAG_SIGNED = 0x01
SIGNATURE_LEN = 13
_MAGIC = bytes([MAGIC_V2])
_HEADER = struct.Struct("<BBBBBBHB")    # after the start marker: length, flags, seq, system, component, id
_SIGN_TS = struct.Struct("<BQ")
_CRC = struct.Struct("<H")
_START = re.compile(b"[\xfd\xfe]")


def crc16_byte(crc: int, b: int) -> int:
    """One byte into CRC-16/MCRF4XX (MAVLink's X.25 checksum); plain arithmetic, so numba compiles
    it too (:mod:`hgam_fly.sim.state_frames`)."""
    tmp = (b ^ crc) & 0xFF
    tmp = (tmp ^ (tmp << 4)) & 0xFF
    return ((crc >> 8) ^ (tmp << 8) ^ (tmp << 3) ^ (tmp >> 4)) & 0xFFFF


def _crc16_python(data: bytes, crc: int = 0xFFFF) -> int:
    """CRC-16/MCRF4XX of ``data``."""
    for b in data:
        crc = crc16_byte(crc, b)
    return crc


try:  # the same checksum in C; bound directly, as every frame in and out takes two calls
    from fastcrc.crc16 import mcrf4xx as crc16
except ImportError:  # pragma: no cover - fastcrc comes with pymavlink
    crc16 = _crc16_python


class FramePacker:
    """Packs MAVLink 2 frames for one pymavlink ``MAVLink`` object (its ids, sequence and signing)."""

    def __init__(self, mav: Any) -> None:
        self.mav = mav
        module = sys.modules[type(mav).__module__]
        self._classes = {cls.msgname: cls for cls in module.mavlink_map.values()}
        self._plans: dict[str, tuple] = {}
        # name -> the bound packer of :meth:`packer`, for each message packed so far
        self.packers: dict[str, Callable[..., bytes]] = {}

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
        flatten: Callable[[tuple], Sequence[Any]]
        if any(alen for _, alen in order):
            def flatten(args: tuple, order: tuple = tuple(order)) -> Sequence[Any]:
                flat: list[Any] = []
                for idx, alen in order:
                    if alen:
                        flat.extend(args[idx])
                    else:
                        flat.append(args[idx])
                return flat
        elif len(order) == 1:
            def flatten(args: tuple) -> Sequence[Any]:
                return (args[0],)
        else:
            flatten = operator.itemgetter(*(idx for idx, _ in order))   # argument order -> wire order
        plan = (cls.unpacker.pack, bytes([cls.crc_extra]), cls.id & 0xFFFF, cls.id >> 16, flatten,
                len(defaults), tuple(defaults))
        self._plans[name] = plan
        return plan

    def pack(self, name: str, *args: Any) -> bytes:
        """The frame of message ``name`` with fields ``args`` in the order of ``MAVLink.<name>_encode``;
        trailing fields left out (MAVLink 2 extensions) are zero."""
        return (self.packers.get(name) or self.packer(name))(*args)

    def packer(self, name: str) -> Callable[..., bytes]:
        """``pack`` for message ``name`` alone: ``packer(name)(*args) == pack(name, *args)``, with
        the message's plan bound once (the hot path of a sender of a few message kinds)."""
        got = self.packers.get(name)
        if got is not None:
            return got
        plan = self._plans.get(name) or self._plan(name)
        pack_payload, crc_extra, id_low, id_high, flatten, n_fields, defaults = plan
        mav = self.mav

        def pack_message(*args: Any) -> bytes:
            if len(args) < n_fields:
                args = args + defaults[len(args):]
            payload = pack_payload(*flatten(args)).rstrip(b"\x00") or b"\x00"   # MAVLink 2: never empty
            signing = mav.signing
            signed = signing.sign_outgoing
            seq = mav.seq
            body = _HEADER.pack(len(payload), IFLAG_SIGNED if signed else 0, 0, seq, mav.srcSystem,
                                mav.srcComponent, id_low, id_high) + payload    # what the CRC covers
            frame = _MAGIC + body + _CRC.pack(crc16(crc_extra, crc16(body)))
            mav.seq = (seq + 1) & 0xFF
            if signed:
                frame += _SIGN_TS.pack(signing.link_id, signing.timestamp)[:7]
                frame += hashlib.sha256(signing.secret_key + frame).digest()[:6]
                signing.timestamp += 1
            return frame

        self.packers[name] = pack_message
        return pack_message


class FrameDecoder:
    """The fast path of ``MAVLink.decode`` for one pymavlink ``MAVLink`` object (see the module docstring)."""

    def __init__(self, mav: Any) -> None:
        self.mav = mav
        module = sys.modules[type(mav).__module__]
        self._map = module.mavlink_map
        self._header = module.MAVLink_header
        self._plans: dict[int, tuple | None] = {}

    def _plan(self, msg_id: int) -> tuple | None:
        cls = self._map.get(msg_id)
        plan = None
        # messages with arrays or strings take pymavlink's own path (their fields need regrouping)
        if cls is not None and sum(cls.lengths) == len(cls.lengths) and "char" not in cls.fieldtypes:
            n = len(cls.orders)
            to_args = operator.itemgetter(*cls.orders) if n > 1 else (lambda t: (t[0],))
            # What the class's __init__ puts in every instance besides the fields (its name, field
            # list, signing flags): taken from one real instance, copied into each decoded message.
            base = {k: v for k, v in vars(cls(*([0] * n))).items() if k not in cls.fieldnames}
            plan = (cls, cls.unpacker.unpack, cls.unpacker.size, bytes([cls.crc_extra]), to_args,
                    tuple(cls.fieldnames), base)
        self._plans[msg_id] = plan
        return plan

    def _checked(self, chunk: bytes) -> tuple[tuple, tuple] | None:
        """(plan, field values in ``cls.fieldnames`` order) of a frame the fast path reads, else None."""
        n = len(chunk)
        if n < 12 or chunk[0] != MAGIC_V2 or chunk[2] != 0 or chunk[1] != n - 12 \
                or self.mav.signing.secret_key is not None:
            return None
        msg_id = chunk[7] | (chunk[8] << 8) | (chunk[9] << 16)
        plan = self._plans.get(msg_id, False)
        if plan is False:
            plan = self._plan(msg_id)
        if plan is None:
            return None
        unpack, size, crc_extra, to_args = plan[1:5]
        if crc16(crc_extra, crc16(chunk[1:n - 2])) != chunk[n - 2] | (chunk[n - 1] << 8):
            return None
        payload = chunk[10:n - 2]
        if len(payload) < size:
            payload += bytes(size - len(payload))      # MAVLink 2 strips trailing zeros
        elif len(payload) > size:
            payload = payload[:size]
        return plan, to_args(unpack(payload))

    def fields(self, chunk: bytes) -> tuple | None:
        """The field values of one frame from :func:`split_frames`, in the order of the message
        class's ``fieldnames``, for the frames :meth:`decode` reads (None for the others): what a
        receiver on the hot path reads without building a message object."""
        checked = self._checked(chunk)
        return None if checked is None else checked[1]

    def decode(self, chunk: bytes) -> Any | None:
        """The message of one frame from :func:`split_frames`, as ``MAVLink.decode`` gives it; None
        where that needs pymavlink's general path (then nothing is counted or changed)."""
        checked = self._checked(chunk)
        if checked is None:
            return None
        (cls, _, _, _, _, names, base), values = checked
        n = len(chunk)
        msg_id = chunk[7] | (chunk[8] << 8) | (chunk[9] << 16)
        crc = chunk[n - 2] | (chunk[n - 1] << 8)
        # the instance cls(*fields) would be, built without its __init__ (a third of the cost)
        msg = cls.__new__(cls)
        attrs = msg.__dict__
        attrs.update(base)
        attrs.update(zip(names, values, strict=True))
        msgbuf = bytearray(chunk)
        attrs["_msgbuf"] = msgbuf
        attrs["_payload"] = msgbuf[6:n - 2]            # what MAVLink.decode stores there, too
        attrs["_crc"] = crc
        attrs["_header"] = self._header(msg_id, 0, chunk[3], chunk[1], chunk[4], chunk[5], chunk[6])
        return msg


def datagram_frames(data: bytes) -> Iterable[tuple[str, bytes]]:
    """:func:`split_frames` of a datagram; the usual one, a single unsigned MAVLink 2 frame, comes
    back as it is, without a generator (the hot path of every lockstep step)."""
    n = len(data)
    if n >= 12 and data[0] == MAGIC_V2 and data[2] == 0 and data[1] == n - 12:
        return (("frame", data),)
    return split_frames(data)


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
