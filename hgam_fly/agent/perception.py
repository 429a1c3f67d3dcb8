"""A UAV's perception rebuilt from MAVLink, turned into the actor's input by the world's own encoder.

    perception = Perception(profile, index=0, scale=load_world_scale("paper"))
    link.on_message(perception.handle)             # every message the vehicle sends
    obs, graph, mask = perception.observe(now_s=t)  # the same arrays as the batched env's

What each message gives (frames and units as :mod:`hgam_fly.mission.payload` and the hgam dialect
define them; mission frame: x east, y north, mission units):

- ``LOCAL_POSITION_NED``: own position (NED metres -> mission units via
  :class:`~hgam_fly.dynamics.airframe.WorldScale`) and velocity (m/s -> units per step, ``vel``);
- ``OBSTACLE_DISTANCE``: laser ranges (cm, clockwise from north) -> ``laser`` (N,) in units,
  in the world's beam order (beam k at world angle ``2 pi k / N``), clipped at the view range;
  a distance above ``max_distance`` is free (the view range). The wire carries whole
  centimetres, so each range is within 0.5 cm of the world's;
- ``HGAM_POIS_IN_VIEW``: the PoIs in view (ids, positions, remaining data), assembled from its
  parts (same ``time_usec``); a new complete view replaces the old one;
- ``HGAM_TEAM_STATE``: team mates (position, velocity in units per second -> units per step,
  battery fraction, role, alive, a MUAV's mission energy for a CUAV's team block). Each mate's
  position and velocity go through its constant-velocity Kalman filter
  (:class:`~hgam_fly.agent.tracking.NeighbourTracker`, noise from :class:`TrackingNoise`), and
  the observation uses the filter's prediction at the observation time (at most
  ``max_predict_s`` ahead), so a late or lost relay message costs a prediction, not a jump;
- ``HGAM_MISSION_STATUS``: own mission step ``t``, mission energy (remaining, charged,
  consumed), alive.

The team link is silent once no mate's HGAM_TEAM_STATE has arrived for ``LINK_SILENT_STEPS``
mission steps; :meth:`Perception.team_link` then gives the shield's rendezvous its row (as the
batched env's ``Observation.link``): the offset to the nearest CUAV mate where its last report
placed it (a MUAV), or to where this UAV was when it last heard a mate (a CUAV).

Beside an external autopilot the mission world runs inside the agent (:mod:`hgam_fly.agent.fly`):
it hands its payload and laser scan straight to :meth:`Perception.take_payload` and
:meth:`Perception.take_laser_scan`, the same fields the messages above carry, and
``ned_offset_m`` shifts the vehicle's local NED frame onto the mission's.

The coverage map (G, G) is kept on board, as a real team would: :func:`mark_cells` once per
mission step, at the step's first observation, with the own position (a MUAV) and every known
MUAV mate's position predicted to that time, as the world marks it with the positions of each step.

Velocities in the observation are the world's (``state.vel``): the displacement over the last
mission step, units per step, from the positions at the last two steps observed (a mate's: its
filter's predictions), not the velocity measured at the instant; a multirotor's velocity lags
its setpoint, so the two differ while it turns or ramps.

:meth:`Perception.observe` calls :func:`hgam_fly.world.observation.encode_muav` /
``encode_cuav`` unchanged (compiled for the profile's layout only), on arrays of the same dtypes
and shapes as the batched env passes, so an observation from telemetry equals the env's for the
same state (``tests/agent``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from hgam_fly.agent.tracking import NeighbourTracker
from hgam_fly.dynamics.airframe import WorldScale, load_airframe
from hgam_fly.mission.payload import LaserScan, MissionPayload
from hgam_fly.profile import Profile
from hgam_fly.world.observation import (
    CUAV_ENCODERS,
    LINK_SILENT_STEPS,
    MUAV_ENCODERS,
    graph_shape,
    mark_cells,
    obs_params,
    observation_specs,
    scratch_size,
)

UINT16_MAX = 0xFFFF
ROLE_MUAV, ROLE_CUAV = 0, 1


def _step_velocities(pred, pred_vel_unit_s, step_s, mates_ok, known, own, new_step, gap, step_pos, step_ok, n_muav,
                     own_mark, visited, width, height, out):
    """:meth:`Perception._step_velocities`' arithmetic, in scalar Python over a few rows (~6 us a
    call, as fast as a numba kernel, with nothing to compile on a first run). pred (U, 2)
    positions now; on a ``new_step`` they replace the older of ``step_pos`` (2, U, 2) /
    ``step_ok`` (2, U) and mark ``visited`` (MUAVs known now, own row by ``own_mark``); ``gap`` > 0:
    steps between the two kept, and rows known at both get their displacement over it; ``out``
    (U, 2) units per step, else the velocity reported now."""
    u = pred.shape[0]
    for j in range(u):
        ok = (mates_ok[j] and known[j]) or j == own
        if new_step:
            step_pos[0, j, 0], step_pos[0, j, 1] = step_pos[1, j, 0], step_pos[1, j, 1]
            step_ok[0, j] = step_ok[1, j]
            step_pos[1, j, 0], step_pos[1, j, 1] = pred[j, 0], pred[j, 1]
            step_ok[1, j] = ok
        if gap > 0.0 and step_ok[0, j] and ok:
            out[j, 0] = (pred[j, 0] - step_pos[0, j, 0]) / gap
            out[j, 1] = (pred[j, 1] - step_pos[0, j, 1]) / gap
        else:
            out[j, 0] = pred_vel_unit_s[j, 0] * step_s
            out[j, 1] = pred_vel_unit_s[j, 1] * step_s
    if new_step:
        marks = np.zeros(n_muav, np.bool_)
        for j in range(n_muav):
            marks[j] = own_mark if j == own else (mates_ok[j] and known[j])
        mark_cells(visited, pred[:n_muav], marks, width, height)


@dataclass(frozen=True)
class TrackingNoise:
    """Noise of the team mates' Kalman filters, in metres and seconds.

    ``accel_std_m_s2``: how hard a mate may change its velocity between reports (white
    acceleration); a multirotor's horizontal acceleration limit, MPC_ACC_HOR, is the natural
    value. ``pos_std_m`` / ``vel_std_m_s``: the noise of a report, which carries the mate's own
    estimate (PX4's EKF on a good GPS fix: decimetres, decimetres per second)."""

    accel_std_m_s2: float
    pos_std_m: float = 0.1
    vel_std_m_s: float = 0.1

    @classmethod
    def for_airframe(cls, airframe: str = "sih-quad", **kw: float) -> TrackingNoise:
        """The airframe's MPC_ACC_HOR as the acceleration noise."""
        return cls(accel_std_m_s2=float(load_airframe(airframe).autopilot.MPC_ACC_HOR), **kw)


class Perception:
    """What one UAV knows, from the messages its vehicle sends (see the module docstring).

    Arrays (vehicle index axis U, MUAVs first): ``pos`` (2,) units, ``vel`` (2,) units per step,
    ``laser`` (N,) units, ``mates_pos`` (U, 2) units, ``mates_vel`` (U, 2) units per step,
    ``mates_batt`` (U,) fraction, ``mates_ok`` (U,) bool (False for self and for mates never
    heard of), ``team_energy`` (M, 2) battery units (remaining, charged), ``visited`` (G, G) bool;
    after :meth:`observe`, ``pred_pos`` (U, 2) units and ``pred_vel_unit_s`` (U, 2) units per
    second: the mates as their Kalman filters predict them at the observation time (own row: own state).
    """

    def __init__(self, profile: Profile, index: int, scale: WorldScale, *, max_predict_s: float = 1.0,
                 tracking: TrackingNoise | None = None):
        self.profile = profile
        self.scale = scale
        self.index = int(index)
        self.n_muav, self.n_uav = profile.team.muavs, profile.team.size
        if not 0 <= self.index < self.n_uav:
            raise ValueError(f"UAV index {index} is out of range for team {profile.team} (0..{self.n_uav - 1}).")
        self.role = "muav" if self.index < self.n_muav else "cuav"
        self.params = obs_params(profile)
        layout = profile.observation.layout
        self._encode_muav, self._encode_cuav = MUAV_ENCODERS[layout], CUAV_ENCODERS[layout]
        self.spec = observation_specs(profile)[self.role]
        self.unit_m = float(scale.unit_m)
        self.step_s = float(scale.step_s)
        self.max_predict_s = float(max_predict_s)
        n_beams = profile.sensors.laser_beams
        self.view = float(profile.view_range)
        u, m = self.n_uav, self.n_muav
        # own state
        self.pos = np.zeros(2)
        self.vel = np.zeros(2)
        self.alt = math.nan                    # units above the ground
        self.pos_ned_m = np.full(3, math.nan)   # the vehicle's own local NED frame
        self.ned_offset_m = np.zeros(3)         # added to it to give the mission frame's NED
        self.vel_ned_m_s = np.zeros(3)
        self.position_time_s = math.nan        # vehicle clock of the last LOCAL_POSITION_NED
        self.t = 0.0                           # mission step
        self.energy = np.array([profile.energy.battery_initial, 0.0, 0.0]) if self.role == "muav" else np.zeros(3)
        self.alive = True
        self.status: Any = None                # the last HGAM_MISSION_STATUS
        self.laser = np.full(n_beams, self.view)
        self.laser_time_s = math.nan
        # team mates (vehicle index order, own slot unused)
        self.mates_pos = np.zeros((u, 2))
        self.mates_vel = np.zeros((u, 2))
        self.mates_vel_unit_s = np.zeros((u, 2))
        self.mates_alt = np.zeros(u)
        self.mates_time_s = np.full(u, -math.inf)
        self.mates_batt = np.ones(u)
        self.mates_role = np.zeros(u, np.int64)
        self.mates_role[m:] = 1
        self.mates_ok = np.zeros(u, bool)
        self.team_energy = np.zeros((m, 2))
        self.team_ok = np.zeros(m, bool)
        self.heard_step = -math.inf            # mission step at which the newest mate's state arrived
        self._pos_when_heard = np.zeros(2)     # own position then: a CUAV's rendezvous point once silent
        self._link = np.zeros(3)
        noise = tracking if tracking is not None else TrackingNoise.for_airframe()
        self.tracker = NeighbourTracker(u, accel_std=noise.accel_std_m_s2 / self.unit_m,
                                        pos_std=noise.pos_std_m / self.unit_m,
                                        vel_std=noise.vel_std_m_s / self.unit_m, max_predict_s=max_predict_s)
        self.pred_pos = np.zeros((u, 2))        # mates predicted to the last observation, units
        self.pred_vel_unit_s = np.zeros((u, 2))  # and their velocity, units per second
        self._pred_vel = np.zeros((u, 2))       # the encoder's velocities: displacement per step (own row too)
        # positions at the last two mission steps observed (own row: own position), for the
        # world's velocity, the displacement over the last step; ``_step_ok``: the row was known then
        self._step_t = [-math.inf, -math.inf]  # [previous, last] mission steps observed
        self._step_pos = np.zeros((2, u, 2))
        self._step_ok = np.zeros((2, u), bool)
        # PoIs in view (sorted by world id: the env scans PoIs in id order, ties keep that order)
        self.poi_ids = np.zeros(0, np.int64)
        self.poi_pos = np.zeros((0, 2))
        self.poi_data = np.zeros(0)
        self.poi_ok = np.zeros(0, bool)
        self.pois_time_s = math.nan             # stamp of the last whole HGAM_POIS_IN_VIEW view
        self._parts: dict[int, list[Any]] = {}
        # coverage map and encoder buffers
        g = profile.observation.coverage_grid
        self.visited = np.zeros((g, g), bool)
        self.obs = np.zeros(self.spec.size, np.float32)
        slots, feats = graph_shape(profile)
        self.graph = np.zeros((slots, feats), np.float32)
        self.graph_mask = np.zeros(slots, bool)
        self._mates_chg = np.zeros(profile.team.size)   # charged energy over battery_max (team link)
        size = scratch_size(profile)
        self._scratch_f = np.zeros(size)
        self._scratch_i = np.zeros(size, np.int64)
        self._beam_of_entry: dict[tuple[float, float, int], np.ndarray] = {}
        self.counts: dict[str, int] = {}
        self._handlers = {
            "LOCAL_POSITION_NED": self._on_local_position,
            "OBSTACLE_DISTANCE": self._on_obstacle_distance,
            "HGAM_POIS_IN_VIEW": self._on_pois,
            "HGAM_TEAM_STATE": self._on_team_state,
            "HGAM_MISSION_STATUS": self._on_status,
        }

    # ------------------------------------------------------------------ messages

    def handle(self, msg: Any) -> None:
        """Take one decoded MAVLink message (any type; the ones listed above are used)."""
        handler = self._handlers.get(msg.get_type())
        if handler is not None:
            handler(msg)
            name = msg.get_type()
            self.counts[name] = self.counts.get(name, 0) + 1

    @property
    def has_position(self) -> bool:
        return bool(np.isfinite(self.pos_ned_m).all())

    def _on_local_position(self, msg: Any) -> None:
        ned = np.array([msg.x, msg.y, msg.z], dtype=np.float64)
        vel = np.array([msg.vx, msg.vy, msg.vz], dtype=np.float64)
        if not (np.isfinite(ned).all() and np.isfinite(vel).all()):
            return
        self.pos_ned_m, self.vel_ned_m_s = ned, vel
        xy, alt = self.scale.from_ned_m(ned + self.ned_offset_m)
        self.pos[:] = xy
        self.alt = float(alt)
        # (east, north) m/s -> units per step (the observation uses the displacement per step)
        self.vel[0] = vel[1] * self.step_s / self.unit_m
        self.vel[1] = vel[0] * self.step_s / self.unit_m
        self.position_time_s = msg.time_boot_ms / 1000.0

    def _beams(self, increment_deg: float, offset_deg: float, count: int) -> np.ndarray:
        """World beam index of each OBSTACLE_DISTANCE entry (entry j points ``offset + j * inc``
        degrees clockwise from north; world beam k points ``360 k / N`` counter-clockwise from east)."""
        key = (increment_deg, offset_deg, count)
        beams = self._beam_of_entry.get(key)
        if beams is None:
            n = self.laser.shape[0]
            world_deg = 90.0 - (offset_deg + increment_deg * np.arange(count))
            beams = np.round(world_deg / (360.0 / n)).astype(np.int64) % n
            self._beam_of_entry[key] = beams
        return beams

    def _on_obstacle_distance(self, msg: Any) -> None:
        if msg.frame not in (0, 12):   # MAV_FRAME_GLOBAL, MAV_FRAME_LOCAL_NED: angles from north
            return
        inc = float(msg.increment_f) if msg.increment_f > 0 else float(msg.increment)
        if not inc > 0:
            return
        dist = np.asarray(msg.distances, dtype=np.int64)
        used = int(np.count_nonzero(dist != UINT16_MAX)) if (dist == UINT16_MAX).any() else dist.shape[0]
        used = min(used, round(360.0 / inc))
        dist = dist[:used]
        beams = self._beams(inc, float(msg.angle_offset), used)
        ranges = np.minimum(dist / 100.0 / self.unit_m, self.view)
        ranges = np.where(dist > msg.max_distance, self.view, ranges)
        self.laser[beams] = ranges
        self.laser_time_s = msg.time_usec / 1e6

    def take_laser_scan(self, scan: LaserScan, time_s: float) -> None:
        """Laser ranges handed over directly (a mission world inside the agent): the same
        mapping as OBSTACLE_DISTANCE, in metres instead of whole centimetres."""
        r = np.asarray(scan.ranges_m, dtype=np.float64).ravel()
        used = min(r.shape[0], round(360.0 / scan.increment_deg))
        r = r[:used]
        beams = self._beams(float(scan.increment_deg), float(scan.angle_offset_deg), used)
        self.laser[beams] = np.where(np.isfinite(r) & (r < scan.max_m), np.minimum(r / self.unit_m, self.view),
                                     self.view)
        self.laser_time_s = float(time_s)

    def _on_pois(self, msg: Any) -> None:
        parts = self._parts.setdefault(int(msg.time_usec), [])
        parts.append(msg)
        if len(self._parts) > 4:   # keep the few newest views being assembled
            for stamp in sorted(self._parts)[:-4]:
                del self._parts[stamp]
        if sum(p.count for p in parts) < msg.total:
            return
        ids, xs, ys, rem = [], [], [], []
        for p in sorted(parts, key=lambda q: q.offset):
            n = p.count
            ids += list(p.poi_id[:n])
            xs += list(p.x[:n])
            ys += list(p.y[:n])
            rem += list(p.remaining[:n])
        del self._parts[int(msg.time_usec)]
        self.pois_time_s = msg.time_usec / 1e6
        self._set_pois(np.asarray(ids, np.int64),
                       np.stack([np.asarray(xs, np.float64), np.asarray(ys, np.float64)], -1).reshape(-1, 2),
                       np.asarray(rem, np.float64))

    def _set_pois(self, ids: np.ndarray, pos: np.ndarray, data: np.ndarray) -> None:
        order = np.argsort(ids, kind="stable")
        self.poi_ids = ids[order]
        self.poi_pos = pos[order].reshape(-1, 2)
        self.poi_data = data[order]
        self.poi_ok = np.ones(ids.shape[0], bool)

    def _on_team_state(self, msg: Any) -> None:
        j = int(msg.mate_system) - 1
        if not 0 <= j < self.n_uav or j == self.index:
            return
        sample_s = msg.time_usec / 1e6
        if sample_s < self.mates_time_s[j]:
            self.tracker.stale += 1
            return      # an older copy overtaken by a newer one: the filter holds a later state
        self.tracker.update(j, sample_s, (msg.x, msg.y), (msg.vx, msg.vy))
        self.heard_step = self.t
        self._pos_when_heard[:] = self.pos
        self.mates_time_s[j] = sample_s
        self.mates_pos[j] = (msg.x, msg.y)
        self.mates_alt[j] = msg.z
        self.mates_vel_unit_s[j] = (msg.vx, msg.vy)
        self.mates_vel[j] = self.mates_vel_unit_s[j] * self.step_s
        self.mates_batt[j] = msg.battery if math.isfinite(msg.battery) else 1.0
        self.mates_role[j] = ROLE_CUAV if msg.role == ROLE_CUAV else ROLE_MUAV
        self.mates_ok[j] = bool(msg.alive)
        if j < self.n_muav:
            self.team_energy[j] = (msg.energy_remaining, msg.energy_charged)
            self.team_ok[j] = bool(msg.alive)

    def team_link(self) -> np.ndarray:
        """(3,) the team link as this UAV knows it, ``[rendezvous, dx, dy]`` (``Observation.link``'s
        row, read by the shield's rendezvous): 1 once a mate has been heard and none for
        ``LINK_SILENT_STEPS`` mission steps, with the offset in units to the rendezvous point: the
        nearest CUAV mate's last reported position (a MUAV; no CUAV mate known: zeros, no
        rendezvous) or where this UAV was when it last heard a mate (a CUAV). Zeros while the
        link is live. The array is reused by the next call: copy to keep."""
        out = self._link
        out[:] = 0.0
        if self.heard_step == -math.inf or self.t - self.heard_step < LINK_SILENT_STEPS:
            return out
        if self.role == "cuav":
            out[:] = (1.0, *(self._pos_when_heard - self.pos))
            return out
        cuavs = np.flatnonzero(self.mates_ok & (self.mates_role == ROLE_CUAV))
        if len(cuavs):
            offsets = self.mates_pos[cuavs] - self.pos
            out[:] = (1.0, *offsets[np.argmin(np.hypot(offsets[:, 0], offsets[:, 1]))])
        return out

    def step_ready(self, after_step: int) -> int | None:
        """The mission step of the last HGAM_MISSION_STATUS when it is later than ``after_step``
        and the lasers (and, for a MUAV, the PoIs) held are stamped no earlier than it: the whole
        step's perception has arrived (the simulator pushes the three together, the status last).
        None otherwise: ask for what is missing."""
        st = self.status
        if st is None or st.step <= after_step:
            return None
        stamp_s = st.time_usec / 1e6
        if not self.laser_time_s >= stamp_s or (self.role == "muav" and not self.pois_time_s >= stamp_s):
            return None
        return int(st.step)

    def _on_status(self, msg: Any) -> None:
        self.status = msg
        self._set_status(msg.step, msg.alive, msg.energy_remaining, msg.energy_charged, msg.energy_consumed)

    def _set_status(self, step: int, alive: bool, remaining: float, charged: float, consumed: float) -> None:
        self.t = float(step)
        self.alive = bool(alive)
        if self.role == "muav":
            self.energy[:] = (remaining, charged, consumed)
            self.team_energy[self.index] = (remaining, charged)
            self.team_ok[self.index] = bool(alive)

    def take_payload(self, payload: MissionPayload) -> None:
        """A mission payload handed over directly (a mission world inside the agent): what
        HGAM_MISSION_STATUS and HGAM_POIS_IN_VIEW carry."""
        self._set_status(payload.step, payload.alive, payload.energy_remaining, payload.energy_charged,
                         payload.energy_consumed)
        if self.role == "muav":
            v = payload.pois
            self._set_pois(np.asarray(v.ids, np.int64), np.asarray(v.pos, np.float64),
                           np.asarray(v.remaining, np.float64))
        self.counts["payload"] = self.counts.get("payload", 0) + 1

    # ------------------------------------------------------------------ the observation

    def observe(self, now_s: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The actor's input now: observation (D,) float32, local graph (S, Dn) float32 and its
        mask (S,) bool (:func:`~hgam_fly.world.observation.graph_shape`), views of internal buffers
        (copy to keep). ``now_s`` (vehicle clock, s): predict team mates to this time (their
        Kalman filters' predictions, also left in ``pred_pos`` / ``pred_vel_unit_s``); None: their
        filters' latest states."""
        p = self.params
        if self.role == "muav":
            self.team_energy[self.index] = self.energy[:2]
            self.team_ok[self.index] = self.alive
        pred, pred_vel = self.pred_pos, self.pred_vel_unit_s
        t_pos, t_vel = self.tracker.predict(now_s if now_s is not None else -math.inf)
        known = self.tracker.known[:, None]
        pred[:] = np.where(known, t_pos, self.mates_pos)
        pred_vel[:] = np.where(known, t_vel, self.mates_vel_unit_s)
        pred[self.index] = self.pos
        pred_vel[self.index] = self.vel / self.step_s
        self._step_velocities()
        team_pos = pred[: self.n_muav]
        self._mates_chg[: self.n_muav] = self.team_energy[:, 1] / p.battery_max
        own_vel = self._pred_vel[self.index]
        if self.role == "muav":
            self._encode_muav(self.obs, self.graph, self.graph_mask, p, self.laser, self.pos, own_vel, self.t,
                              self.energy, pred, self._pred_vel, self.mates_batt, self._mates_chg, self.mates_role,
                              self.mates_ok, self.poi_pos, self.poi_data, self.poi_ok, self.visited, self._scratch_f,
                              self._scratch_i)
        else:
            self._encode_cuav(self.obs, self.graph, self.graph_mask, p, self.laser, self.pos, own_vel, self.t,
                              pred, self._pred_vel, self.mates_batt, self._mates_chg, self.mates_role,
                              self.mates_ok, np.ascontiguousarray(team_pos), self.team_energy, self.team_ok,
                              self.visited, self._scratch_f, self._scratch_i)
        return self.obs, self.graph, self.graph_mask

    def _step_velocities(self) -> None:
        """Each UAV's velocity as the world defines it (``state.vel``: the displacement over the
        last world step, units per step) into ``_pred_vel``, from the positions at the last two
        mission steps observed (own: measured; mates: their filters' predictions at the
        observation times); a row without both (the first step, a mate just heard of) takes the
        velocity reported now. On the first observation of a new step the MUAVs' positions then
        also mark the coverage map, as the world marks it once a step with the positions of
        that step (not every cell a mate's reports pass through between steps)."""
        new_step = self.t > self._step_t[1] and self.has_position   # (not the warm-up's observation)
        if new_step:
            self._step_t[0], self._step_t[1] = self._step_t[1], self.t
        first, last = self._step_t
        gap = last - first if self.t == last and first > -math.inf else 0.0
        own_mark = self.alive if self.role == "muav" else True
        _step_velocities(self.pred_pos, self.pred_vel_unit_s, self.step_s, self.mates_ok, self.tracker.known,
                         self.index, new_step, gap, self._step_pos, self._step_ok, self.n_muav, own_mark,
                         self.visited, self.params.width, self.params.height, self._pred_vel)

    def same_layer_mates(self, tolerance: float) -> np.ndarray:
        """Indices of known, alive mates whose altitude is within ``tolerance`` units of ours."""
        if not math.isfinite(self.alt):
            return np.zeros(0, np.int64)
        near = self.mates_ok & (np.abs(self.mates_alt - self.alt) <= tolerance)
        return np.flatnonzero(near)
