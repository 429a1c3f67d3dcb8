"""MAVLink 2 signing: with a key, a vehicle acts only on frames signed with it (HEARTBEAT excepted)."""

from __future__ import annotations

import hashlib

import pytest

from hgam_fly.errors import LinkConfigError
from hgam_fly.link.framing import FramePacker
from hgam_fly.link.signing import load_signing_key, setup_signing, signing_timestamp_now
from hgam_fly.sim.runner import SimConfig
from tests.sim.fakes import Rig

KEY = bytes(range(32))
ARM = 400


@pytest.fixture
def signed_rig():
    r = Rig(SimConfig(realtime=False, signing_key=KEY), signing_key=KEY)
    yield r
    r.close()


def _packer(rig: Rig, key: bytes | None, timestamp: int | None = None, link_id: int = 7) -> FramePacker:
    mav = rig.link.dialect.MAVLink(None, 250, 190)
    if key is not None:
        setup_signing(mav, key, link_id=link_id, initial_timestamp=timestamp)
    return FramePacker(mav)


def _arm_frame(packer: FramePacker) -> bytes:
    return packer.pack("COMMAND_LONG", 1, 1, ARM, 0, 1, 0, 0, 0, 0, 0, 0)


def _acks(got: list) -> list[int]:
    return [g.result for g in got if g.get_type() == "COMMAND_ACK"]


def test_signed_commands_are_accepted_and_the_vehicle_signs_its_frames(signed_rig):
    r = signed_rig
    assert r.link.latest["HEARTBEAT"]._signed      # the client checked the vehicle's signature with the key
    r.link.send(r.link.mav.command_long_encode(1, 1, ARM, 0, 1, 0, 0, 0, 0, 0, 0))   # signed by the link
    assert _acks(r.exchange()) == [0]
    assert r.fleet.armed[0]
    assert r.ep.counters.rx_unsigned_rejected == 0 and r.ep.counters.rx_bad_signature == 0


def test_unsigned_and_wrongly_signed_commands_and_setpoints_are_refused_and_counted(signed_rig):
    r = signed_rig
    unsigned, wrong = _packer(r, None), _packer(r, b"\x01" * 32)
    for p in (unsigned, wrong):
        r.link.send_bytes(_arm_frame(p))
        r.link.send_bytes(p.pack("SET_POSITION_TARGET_LOCAL_NED", 0, 1, 1, 1, 0x9C7, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0))
        r.link.send_bytes(p.pack("PARAM_SET", 1, 1, b"COM_OF_LOSS_T", 9.0, 9))
    assert _acks(r.exchange()) == []
    assert not r.fleet.armed[0] and r.fleet.params[0]["COM_OF_LOSS_T"] == 1.0
    c = r.ep.counters
    assert (c.rx_unsigned_rejected, c.rx_bad_signature) == (3, 3)
    assert c.setpoints_accepted == 0 and c.setpoints_rejected == 0     # never reached the fleet


def test_an_unsigned_heartbeat_is_accepted(signed_rig):
    r = signed_rig
    before = r.ep.counters.rx_messages
    r.link.send_bytes(_packer(r, None).pack("HEARTBEAT", 6, 8, 0, 0, 4, 3))
    r.exchange()
    assert r.ep.counters.rx_messages == before + 1 and r.ep.counters.rx_unsigned_rejected == 0


def test_a_replayed_signed_frame_is_refused(signed_rig):
    r = signed_rig
    frame = _arm_frame(_packer(r, KEY))
    r.link.send_bytes(frame)
    assert _acks(r.exchange()) == [0]
    r.link.send_bytes(frame)
    assert _acks(r.exchange()) == []
    assert r.ep.counters.rx_bad_signature == 1


def test_a_forged_frame_from_the_future_does_not_lock_the_real_sender_out(signed_rig):
    r = signed_rig
    now = signing_timestamp_now()
    forged = _packer(r, b"\x02" * 32, timestamp=now + 10**12, link_id=7)   # same stream key as the real one
    r.link.send_bytes(_arm_frame(forged))
    r.exchange()
    r.link.send_bytes(_arm_frame(_packer(r, KEY, timestamp=now, link_id=7)))
    assert _acks(r.exchange()) == [0]


def test_signing_key_files(tmp_path):
    raw = tmp_path / "raw.key"
    raw.write_bytes(KEY)
    assert load_signing_key(raw) == KEY
    hexed = tmp_path / "hex.key"
    hexed.write_text(KEY.hex() + "\n")
    assert load_signing_key(hexed) == KEY
    phrase = tmp_path / "phrase.key"
    phrase.write_text("correct horse battery staple\n")
    assert load_signing_key(phrase) == hashlib.sha256(b"correct horse battery staple").digest()
    empty = tmp_path / "empty.key"
    empty.write_text("\n")
    with pytest.raises(LinkConfigError, match="empty"):
        load_signing_key(empty)
    with pytest.raises(LinkConfigError, match="cannot read"):
        load_signing_key(tmp_path / "missing.key")
