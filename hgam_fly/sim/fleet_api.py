"""The seam between the vehicles (``hgam_fly.sim.fleet``) and the MAVLink side.

Everything the MAVLink endpoint needs from the vehicles goes through :class:`FleetApi`; the
endpoint never reaches into the dynamics. Frames and units: NED (north, east, down) in metres,
metres per second, radians; times in seconds of simulation time. Vehicle ``i`` is MAVLink
system ``i + 1``. The MAVLink numbers both sides use live in :mod:`hgam_fly.link.px4`.
"""

from __future__ import annotations

from typing import NamedTuple, Protocol

import numpy as np


class VehicleSnapshot(NamedTuple):
    """One vehicle's state as telemetry reports it (immutable; a NamedTuple because the endpoint
    takes one per vehicle for every telemetry burst, and a tuple is the cheapest record to build)."""

    time_s: float
    pos_ned_m: np.ndarray          # (3,)
    vel_ned_m_s: np.ndarray        # (3,)
    att_rpy_rad: np.ndarray        # (3,) roll, pitch, yaw
    rates_rad_s: np.ndarray        # (3,)
    armed: bool
    main_mode: int
    sub_mode: int
    landed_state: int              # MAV_LANDED_STATE: 1 on ground, 2 in air, 3 taking off, 4 landing
    battery_remaining: float       # 0..1
    battery_voltage_v: float
    battery_current_a: float
    home_ned_m: np.ndarray         # (3,)
    failsafe: str                  # "" when none, else e.g. "offboard_loss", "low_battery", "geofence"
    healthy: bool                  # sensors and estimator fine (MAVSDK's is_global/local position ok)
    armable: bool                  # pre-arm checks pass


class FleetApi(Protocol):
    """V vehicles stepped together; commands address one vehicle by index."""

    n_vehicles: int
    time_s: float                  # simulation time of the last step
    origin_alt_amsl_m: float       # altitude of the local NED origin; MAV_CMD_NAV_TAKEOFF param7 is AMSL

    def step(self, dt_s: float) -> None:
        """Advance physics and controllers of every vehicle by dt_s (sub-stepped internally)."""

    def snapshot(self, i: int) -> VehicleSnapshot: ...

    def command_long(self, i: int, command: int, params: tuple[float, ...]) -> int:
        """Handle a MAV_CMD for vehicle i; returns a MAV_RESULT (0 accepted, 4 failed, ...)."""

    def set_position_target_local_ned(self, i: int, frame: int, type_mask: int, pos: np.ndarray,
                                      vel: np.ndarray, acc: np.ndarray, yaw: float, yaw_rate: float) -> bool:
        """Take an offboard setpoint (MAV_FRAME_LOCAL_NED 1, LOCAL_OFFSET_NED 7, BODY_NED 8 or
        BODY_OFFSET_NED 9); ``pos``,
        ``vel``, ``acc`` are (3,) arrays or sequences of three floats (the endpoint passes tuples). Returns
        False, changing nothing, for NaN/inf in a used field, an out-of-range value or an
        unsupported frame; the caller counts those rejections."""

    def set_mission(self, i: int, items: list) -> None:
        """Vehicle i's mission (a list of :class:`hgam_fly.sim.navigator.NavItem`; empty clears it)."""

    def mission_progress(self, i: int) -> tuple[int, int, int]:
        """(current seq, item count, MISSION_STATE) of vehicle i's mission."""

    def set_mission_current(self, i: int, seq: int) -> bool: ...

    def pop_reached(self, i: int) -> list[int]:
        """The mission items vehicle i reached since the last call, oldest first."""

    def reposition(self, i: int, target_ned_m: np.ndarray, yaw_rad: float) -> int:
        """MAV_CMD_DO_REPOSITION: Hold (AUTO.LOITER) at ``target_ned_m`` (3,); a NaN component keeps
        that coordinate of where the vehicle would stop, a NaN yaw its heading. A MAV_RESULT."""

    def get_param(self, i: int, name: str) -> float | None: ...

    def set_param(self, i: int, name: str, value: float) -> bool: ...

    def param_names(self) -> list[str]: ...

    def param_type(self, name: str) -> int:
        """MAV_PARAM_TYPE of a parameter: MAV_PARAM_TYPE_INT32 (6) or MAV_PARAM_TYPE_REAL32 (9)."""
