"""AUTO.MISSION: the fleet's emulated PX4 navigator flying an uploaded mission, item by item.

    nav = fleet.navigator
    fleet.set_mission(0, [NavItem.takeoff(0, alt_m=10.0), NavItem.waypoint(1, 30.0, 0.0, 10.0)])
    fleet.command_long(0, MAV_CMD_MISSION_START, (0, 0, 0, 0, 0, 0, 0))
    fleet.step(0.02)          # the navigator runs every autopilot tick, before the controllers

Items are in the fleet's local NED frame (:class:`NavItem`; :mod:`hgam_fly.sim.mission_protocol`
converts the MAVLink items a ground station uploads). What each kind does, as PX4's navigator
does it for a multicopter:

- ``waypoint``: fly to the point at the current speed (``MPC_XY_CRUISE``, or the last
  ``speed`` item), facing it unless the item gives a yaw. Reached when within the acceptance
  radius horizontally (the item's, else ``NAV_ACC_RAD``) and ``NAV_MC_ALT_RAD`` vertically; then
  it holds there for the item's hold time (0: fly through);
- ``loiter_time``: a waypoint whose hold time is the item's loiter time;
- ``delay`` (NAV_DELAY, which MAVSDK sends for a mission item's loiter time): hold where the
  vehicle is for the item's hold time;
- ``takeoff``: climb straight up to the item's altitude at ``MPC_TKO_SPEED``; reached within
  ``NAV_MC_ALT_RAD``;
- ``land``: fly to the point at the current altitude, then descend as Land does; reached on
  touchdown (which disarms);
- ``return``: Return (AUTO.RTL) takes over; the mission is complete;
- ``speed`` (DO_CHANGE_SPEED): the horizontal speed of the items after it (-1 keeps it, -2
  restores ``MPC_XY_CRUISE``); done at once.

A vehicle on the ground that starts a mission whose current item is not a take-off climbs
straight up to that item's altitude first, as PX4 inserts a take-off. A missing coordinate (NaN)
is where the vehicle is when the item starts. Altitudes are relative to home (``alt_amsl`` False)
or above mean sea level; they are resolved when the item starts, so a mission uploaded before
arming flies relative to the home that arming sets. After the last item the mission is complete
and the vehicle holds (AUTO.LOITER) where it is, unless it landed. Leaving AUTO.MISSION pauses
the mission at its current item; entering it again resumes there (from the start once complete).
Every reached item is queued for MISSION_ITEM_REACHED (:meth:`Navigator.pop_reached`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from hgam_fly.link.px4 import MAV_RESULT_ACCEPTED, MAV_RESULT_DENIED, PX4_AUTO_SUB, PX4_MAIN
from hgam_fly.sim.autopilot import MIS_GOTO, MIS_LAND, MIS_TAKEOFF

AUTO, MISSION = PX4_MAIN["AUTO"], PX4_AUTO_SUB["MISSION"]
KINDS = ("waypoint", "loiter_time", "delay", "takeoff", "land", "return", "speed")

# MISSION_STATE, as PX4's MISSION_CURRENT reports it (PX4 never sends NO_MISSION: UNKNOWN instead)
MISSION_STATE_UNKNOWN, MISSION_STATE_NOT_STARTED, MISSION_STATE_ACTIVE = 0, 2, 3
MISSION_STATE_PAUSED, MISSION_STATE_COMPLETE = 4, 5
LOITER = PX4_AUTO_SUB["LOITER"]

_FACE_MIN_M = 1.0          # closer than this the heading is left as it is
_nan = math.nan


@dataclass(frozen=True)
class NavItem:
    """One mission item as a vehicle flies it. Positions NED metres from the fleet's origin (NaN:
    where the vehicle is when the item starts); ``alt_m`` up, relative to home or AMSL."""

    seq: int
    kind: str
    north_m: float = _nan
    east_m: float = _nan
    alt_m: float = _nan
    alt_amsl: bool = False
    hold_s: float = 0.0
    accept_m: float = 0.0        # 0: NAV_ACC_RAD
    yaw_rad: float = _nan        # NaN: face the point
    speed_m_s: float = -1.0      # the speed item's: > 0 sets, -2 restores the cruise speed

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"unknown mission item kind {self.kind!r}; expected one of {KINDS}")

    @classmethod
    def waypoint(cls, seq: int, north_m: float, east_m: float, alt_m: float, **kw: float) -> NavItem:
        return cls(seq, "waypoint", north_m, east_m, alt_m, **kw)

    @classmethod
    def takeoff(cls, seq: int, alt_m: float) -> NavItem:
        return cls(seq, "takeoff", alt_m=alt_m)


class Navigator:
    """The missions of a fleet's vehicles and their progress (see the module docstring).

    It works on the fleet's own arrays (mode, target, ``mis_nav``, ...), as the fleet's commands
    do; the fleet calls :meth:`tick` every autopilot tick before the controllers run."""

    def __init__(self, fleet: Any) -> None:       # a hgam_fly.sim.fleet.Fleet
        v = fleet.n_vehicles
        self._fleet = fleet
        self.items: list[list[NavItem]] = [[] for _ in range(v)]
        self.current = np.zeros(v, np.int64)
        self._started = np.zeros(v, bool)        # entered AUTO.MISSION since the upload or the last change
        self._any_reached = np.zeros(v, bool)    # an item reached since the upload
        self._complete = np.zeros(v, bool)
        self._applied = np.zeros(v, bool)        # the current item's targets are written
        self._climb_first = np.zeros(v, bool)    # a take-off before the current item
        self._landing = np.zeros(v, bool)        # a land item past its approach
        self._hold_until = np.full(v, np.inf)    # s of simulation time; inf: not holding yet
        self._reached: list[list[int]] = [[] for _ in range(v)]
        self.any = False                         # some vehicle has a mission (skip the tick otherwise)

    # ------------------------------------------------------------------ what the protocol calls
    def set_mission(self, i: int, items: list[NavItem]) -> None:
        """Replace vehicle ``i``'s mission (the items in seq order); the current item is the first.
        A vehicle flying a mission goes on with the new one from its first item."""
        self.items[i] = [replace(item, seq=k) for k, item in enumerate(items)]
        self.current[i] = 0
        self._started[i] = self._complete[i] = self._any_reached[i] = False
        self._reset_item(i)
        self.any = any(self.items)
        if self._in_mission(i):
            if items:
                self._started[i] = True
                self._apply(i)
            else:
                self._fleet._enter_hold(np.array([i]))
                self._fleet._write_setpoints(i)

    def set_current(self, i: int, seq: int) -> bool:
        """Make item ``seq`` current (MISSION_SET_CURRENT); False if there is no such item."""
        if not 0 <= seq < len(self.items[i]):
            return False
        self.current[i] = seq
        self._complete[i] = False
        self._reset_item(i)
        if self._in_mission(i):
            self._apply(i)
        return True

    def start(self, i: int, first: int | None = None) -> int:
        """Enter AUTO.MISSION (DO_SET_MODE or MAV_CMD_MISSION_START from item ``first``): a MAV_RESULT.
        DENIED without a mission or for an item it does not have."""
        n = len(self.items[i])
        if n == 0 or (first is not None and not 0 <= first < n):
            return MAV_RESULT_DENIED
        f = self._fleet
        if first is not None and first != self.current[i]:
            self.current[i] = first
            self._complete[i] = False
            self._reset_item(i)
        elif self._complete[i]:
            self.current[i] = 0
            self._complete[i] = False
            self._reset_item(i)
        was_flying = self._in_mission(i)
        f.main_mode[i], f.sub_mode[i] = AUTO, MISSION
        self._started[i] = True
        if not was_flying:
            self._reset_item(i)      # resuming: the item's targets again from where the vehicle is now
        self._apply(i)
        return MAV_RESULT_ACCEPTED

    def pop_reached(self, i: int) -> list[int]:
        """The seqs reached since the last call (for MISSION_ITEM_REACHED), oldest first."""
        out, self._reached[i] = self._reached[i], []
        return out

    def progress(self, i: int) -> tuple[int, int, int]:
        """(current seq, item count, MISSION_STATE) for MISSION_CURRENT, as PX4 reports them: not
        started until an item is reached, then active in AUTO.MISSION, paused in Hold (AUTO.LOITER),
        unknown in other modes; complete at the end (the current item stays the last)."""
        n = len(self.items[i])
        if n == 0:
            return 0, 0, MISSION_STATE_UNKNOWN
        seq = int(self.current[i])
        if self._complete[i]:
            return seq, n, MISSION_STATE_COMPLETE
        if not self._any_reached[i]:
            return seq, n, MISSION_STATE_NOT_STARTED
        f = self._fleet
        if f.main_mode[i] == AUTO and f.sub_mode[i] in (MISSION, LOITER):
            return seq, n, MISSION_STATE_ACTIVE if f.sub_mode[i] == MISSION else MISSION_STATE_PAUSED
        return seq, n, MISSION_STATE_UNKNOWN


    # ------------------------------------------------------------------ every autopilot tick
    def tick(self, time_s: float) -> None:
        """Advance every vehicle flying a mission: the current item's targets, reached or not."""
        f = self._fleet
        # (a land item's touchdown disarms: it is still the navigator's to finish)
        flying = np.flatnonzero((f.main_mode == AUTO) & (f.sub_mode == MISSION) & (f.armed | (f._mis_nav == MIS_LAND)))
        for i in flying.tolist():
            if self._complete[i] or not self.items[i]:
                continue
            if not self._applied[i]:
                self._apply(i)
            if self._item_done(i, time_s):
                self._advance(i)

    # ------------------------------------------------------------------ items
    def _in_mission(self, i: int) -> bool:
        f = self._fleet
        return bool(f.main_mode[i] == AUTO and f.sub_mode[i] == MISSION)

    def _reset_item(self, i: int) -> None:
        self._applied[i] = self._climb_first[i] = self._landing[i] = False
        self._hold_until[i] = math.inf

    def _param(self, i: int, name: str) -> float:
        return float(self._fleet.param(name)[i])

    def _down(self, i: int, item: NavItem) -> float:
        f = self._fleet
        if not math.isfinite(item.alt_m):
            return float(f.pos_ned_m[i, 2])
        if item.alt_amsl:
            return -(item.alt_m - f.origin_alt_amsl_m)
        return float(f.home_ned_m[i, 2]) - item.alt_m

    def _apply(self, i: int) -> None:
        """Write the current item's targets; items done at once (speed, return) are done here."""
        f = self._fleet
        while not self._complete[i] and self._in_mission(i):
            item = self.items[i][self.current[i]]
            if item.kind == "speed":
                if item.speed_m_s > 0:
                    f._mis_speed[i] = item.speed_m_s
                elif item.speed_m_s == -2:
                    f._mis_speed[i] = math.nan
                self._mark_reached(i, item.seq)
                self._next(i)
                continue
            if item.kind == "return":
                self._mark_reached(i, item.seq)
                self._complete[i] = True
                f._cmd_return(i) if not f.landed[i] else f._enter_hold(np.array([i]))
                return
            break
        else:
            return
        pos = f.pos_ned_m[i]
        north = item.north_m if math.isfinite(item.north_m) else float(pos[0])
        east = item.east_m if math.isfinite(item.east_m) else float(pos[1])
        down = min(self._down(i, item), 0.0)
        t = f._target
        if item.kind == "land" and f.landed[i]:
            self._landing[i] = True            # already down: nothing to fly
        if item.kind == "land" and self._landing[i]:
            f._mis_nav[i] = MIS_LAND
            f._land_ne[i, 0], f._land_ne[i, 1] = north, east
        elif item.kind == "takeoff" or (f.landed[i] and f.armed[i] and not self._applied[i]):
            # a take-off item, or one PX4 inserts before an item flown from the ground (to the item's
            # altitude, and at least MIS_TAKEOFF_ALT up)
            self._climb_first[i] = item.kind != "takeoff"
            if self._climb_first[i]:
                down = min(down, float(pos[2]) - self._param(i, "MIS_TAKEOFF_ALT"))
            f._mis_nav[i] = MIS_TAKEOFF
            t[i, 0], t[i, 1], t[i, 2] = float(pos[0]), float(pos[1]), down
        else:
            f._mis_nav[i] = MIS_GOTO
            if item.kind == "land":
                down = float(pos[2]) if not math.isfinite(item.alt_m) else down
                down = min(down, float(pos[2]))            # approach no lower than it is
            t[i, 0], t[i, 1], t[i, 2] = north, east, down
            dn, de = north - float(pos[0]), east - float(pos[1])
            if math.isfinite(item.yaw_rad):
                f._target_yaw[i] = item.yaw_rad
            elif math.hypot(dn, de) > _FACE_MIN_M:
                f._target_yaw[i] = math.atan2(de, dn)
        self._applied[i] = True
        f._write_setpoints(i)

    def _item_done(self, i: int, time_s: float) -> bool:
        f = self._fleet
        item = self.items[i][self.current[i]]
        pos, t = f.pos_ned_m[i], f._target[i]
        alt_ok = abs(float(pos[2]) - float(t[2])) <= self._param(i, "NAV_MC_ALT_RAD")
        nav = f._mis_nav[i]
        if nav == MIS_TAKEOFF:
            if not alt_ok or f.landed[i]:
                return False
            if self._climb_first[i]:           # the inserted take-off is done: now the item itself
                self._reset_item(i)
                self._apply(i)                 # airborne now, so no second take-off
                return False
            return True
        if nav == MIS_LAND:
            return bool(f.landed[i])
        accept = item.accept_m if item.accept_m > 0 else self._param(i, "NAV_ACC_RAD")
        near = math.hypot(float(pos[0]) - float(t[0]), float(pos[1]) - float(t[1])) <= accept
        if item.kind == "land":
            if near:
                self._landing[i] = True
                self._apply(i)
            return False
        if not (near and alt_ok):
            return False
        if item.yaw_rad == item.yaw_rad:       # a given yaw is held at the point
            f._target_yaw[i] = item.yaw_rad
        if item.hold_s <= 0:
            return True
        if self._hold_until[i] == math.inf:
            self._hold_until[i] = time_s + item.hold_s
        return time_s >= self._hold_until[i] - 1e-9

    def _mark_reached(self, i: int, seq: int) -> None:
        self._reached[i].append(int(seq))
        self._any_reached[i] = True

    def _advance(self, i: int) -> None:
        self._mark_reached(i, int(self.current[i]))
        self._next(i)
        if not self._complete[i]:
            self._apply(i)

    def _next(self, i: int) -> None:
        """The item after the current one; past the last, the mission is complete. PX4 then stays
        in AUTO.MISSION, holding the last setpoint (idle if it landed)."""
        self._reset_item(i)
        if self.current[i] + 1 < len(self.items[i]):
            self.current[i] += 1
            return
        self._complete[i] = True
        f = self._fleet
        f._mis_nav[i] = MIS_GOTO
        if f.landed[i]:
            f._target[i] = f.pos_ned_m[i]     # on the ground: stay there
        f._write_setpoints(i)
