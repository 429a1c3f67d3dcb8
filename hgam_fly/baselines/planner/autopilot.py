"""The pre-planned mission as autopilot missions: each vehicle's part of the plan as MAVLink items.

    missions = autopilot_missions(profile, episode_seed=0, world=load_world_scale("paper"))
    missions[0].items            # MUAV 0: take-off, speed, its waypoints (hold = the planned dwell)
    missions[2].items            # the CUAV: take-off, speed, its rehearsed path (rendezvous as loiters)

This is how an operator flies a pre-planned route: uploaded once to each autopilot and flown in
AUTO.MISSION, with no agent on board and nothing re-planned. The plan is the ``planner``
baseline's (:class:`~hgam_fly.baselines.planner.MissionPlanner`, from the episode's initial layout):

- a MUAV's mission: NAV_TAKEOFF to its altitude layer, DO_CHANGE_SPEED to the mission's speed
  (``step_length`` per step: 5.2 m/s in the paper's world), then each waypoint of its route as a
  NAV_WAYPOINT, held at a collection stop for the planned dwell (``dwell`` steps x ``step_s``)
  with an acceptance radius of the planner's arrival tolerance, flown through at a detour corner;
- a CUAV's mission: its path in the planner's rehearsal (the charger chasing the MUAV its schedule
  serves), simplified to within ``path_tolerance`` units (Douglas-Peucker, no simplified leg
  closer to an obstacle than the planner's tight clearance) as fly-through waypoints; where it
  hovered beside a MUAV, a NAV_LOITER_TIME for as long as it hovered: the rendezvous.

Positions go from mission units through the world scale (:class:`~hgam_fly.dynamics.airframe.WorldScale`)
to NED metres and to latitude and longitude about the world's origin
(:mod:`hgam_fly.link.geodesy`); altitudes are metres above home (each vehicle's take-off point).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hgam_fly.baselines.planner.navmap import leg_clear
from hgam_fly.baselines.planner.plan import MissionPlan, MissionPlanner
from hgam_fly.link.geodesy import ned_to_geodetic
from hgam_fly.link.mission_client import MissionItemInt

MIN_ACCEPT_M = 1.0


@dataclass(frozen=True)
class AutopilotMission:
    """One vehicle's mission: ``items`` to upload, and what they were made from."""

    vehicle: int
    role: str                       # "muav" or "cuav"
    items: tuple[MissionItemInt, ...]
    altitude_m: float               # its layer, metres above home
    speed_m_s: float
    home: tuple[float, float, float]   # lat_deg, lon_deg, alt_m AMSL of its start


def simplify(points: np.ndarray, tolerance: float, clear=None) -> np.ndarray:
    """Douglas-Peucker: the indices of ``points`` (K, 2) to keep so that the polyline through them
    stays within ``tolerance`` of every point, and every kept segment passes ``clear(a, b)`` (the
    obstacles' clearance; neighbouring points always do); the first and last are always kept."""
    keep = np.zeros(len(points), bool)
    keep[[0, -1]] = True
    stack = [(0, len(points) - 1)]
    while stack:
        a, b = stack.pop()
        if b - a < 2:
            continue
        seg = points[b] - points[a]
        rel = points[a + 1:b] - points[a]
        length = float(np.hypot(*seg))
        if length < 1e-12:
            dist = np.hypot(rel[:, 0], rel[:, 1])
        else:
            dist = np.abs(seg[0] * rel[:, 1] - seg[1] * rel[:, 0]) / length
        k = int(np.argmax(dist))
        if dist[k] > tolerance or (clear is not None and not clear(points[a], points[b])):
            mid = a + 1 + k
            keep[mid] = True
            stack += [(a, mid), (mid, b)]
    return np.flatnonzero(keep)


def path_keyframes(path: np.ndarray, end: int, tolerance: float, clear=None) -> list[tuple[np.ndarray, int]]:
    """A rehearsed path (T + 1, 2), up to step ``end``, as (position, hover steps) keyframes: the
    simplified corners of every stretch flown (see :func:`simplify`), and every hover added to the
    keyframe it began at."""
    pts = np.asarray(path[: end + 1], dtype=np.float64)
    moving = np.hypot(*np.diff(pts, axis=0).T) > 1e-9          # (end,)
    frames: list[tuple[np.ndarray, int]] = []
    i = 0
    while i < len(moving):
        j = i
        while j < len(moving) and moving[j] == moving[i]:
            j += 1
        if moving[i]:
            stretch = pts[i: j + 1]
            frames += [(stretch[k].copy(), 0) for k in simplify(stretch, tolerance, clear)[1:]]
        elif frames:
            frames[-1] = (frames[-1][0], frames[-1][1] + (j - i))
        else:
            frames.append((pts[i].copy(), j - i))
        i = j
    return frames


