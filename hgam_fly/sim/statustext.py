"""STATUSTEXT, the vehicle's messages to its operator: mode changes, failsafes, refusals.

    status = StatusReporter(lambda severity, text: endpoint.send_statustext(severity, text))
    status.vehicle(snapshot)        # says what changed since the last snapshot it saw
    status.refused(176, 2)          # "DO_SET_MODE denied"

A ground station shows these lines as PX4's are shown (QGroundControl's message list, MAVProxy's
console). Texts are at most 50 characters, MAVLink's single-chunk STATUSTEXT.
"""

from __future__ import annotations

from collections.abc import Callable

from hgam_fly.link.px4 import mode_name
from hgam_fly.sim.fleet_api import VehicleSnapshot

# MAV_SEVERITY
EMERGENCY, ALERT, CRITICAL, ERROR, WARNING, NOTICE, INFO = range(7)
TEXT_LEN = 50

_COMMAND_NAMES = {16: "NAV_WAYPOINT", 20: "RETURN_TO_LAUNCH", 21: "LAND", 22: "TAKEOFF", 176: "DO_SET_MODE",
                  192: "DO_REPOSITION", 224: "DO_SET_MISSION_CURRENT", 300: "MISSION_START", 400: "ARM_DISARM"}
_RESULT_NAMES = {1: "temporarily rejected", 2: "denied", 3: "unsupported", 4: "failed"}
_FAILSAFE_TEXT = {"offboard_loss": "Failsafe: offboard lost, holding", "low_battery": "Failsafe: low battery",
                  "geofence": "Failsafe: geofence breached"}


class StatusReporter:
    """Turns the vehicle's changes and refusals into STATUSTEXT lines (see the module docstring)."""

    def __init__(self, say: Callable[[int, str], None]) -> None:
        self._say = say
        self._last: tuple | None = None
        self.sent = 0

    def say(self, severity: int, text: str) -> None:
        self.sent += 1
        self._say(severity, text[:TEXT_LEN])

    def vehicle(self, s: VehicleSnapshot) -> None:
        """Say what changed since the last snapshot: arming, mode, a new failsafe."""
        key = (s.armed, s.main_mode, s.sub_mode, s.failsafe)
        last, self._last = self._last, key
        if last is None or key == last:
            return
        if s.armed != last[0]:
            self.say(INFO, "Armed" if s.armed else "Disarmed")
        if (s.main_mode, s.sub_mode) != last[1:3]:
            self.say(INFO, f"Mode {mode_name(s.main_mode, s.sub_mode)}")
        if s.failsafe and s.failsafe != last[3]:
            self.say(CRITICAL, _FAILSAFE_TEXT.get(s.failsafe, f"Failsafe: {s.failsafe}"))

    def refused(self, command: int, result: int) -> None:
        """A command answered with anything but ACCEPTED."""
        name = _COMMAND_NAMES.get(command, f"command {command}")
        self.say(WARNING, f"{name} {_RESULT_NAMES.get(result, f'result {result}')}")
