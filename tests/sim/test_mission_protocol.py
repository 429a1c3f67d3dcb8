"""The vehicle's mission protocol, message by message: real pymavlink frames (packed and decoded),
a real fleet, a clock the test moves. What PX4 answers, for every way an upload or a download can go."""

from __future__ import annotations

import math

import pytest

from hgam_fly.link.dialect import load_dialect
from hgam_fly.sim.mission_protocol import (
    MAV_MISSION_ACCEPTED,
    MAV_MISSION_ERROR,
    MAV_MISSION_INVALID_PARAM1,
    MAV_MISSION_INVALID_PARAM5_X,
    MAV_MISSION_NO_SPACE,
    MAV_MISSION_UNSUPPORTED,
    MAV_MISSION_UNSUPPORTED_FRAME,
    MissionProtocol,
)

HOME_LAT, HOME_LON = 47.397742, 8.545594
EARTH_M = 6_378_137.0
NAN = math.nan
REL_INT, MISSION_FRAME = 6, 2


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


class Station:
    """A ground station's frames, packed and decoded by pymavlink as they would cross the link."""

    def __init__(self, sysid: int = 255) -> None:
        self.m = load_dialect()
        self.mav = self.m.MAVLink(None, srcSystem=sysid, srcComponent=190)
        self.rx = self.m.MAVLink(None, srcSystem=1, srcComponent=1)

    def __getattr__(self, name: str):
        encode = getattr(self.mav, f"{name}_encode")

        def build(*args):
            return self.rx.decode(bytearray(encode(*args).pack(self.mav)))
        return build

    def item(self, seq: int, command: int = 16, frame: int = REL_INT, p1: float = 0.0, x: int | float = 0,
             y: int | float = 0, z: float = 10.0, as_int: bool = True, current: int = 0):
        if as_int:
            return self.mission_item_int(1, 1, seq, frame, command, current, 1, p1, 0.0, 0.0, NAN, int(x), int(y), z, 0)
        return self.mission_item(1, 1, seq, frame, command, current, 1, p1, 0.0, 0.0, NAN, float(x), float(y), z, 0)


def _ne_to_int(north_m: float, east_m: float) -> tuple[int, int]:
    lat = HOME_LAT + math.degrees(north_m / EARTH_M)
    lon = HOME_LON + math.degrees(east_m / (EARTH_M * math.cos(math.radians(HOME_LAT))))
    return round(lat * 1e7), round(lon * 1e7)


def _to_ne(lat: float, lon: float) -> tuple[float, float]:
    return (math.radians(lat - HOME_LAT) * EARTH_M,
            math.radians(lon - HOME_LON) * EARTH_M * math.cos(math.radians(HOME_LAT)))


@pytest.fixture
def setup():
    from hgam_fly.sim.fleet import Fleet

    fleet = Fleet(1)
    sent: list[tuple] = []
    said: list[str] = []
    clock = Clock()
    proto = MissionProtocol(fleet, 0, send=lambda name, *f, to=None: sent.append((name, *f)), to_ne=_to_ne,
                            say=lambda sev, text: said.append(text), clock=clock)
    return fleet, proto, sent, said, clock, Station()


def _upload(proto, st, items):
    proto.handle(st.mission_count(1, 1, len(items), 0), ("gcs", 1))
    for it in items:
        proto.handle(it, ("gcs", 1))


def test_an_upload_asks_for_every_item_in_turn_and_the_fleet_gets_the_mission_in_ned(setup):
    fleet, proto, sent, _said, _clock, st = setup
    x1, y1 = _ne_to_int(30.0, 0.0)
    x2, y2 = _ne_to_int(30.0, 20.0)
    proto.handle(st.mission_count(1, 1, 3, 0), ("gcs", 1))
    assert sent[-1] == ("MISSION_REQUEST_INT", 255, 190, 0, 0)
    proto.handle(st.item(0, command=22, z=10.0), ("gcs", 1))
    assert sent[-1] == ("MISSION_REQUEST_INT", 255, 190, 1, 0)
    proto.handle(st.item(1, x=x1, y=y1, p1=2.0), ("gcs", 1))
    proto.handle(st.item(2, x=x2, y=y2, z=15.0), ("gcs", 1))
    assert sent[-1] == ("MISSION_ACK", 255, 190, MAV_MISSION_ACCEPTED, 0)
    items = fleet.navigator.items[0]
    assert [it.kind for it in items] == ["takeoff", "waypoint", "waypoint"]
    assert math.isnan(items[0].north_m)                      # a take-off at 0, 0: where the vehicle is
    assert items[1].north_m == pytest.approx(30.0, abs=0.01) and items[1].east_m == pytest.approx(0.0, abs=0.01)
    assert items[1].hold_s == 2.0 and items[2].alt_m == 15.0 and not items[2].alt_amsl
    assert items[2].east_m == pytest.approx(20.0, abs=0.01)
    assert proto.counters.uploads == 1 and fleet.mission_progress(0) == (0, 3, 2)   # not started


