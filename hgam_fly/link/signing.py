"""MAVLink 2 signing for the simulated vehicles: key files and pymavlink's signing state.

A vehicle started with a key (``--signing-key FILE``) signs what it sends and accepts only
frames signed with that key, except the message types in ``ALLOW_UNSIGNED`` (HEARTBEAT, so an
unsigned ground station still sees the vehicle). Refused frames are dropped and counted by the
endpoint (``rx_unsigned_rejected``, ``rx_bad_signature``).

Key file formats (:func:`load_signing_key`), tried in this order:

- exactly 32 bytes: the raw secret key;
- 64 hexadecimal digits (spaces and a trailing newline allowed): the key in hex;
- anything else: a passphrase, whose SHA-256 is the key. That is MAVProxy's convention
  (``signing setup <passphrase>``), so the same file serves MAVProxy users.

pymavlink's ``check_signature`` records a stream's timestamp before it compares the signature,
so one forged frame with a far-future timestamp locks the real sender out (its timestamps look
like replays). :func:`setup_signing` installs a check that records the timestamp only after the
signature matched.
"""

from __future__ import annotations

import hashlib
import re
import struct
import sys
import time
import types
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from hgam_fly.errors import LinkConfigError

KEY_BYTES = 32
ALLOW_UNSIGNED = ("HEARTBEAT",)
# MAVLink signing timestamps count 10 us since 2015-01-01 00:00 UTC.
SIGNING_EPOCH_S = 1420070400
_HEX_KEY = re.compile(r"^[0-9a-fA-F]{64}$")


def load_signing_key(path: str | Path) -> bytes:
    """Read a 32-byte MAVLink signing key from ``path`` (raw, hex or passphrase; see the module doc)."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as err:
        raise LinkConfigError(f"{path}: cannot read the signing key file ({err.strerror}).") from None
    if len(raw) == KEY_BYTES:
        return raw
    text = raw.decode("utf-8", errors="replace").strip()
    compact = re.sub(r"\s+", "", text)
    if _HEX_KEY.match(compact):
        return bytes.fromhex(compact)
    if not text:
        raise LinkConfigError(
            f"{path}: the signing key file is empty; write 32 raw bytes, 64 hex digits or a passphrase into it."
        )
    return hashlib.sha256(text.encode("utf-8")).digest()


def signing_timestamp_now() -> int:
    """The current MAVLink signing timestamp (10 us units since 2015-01-01)."""
    return int((max(time.time(), SIGNING_EPOCH_S) - SIGNING_EPOCH_S) * 100_000)


def _check_signature(self: Any, msgbuf: bytearray, src_system: int, src_component: int) -> bool:
    """pymavlink's check, reordered: verify the signature before recording the timestamp."""
    h = hashlib.new("sha256")
    h.update(self.signing.secret_key)
    h.update(msgbuf[:-6])
    if h.digest()[:6] != bytes(msgbuf[-6:]):
        return False
    tlow, thigh = struct.unpack("<IH", bytes(msgbuf[-12:-6]))
    timestamp = tlow + (thigh << 32)
    stream_key = (msgbuf[-13], src_system, src_component)
    last = self.signing.stream_timestamps.get(stream_key)
    if last is not None:
        if timestamp <= last:
            return False  # replayed or reordered
    elif timestamp + 6000 * 1000 < self.signing.timestamp:
        return False  # a new stream more than a minute in the past
    self.signing.stream_timestamps[stream_key] = timestamp
    self.signing.timestamp = max(self.signing.timestamp, timestamp)
    return True


def setup_signing(mav: Any, key: bytes, *, sign_outgoing: bool = True,
                  allow_unsigned: Iterable[str] = ALLOW_UNSIGNED, link_id: int = 0,
                  initial_timestamp: int | None = None) -> None:
    """Turn signing on for a pymavlink ``MAVLink`` object (the same fields as mavutil's ``setup_signing``).

    ``allow_unsigned``: message names accepted without a valid signature.
    """
    if len(key) != KEY_BYTES:
        raise LinkConfigError(f"a MAVLink signing key is {KEY_BYTES} bytes, got {len(key)}.")
    allowed_names = frozenset(allow_unsigned)

    def allow_unsigned_callback(_mav: Any, msg_id: int) -> bool:
        cls = getattr(_mav, "_hgam_msg_classes", {}).get(msg_id)
        return cls is not None and cls.msgname in allowed_names

    mav._hgam_msg_classes = dict(sys.modules[type(mav).__module__].mavlink_map)
    mav.signing.secret_key = bytes(key)
    mav.signing.sign_outgoing = sign_outgoing
    mav.signing.allow_unsigned_callback = allow_unsigned_callback
    mav.signing.link_id = int(link_id) & 0xFF
    mav.signing.timestamp = signing_timestamp_now() if initial_timestamp is None else int(initial_timestamp)
    mav.check_signature = types.MethodType(_check_signature, mav)
