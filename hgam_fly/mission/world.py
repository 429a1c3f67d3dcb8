"""The mission world beside the simulator's vehicles (or an external autopilot's): one world, its rules.

    mission = MissionWorld("paper-2m1c", episode_seed=0)
    fleet = Fleet(mission.n_uav, start_ned_m=mission.start_ned_m(), geofence_ned_m=mission.geofence_ned_m)
    while not mission.episode_done:
        fleet.step(0.02)
        mission.sync(fleet)                     # positions in, world steps when due
    print(mission.metrics)                      # C, omega, upsilon, D, F

A :class:`MissionWorld` is one :class:`~hgam_fly.env.batched.BatchedEnv` world (``num_envs=1``,
``auto_reset=False``) of a profile and an episode seed, moved by the ``external`` motion model
(:mod:`hgam_fly.dynamics.external`): the rules (collection, energy, charging, collisions,
metrics, rewards) are the env's own, never a second copy. What it adds is the mapping between
the vehicles and the world:

- **who**: vehicle ``i`` is UAV ``i`` of the world, MUAVs first (``0 .. M-1``), then CUAVs.
- **where**: NED metres from the sim world file's origin (:class:`~hgam_fly.dynamics.airframe.WorldScale`)
  to mission units: ``x = east_m / unit_m``, ``y = north_m / unit_m``, altitude ``= -down_m / unit_m``.
  The world is 2-D (obstacles span every layer), so it uses ``x, y`` only.
- **when**: one world step is ``step_s`` seconds of simulated time (0.5 s in the ``paper`` world).
  The mission clock starts at the first :meth:`sync` (``on_station_m=None``), or, with
  ``on_station_m``, at the first sync at which every vehicle is within that many metres of its
  altitude layer (the team has taken off and climbed: the paper's episode starts with every UAV
  at its start position on its layer, and the time a sortie spends getting there is not the
  mission's), at the latest ``start_deadline_s`` after the first sync. It takes the vehicles
  where they are then (no energy charged for getting there). Each later sync adds the horizontal path flown
  since the previous sync (summed over control periods, so a vehicle weaving within a step pays
  for its whole path) and steps the world once for every ``step_s`` that has passed since the
  start, with the positions of that sync. A sync that comes late catches up: the first step it
  takes carries the whole path, the others zero distance. Without ``on_station_m`` the time
  spent taking off counts against the mission's ``max_steps``.
- **mission energy** is the world's (``e_rem``, battery units of the profile), not the vehicle's
  physical battery, which the airframe models separately and BATTERY_STATUS reports.

Once the episode ends (collision, an empty mission battery, or ``max_steps``) the world is frozen:
:attr:`record` holds its :class:`~hgam_fly.env.batched.EpisodeRecord`, :attr:`metrics` its five
metrics (before the end, the metrics of the episode so far).

The providers (:meth:`payload_provider`, :meth:`laser_provider`) implement
:mod:`hgam_fly.mission.payload`'s interfaces for the endpoints. Frames and units, as the hgam dialect
defines them: every position, PoI and team-mate state is in the mission frame (mission units,
velocities in units per second); laser ranges are in metres.

- PoIs in view: a MUAV's sensor sees every PoI that has appeared, still holds data, and lies
  within the profile's view range of its latest position, nearest first. A CUAV carries no data
  sensor (its observation has no PoIs): it reports none.
- charging: a CUAV reports GIVING to the MUAV its charger engaged in the last world step (the
  closest in range, the world's rule) with ``charge_rate`` the energy stored there (0 when the
  battery was full and the charge was wasted); a MUAV reports RECEIVING from the CUAV that stored
  the most in it, ``charge_rate`` the total it received.
- alive: a UAV leaves the mission when it is lost (an event), collides, or (a MUAV) runs dry.
- lasers: the world's laser kernel cast at the vehicle's latest position (not the world's last
  step, 0.5 s and up to 2.6 m behind) against the world's obstacles and walls, clipped at the
  view range, scaled to metres and reordered for OBSTACLE_DISTANCE: entry ``j`` points
  ``90 + j * 360/N`` degrees clockwise from north (entry 0 east), i.e. world beam ``-j mod N``.
"""