def test_a_request_is_sent_again_after_250_ms_and_a_silent_upload_is_abandoned_after_5_s(setup):
    fleet, proto, sent, said, clock, st = setup
    _upload(proto, st, [st.item(0, command=22)])              # an earlier mission of one item
    proto.handle(st.mission_count(1, 1, 2, 0), ("gcs", 1))
    n = len(sent)
    clock.t += 0.2
    proto.poll()
    assert len(sent) == n                                     # not yet
    clock.t += 0.1
    proto.poll()
    assert sent[-1] == ("MISSION_REQUEST_INT", 255, 190, 0, 0) and proto.counters.requests_resent == 1
    proto.handle(st.item(0, command=22), ("gcs", 1))
    clock.t += 5.1
    proto.poll()
    assert not proto.uploading and proto.counters.uploads_timed_out == 1
    assert sent[-1][0] == "MISSION_REQUEST_INT"               # PX4 sends no ACK on a timeout
    assert "timeout" in said[-1]
    assert len(fleet.navigator.items[0]) == 1                 # the old mission stays


@pytest.mark.parametrize("build, result", [
    (lambda st: st.item(0, command=183), MAV_MISSION_UNSUPPORTED),                    # DO_SET_SERVO
    (lambda st: st.item(0, command=16, frame=MISSION_FRAME), MAV_MISSION_UNSUPPORTED),  # a waypoint needs a place
    (lambda st: st.item(0, command=20, frame=REL_INT), MAV_MISSION_UNSUPPORTED),      # RTL is a mission-frame item
    (lambda st: st.item(0, frame=1), MAV_MISSION_UNSUPPORTED_FRAME),                  # local NED
    (lambda st: st.item(0, frame=REL_INT, as_int=False, x=HOME_LAT, y=HOME_LON), MAV_MISSION_UNSUPPORTED_FRAME),
    (lambda st: st.item(0, frame=3, as_int=False, x=NAN, y=HOME_LON), MAV_MISSION_INVALID_PARAM5_X),
    (lambda st: st.item(0, p1=-1.0, x=474000000, y=85000000), MAV_MISSION_INVALID_PARAM1),   # negative hold
])
def test_an_item_that_cannot_be_flown_ends_the_upload_with_px4s_code_and_the_old_mission_stays(setup, build, result):
    fleet, proto, sent, said, _clock, st = setup
    _upload(proto, st, [st.item(0, command=22)])
    proto.handle(st.mission_count(1, 1, 2, 0), ("gcs", 1))
    proto.handle(build(st), ("gcs", 1))
    assert sent[-1] == ("MISSION_ACK", 255, 190, result, 0)
    assert not proto.uploading and proto.counters.uploads_refused == 1
    assert len(fleet.navigator.items[0]) == 1 and "refused" in said[-1]