class AutopilotMissionMaker:
    """Turns one episode's plan into per-vehicle autopilot missions (see the module docstring)."""

    def __init__(self, profile, world, path_tolerance: float = 0.25) -> None:
        self.profile = profile
        self.scale = world
        self.path_tolerance = float(path_tolerance)
        self.planner = MissionPlanner(profile)

    def _latlon(self, xy: np.ndarray) -> tuple[float, float]:
        o = self.scale.origin
        lat, lon, _ = ned_to_geodetic(self.scale.to_ned_m(xy, 0.0), (o.lat_deg, o.lon_deg, o.alt_amsl_m))
        return lat, lon

    def missions(self, state, altitudes: np.ndarray, b: int = 0) -> list[AutopilotMission]:
        """The missions of world ``b`` of a reset env's ``state`` (altitudes (U,) in units)."""
        s = state
        plan = self.planner.plan(s.pos[b], s.poi_pos[b], s.poi_data0[b], s.poi_on[b], s.cyl[b], s.cyl_on[b],
                                 s.box[b], s.box_on[b], s.e_rem[b])
        obstacles = (s.cyl[b], s.cyl_on[b], s.box[b], s.box_on[b])
        return self.from_plan(plan, np.asarray(s.pos[b]), np.asarray(altitudes), obstacles)

    def from_plan(self, plan: MissionPlan, start_xy: np.ndarray, altitudes: np.ndarray,
                  obstacles: tuple) -> list[AutopilotMission]:
        """The missions of ``plan``; ``obstacles`` (cyl, cyl_on, box, box_on) as in the world state:
        a simplified CUAV leg keeps the planner's tight clearance from them."""
        p, sc = self.profile, self.scale
        m, c = p.team.muavs, p.team.cuavs
        speed = sc.speed_m_s(p.uav.step_length)
        unit = sc.unit_m
        cyl, cyl_on, box, box_on = (np.ascontiguousarray(a) for a in obstacles)
        margin = self.planner.tight

        def clear(a: np.ndarray, b: np.ndarray) -> bool:
            return bool(leg_clear(a[0], a[1], b[0], b[1], cyl, cyl_on, box, box_on, margin))
        out = []
        for j in range(m + c):
            alt_m = float(altitudes[j] * unit)
            items = [MissionItemInt.takeoff(alt_m), MissionItemInt.speed(speed)]
            if j < m:
                for xy, stop, dwell in zip(plan.routes[j], plan.is_stop[j], plan.dwell[j], strict=True):
                    lat, lon = self._latlon(xy)
                    tol = self.planner.tol_stop if stop else self.planner.tol_via
                    hold = float(dwell) * sc.step_s if stop else 0.0
                    items.append(MissionItemInt.waypoint(lat, lon, alt_m, hold_s=hold,
                                                         accept_m=max(tol * unit, MIN_ACCEPT_M)))
            else:
                end = int(min(plan.workload.max(), plan.cuav_path.shape[0] - 1))
                for xy, hover in path_keyframes(plan.cuav_path[:, j - m], end, self.path_tolerance, clear):
                    lat, lon = self._latlon(xy)
                    if hover > 0:
                        items.append(MissionItemInt.loiter_time(lat, lon, alt_m, hover * sc.step_s))
                    else:
                        items.append(MissionItemInt.waypoint(lat, lon, alt_m, accept_m=2.0))
            home_lat, home_lon = self._latlon(start_xy[j])
            out.append(AutopilotMission(j, "muav" if j < m else "cuav", tuple(items), alt_m, speed,
                                        (home_lat, home_lon, sc.origin.alt_amsl_m)))
        return out


def autopilot_missions(profile, episode_seed: int, world) -> list[AutopilotMission]:
    """Every vehicle's autopilot mission for episode ``episode_seed`` of ``profile`` in ``world``."""
    from hgam_fly.env.batched import BatchedEnv

    env = BatchedEnv(profile, num_envs=1, seed=0, motion="kinematic", auto_reset=False, observe=False)
    env.reset(seeds=np.array([int(episode_seed)]))
    return AutopilotMissionMaker(profile, world).missions(env.state, np.asarray(env.altitudes))
