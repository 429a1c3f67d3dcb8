"""VehicleLink reading field values: the same numbers as its decoded messages, on real UDP sockets."""

from __future__ import annotations

import socket
import time

import pytest

from hgam_fly.link.client import VehicleLink
from hgam_fly.link.dialect import load_dialect
from hgam_fly.link.framing import FramePacker
from hgam_fly.link.signing import setup_signing
from tests.sim.fakes import free_base_port

KEY = bytes(range(32))


def _vehicle(system: int, key: bytes | None):
    m = load_dialect()
    mav = m.MAVLink(None, srcSystem=system, srcComponent=1)
    if key is not None:
        setup_signing(mav, key, link_id=1)
    return FramePacker(mav)


def _datagram(key: bytes | None) -> bytes:
    """HEARTBEAT, HGAM_LOCKSTEP step 7, a copy of it with a broken CRC, ATTITUDE, HGAM_LOCKSTEP step 8
    from another system, then HGAM_LOCKSTEP step 9: what a vehicle's burst may hold."""
    p, other = _vehicle(1, key), _vehicle(2, key)
    heartbeat = p.pack("HEARTBEAT", 2, 12, 0, 0, 3, 3)    # packed in order: signed timestamps only grow
    good = p.pack("HGAM_LOCKSTEP", 123_456, 7, 20_000, 0)
    broken = bytearray(p.pack("HGAM_LOCKSTEP", 123_456, 7, 20_000, 0))
    broken[-1 if key is None else -14] ^= 0xFF
    return b"".join([heartbeat, good, bytes(broken),
                     p.pack("ATTITUDE", 5, 0.1, 0.2, 0.3, 0.0, 0.0, 0.0),
                     other.pack("HGAM_LOCKSTEP", 1, 8, 20_000, 0), p.pack("HGAM_LOCKSTEP", 999, 9, 20_000, 0)])


def _receive(link: VehicleLink, data: bytes, read) -> list:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.sendto(data, link.sock.getsockname())
    deadline = time.monotonic() + 2.0
    while time.monotonic() < deadline:
        got = read()
        if got:
            return got
        time.sleep(0.001)
    return []


@pytest.mark.parametrize("key", [None, KEY], ids=["unsigned", "signed"])
def test_pump_fields_gives_the_values_of_the_messages_pump_decodes(key):
    m = load_dialect()
    names = m.MAVLink_hgam_lockstep_message.fieldnames
    lockstep = m.MAVLINK_MSG_ID_HGAM_LOCKSTEP
    base = free_base_port(2)
    with VehicleLink(base, target_system=1, signing_key=key) as a, \
            VehicleLink(base + 1, target_system=1, signing_key=key) as b:
        data = _datagram(key)
        values = _receive(a, data, lambda: a.pump_fields(lockstep))
        msgs = [msg for msg in _receive(b, data, lambda: b.pump(0.0)) if msg.get_type() == "HGAM_LOCKSTEP"]
        # the broken copy and the other system's step are dropped: steps 7 and 9, as pump reads them
        assert [v[names.index("step")] for v in values] == [7, 9]
        assert values == [tuple(getattr(msg, n) for n in names) for msg in msgs]
        assert a.vehicle_addr is not None
        if key is None:        # HEARTBEAT and ATTITUDE skipped by their ids, unread
            assert a.received == 2 and a.skipped == 2