def test_out_of_order_items_are_ignored_and_counts_are_answered_as_px4_does(setup):
    _fleet, proto, sent, _said, _clock, st = setup
    proto.handle(st.mission_count(1, 1, 501, 0), ("gcs", 1))
    assert sent[-1] == ("MISSION_ACK", 255, 190, MAV_MISSION_NO_SPACE, 0)
    proto.handle(st.mission_count(1, 1, 3, 0), ("gcs", 1))
    proto.handle(st.mission_count(1, 1, 3, 0), ("gcs", 1))           # again before item 0: asked again
    assert sent[-2:] == [("MISSION_REQUEST_INT", 255, 190, 0, 0)] * 2
    proto.handle(st.item(1), ("gcs", 1))                             # one ahead
    proto.handle(st.item(0, command=22), ("gcs", 1))
    proto.handle(st.item(0, command=22), ("gcs", 1))                 # a duplicate
    assert proto.counters.items_ignored == 2
    other = Station(sysid=250)
    proto.handle(other.mission_count(1, 1, 1, 0), ("other", 2))      # another station while busy
    assert sent[-1] == ("MISSION_ACK", 250, 190, MAV_MISSION_ERROR, 0) and proto.uploading
    proto.handle(st.mission_count(1, 1, 3, 0), ("gcs", 1))           # the same station past item 0
    assert sent[-1] == ("MISSION_ACK", 255, 190, MAV_MISSION_ERROR, 0) and proto.uploading
    proto.handle(st.item(1, x=474000000, y=85000000), ("gcs", 1))
    proto.handle(st.item(2, x=474000000, y=85000000), ("gcs", 1))
    assert sent[-1] == ("MISSION_ACK", 255, 190, MAV_MISSION_ACCEPTED, 0)
    proto.handle(st.item(2, x=474000000, y=85000000), ("gcs", 1))   # the ACK was lost: answered again
    assert sent[-1] == ("MISSION_ACK", 255, 190, MAV_MISSION_ACCEPTED, 0)
    assert proto.counters.uploads == 1


def test_a_download_returns_the_items_as_uploaded_in_order_only(setup):
    _fleet, proto, sent, _said, _clock, st = setup
    x1, y1 = _ne_to_int(10.0, 5.0)
    _upload(proto, st, [st.item(0, command=22, z=7.0), st.item(1, x=x1, y=y1, p1=3.0)])
    proto.handle(st.mission_request_list(1, 1, 0), ("gcs", 1))
    assert sent[-1] == ("MISSION_COUNT", 255, 190, 2, 0)
    proto.handle(st.mission_request_int(1, 1, 0, 0), ("gcs", 1))
    assert sent[-1][:6] == ("MISSION_ITEM_INT", 255, 190, 0, REL_INT, 22) and sent[-1][-2] == 7.0
    proto.handle(st.mission_request_int(1, 1, 1, 0), ("gcs", 1))
    assert sent[-1][3] == 1 and sent[-1][-4:-2] == (x1, y1) and sent[-1][8] == 3.0
    proto.handle(st.mission_ack(1, 1, 0, 0), ("gcs", 1))
    assert not proto.busy
    proto.handle(st.mission_request_list(1, 1, 0), ("gcs", 1))
    proto.handle(st.mission_request_int(1, 1, 1, 0), ("gcs", 1))   # skips item 0
    assert sent[-1] == ("MISSION_ACK", 255, 190, MAV_MISSION_ERROR, 0) and not proto.busy


def test_fence_and_rally_plans_are_refused_and_clear_all_clears(setup):
    fleet, proto, sent, _said, _clock, st = setup
    proto.handle(st.mission_count(1, 1, 4, 1), ("gcs", 1))          # a fence
    assert sent[-1] == ("MISSION_ACK", 255, 190, MAV_MISSION_UNSUPPORTED, 1)
    _upload(proto, st, [st.item(0, command=22)])
    proto.handle(st.mission_clear_all(1, 1, 0), ("gcs", 1))
    assert sent[-1] == ("MISSION_ACK", 255, 190, MAV_MISSION_ACCEPTED, 0)
    assert fleet.navigator.items[0] == [] and proto.items == [] and fleet.mission_progress(0)[1] == 0


def test_a_dead_transfer_gives_way_to_a_new_upload_after_a_second_of_silence(setup):
    fleet, proto, sent, _, clock, st = setup
    other = Station(sysid=250)
    proto.handle(other.mission_count(1, 1, 3, 0), ("other", 2))      # an upload that then goes silent
    clock.t += 0.5
    proto.handle(st.mission_count(1, 1, 1, 0), ("gcs", 1))
    assert sent[-1] == ("MISSION_ACK", 255, 190, MAV_MISSION_ERROR, 0)   # still alive: refused
    clock.t += 0.6                                                     # 1.1 s of silence
    proto.handle(st.mission_count(1, 1, 1, 0), ("gcs", 1))
    assert sent[-1] == ("MISSION_REQUEST_INT", 255, 190, 0, 0) and proto.counters.stale_dropped == 1
    proto.handle(st.item(0, command=22), ("gcs", 1))
    assert sent[-1] == ("MISSION_ACK", 255, 190, MAV_MISSION_ACCEPTED, 0) and len(fleet.navigator.items[0]) == 1