from __future__ import annotations

import math
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numba
import numpy as np

from hgam_fly.dynamics.airframe import WorldScale, load_world_scale
from hgam_fly.dynamics.external import ExternalMotion
from hgam_fly.env.batched import BatchedEnv, EpisodeRecord, StepResult
from hgam_fly.errors import MissionError
from hgam_fly.mission.payload import (
    CHARGING_GIVING,
    CHARGING_IDLE,
    CHARGING_RECEIVING,
    ROLE_CUAV,
    ROLE_MUAV,
    LaserScan,
    MissionPayload,
    PoiView,
    SharedState,
)
from hgam_fly.profile import Profile, load_profile
from hgam_fly.world.geometry import cast_lasers
from hgam_fly.world.metrics import METRICS, batch_episode_metrics

_TIME_EPS_S = 1e-9   # fleet times are whole physics steps; this absorbs float rounding in the division


@dataclass(frozen=True)
class MissionOutcome:
    """Where a mission stands: steps taken, whether and how it ended, its five metrics."""

    profile: str
    episode_seed: int
    steps: int
    max_steps: int
    ended: bool
    cause: str                      # "collision", "depleted", "time limit"; "running" before the end
    metrics: dict[str, float]

    def summary(self) -> str:
        state = self.cause if self.ended else f"stopped while running at step {self.steps}"
        values = "  ".join(f"{name} {self.metrics[name]:.3f}" for name in METRICS)
        return (f"mission {self.profile} (episode seed {self.episode_seed}): {self.steps}/{self.max_steps} steps, "
                f"{state} | {values}")


