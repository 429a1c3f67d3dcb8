"""The vehicle's side of the MAVLink mission protocol, as PX4 speaks it.

    proto = MissionProtocol(fleet, 0, send=endpoint_send, to_ne=endpoint_geodesy, say=statustext)
    proto.handle(msg, addr)      # MISSION_COUNT, MISSION_ITEM(_INT), MISSION_REQUEST(_INT|_LIST), ...
    proto.poll()                 # re-requests and timeouts, once per control period

Upload (a ground station sends a mission): MISSION_COUNT -> the vehicle asks for each item in
turn with MISSION_REQUEST_INT (MISSION_REQUEST once the station has used float items) ->
MISSION_ITEM(_INT) ... -> MISSION_ACK ACCEPTED. As PX4 (``mavlink_mission.cpp``) does it:

- an item that does not come within ``retry_s`` (250 ms) is asked for again; an upload with nothing
  received for ``timeout_s`` (5 s) is abandoned with a STATUSTEXT and no ACK, and the mission the
  vehicle had stays;
- an item out of order (a duplicate, or one ahead) is ignored: the standing request is re-sent;
- a MISSION_COUNT again from the same station before its first item re-requests item 0; later,
  or from another station, it is answered ACK ERROR and the upload goes on. Unlike PX4, a
  transfer whose station has been silent for ``stale_s`` (1 s: four re-requests unanswered) gives
  way to a new MISSION_COUNT from any station, so that a dead upload (a station that crashed,
  hostile input) does not refuse the next one for the whole 5 s timeout;
- an item that cannot be flown (:func:`check_item`) ends the upload with PX4's MISSION_ACK code
  (UNSUPPORTED_FRAME, UNSUPPORTED, INVALID_PARAMn), and the old mission stays;
- the last item again after the ACK (the ACK was lost) is answered ACCEPTED again;
- only a complete upload replaces the mission. Its current item is the one marked ``current``,
  else the old current item (clamped to the new count).

Download: MISSION_REQUEST_LIST -> MISSION_COUNT; the station then asks for the items in order
(the next one, or the last one again; any other ends the download with ACK ERROR), and each is
answered exactly as it was uploaded; its MISSION_ACK ends the download (or 5 s of silence).
MISSION_CLEAR_ALL clears (ACK ACCEPTED); MISSION_SET_CURRENT makes an item current (no ACK,
MISSION_CURRENT shows it). Only mission plans are kept: the vehicle does not claim the fence and
rally capability bits, and refuses such plans with MAV_MISSION_UNSUPPORTED.

Timeouts are in wall seconds (:func:`time.monotonic`), so that a lockstep simulator waiting for its
clients does not freeze a transfer. Every refused or ignored message is counted in
:class:`MissionCounters`; nothing a station sends can stop the vehicle.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

from hgam_fly.link.px4 import (
    MAV_CMD_DO_CHANGE_SPEED,
    MAV_CMD_NAV_DELAY,
    MAV_CMD_NAV_LAND,
    MAV_CMD_NAV_LOITER_TIME,
    MAV_CMD_NAV_RETURN_TO_LAUNCH,
    MAV_CMD_NAV_TAKEOFF,
    MAV_CMD_NAV_WAYPOINT,
    MAV_FRAME_GLOBAL,
    MAV_FRAME_GLOBAL_INT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    MAV_FRAME_MISSION,
    MAV_MISSION_ACCEPTED,
    MAV_MISSION_ERROR,
    MAV_MISSION_INVALID_PARAM1,
    MAV_MISSION_INVALID_PARAM2,
    MAV_MISSION_INVALID_PARAM5_X,
    MAV_MISSION_INVALID_PARAM6_Y,
    MAV_MISSION_INVALID_PARAM7,
    MAV_MISSION_NO_SPACE,
    MAV_MISSION_OPERATION_CANCELLED,
    MAV_MISSION_TYPE_ALL,
    MAV_MISSION_TYPE_MISSION,
    MAV_MISSION_UNSUPPORTED,
    MAV_MISSION_UNSUPPORTED_FRAME,
)
from hgam_fly.sim.navigator import NavItem
from hgam_fly.sim.statustext import CRITICAL as SEVERITY_CRITICAL
from hgam_fly.sim.statustext import WARNING as SEVERITY_WARNING

# the mission items a multicopter flies here, and the navigator's name for each
ITEM_KINDS = {MAV_CMD_NAV_WAYPOINT: "waypoint", MAV_CMD_NAV_LOITER_TIME: "loiter_time",
              MAV_CMD_NAV_RETURN_TO_LAUNCH: "return", MAV_CMD_NAV_LAND: "land", MAV_CMD_NAV_TAKEOFF: "takeoff",
              MAV_CMD_NAV_DELAY: "delay", MAV_CMD_DO_CHANGE_SPEED: "speed"}
_POSITIONED = (MAV_CMD_NAV_WAYPOINT, MAV_CMD_NAV_LOITER_TIME, MAV_CMD_NAV_LAND, MAV_CMD_NAV_TAKEOFF)

# the frames of mission items
_GLOBAL_FRAMES = (MAV_FRAME_GLOBAL, MAV_FRAME_GLOBAL_RELATIVE_ALT, MAV_FRAME_GLOBAL_INT,
                  MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
_INT_FRAMES = (MAV_FRAME_GLOBAL_INT, MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
_RELATIVE_FRAMES = (MAV_FRAME_GLOBAL_RELATIVE_ALT, MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)

MAX_ITEMS = 500

_RESULT_NAMES = {MAV_MISSION_ERROR: "error", MAV_MISSION_UNSUPPORTED_FRAME: "unsupported frame",
                 MAV_MISSION_UNSUPPORTED: "unsupported", MAV_MISSION_INVALID_PARAM1: "bad param1",
                 MAV_MISSION_INVALID_PARAM2: "bad param2", MAV_MISSION_INVALID_PARAM5_X: "bad latitude",
                 MAV_MISSION_INVALID_PARAM6_Y: "bad longitude", MAV_MISSION_INVALID_PARAM7: "bad altitude"}


@dataclass(frozen=True)
class RawItem:
    """A mission item as MAVLink carries it (MISSION_ITEM_INT's fields; ``x``, ``y`` are degE7
    integers in the INT frames and in every item uploaded as MISSION_ITEM_INT, degrees otherwise)."""

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: float
    y: float
    z: float
    int_coords: bool = True

    @classmethod
    def from_message(cls, msg: Any) -> RawItem:
        int_coords = msg.get_type() == "MISSION_ITEM_INT"
        return cls(int(msg.seq), int(msg.frame), int(msg.command), int(msg.current), int(msg.autocontinue),
                   float(msg.param1), float(msg.param2), float(msg.param3), float(msg.param4),
                   float(msg.x), float(msg.y), float(msg.z), int_coords)

    def lat_lon_deg(self) -> tuple[float, float]:
        if self.int_coords:
            return self.x / 1e7, self.y / 1e7
        return self.x, self.y

    def unset_position(self) -> bool:
        """Take-off, land and return items may leave the position at 0, 0: where the vehicle is."""
        return self.x == 0 and self.y == 0


def check_item(item: RawItem) -> int:
    """MAV_MISSION_ACCEPTED, or the MAV_MISSION_RESULT with which PX4 refuses ``item``.

    Navigation items fly in the global frames (the ``_INT`` ones only when sent as
    MISSION_ITEM_INT); Return, NAV_DELAY and DO_CHANGE_SPEED are MAV_FRAME_MISSION items. A command in the
    other kind of frame is UNSUPPORTED, as it is for PX4; so is a command this vehicle cannot fly.
    Unlike PX4, NaN or out-of-range coordinates are refused here (INVALID_PARAM5_X / 6_Y / 7)
    instead of being flown."""
    if item.frame not in (MAV_FRAME_MISSION, *_GLOBAL_FRAMES) or (item.frame in _INT_FRAMES and not item.int_coords):
        return MAV_MISSION_UNSUPPORTED_FRAME
    if item.command not in ITEM_KINDS:
        return MAV_MISSION_UNSUPPORTED
    if (item.command in _POSITIONED) != (item.frame != MAV_FRAME_MISSION):
        return MAV_MISSION_UNSUPPORTED
    if item.command == MAV_CMD_DO_CHANGE_SPEED:
        return MAV_MISSION_ACCEPTED if math.isfinite(item.param2) else MAV_MISSION_INVALID_PARAM2
    if item.command == MAV_CMD_NAV_RETURN_TO_LAUNCH:
        return MAV_MISSION_ACCEPTED
    if item.command == MAV_CMD_NAV_DELAY:      # param1 < 0 (a time of day) is not flown here
        return MAV_MISSION_ACCEPTED if math.isfinite(item.param1) and item.param1 >= 0 else MAV_MISSION_INVALID_PARAM1
    if item.command in (MAV_CMD_NAV_WAYPOINT, MAV_CMD_NAV_LOITER_TIME) and not (
            math.isfinite(item.param1) and item.param1 >= 0):
        return MAV_MISSION_INVALID_PARAM1
    if item.command == MAV_CMD_NAV_WAYPOINT and math.isfinite(item.param2) and item.param2 < 0:
        return MAV_MISSION_INVALID_PARAM2
    lat, lon = item.lat_lon_deg()
    if not (math.isfinite(lat) and -90.0 <= lat <= 90.0):
        return MAV_MISSION_INVALID_PARAM5_X
    if not (math.isfinite(lon) and -180.0 <= lon <= 180.0):
        return MAV_MISSION_INVALID_PARAM6_Y
    if not (math.isfinite(item.z) and -1000.0 <= item.z <= 1e5):
        return MAV_MISSION_INVALID_PARAM7
    return MAV_MISSION_ACCEPTED


def to_nav_item(item: RawItem, to_ne: Callable[[float, float], tuple[float, float]]) -> NavItem:
    """The item as the navigator flies it; ``to_ne(lat_deg, lon_deg)`` is the vehicle's geodesy."""
    kind = ITEM_KINDS[item.command]
    if item.command == MAV_CMD_DO_CHANGE_SPEED:
        return NavItem(item.seq, kind, speed_m_s=item.param2)
    if item.command == MAV_CMD_NAV_RETURN_TO_LAUNCH:
        return NavItem(item.seq, kind)
    if item.command == MAV_CMD_NAV_DELAY:
        return NavItem(item.seq, kind, hold_s=item.param1)
    north = east = math.nan
    if not (item.command in (MAV_CMD_NAV_TAKEOFF, MAV_CMD_NAV_LAND) and item.unset_position()):
        north, east = to_ne(*item.lat_lon_deg())
    yaw = math.radians(item.param4) if math.isfinite(item.param4) else math.nan
    hold = item.param1 if item.command in (MAV_CMD_NAV_WAYPOINT, MAV_CMD_NAV_LOITER_TIME) else 0.0
    accept = item.param2 if item.command == MAV_CMD_NAV_WAYPOINT and math.isfinite(item.param2) else 0.0
    return NavItem(item.seq, kind, north, east, item.z, alt_amsl=item.frame not in _RELATIVE_FRAMES,
                   hold_s=hold, accept_m=accept, yaw_rad=yaw)


