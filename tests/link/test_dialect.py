"""The hgam dialect (XML -> generated module), the fast framing, and the .tlog files."""

from __future__ import annotations

import math
import os
import random
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from hgam_fly.errors import DialectError
from hgam_fly.link.dialect import DIALECT_XML, dialect_hash, generate, load_dialect, module_path
from hgam_fly.link.framing import FrameDecoder, FramePacker, datagram_frames, split_frames
from hgam_fly.link.signing import setup_signing
from hgam_fly.link.tlog import read_tlog
from hgam_fly.sim.runner import SimConfig, Simulator
from tests.sim.fakes import FakeFleet, free_base_port


def test_generated_module_matches_the_xml():
    from pymavlink.generator import mavparse

    xml = mavparse.MAVXML(str(DIALECT_XML), "2.0")
    m = load_dialect()
    assert {msg.name for msg in xml.message} == {"HGAM_MISSION_STATUS", "HGAM_POIS_IN_VIEW", "HGAM_TEAM_STATE",
                                                 "HGAM_LOCKSTEP", "HGAM_TEAM_STEP"}
    for msg in xml.message:
        cls = m.mavlink_map[msg.id]
        assert cls.msgname == msg.name
        assert cls.fieldnames == msg.fieldnames
        assert cls.crc_extra == msg.crc_extra
        assert cls.unpacker.size == msg.wire_length
    for enum in xml.enum:
        for entry in enum.entry:
            if not entry.name.endswith("_ENUM_END"):
                assert getattr(m, entry.name) == entry.value
    assert m.MAVLINK_MSG_ID_HEARTBEAT == 0 and m.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED == 84  # common.xml


def test_dialect_ids_are_free_in_every_dialect_pymavlink_ships():
    import pymavlink

    ours = {int(i) for i in re.findall(r'<message id="(\d+)"', DIALECT_XML.read_text())}
    shipped = Path(pymavlink.__file__).parent / "dialects" / "v20"
    for xml in shipped.glob("*.xml"):
        theirs = {int(i) for i in re.findall(r'<message id="(\d+)"', xml.read_text(errors="replace"))}
        assert not ours & theirs, f"{xml.name} uses {sorted(ours & theirs)}"


def test_generation_is_reproducible_and_keyed_on_the_xml(tmp_path):
    fresh = generate(tmp_path / "hgam.py")
    assert fresh.read_bytes() == module_path().read_bytes()
    edited = tmp_path / "hgam.xml"
    edited.write_text(DIALECT_XML.read_text().replace("Step index, from 0.", "Step index, from zero."))
    assert dialect_hash(edited) != dialect_hash()
    broken = tmp_path / "broken" / "hgam.xml"
    broken.parent.mkdir()
    broken.write_text(DIALECT_XML.read_text().replace('name="step"', 'name="step" type="bogus_t"', 1))
    with pytest.raises(DialectError, match="mavgen could not generate"):
        generate(tmp_path / "broken.py", broken)


def test_the_dialect_is_ready_once_generated_and_compiled(tmp_path):
    probe = ("from hgam_fly.link.dialect import dialect_ready, load_dialect; "
             "print(dialect_ready()); load_dialect(); print(dialect_ready())")
    env = {**os.environ, "HGAM_FLY_CACHE": str(tmp_path)}
    out = subprocess.run([sys.executable, "-c", probe], env=env, capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "True"]
    assert len(list((tmp_path / "mavlink").glob("hgam_*.code"))) == 1     # the compiled code beside it


@pytest.mark.parametrize("signed", [False, True])
def test_frame_packer_writes_the_bytes_pymavlink_writes(signed):
    m = load_dialect()
    rng = random.Random(signed)
    ref, fast = m.MAVLink(None, 3, 1), m.MAVLink(None, 3, 1)
    if signed:
        setup_signing(ref, b"k" * 32, initial_timestamp=1000)
        setup_signing(fast, b"k" * 32, initial_timestamp=1000)
    packer = FramePacker(fast)
    for cls in m.mavlink_map.values():
        args = _random_args(cls, rng)
        expected = getattr(ref, f"{cls.msgname.lower()}_encode")(*args).pack(ref)
        ref.seq = (ref.seq + 1) & 0xFF
        assert packer.pack(cls.msgname, *args) == expected, cls.msgname


def _random_args(cls, rng: random.Random) -> list:
    """Arguments for ``MAVLink.<name>_encode`` of message class ``cls``: zeros, extremes and random values."""
    args = []
    for name, ftype in zip(cls.fieldnames, cls.fieldtypes, strict=True):
        alen = cls.array_lengths[cls.ordered_fieldnames.index(name)]
        if ftype == "char":
            args.append(bytes(rng.choice(b"AB\0") for _ in range(max(alen, 1))))
            continue

        def one(ftype=ftype):
            if ftype in ("float", "double"):
                return rng.choice([0.0, 1.5, -2.25, math.inf, -0.0, 3.0e38])
            bits = int(re.sub(r"\D", "", ftype))
            lo, hi = (0, 2**bits - 1) if ftype.startswith("u") else (-(2 ** (bits - 1)), 2 ** (bits - 1) - 1)
            return rng.choice([0, lo, hi, rng.randint(lo, hi)])
        args.append([one() for _ in range(alen)] if alen else one())
    return args