class MissionWorld:
    """One mission world stepped from outside positions (see the module docstring)."""

    def __init__(self, profile: Profile | str | Path = "paper-2m1c", episode_seed: int = 0, *,
                 world: str | Path | WorldScale = "paper", team: str | None = None,
                 on_station_m: float | None = None, start_deadline_s: float = 120.0, observe: bool = False):
        if isinstance(profile, Profile):
            self.profile = profile.with_team(team) if team is not None else profile
        else:
            self.profile = load_profile(profile, team=team)
        self.scale = world if isinstance(world, WorldScale) else load_world_scale(world)
        self.episode_seed = int(episode_seed)
        # The vehicles' agents sense and decide for themselves: the world steps the rules alone
        # unless ``observe`` (its own observations in env.out, to check an agent's perception against)
        self.env = BatchedEnv(self.profile, num_envs=1, seed=0, motion="external", auto_reset=False, observe=observe,
                              light_compile=True)
        self.motion: ExternalMotion = self.env.motion   # type: ignore[assignment]
        # One throw-away step before the episode starts: the step kernels' first call (loading
        # numba's cache, ~40 ms) then happens here, not inside the simulator's real-time loop.
        self.env.reset(seeds=[self.episode_seed])
        self.motion.set_positions(self.env.state.pos.copy())
        self.env.step(np.zeros((1, self.env.n_uav, 2)))
        self.env.reset(seeds=[self.episode_seed])
        p = self.profile
        self.n_muav, self.n_cuav, self.n_uav = p.team.muavs, p.team.cuavs, p.team.size
        self.step_s = float(self.scale.step_s)
        self.unit_m = float(self.scale.unit_m)
        self.altitudes = np.asarray(self.env.altitudes, dtype=np.float64)   # (U,) units
        self.start_xy = self.env.state.pos[0].copy()                          # (U, 2) units
        self.last: StepResult | None = None
        self.record: EpisodeRecord | None = None
        st = self.env.state
        # The flown episode, world step by world step, for its trajectory figure (see trace()).
        self._trace_pos = [st.pos[0].copy()]
        self._trace_target: list[np.ndarray] = []
        self._trace_stored: list[np.ndarray] = []
        self._cyl0 = st.cyl[0][st.cyl_on[0]].copy()
        self._box0 = st.box[0][st.box_on[0]].copy()
        self._lost = np.full(self.n_uav, -1, np.int64)
        if on_station_m is not None and not on_station_m > 0:
            raise MissionError(f"on_station_m must be a distance > 0 in metres (or None), got {on_station_m!r}.")
        self.on_station_m = on_station_m
        self.start_deadline_s = float(start_deadline_s)
        self.first_sync_s: float | None = None
        self.started_s: float | None = None
        self.time_s = math.nan
        self.pos_xy = self.start_xy.copy()          # (U, 2) units, latest sync
        self.alt = np.zeros(self.n_uav)             # (U,) units, latest sync
        self.vel_xy = np.zeros((self.n_uav, 2))     # (U, 2) units per second, latest sync
        self._path = np.zeros(self.n_uav)           # (U,) units flown since the last world step
        self._out = np.zeros(self.n_uav, bool)      # left the mission (collided / ran dry)
        self._laser = np.zeros(p.sensors.laser_beams)
        n = p.sensors.laser_beams
        self._beam_order = (-np.arange(n)) % n      # OBSTACLE_DISTANCE entry j <- world beam -j mod N
        self.laser_scan(0)     # the laser kernel's first call (its compile on a first run) here too, not in the loop

    # ------------------------------------------------------------------ geometry the vehicles need

    @property
    def altitudes_m(self) -> np.ndarray:
        """(U,) each UAV's altitude layer in metres above the ground: what an agent climbs to."""
        return self.altitudes * self.unit_m

    def start_ned_m(self, airborne: bool = False) -> np.ndarray:
        """(U, 3) the mission layout's start positions in NED metres: on the ground, or with
        ``airborne`` on each UAV's altitude layer (a Fleet starts those flying, in Hold)."""
        return self.scale.to_ned_m(self.start_xy, self.altitudes if airborne else 0.0)

    @property
    def geofence_ned_m(self) -> np.ndarray:
        """(6,) the world's walls and ceiling as the Fleet's geofence box (NED metres)."""
        return self.scale.walls_ned_m(self.profile.world.size)

    # ------------------------------------------------------------------ stepping

    @property
    def episode_done(self) -> bool:
        return bool(self.env.done[0])

    @property
    def step(self) -> int:
        """World steps taken this episode."""
        return int(self.env.state.t[0])

    def sync(self, fleet: Any) -> int:
        """Take every vehicle's position from ``fleet`` (a FleetApi; vehicle i = UAV i) at its
        ``time_s`` and step the world as often as is due. Returns the world steps taken."""
        if fleet.n_vehicles != self.n_uav:
            raise MissionError(
                f"the fleet has {fleet.n_vehicles} vehicles but the mission's team {self.profile.team} has "
                f"{self.n_uav} UAVs; start the fleet with the profile's team (or pass --uavs to both).")
        pos = getattr(fleet, "pos_ned_m", None)
        vel = getattr(fleet, "vel_ned_m_s", None)
        if pos is None or vel is None:
            snaps = [fleet.snapshot(i) for i in range(self.n_uav)]
            pos = np.array([s.pos_ned_m for s in snaps])
            vel = np.array([s.vel_ned_m_s for s in snaps])
        return self.update(float(fleet.time_s), pos, vel)

    def update(self, time_s: float, pos_ned_m: np.ndarray, vel_ned_m_s: np.ndarray | None = None) -> int:
        """The same from raw telemetry: ``pos_ned_m`` (U, 3) and ``vel_ned_m_s`` (U, 3) at ``time_s``
        seconds (shadow mode beside an external autopilot). Returns the world steps taken."""
        pos_ned_m = np.asarray(pos_ned_m, dtype=np.float64)
        if pos_ned_m.shape != (self.n_uav, 3) or not np.isfinite(pos_ned_m).all():
            raise MissionError(
                f"vehicle positions must be finite ({self.n_uav}, 3) NED metres, got shape {pos_ned_m.shape}.")
        if not math.isfinite(time_s):
            raise MissionError(f"the vehicles' time must be finite seconds, got {time_s!r}.")
        xy, alt = self.scale.from_ned_m(pos_ned_m)
        self.time_s = time_s
        self.alt = alt
        if vel_ned_m_s is not None:
            v = np.asarray(vel_ned_m_s, dtype=np.float64)
            self.vel_xy = v[:, [1, 0]] / self.unit_m          # (east, north) = (x, y)
        s = self.env.state
        if self.started_s is None:
            if self.first_sync_s is None:
                self.first_sync_s = time_s
            if not self._on_station(alt, time_s):
                self.pos_xy = xy
                return 0
            # The mission starts here, with the vehicles where they are.
            self.started_s = time_s
            s.pos[0] = np.where(s.alive[0][:, None], xy, s.pos[0])
            self.pos_xy = xy
            return 0
        if self.episode_done:
            self.pos_xy = xy
            return 0
        self._path += np.where(s.alive[0], np.hypot(*(xy - self.pos_xy).T), 0.0)
        self.pos_xy = xy
        due = math.floor((time_s - self.started_s) / self.step_s + _TIME_EPS_S)
        if self.step >= due:
            return 0
        taken = 0
        zeros = np.zeros((1, self.n_uav, 2))
        # One world gains nothing from numba's worker threads, and waiting for them on a busy
        # machine costs milliseconds per step (measured 8 ms with 2 threads vs 0.12 ms with 1,
        # both cores loaded), which a 100 Hz loop cannot afford: step on the calling thread.
        threads = numba.get_num_threads()
        numba.set_num_threads(1)
        try:
            while not self.episode_done and self.step < due:
                self.motion.set_positions(xy[None], self._path[None])
                self._path[:] = 0.0
                self._after(self.env.step(zeros))
                taken += 1
        finally:
            numba.set_num_threads(threads)
        return taken

    # ------------------------------------------------------------------ stepped from records

    def begin(self, time_s: float, xy: np.ndarray, members: np.ndarray | None = None) -> None:
        """Start the mission now, at vehicle time ``time_s``, with the UAVs at ``xy`` (U, 2)
        mission units; UAVs not in ``members`` (U,) bool are out of the mission from the start,
        as if lost. For a world stepped by :meth:`advance` (a team's shadow world) rather than
        by :meth:`update`."""
        s = self.env.state
        if members is not None:
            for j in np.flatnonzero(~np.asarray(members, bool)):
                self.lose(int(j))
        xy = np.asarray(xy, dtype=np.float64).reshape(self.n_uav, 2)
        s.pos[0] = np.where(s.alive[0][:, None], xy, s.pos[0])
        self.pos_xy = s.pos[0].copy()
        self.first_sync_s = time_s if self.first_sync_s is None else self.first_sync_s
        self.started_s = self.time_s = time_s

    def advance(self, xy: np.ndarray, moved: np.ndarray) -> StepResult | None:
        """One world step with every UAV at ``xy`` (U, 2) mission units at its end, having flown
        ``moved`` (U,) units during it. Nothing happens once the episode has ended (None)."""
        if self.started_s is None:
            raise MissionError("advance() before begin(): start the mission first.")
        if self.episode_done:
            return None
        xy = np.asarray(xy, dtype=np.float64).reshape(self.n_uav, 2)
        moved = np.asarray(moved, dtype=np.float64).reshape(self.n_uav)
        if not (np.isfinite(xy).all() and np.isfinite(moved).all()):
            raise MissionError("advance() needs finite positions and distances.")
        threads = numba.get_num_threads()
        numba.set_num_threads(1)
        try:
            self.motion.set_positions(xy[None], np.maximum(moved, 0.0)[None])
            result = self.env.step(np.zeros((1, self.n_uav, 2)))
        finally:
            numba.set_num_threads(threads)
        self.pos_xy = xy.copy()
        self.time_s = self.started_s + self.step * self.step_s
        self._after(result)
        return result

    def lose(self, j: int) -> None:
        """UAV ``j`` leaves the mission now (lost), as a ``uav_lost`` event takes it out."""
        self._check(j)
        s = self.env.state
        s.alive[0, j] = False
        s.vel[0, j] = 0.0
        if self._lost[j] < 0:
            self._lost[j] = len(self._trace_pos)

    def digest(self) -> int:
        """CRC-32 of what the members of a team must agree on: the step, every PoI's data, every
        UAV's energies and whether it is in the mission, the CUAVs' charging counters."""
        s = self.env.state
        h = zlib.crc32(np.int64(s.t[0]).tobytes())
        for a in (s.poi_data[0], s.poi_on[0], s.e_rem[0], s.e_chg[0], s.e_con[0], s.alive[0], s.c_active[0]):
            h = zlib.crc32(np.ascontiguousarray(a).tobytes(), h)
        return h & 0xFFFFFFFF

    def _on_station(self, alt_units: np.ndarray, time_s: float) -> bool:
        """Whether the mission may start now (see ``on_station_m`` in the module docstring)."""
        if self.on_station_m is None or time_s - self.first_sync_s >= self.start_deadline_s:
            return True
        gap_m = np.abs(alt_units - self.altitudes) * self.unit_m
        return bool((gap_m[self.env.state.alive[0]] <= self.on_station_m).all())

    def _after(self, result: StepResult) -> None:
        self.last = result
        out, s = self.env.out, self.env.state
        self._trace_pos.append(s.pos[0].copy())
        self._trace_target.append(result.info["charge_target"][0].copy())
        self._trace_stored.append(result.info["stored"][0].copy())
        self._lost[(~s.alive[0]) & (self._lost < 0)] = len(self._trace_pos) - 1
        self._out |= out.collided[0] & s.alive[0]
        self._out[: self.n_muav] |= out.depleted[0] & s.alive[0, : self.n_muav]
        if result.episodes:
            self.record = result.episodes[0]

    # ------------------------------------------------------------------ outcome

    def trace(self, policy: str):
        """The episode flown so far as an :class:`~hgam_fly.evaluation.trace.EpisodeTrace`."""
        from hgam_fly.evaluation.trace import EpisodeTrace

        s, c = self.env.state, self.n_cuav
        w, h, _ = self.profile.world.size
        rec = self.record
        return EpisodeTrace(
            policy=policy, profile=self.profile.name, seed=self.episode_seed, pos=np.array(self._trace_pos),
            roles=("muav",) * self.n_muav + ("cuav",) * c,
            charge_target=np.array(self._trace_target).reshape(-1, c),
            charge_stored=np.array(self._trace_stored).reshape(-1, c),
            poi_pos=s.poi_pos[0].copy(), poi_data0=s.poi_data0[0].copy(), poi_data=s.poi_data[0].copy(),
            poi_on=s.poi_on[0].copy(), cylinders=s.cyl[0][s.cyl_on[0]].copy(), boxes=s.box[0][s.box_on[0]].copy(),
            cylinders_t0=self._cyl0, boxes_t0=self._box0, size=(float(w), float(h)), lost=self._lost.copy(),
            metrics=self.metrics, cause=rec.cause if rec is not None else "", poi_appear=s.poi_appear[0].copy())

    @property
    def metrics(self) -> dict[str, float]:
        """The paper's five metrics: of the finished episode, else of the episode so far."""
        if self.record is not None:
            return dict(self.record.metrics)
        s = self.env.state
        batch = batch_episode_metrics(s.poi_data0, s.poi_data, s.poi_on, s.e_init, s.e_con, s.e_chg, s.c_active,
                                      np.maximum(s.t, 1), self.profile.energy.battery_max)
        return {name: float(v[0]) for name, v in batch.items()}

    def outcome(self) -> MissionOutcome:
        rec = self.record
        return MissionOutcome(profile=self.profile.name, episode_seed=self.episode_seed, steps=self.step,
                              max_steps=self.profile.world.max_steps, ended=rec is not None,
                              cause=rec.cause if rec is not None else "running", metrics=self.metrics)

    def status(self) -> str:
        """One status line: step, data collected, the MUAVs' mission batteries, who charges whom."""
        s, p = self.env.state, self.profile
        on = s.poi_on[0]
        total = float(s.poi_data0[0][on].sum())
        got = float(s.collected[0].sum())
        frac = got / total if total > 0 else 0.0
        batt = " ".join(f"{e / p.energy.battery_max:.0%}" for e in s.e_rem[0])
        charging = [f"{self.n_muav + k}->{int(t)}" for k, t in enumerate(self.env.out.target[0])
                    if t >= 0 and self.env.out.stored[0, k] > 0]
        return (f"step {self.step}/{p.world.max_steps} | data {got:.1f}/{total:.1f} ({frac:.0%}) | "
                f"mission batteries {batt} | charging {' '.join(charging) or '-'}"
                + (f" | ended: {self.record.cause}" if self.record is not None else ""))

    # ------------------------------------------------------------------ what the vehicles report

    def alive(self, i: int) -> bool:
        """Vehicle ``i`` is still in the mission (not lost, not collided, battery not run dry)."""
        return bool(self.env.state.alive[0, i]) and not bool(self._out[i])

    def pois_in_view(self, i: int) -> PoiView:
        """PoIs vehicle ``i``'s sensor sees now (see the module docstring); empty for a CUAV."""
        if i >= self.n_muav:
            return PoiView()
        s = self.env.state
        d = s.poi_pos[0] - self.pos_xy[i]
        d2 = (d * d).sum(-1)
        view = self.profile.view_range
        ids = np.flatnonzero(s.poi_on[0] & (s.poi_data[0] > 0.0) & (d2 <= view * view))
        ids = ids[np.argsort(d2[ids], kind="stable")]
        return PoiView(ids=ids.astype(np.int64), pos=s.poi_pos[0, ids].copy(), remaining=s.poi_data[0, ids].copy())

    def payload(self, i: int) -> MissionPayload:
        """Vehicle ``i``'s mission payload report (mission frame, battery and data units)."""
        self._check(i)
        s, out, m = self.env.state, self.env.out, self.n_muav
        common = {"step": self.step, "pos_xy": (float(self.pos_xy[i, 0]), float(self.pos_xy[i, 1])),
                  "alive": self.alive(i)}
        if i < m:
            givers = [k for k in range(self.n_cuav) if out.target[0, k] == i]
            rate = float(sum(out.stored[0, k] for k in givers))
            partner = m + max(givers, key=lambda k: out.stored[0, k]) if givers else -1
            return MissionPayload(
                role=ROLE_MUAV, data_collected=float(s.collected[0, i]), energy_remaining=float(s.e_rem[0, i]),
                energy_charged=float(s.e_chg[0, i]), energy_consumed=float(s.e_con[0, i]), charge_rate=rate,
                charging_state=CHARGING_RECEIVING if givers else CHARGING_IDLE, charge_partner=partner,
                pois=self.pois_in_view(i), **common)
        target = int(out.target[0, i - m])
        return MissionPayload(
            role=ROLE_CUAV, charge_rate=float(out.stored[0, i - m]) if target >= 0 else 0.0,
            charging_state=CHARGING_GIVING if target >= 0 else CHARGING_IDLE, charge_partner=target, **common)

    @property
    def link_silent(self) -> bool:
        """True while a team-link dropout of the profile's events lasts (the world's mates are stale)."""
        s = self.env.state
        return bool(s.t[0] < s.link_until[0])

    def shared_state(self, i: int, time_s: float) -> SharedState:
        """What vehicle ``i`` tells its team mates (mission frame; battery as the mission sees it)."""
        self._check(i)
        s = self.env.state
        muav = i < self.n_muav
        return SharedState(
            vehicle=i, time_s=float(time_s),
            pos=(float(self.pos_xy[i, 0]), float(self.pos_xy[i, 1]), float(self.alt[i])),
            vel_xy=(float(self.vel_xy[i, 0]), float(self.vel_xy[i, 1])),
            battery=float(s.e_rem[0, i] / self.profile.energy.battery_max) if muav else 1.0,
            role=ROLE_MUAV if muav else ROLE_CUAV, alive=self.alive(i),
            energy_remaining=float(s.e_rem[0, i]) if muav else math.nan,
            energy_charged=float(s.e_chg[0, i]) if muav else math.nan)

    def laser_scan(self, i: int) -> LaserScan:
        """Vehicle ``i``'s laser ranges in metres, ordered for OBSTACLE_DISTANCE (module docstring)."""
        self._check(i)
        s, rules = self.env.state, self.env.world.rules
        cast_lasers(float(self.pos_xy[i, 0]), float(self.pos_xy[i, 1]), self.env.world.dirs, s.cyl[0], s.cyl_on[0],
                    s.box[0], s.box_on[0], rules.width, rules.height, rules.laser_range, self._laser)
        n = self._laser.shape[0]
        return LaserScan(ranges_m=self._laser[self._beam_order] * self.unit_m, increment_deg=360.0 / n,
                         angle_offset_deg=90.0, max_m=rules.laser_range * self.unit_m, frame=0)

    def payload_provider(self) -> MissionPayloadProvider:
        return MissionPayloadProvider(self)

    def laser_provider(self) -> MissionLaserProvider:
        return MissionLaserProvider(self)

    def _check(self, i: int) -> None:
        if not 0 <= i < self.n_uav:
            raise MissionError(f"vehicle index {i} is out of range: the mission has UAVs 0..{self.n_uav - 1}.")