@dataclass
class MissionCounters:
    """What the mission protocol of one vehicle did and refused."""

    uploads: int = 0               # complete uploads that replaced the mission
    uploads_refused: int = 0       # ended by an item that cannot be flown, or too many items
    uploads_timed_out: int = 0
    downloads: int = 0
    downloads_refused: int = 0     # a request out of order or out of range ended it
    requests_resent: int = 0
    items_ignored: int = 0         # out of order, or not from the uploading station
    busy_refused: int = 0          # another transfer in progress
    stale_dropped: int = 0         # a silent transfer that gave way to a new upload
    other_types_refused: int = 0   # fence and rally plans
    clears: int = 0

    def as_dict(self) -> dict[str, int]:
        return asdict(self)


@dataclass
class _Transfer:
    upload: bool                   # else a download
    partner: tuple[int, int]
    addr: tuple
    count: int
    last_rx_s: float
    items: list[RawItem] = field(default_factory=list)   # upload: received so far
    int_mode: bool = True
    next_seq: int = 0              # download: the next item the station may ask for
    last_request_s: float = 0.0


class MissionProtocol:
    """One vehicle's mission transfers (see the module docstring).

    ``send(name, *fields, to=addr)`` queues one message; ``say(severity, text)`` a STATUSTEXT;
    ``fleet`` takes the finished mission (``set_mission``) and answers for the current item
    (``mission_progress``, ``set_mission_current``)."""

    def __init__(self, fleet: Any, index: int, *, send: Callable[..., None],
                 to_ne: Callable[[float, float], tuple[float, float]],
                 say: Callable[[int, str], None] = lambda severity, text: None, retry_s: float = 0.25,
                 timeout_s: float = 5.0, stale_s: float = 1.0, clock: Callable[[], float] = time.monotonic) -> None:
        self.fleet = fleet
        self.index = index
        self._send = send
        self._to_ne = to_ne
        self._say = say
        self.retry_s = retry_s
        self.timeout_s = timeout_s
        self.stale_s = stale_s
        self._clock = clock
        self.items: list[RawItem] = []
        self.counters = MissionCounters()
        self._xfer: _Transfer | None = None
        self._int_mode = True          # ask in MISSION_REQUEST_INT until a station uses float items
        self.changed = False           # the mission or its current item changed: send MISSION_CURRENT

    @property
    def uploading(self) -> bool:
        return self._xfer is not None and self._xfer.upload

    @property
    def busy(self) -> bool:
        return self._xfer is not None

    # ------------------------------------------------------------------ entry points
    def handle(self, msg: Any, addr: tuple) -> None:
        """Act on one mission-protocol message addressed to this vehicle."""
        mtype = msg.get_type()
        if mtype == "MISSION_SET_CURRENT":
            self._on_set_current(msg)
            return
        mission_type = int(getattr(msg, "mission_type", 0) or 0)
        if mtype == "MISSION_CLEAR_ALL":
            self._on_clear(msg, addr, mission_type)
            return
        if mission_type != MAV_MISSION_TYPE_MISSION:
            self.counters.other_types_refused += 1
            if mtype in ("MISSION_COUNT", "MISSION_REQUEST_LIST"):
                self._ack(msg, addr, MAV_MISSION_UNSUPPORTED, mission_type)
            elif mtype in ("MISSION_ITEM_INT", "MISSION_ITEM") and self.uploading:
                self._ack(msg, addr, MAV_MISSION_ERROR, mission_type)   # PX4: refused, the upload goes on
            return
        if mtype == "MISSION_COUNT":
            self._on_count(msg, addr)
        elif mtype in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            self._on_item(msg, addr)
        elif mtype == "MISSION_REQUEST_LIST":
            self._on_request_list(msg, addr)
        elif mtype in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            self._on_request(msg, addr)
        elif mtype == "MISSION_ACK":
            self._on_ack(msg)

    def poll(self) -> None:
        """Ask again for an item that did not come; abandon a transfer that went silent."""
        x = self._xfer
        if x is None:
            return
        now = self._clock()
        if now - x.last_rx_s > self.timeout_s:
            self._xfer = None
            if x.upload:
                self.counters.uploads_timed_out += 1
                self._say(SEVERITY_CRITICAL, f"Mission upload: operation timeout at item {len(x.items)}")
            return
        if x.upload and now - x.last_request_s >= self.retry_s:
            self.counters.requests_resent += 1
            self._request(x, len(x.items), now)

    # ------------------------------------------------------------------ upload
    def _on_count(self, msg: Any, addr: tuple) -> None:
        count, partner, x = int(msg.count), self._reply_to(msg), self._xfer
        if x is not None and self._clock() - x.last_rx_s > self.stale_s and not (x.upload and x.partner == partner):
            self._xfer = x = None                     # a dead transfer gives way (see the module docstring)
            self.counters.stale_dropped += 1
        if x is not None:
            if x.upload and x.partner == partner and not x.items:
                self._request(x, 0, self._clock())     # the station did not hear the first request
                return
            self.counters.busy_refused += 1
            self._say(SEVERITY_WARNING, "Mission transfer busy: upload refused")
            self._ack(msg, addr, MAV_MISSION_ERROR, MAV_MISSION_TYPE_MISSION)
            return
        if count > MAX_ITEMS:
            self.counters.uploads_refused += 1
            self._say(SEVERITY_CRITICAL, f"Mission upload refused: {count} items, at most {MAX_ITEMS}")
            self._ack(msg, addr, MAV_MISSION_NO_SPACE, MAV_MISSION_TYPE_MISSION)
            return
        if count <= 0:
            self._commit([])
            self._ack(msg, addr, MAV_MISSION_ACCEPTED, MAV_MISSION_TYPE_MISSION)
            return
        now = self._clock()
        self._xfer = _Transfer(True, partner, addr, count, now, int_mode=self._int_mode)
        self._request(self._xfer, 0, now)

    def _on_item(self, msg: Any, addr: tuple) -> None:
        x, seq, is_int = self._xfer, int(msg.seq), msg.get_type() == "MISSION_ITEM_INT"
        if x is None or not x.upload:
            if x is None and self.items and seq == len(self.items) - 1:
                self._ack(msg, addr, MAV_MISSION_ACCEPTED, MAV_MISSION_TYPE_MISSION)   # our ACK was lost
            else:
                self.counters.items_ignored += 1
                self._ack(msg, addr, MAV_MISSION_ERROR, MAV_MISSION_TYPE_MISSION)
            return
        if self._reply_to(msg) != x.partner or seq != len(x.items):
            self.counters.items_ignored += 1       # another station, a duplicate or one ahead
            return
        x.last_rx_s = self._clock()
        x.int_mode = self._int_mode = is_int
        item = RawItem.from_message(msg)
        result = check_item(item)
        if result != MAV_MISSION_ACCEPTED:
            self._xfer = None
            self.counters.uploads_refused += 1
            self._say(SEVERITY_CRITICAL, f"Mission item {seq} refused: {_RESULT_NAMES.get(result, result)} "
                      f"(cmd {item.command}, frame {item.frame})")
            self._ack(msg, addr, result, MAV_MISSION_TYPE_MISSION)
            return
        x.items.append(item)
        if len(x.items) < x.count:
            self._request(x, len(x.items), x.last_rx_s)
            return
        self._xfer = None
        self._commit(x.items)
        self._ack(msg, addr, MAV_MISSION_ACCEPTED, MAV_MISSION_TYPE_MISSION)

    def _request(self, x: _Transfer, seq: int, now: float) -> None:
        name = "MISSION_REQUEST_INT" if x.int_mode else "MISSION_REQUEST"
        self._send(name, *x.partner, seq, MAV_MISSION_TYPE_MISSION, to=x.addr)
        x.last_request_s = now

    def _commit(self, items: list[RawItem]) -> None:
        old_current = self.fleet.mission_progress(self.index)[0]
        marked = [it.seq for it in items if it.current]
        current = marked[0] if marked else min(old_current, len(items) - 1)
        self.items = list(items)
        self.fleet.set_mission(self.index, [to_nav_item(it, self._to_ne) for it in items])
        if items and current > 0:
            self.fleet.set_mission_current(self.index, current)
        self.counters.uploads += 1
        self.changed = True

    # ------------------------------------------------------------------ download
    def _on_request_list(self, msg: Any, addr: tuple) -> None:
        x, partner = self._xfer, self._reply_to(msg)
        if x is not None and not (not x.upload and x.partner == partner):
            self.counters.busy_refused += 1
            self._say(SEVERITY_WARNING, "Mission transfer busy: download ignored")
            return
        self._xfer = _Transfer(False, partner, addr, len(self.items), self._clock())
        self._send("MISSION_COUNT", *partner, len(self.items), MAV_MISSION_TYPE_MISSION, to=addr)
        self.counters.downloads += 1
        if not self.items:
            self._xfer = None

    def _on_request(self, msg: Any, addr: tuple) -> None:
        x, seq = self._xfer, int(msg.seq)
        if x is None:
            self.counters.items_ignored += 1       # PX4: a request with no download in progress
            return
        if x.upload or self._reply_to(msg) != x.partner:
            self.counters.busy_refused += 1
            return
        if seq not in (x.next_seq, x.next_seq - 1) or not 0 <= seq < len(self.items):
            self._xfer = None
            self.counters.downloads_refused += 1
            self._ack(msg, addr, MAV_MISSION_ERROR, MAV_MISSION_TYPE_MISSION)
            return
        want_int = msg.get_type() == "MISSION_REQUEST_INT"
        self._int_mode = want_int
        x.next_seq = seq + 1
        x.last_rx_s = self._clock()
        name, fields_ = self._item_fields(self.items[seq], want_int)
        self._send(name, *x.partner, *fields_, to=addr)

    def _on_ack(self, msg: Any) -> None:
        x = self._xfer
        if x is not None and self._reply_to(msg) == x.partner:
            if not x.upload or int(msg.type) == MAV_MISSION_OPERATION_CANCELLED:
                self._xfer = None      # a download's end, or the station gave up its upload

    def _item_fields(self, it: RawItem, want_int: bool) -> tuple[str, tuple]:
        """The message name and its fields after the target, for one stored item."""
        current_seq = self.fleet.mission_progress(self.index)[0]
        x, y, frame = it.x, it.y, it.frame
        if it.int_coords and not want_int:
            x, y = it.x / 1e7, it.y / 1e7
            frame = {MAV_FRAME_GLOBAL_INT: MAV_FRAME_GLOBAL,
                     MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: MAV_FRAME_GLOBAL_RELATIVE_ALT}.get(
                frame, frame)
        elif want_int and not it.int_coords:
            x, y = round(it.x * 1e7), round(it.y * 1e7)
        name = "MISSION_ITEM_INT" if want_int else "MISSION_ITEM"
        cast = int if want_int else float
        return name, (it.seq, frame, it.command, 1 if it.seq == current_seq else 0, it.autocontinue,
                      it.param1, it.param2, it.param3, it.param4, cast(x), cast(y), it.z, MAV_MISSION_TYPE_MISSION)

    # ------------------------------------------------------------------ clear and current item
    def _on_clear(self, msg: Any, addr: tuple, mission_type: int) -> None:
        if self._xfer is not None:
            self.counters.busy_refused += 1
            self._say(SEVERITY_WARNING, "Mission transfer busy: clear ignored")
            return
        if mission_type in (MAV_MISSION_TYPE_MISSION, MAV_MISSION_TYPE_ALL):
            self.items = []
            self.fleet.set_mission(self.index, [])
            self.counters.clears += 1
            self.changed = True
        self._ack(msg, addr, MAV_MISSION_ACCEPTED, mission_type)

    def _on_set_current(self, msg: Any) -> None:
        seq = int(msg.seq)
        if self._xfer is not None:
            self.counters.busy_refused += 1
            self._say(SEVERITY_WARNING, "Mission transfer busy: set current ignored")
        elif self.fleet.set_mission_current(self.index, seq):
            self.changed = True
        else:
            self.counters.items_ignored += 1
            self._say(SEVERITY_WARNING, f"Mission set current: item {seq} not in list")

    # ------------------------------------------------------------------ helpers
    def _reply_to(self, msg: Any) -> tuple[int, int]:
        return msg.get_srcSystem(), msg.get_srcComponent()

    def _ack(self, msg: Any, addr: tuple, result: int, mission_type: int) -> None:
        self._send("MISSION_ACK", *self._reply_to(msg), result, mission_type, to=addr)
