"""The team link: MAVLink 2 over UDP between the companion computers of one team, no simulator between.

    plan = parse_team_link("udp://127.0.0.1:15640", team_size=3)   # member i at port 15640 + i
    link = TeamLink(plan, index=0, signing_key=key)                 # bind own address, peers = the rest
    link.send("HGAM_TEAM_STATE", ...)                                # to every other member
    for msg in link.receive(now_s):                                  # what has arrived (and is due)
        ...

Addresses (``--team-link URL``):

- ``udp://HOST:PORT``: member ``i`` at ``HOST:PORT+i``, every member on one host (loopback, or one
  machine's agents);
- ``udp://H0:P0,H1:P1,...``: member ``i`` at the ``i``-th address, one per companion computer;
- ``udpm://GROUP:PORT``: one IPv4 multicast group; every member binds the group's port and sends
  to the group (members tell themselves apart by system id, ``i + 1``).

Each member sends as system ``index + 1``, component ``MAV_COMP_ID_ONBOARD_COMPUTER`` (191). With a
signing key every frame is signed, and a frame unsigned or signed with another key is refused and
counted (``refused_unsigned``, ``refused_signature``); so are malformed frames (``malformed``), and
frames from a system outside the team (``foreign``). Nothing received is ever raised.

For tests and benchmarks the receiving side can degrade the link: ``loss`` drops that fraction of
messages (seeded), ``latency_s`` holds each message until the receiver's vehicle clock has passed
the message's own ``time_usec`` plus the latency, so that lockstep runs see the latency in vehicle
time, as a real link's latency would be seen by vehicles flying in real time.
"""

from __future__ import annotations

import heapq
import random
import socket
from dataclasses import dataclass, field
from typing import Any
from urllib.parse import urlsplit

from hgam_fly.errors import LinkConfigError
from hgam_fly.link.dialect import load_dialect
from hgam_fly.link.framing import IFLAG_SIGNED, FrameDecoder, FramePacker, datagram_frames
from hgam_fly.link.signing import setup_signing

COMPONENT_ONBOARD_COMPUTER = 191
DEFAULT_TEAM_LINK = "udp://127.0.0.1:15640"
MAX_MEMBERS = 64   # one host: member i at 15640 + i, clear of 14540+ and 14550


@dataclass(frozen=True)
class TeamLinkPlan:
    """Where each member of a team listens: ``addresses[i]`` (host, port); ``multicast``: one group."""

    addresses: tuple[tuple[str, int], ...]
    multicast: bool = False

    @property
    def size(self) -> int:
        return len(self.addresses)


def _host_port(text: str, url: str) -> tuple[str, int]:
    host, _, port = text.rpartition(":")
    try:
        number = int(port)
    except ValueError:
        number = -1
    if not host or not 1 <= number <= 65535:
        raise LinkConfigError(f"--team-link {url!r}: {text!r} is not HOST:PORT with a port in 1..65535, "
                              "e.g. udp://127.0.0.1:15640.")
    return host, number


def parse_team_link(url: str, team_size: int) -> TeamLinkPlan:
    """The plan of a ``--team-link`` URL for a team of ``team_size`` (see the module docstring)."""
    if not 1 <= team_size <= MAX_MEMBERS:
        raise LinkConfigError(f"the team link carries teams of 1 to {MAX_MEMBERS} members (its START record "
                              f"lists them in 64 bits), not {team_size}.")
    parts = urlsplit(url)
    if parts.scheme not in ("udp", "udpm") or not parts.netloc:
        raise LinkConfigError(f"--team-link {url!r}: give udp://HOST:PORT (member i at PORT+i), "
                              "udp://H0:P0,H1:P1,... (one address per member) or udpm://GROUP:PORT (multicast).")
    entries = [_host_port(e.strip(), url) for e in parts.netloc.split(",") if e.strip()]
    if parts.scheme == "udpm":
        if len(entries) != 1:
            raise LinkConfigError(f"--team-link {url!r}: a multicast link is one GROUP:PORT.")
        host, port = entries[0]
        first = int(host.split(".")[0]) if host.split(".")[0].isdigit() else -1
        if not 224 <= first <= 239:
            raise LinkConfigError(f"--team-link {url!r}: {host} is not an IPv4 multicast group (224.0.0.0 to "
                                  "239.255.255.255; 239.255.x.y is for local use).")
        return TeamLinkPlan(tuple((host, port) for _ in range(team_size)), multicast=True)
    if len(entries) == 1:
        host, base = entries[0]
        if base + team_size - 1 > 65535:
            raise LinkConfigError(f"--team-link {url!r}: ports {base}..{base + team_size - 1} do not fit below 65536.")
        return TeamLinkPlan(tuple((host, base + i) for i in range(team_size)))
    if len(entries) != team_size:
        raise LinkConfigError(f"--team-link {url!r} lists {len(entries)} addresses for a team of {team_size}: "
                              "give one per member, in index order, or one HOST:PORT for all on one host.")
    return TeamLinkPlan(tuple(entries))


@dataclass
class TeamLinkCounters:
    sent: int = 0
    received: int = 0            # messages decoded from team members
    delivered: int = 0           # handed to the caller (after the emulated loss and latency)
    lost: int = 0                # dropped by the emulated loss
    refused_unsigned: int = 0
    refused_signature: int = 0
    malformed: int = 0
    foreign: int = 0             # from a system outside the team, or this member's own echo
    send_errors: int = 0
    by_type: dict[str, int] = field(default_factory=dict)