def _same_message(a, b) -> bool:
    va, vb = vars(a), vars(b)
    return (va.keys() == vb.keys() and vars(va["_header"]) == vars(vb["_header"])
            and all(repr(va[k]) == repr(vb[k]) for k in va if k != "_header"))   # repr: -0.0, inf, nan


def test_frame_decoder_gives_the_messages_pymavlink_decode_gives():
    m = load_dialect()
    rng = random.Random(3)
    sender = m.MAVLink(None, 7, 190)
    receiver = m.MAVLink(None, 1, 1)
    decoder, packer = FrameDecoder(receiver), FramePacker(sender)
    fast = 0
    for cls in m.mavlink_map.values():
        for _ in range(20):
            frame = packer.pack(cls.msgname, *_random_args(cls, rng))
            mine = decoder.decode(frame)
            theirs = receiver.decode(bytearray(frame))
            if mine is None:   # only messages with arrays or strings take pymavlink's path
                assert any(n > 1 for n in cls.lengths) or "char" in cls.fieldtypes, cls.msgname
                continue
            fast += 1
            assert _same_message(mine, theirs), cls.msgname
            assert decoder.fields(frame) == tuple(getattr(theirs, n) for n in cls.fieldnames), cls.msgname
            assert mine.get_msgbuf() == frame and mine.get_srcSystem() == 7 and mine.get_type() == cls.msgname
    assert fast > 1000     # most messages, among them every one the lockstep loop reads


def test_frame_decoder_leaves_damaged_signed_and_unknown_frames_to_pymavlink():
    m = load_dialect()
    packer = FramePacker(m.MAVLink(None, 7, 190))
    frame = packer.pack("SET_POSITION_TARGET_LOCAL_NED", 0, 1, 1, 1, 0x9C7, 0.0, 0.0, 0.0, 1.0, 2.0, 0.0, 0.0, 0.0,
                        0.0, 0.0, 0.0)
    decoder = FrameDecoder(m.MAVLink(None, 1, 1))
    assert decoder.decode(frame) is not None
    bad_crc = frame[:-1] + bytes([frame[-1] ^ 0xFF])
    unknown = bytearray(frame)
    unknown[7:10] = (0xABCDEF).to_bytes(3, "little")
    for refused in (bad_crc, frame[:-3], frame + b"\0", bytes(unknown), b"\xfe" + frame[1:]):
        assert decoder.decode(refused) is None
        assert decoder.fields(refused) is None
    signer = m.MAVLink(None, 7, 190)
    setup_signing(signer, b"k" * 32, initial_timestamp=1000)
    assert decoder.decode(FramePacker(signer).pack("PING", 1, 2, 0, 0)) is None      # signed
    keyed = m.MAVLink(None, 1, 1)
    setup_signing(keyed, b"k" * 32)
    assert FrameDecoder(keyed).decode(frame) is None      # signing on: pymavlink checks who may send unsigned


def test_split_frames_cuts_by_length_and_reports_junk_and_truncation():
    m = load_dialect()
    packer = FramePacker(m.MAVLink(None, 1, 1))
    a, b = packer.pack("PING", 1, 2, 0, 0), packer.pack("HEARTBEAT", 2, 12, 1, 0, 3, 3)
    data = b"xy" + a + b + b[:5]
    assert list(split_frames(data)) == [("junk", b"xy"), ("frame", a), ("frame", b), ("truncated", b[:5])]


def test_datagram_frames_is_split_frames_for_every_kind_of_datagram():
    m = load_dialect()
    packer = FramePacker(m.MAVLink(None, 1, 1))
    a, b = packer.pack("PING", 1, 2, 0, 0), packer.pack("HEARTBEAT", 2, 12, 1, 0, 3, 3)
    signed = bytearray(a)
    signed[2] = 0x01                                  # flagged signed: no shortcut, whatever its length
    for data in (a, a + b, b"xy" + a, a[:-1], a + b"\x00", bytes(signed), b"", a[:11]):
        assert list(datagram_frames(data)) == list(split_frames(data)), data
    assert datagram_frames(a) == (("frame", a),)     # the one-frame datagram: no generator


def test_every_run_writes_a_tlog_per_vehicle_that_mavlogdump_reads(tmp_path):
    base = free_base_port(3)
    cfg = SimConfig(realtime=False, base_port=base, bind_base_port=base + 2000, tlog_dir=tmp_path)
    with Simulator(FakeFleet(3), cfg) as sim:
        sim.start()
        for _ in range(50):
            sim.tick()
        sim.close()
    paths = sorted(tmp_path.glob("vehicle-*.tlog"))
    assert [p.name for p in paths] == ["vehicle-1.tlog", "vehicle-2.tlog", "vehicle-3.tlog"]
    positions = [msg for _, msg in read_tlog(paths[1]) if msg.get_type() == "LOCAL_POSITION_NED"]
    assert len(positions) in (30, 31) and {p.get_srcSystem() for p in positions} == {2}
    assert positions[0].y == 2.0            # the fake's second vehicle starts 2 m east
    tool = shutil.which("mavlogdump.py")
    if tool is None:
        pytest.skip("pymavlink's mavlogdump.py is not on PATH")
    out = subprocess.run([sys.executable, tool, "--types", "LOCAL_POSITION_NED", str(paths[1])],
                         capture_output=True, text=True, timeout=60, check=True).stdout
    lines = [ln for ln in out.splitlines() if "LOCAL_POSITION_NED" in ln]
    assert len(lines) == len(positions)
    assert "y : 2.0" in lines[0]
