"""The team link: real UDP sockets on loopback, real MAVLink 2 framing and signing."""

from __future__ import annotations

import select
import time

import pytest

from hgam_fly.errors import LinkConfigError
from hgam_fly.link.team import TeamLink, pack_members, parse_team_link, unpack_members
from tests.sim.fakes import free_base_port

KEY = bytes(range(32))
OTHER_KEY = bytes(range(1, 33))


def _state(link: TeamLink, t_s: float = 1.0, x: float = 2.0) -> None:
    link.send("HGAM_TEAM_STATE", int(t_s * 1e6), x, 3.0, 1.0, 0.1, 0.2, 0.5, 50.0, 0.0, link.sysid, 0, 1)


def _collect(link: TeamLink, n: int, now_s: float = float("inf"), timeout_s: float = 2.0) -> list:
    got, deadline = [], time.monotonic() + timeout_s
    while len(got) < n and time.monotonic() < deadline:
        select.select([link.sock], [], [], 0.05)
        got += link.receive(now_s)
    return got


def test_addresses_of_each_form():
    plan = parse_team_link("udp://127.0.0.1:15640", 3)
    assert plan.addresses == (("127.0.0.1", 15640), ("127.0.0.1", 15641), ("127.0.0.1", 15642))
    plan = parse_team_link("udp://10.0.0.1:15000,10.0.0.2:15000", 2)
    assert plan.addresses == (("10.0.0.1", 15000), ("10.0.0.2", 15000)) and not plan.multicast
    plan = parse_team_link("udpm://239.255.76.67:15640", 3)
    assert plan.multicast and set(plan.addresses) == {("239.255.76.67", 15640)}


@pytest.mark.parametrize("url, needle", [
    ("tcp://127.0.0.1:1", "udp://HOST:PORT"), ("udp://127.0.0.1:abc", "HOST:PORT"),
    ("udp://10.0.0.1:1,10.0.0.2:1", "lists 2 addresses for a team of 3"), ("udpm://10.0.0.1:15640", "multicast"),
    ("udp://127.0.0.1:65534", "do not fit"),
])
def test_bad_addresses_are_refused_with_the_reason(url, needle):
    with pytest.raises(LinkConfigError, match=needle):
        parse_team_link(url, 3)


def test_members_bitmask_round_trips():
    assert pack_members([0, 2]) == 0b101 and unpack_members(0b101, 3) == [0, 2]


def test_states_reach_every_other_member_and_not_the_sender():
    plan = parse_team_link(f"udp://127.0.0.1:{free_base_port(3)}", 3)
    links = [TeamLink(plan, i) for i in range(3)]
    try:
        _state(links[0])
        for other in links[1:]:
            (msg,) = _collect(other, 1)
            assert msg.get_type() == "HGAM_TEAM_STATE" and msg.mate_system == 1 and msg.get_srcSystem() == 1
            assert msg.x == pytest.approx(2.0)
        assert links[0].receive() == [] and links[0].counters.sent == 1
    finally:
        for link in links:
            link.close()


def test_with_signing_unsigned_and_forged_reports_are_refused_and_counted():
    plan = parse_team_link(f"udp://127.0.0.1:{free_base_port(3)}", 3)
    receiver = TeamLink(plan, 0, signing_key=KEY)
    mate = TeamLink(plan, 1, signing_key=KEY)
    try:
        with TeamLink(plan, 2) as unsigned:
            _state(unsigned, x=8.0)              # no signature
        with TeamLink(plan, 2, signing_key=OTHER_KEY) as forger:
            _state(forger, x=9.0)                # signed, with another key
        _state(mate, x=4.0)                      # the real thing
        got = _collect(receiver, 1)
        time.sleep(0.1)
        got += receiver.receive()
        assert [m.x for m in got] == [pytest.approx(4.0)]
        c = receiver.counters
        assert c.refused_unsigned == 1 and c.refused_signature == 1 and c.delivered == 1
    finally:
        receiver.close()
        mate.close()


def test_emulated_latency_holds_reports_until_the_receivers_vehicle_clock_passes_it():
    plan = parse_team_link(f"udp://127.0.0.1:{free_base_port(2)}", 2)
    a, b = TeamLink(plan, 0, latency_s=0.3), TeamLink(plan, 1)
    try:
        _state(b, t_s=10.0)
        assert _collect(a, 1, now_s=10.2, timeout_s=0.3) == [] and a.held_until_later(10.2)
        (msg,) = a.receive(now_s=10.3)
        assert msg.time_usec == 10_000_000 and not a.held_until_later(10.3)
    finally:
        a.close()
        b.close()


def test_emulated_loss_drops_its_share():
    plan = parse_team_link(f"udp://127.0.0.1:{free_base_port(2)}", 2)
    a, b = TeamLink(plan, 0, loss=0.3, seed=4), TeamLink(plan, 1)
    try:
        for k in range(400):
            _state(b, t_s=k)
        _collect(a, 400, timeout_s=1.0)
        c = a.counters
        assert c.received == 400 and c.lost + c.delivered == 400
        assert c.lost / 400 == pytest.approx(0.3, abs=0.07)
    finally:
        a.close()
        b.close()


def test_a_second_agent_of_the_same_index_is_told_why_it_cannot_bind():
    plan = parse_team_link(f"udp://127.0.0.1:{free_base_port(2)}", 2)
    first = TeamLink(plan, 0)
    try:
        with pytest.raises(LinkConfigError, match="another agent of this index"):
            TeamLink(plan, 0)
    finally:
        first.close()


def test_a_multicast_team_link_reaches_the_others_and_not_the_sender():
    plan = parse_team_link(f"udpm://239.255.76.67:{free_base_port(1)}", 2)
    try:
        a, b = TeamLink(plan, 0), TeamLink(plan, 1)
    except (OSError, LinkConfigError) as err:          # a host without a multicast route
        pytest.skip(f"no IPv4 multicast here: {err}")
    try:
        _state(a)
        (msg,) = _collect(b, 1)
        assert msg.mate_system == 1
        time.sleep(0.05)
        assert a.receive() == [] and a.counters.foreign == 1       # its own copy, looped back, is not delivered
    finally:
        a.close()
        b.close()