class TeamLink:
    """One member's end of the team link (see the module docstring)."""

    def __init__(self, plan: TeamLinkPlan, index: int, *, signing_key: bytes | None = None, loss: float = 0.0,
                 latency_s: float = 0.0, seed: int = 0, bind_host: str | None = None):
        if not 0 <= index < plan.size:
            raise LinkConfigError(f"member index {index} is outside the team link's {plan.size} members.")
        if not 0.0 <= loss <= 1.0 or not latency_s >= 0.0:
            raise LinkConfigError(f"team link loss must be in [0, 1] and latency >= 0 s, got {loss}, {latency_s}.")
        self.plan, self.index = plan, index
        self.sysid = index + 1
        self._m = load_dialect()
        self.mav = self._m.MAVLink(None, srcSystem=self.sysid, srcComponent=COMPONENT_ONBOARD_COMPUTER)
        self.mav.robust_parsing = True
        self.signed = signing_key is not None
        if signing_key is not None:
            setup_signing(self.mav, signing_key, allow_unsigned=(), link_id=self.index & 0xFF)
        self._packer = FramePacker(self.mav)
        self._decoder = FrameDecoder(self.mav)
        self.loss, self.latency_s = float(loss), float(latency_s)
        self._rng = random.Random(seed * 7919 + index)
        self._held: list[tuple[float, int, Any]] = []     # (due vehicle time, order, message)
        self._order = 0
        self.counters = TeamLinkCounters()
        own_host, own_port = plan.addresses[index]
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        if plan.multicast:
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            self.sock.bind(("", own_port))
            group = socket.inet_aton(own_host)
            self.sock.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP, group + socket.inet_aton("0.0.0.0"))
            self.sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, 1)
            self.sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_LOOP, 1)
            self.peers = [(own_host, own_port)]
        else:
            try:
                self.sock.bind((bind_host or own_host, own_port))
            except OSError as err:
                self.sock.close()
                raise LinkConfigError(f"the team link cannot bind {own_host}:{own_port} for member {index} "
                                      f"({err.strerror}); is another agent of this index running?") from None
            self.peers = [a for i, a in enumerate(plan.addresses) if i != index]
        self.sock.setblocking(False)

    def send(self, name: str, *fields: Any) -> None:
        """Pack message ``name`` (fields in ``MAVLink.<name>_encode`` order) and send it to every other member."""
        frame = self._packer.pack(name, *fields)
        for addr in self.peers:
            try:
                self.sock.sendto(frame, addr)
            except OSError:      # a member's host unreachable: the link is lossy, the mission goes on
                self.counters.send_errors += 1
        self.counters.sent += 1

    def fileno(self) -> int:
        return self.sock.fileno()

    def receive(self, now_s: float = float("inf")) -> list[Any]:
        """The messages that have arrived from other members, and are due at vehicle time ``now_s``
        under the emulated latency, in arrival order."""
        c = self.counters
        for _ in range(100_000):
            try:
                data, _addr = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                break
            for kind, chunk in datagram_frames(data):
                if kind != "frame":
                    c.malformed += 1
                    continue
                msg = self._decode(chunk)
                if msg is None:
                    continue
                src = msg.get_srcSystem()
                if src == self.sysid or not 1 <= src <= self.plan.size:
                    c.foreign += 1
                    continue
                c.received += 1
                if self.loss and self._rng.random() < self.loss:
                    c.lost += 1
                    continue
                due = getattr(msg, "time_usec", 0) / 1e6 + self.latency_s if self.latency_s else -1.0
                self._order += 1
                heapq.heappush(self._held, (due, self._order, msg))
        out = []
        while self._held and self._held[0][0] <= now_s:
            msg = heapq.heappop(self._held)[2]
            out.append(msg)
            c.delivered += 1
            kind = msg.get_type()
            c.by_type[kind] = c.by_type.get(kind, 0) + 1
        return out

    def held_until_later(self, now_s: float) -> bool:
        """Whether messages have arrived that the emulated latency holds past vehicle time ``now_s``."""
        return bool(self._held) and self._held[0][0] > now_s

    def _decode(self, chunk: bytes) -> Any | None:
        c = self.counters
        signed = len(chunk) > 2 and chunk[0] == 0xFD and bool(chunk[2] & IFLAG_SIGNED)
        if self.signed and not signed:
            c.refused_unsigned += 1
            return None
        try:
            msg = self._decoder.decode(chunk)
            if msg is None:
                msg = self.mav.decode(bytearray(chunk))
        except Exception:
            if self.signed:
                c.refused_signature += 1
            else:
                c.malformed += 1
            return None
        if msg is None or msg.get_type().startswith("UNKNOWN") or msg.get_type() == "BAD_DATA":
            c.malformed += 1
            return None
        return msg

    def close(self) -> None:
        self.sock.close()

    def __enter__(self) -> TeamLink:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def pack_members(members: list[int] | set[int]) -> int:
    """The START record's ``members`` bitmask of member indices (up to 64 members)."""
    mask = 0
    for i in members:
        mask |= 1 << int(i)
    return mask


def unpack_members(mask: int, team_size: int) -> list[int]:
    return [i for i in range(team_size) if (int(mask) >> i) & 1]


__all__ = ["DEFAULT_TEAM_LINK", "TeamLink", "TeamLinkCounters", "TeamLinkPlan", "pack_members", "parse_team_link",
           "unpack_members"]
