"""The ground station's side of the MAVLink mission protocol, over a :class:`VehicleLink`.

    items = [MissionItemInt.waypoint(0, lat_deg, lon_deg, rel_alt_m=10.0, hold_s=2.0), ...]
    upload_mission(link, items)          # MISSION_COUNT, answer every MISSION_REQUEST_INT, MISSION_ACK
    back = download_mission(link)        # MISSION_REQUEST_LIST, MISSION_COUNT, request every item
    link.command_long(MAV_CMD_MISSION_START, (0, 0))

As MAVSDK does it: MISSION_COUNT is sent again when no request comes within ``retry_s``
(``retries`` times); a request for an item is answered whenever it comes (the vehicle re-asks
for what it did not get); the upload ends at the vehicle's MISSION_ACK, and raises
:class:`MissionTransferError` with the MAV_MISSION_RESULT when the vehicle refuses an item.
Items travel as MISSION_ITEM_INT in MAV_FRAME_GLOBAL_RELATIVE_ALT_INT (navigation items) or
MAV_FRAME_MISSION (the others). The link must be serviced by nothing else meanwhile.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

from hgam_fly.errors import LinkTimeoutError, MissionTransferError
from hgam_fly.link.px4 import (
    MAV_CMD_DO_CHANGE_SPEED,
    MAV_CMD_NAV_LAND,
    MAV_CMD_NAV_LOITER_TIME,
    MAV_CMD_NAV_RETURN_TO_LAUNCH,
    MAV_CMD_NAV_TAKEOFF,
    MAV_CMD_NAV_WAYPOINT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    MAV_FRAME_MISSION,
    MAV_MISSION_ACCEPTED,
    MAV_MISSION_INVALID_SEQUENCE,
    MAV_MISSION_RESULT_NAMES,
)


@dataclass(frozen=True)
class MissionItemInt:
    """One MISSION_ITEM_INT's content (``x``, ``y`` degE7; ``z`` metres above home)."""

    command: int
    frame: int = MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = float("nan")
    x: int = 0
    y: int = 0
    z: float = 0.0
    autocontinue: int = 1

    @classmethod
    def waypoint(cls, lat_deg: float, lon_deg: float, rel_alt_m: float, *, hold_s: float = 0.0,
                 accept_m: float = 0.0, yaw_deg: float = float("nan")) -> MissionItemInt:
        return cls(MAV_CMD_NAV_WAYPOINT, param1=hold_s, param2=accept_m, param4=yaw_deg, x=round(lat_deg * 1e7),
                   y=round(lon_deg * 1e7), z=rel_alt_m)

    @classmethod
    def loiter_time(cls, lat_deg: float, lon_deg: float, rel_alt_m: float, seconds: float) -> MissionItemInt:
        return cls(MAV_CMD_NAV_LOITER_TIME, param1=seconds, x=round(lat_deg * 1e7), y=round(lon_deg * 1e7), z=rel_alt_m)

    @classmethod
    def takeoff(cls, rel_alt_m: float) -> MissionItemInt:
        return cls(MAV_CMD_NAV_TAKEOFF, z=rel_alt_m)

    @classmethod
    def land(cls, lat_deg: float, lon_deg: float) -> MissionItemInt:
        return cls(MAV_CMD_NAV_LAND, x=round(lat_deg * 1e7), y=round(lon_deg * 1e7))

    @classmethod
    def speed(cls, m_s: float) -> MissionItemInt:
        return cls(MAV_CMD_DO_CHANGE_SPEED, frame=MAV_FRAME_MISSION, param1=1.0, param2=m_s, param3=-1.0, param4=0.0)

    @classmethod
    def return_to_launch(cls) -> MissionItemInt:
        return cls(MAV_CMD_NAV_RETURN_TO_LAUNCH, frame=MAV_FRAME_MISSION, param4=0.0)

    @classmethod
    def from_message(cls, msg: Any) -> MissionItemInt:
        return cls(int(msg.command), int(msg.frame), float(msg.param1), float(msg.param2), float(msg.param3),
                   float(msg.param4), int(msg.x), int(msg.y), float(msg.z), int(msg.autocontinue))


def upload_mission(link: Any, items: list[MissionItemInt], *, retry_s: float = 0.5, retries: int = 5,
                   timeout_s: float = 10.0) -> None:
    """Upload ``items`` to the link's vehicle (see the module docstring)."""
    target, comp = link.target_system, 1
    count = len(items)
    sent_first_request = False
    for _attempt in range(retries + 1):
        link.send(link.mav.mission_count_encode(target, comp, count, 0))
        try:
            first = link.wait_message(("MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"), retry_s)
        except LinkTimeoutError:
            continue
        sent_first_request = True
        break
    if not sent_first_request:
        raise LinkTimeoutError(f"system {target} did not answer MISSION_COUNT ({retries + 1} tries).")
    deadline = time.monotonic() + timeout_s
    msg = first
    while True:
        if msg.get_type() == "MISSION_ACK":
            if msg.type != MAV_MISSION_ACCEPTED:
                known = 0 <= msg.type < len(MAV_MISSION_RESULT_NAMES)
                name = MAV_MISSION_RESULT_NAMES[msg.type] if known else str(msg.type)
                raise MissionTransferError(f"system {target} refused the mission upload: {name}.", msg.type)
            return
        seq = int(msg.seq)
        if not 0 <= seq < count:
            raise MissionTransferError(f"system {target} asked for item {seq} of {count}.",
                                       MAV_MISSION_INVALID_SEQUENCE)
        it = items[seq]
        link.send(link.mav.mission_item_int_encode(
            target, comp, seq, it.frame, it.command, 1 if seq == 0 else 0, it.autocontinue, it.param1, it.param2,
            it.param3, it.param4, it.x, it.y, it.z, 0))
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            raise LinkTimeoutError(f"system {target}: the mission upload did not finish within {timeout_s} s.")
        msg = link.wait_message(("MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"), remaining)


def download_mission(link: Any, *, retry_s: float = 0.5, retries: int = 5) -> list[MissionItemInt]:
    """The vehicle's mission, item by item (each request sent again on silence)."""
    target, comp = link.target_system, 1

    def ask(send: Any, wanted: str, condition: Any = None) -> Any:
        for _ in range(retries + 1):
            send()
            try:
                return link.wait_message(wanted, retry_s, condition)
            except LinkTimeoutError:
                continue
        raise LinkTimeoutError(f"system {target} did not send {wanted} ({retries + 1} tries).")

    count_msg = ask(lambda: link.send(link.mav.mission_request_list_encode(target, comp, 0)), "MISSION_COUNT")
    items = []
    for seq in range(int(count_msg.count)):
        msg = ask(lambda s=seq: link.send(link.mav.mission_request_int_encode(target, comp, s, 0)),
                  "MISSION_ITEM_INT", lambda m, s=seq: m.seq == s)
        items.append(MissionItemInt.from_message(msg))
    link.send(link.mav.mission_ack_encode(target, comp, MAV_MISSION_ACCEPTED, 0))
    return items
