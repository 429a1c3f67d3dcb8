"""What the simulator's vehicles carry besides an autopilot: the mission payload and the laser.

The endpoint does not know the mission world. The runner hands it two optional providers:

- a :class:`PayloadProvider`: per vehicle and step, the mission payload (:class:`MissionPayload`:
  data collected, mission energy, charging, PoIs in view) and the state the vehicle shares with
  its team mates over the team radio (:class:`SharedState`, delivered by
  :class:`hgam_fly.mission.relay.TeamRelay`). The endpoint sends them as the hgam dialect's
  HGAM_MISSION_STATUS, HGAM_POIS_IN_VIEW and HGAM_TEAM_STATE;
- a :data:`LaserProvider`: per vehicle, the laser ranges (:class:`LaserScan`), sent as
  OBSTACLE_DISTANCE.

:class:`hgam_fly.mission.world.MissionWorld` implements both (``run_sim(profile=...)``, ``hgam-fly
sim --profile``); a run without a mission profile has no PoIs and no lasers, and these messages
are not sent.

Frames: PoI and shared positions are in the mission frame (x, y, z in mission units, velocities
in mission units per second), the frame of ``hgam_fly.world``; laser ranges are in metres.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

# Sent together at every new mission step (VehicleEndpoint.push_mission_step), the status last:
# a client that holds a status of a new step holds that step's lasers and PoIs too.
MISSION_STEP_MESSAGES = ("OBSTACLE_DISTANCE", "HGAM_POIS_IN_VIEW", "HGAM_MISSION_STATUS")

ROLE_MUAV = 0
ROLE_CUAV = 1
CHARGING_IDLE = 0
CHARGING_GIVING = 1
CHARGING_RECEIVING = 2


@dataclass(frozen=True)
class PoiView:
    """PoIs in view of one UAV: ``ids`` (P,) int world indices, ``pos`` (P, 2) mission units,
    ``remaining`` (P,) data units."""

    ids: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    pos: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    remaining: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def __len__(self) -> int:
        return int(self.ids.shape[0])


@dataclass(frozen=True)
class MissionPayload:
    """One UAV's mission state at one step, as its payload computer reports it."""

    step: int
    pos_xy: tuple[float, float]
    role: int = ROLE_MUAV
    alive: bool = True
    data_collected: float = 0.0
    energy_remaining: float = math.nan   # battery units; NaN for a CUAV
    energy_charged: float = math.nan
    energy_consumed: float = math.nan
    charge_rate: float = 0.0             # battery units per step, given (CUAV) or received (MUAV)
    charging_state: int = CHARGING_IDLE
    charge_partner: int = -1             # vehicle index of the partner, -1 when none
    pois: PoiView = field(default_factory=PoiView)


@dataclass(frozen=True)
class SharedState:
    """What a UAV tells its team mates over the team radio (mission frame)."""

    vehicle: int                         # sender's vehicle index
    time_s: float                        # when it was sampled
    pos: tuple[float, float, float]
    vel_xy: tuple[float, float]
    battery: float                       # fraction 0..1 (1 for a CUAV)
    role: int = ROLE_MUAV
    alive: bool = True
    energy_remaining: float = math.nan
    energy_charged: float = math.nan


class PayloadProvider(Protocol):
    """Mission state per vehicle; :class:`hgam_fly.mission.world.MissionPayloadProvider` implements it."""

    def payload(self, i: int, time_s: float) -> MissionPayload | None:
        """Vehicle ``i``'s payload report at ``time_s``; None sends nothing this time."""

    def shared_state(self, i: int, time_s: float) -> SharedState | None:
        """The state vehicle ``i`` broadcasts to its mates at ``time_s``; None sends nothing."""


@dataclass(frozen=True)
class LaserScan:
    """Laser ranges of one UAV: ``ranges_m`` (N,) metres, N <= 72, beam k at
    ``angle_offset_deg + k * increment_deg`` (clockwise from north when ``frame`` is 0,
    MAV_FRAME_GLOBAL, as OBSTACLE_DISTANCE defines it). Ranges >= ``max_m`` mean free."""

    ranges_m: np.ndarray
    increment_deg: float
    angle_offset_deg: float = 0.0
    min_m: float = 0.05
    max_m: float = 40.0
    frame: int = 0


LaserProvider = Callable[[int, float], "LaserScan | None"]
"""``lasers(i, time_s) -> LaserScan | None``: the laser ranges of vehicle ``i``."""