class MissionPayloadProvider:
    """:class:`hgam_fly.mission.payload.PayloadProvider` backed by a :class:`MissionWorld`.

    The mission payload exists once the mission clock has started (None before: nothing is
    sent). The team radio carries each vehicle's shared state from the first sync on (position
    and velocity as the vehicles climb, the start energies), as a real team's link runs from
    power-on: every agent knows its mates when the mission's first step is observed, as every
    UAV of the batched env does at its first observation."""

    def __init__(self, mission: MissionWorld):
        self.mission = mission

    def payload(self, i: int, time_s: float) -> MissionPayload | None:
        if self.mission.started_s is None:
            return None
        return self.mission.payload(i)

    def shared_state(self, i: int, time_s: float) -> SharedState | None:
        """None before the mission's first sync and while a team-link dropout (the profile's
        ``link_dropout`` event) lasts: the vehicle's state does not reach its mates."""
        if self.mission.first_sync_s is None or self.mission.link_silent:
            return None
        return self.mission.shared_state(i, time_s)


class MissionLaserProvider:
    """:data:`hgam_fly.mission.payload.LaserProvider` backed by a :class:`MissionWorld`."""

    def __init__(self, mission: MissionWorld):
        self.mission = mission

    def __call__(self, i: int, time_s: float) -> LaserScan | None:
        if self.mission.started_s is None:
            return None
        return self.mission.laser_scan(i)


__all__ = ["MissionLaserProvider", "MissionOutcome", "MissionPayloadProvider", "MissionWorld"]
