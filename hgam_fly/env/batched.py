"""The batched environment: B worlds of one profile stepped together, with auto-reset.

    env = BatchedEnv(load_profile("paper-2m1c"), num_envs=1024, seed=0)
    obs = env.reset()
    result = env.step(actions)          # actions (B, U, 2) in [-1, 1]

Observations (:class:`Observation`): ``muav`` (B, M, Dm) and ``cuav`` (B, C, Dc) float32, laid out
as ``env.specs`` says; ``graph`` (B, U, 2, Dn) / ``graph_mask`` (B, U, 2), the HGAM actor's local
graph (closest MUAV, closest CUAV in view); ``alive`` (B, U); ``link`` (B, U, 3), the team link as each
UAV knows it during a ``link_dropout`` event, for the shield's rendezvous.

Episodes are seeded one by one: the ``k``-th episode this env starts uses
:func:`~hgam_fly.world.layout.training_episode_seed` ``(seed, k)``; ``reset(seeds=...)`` starts
chosen episodes instead (evaluation). The same seeds give bit-identical episodes.

With ``auto_reset=True`` a world that ends starts its next episode at once; the step's result
then carries the ended episodes' last observations in ``final`` (one row per world listed in
``final_envs``) and their metrics in ``episodes``.
With ``auto_reset=False`` an ended world stays frozen until the next ``reset``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hgam_fly.dynamics.motion import check_actions, make_motion
from hgam_fly.errors import EnvUsageError
from hgam_fly.profile import LinkDropoutEvent, NewPoisEvent, ObstacleEvent, Profile, UavLostEvent, WindEvent
from hgam_fly.world.layout import (
    episode_rng,
    points_clearance,
    sample_layout,
    training_episode_seed,
)
from hgam_fly.world.metrics import batch_episode_metrics
from hgam_fly.world.observation import LINK_SILENT_STEPS, learner_sizes, mark_cells
from hgam_fly.world.step import (
    TERMS,
    World,
    allocate_out,
    allocate_scratch,
    allocate_state,
    light_rules,
    observe_worlds,
    step_world_rules,
    step_worlds,
    step_worlds_rules,
)


@dataclass
class Observation:
    muav: np.ndarray        # (B, M, Dm) float32
    cuav: np.ndarray        # (B, C, Dc) float32
    graph: np.ndarray       # (B, U, 2, Dn) float32
    graph_mask: np.ndarray  # (B, U, 2) bool
    alive: np.ndarray       # (B, U) bool
    # (B, U, 3) float64, the team link as each UAV knows it: [1 while it counts the link silent
    # (hgam_fly.world.observation.LINK_SILENT_STEPS) and has a rendezvous point, else 0; then dx,
    # dy in units to that point] (hgam_fly.baselines.shield)
    link: np.ndarray | None = None


@dataclass
class EpisodeRecord:
    """One finished episode: which world, which seed, how it ended, and its metrics."""

    env: int
    seed: int
    length: int
    terminated: bool
    cause: str              # "collision", "depleted" or "time limit"
    metrics: dict[str, float]
    returns: np.ndarray     # (U,) undiscounted sum of rewards per UAV


@dataclass
class StepResult:
    obs: Observation        # after auto-reset for worlds that ended
    reward: np.ndarray      # (B, U)
    terminated: np.ndarray  # (B,) collision or depletion
    truncated: np.ndarray   # (B,) step limit
    terms: np.ndarray       # (B, U, len(TERMS)), reward = terms.sum(-1)
    final: Observation | None = None  # last observation of the worlds that ended, rows as in final_envs
    final_envs: np.ndarray | None = None  # (K,) indices of the worlds that ended this step
    episodes: list[EpisodeRecord] = field(default_factory=list)
    info: dict[str, np.ndarray] = field(default_factory=dict)


class BatchedEnv:
    """B worlds of one profile, stepped together."""

    def __init__(self, profile: Profile, num_envs: int = 1, seed: int = 0,
                 motion: str = "kinematic", auto_reset: bool = True, observe: bool = True, first_episode: int = 0,
                 light_compile: bool = False):
        if num_envs < 1:
            raise EnvUsageError(f"num_envs must be at least 1, got {num_envs}.")
        if not 0 <= int(seed) < 2**20:
            raise EnvUsageError(f"the run seed must be in [0, 2**20) so runs never share episodes, got {seed}.")
        self.profile = profile
        self.num_envs = num_envs
        self.seed = int(seed)
        self.auto_reset = auto_reset
        # observe=False: the rules alone, no lasers, observations or rewards (obs None, rewards 0),
        # for a world whose UAVs sense and decide for themselves; its kernels compile in seconds
        self.observe = observe
        # light_compile: for one world stepped from outside (the mission world), draw layouts with
        # the layout kernel's Python source and step the rules with the rules kernel's Python
        # source (step.light_rules). The same state, and seconds less to compile on a first
        # run: that world resets once, and its rules cost tens of microseconds a step either way.
        self.light_compile = light_compile
        self._rules_one = light_rules() if light_compile else step_world_rules
        self.world = World(profile)
        self.specs = self.world.specs
        self.motion = make_motion(motion, profile)
        self.state = allocate_state(profile, num_envs)
        self.out = allocate_out(profile, num_envs)
        self.scratch = allocate_scratch(profile, num_envs)
        self.n_muav, self.n_cuav = profile.team.muavs, profile.team.cuavs
        self.n_uav = profile.team.size
        self.altitudes = (np.linspace(*profile.world.altitude, self.n_uav) if self.n_uav > 1
                          else np.array([profile.world.altitude[0]]))
        self._rngs: list[np.random.Generator | None] = [None] * num_envs
        self.episode_seed = np.zeros(num_envs, np.int64)
        # the run's training episodes this env draws start at its first_episode-th (a rollout
        # worker of a run takes its own block, see hgam_fly.learning.rollouts)
        self._started = int(first_episode)
        self._was_reset = False
        self._done = np.ones(num_envs, bool)
        self._returns = np.zeros((num_envs, self.n_uav))
        self._all = np.arange(num_envs, dtype=np.int64)
        # wind (events): mean drift (B, 2) units per step until step _wind_until, plus a gust (B, 2)
        # that relaxes over _gust_steps with stationary std _gust_std; only the kinematic step drifts
        self._wind = np.zeros((num_envs, 2))
        self._gust = np.zeros((num_envs, 2))
        self._gust_std = np.zeros(num_envs)
        self._gust_steps = np.ones(num_envs)
        self._wind_until = np.zeros(num_envs, np.int64)
        self._drifts = motion == "kinematic"
        # team-link dropout (events): its first step, and which UAVs were alive then (the team as
        # the link last told it, for the rendezvous points of Observation.link)
        self._link_from = np.zeros(num_envs, np.int64)
        self._link_alive = np.zeros((num_envs, self.n_uav), bool)

    # --- public API --------------------------------------------------------------------
    def reset(self, seeds: list[int] | np.ndarray | None = None) -> Observation | None:
        """Start an episode in every world; ``seeds`` (B,) picks them (else the run's stream)."""
        if seeds is not None:
            seeds = np.asarray(seeds).reshape(-1)
            if seeds.dtype.kind not in "iu" or (seeds < 0).any() or (seeds >= 2**63).any():
                raise EnvUsageError(f"episode seeds must be integers in [0, 2**63), got {seeds[:4].tolist()}...")
            seeds = seeds.astype(np.int64)
            if seeds.shape != (self.num_envs,):
                raise EnvUsageError(f"reset needs one seed per world ({self.num_envs}), got {seeds.shape[0]}.")
        for b in range(self.num_envs):
            self._reset_world(b, None if seeds is None else int(seeds[b]))
        self._observe(self._all)
        self._done[:] = False
        self._was_reset = True
        return self._observation()

    def step(self, actions: np.ndarray) -> StepResult:
        """Advance every running world by one step. actions (B, U, 2), finite, in [-1, 1]."""
        if not self._was_reset:
            raise EnvUsageError("step() was called before reset(); call env.reset() first.")
        actions = check_actions(actions, (self.num_envs, self.n_uav, 2))
        envs = self._all[~self._done]
        s = self.state
        self._apply_events(envs)
        prev = s.pos.copy()
        moved = self.motion.move(s, actions, envs)
        if self._drifts:
            self._blow(envs)
        if self.observe:
            step_worlds(s, prev, moved, self.world.rules, self.world.obs, self.world.dirs, envs, self.out,
                        self.scratch)
        else:
            out = self.out
            out.reward[envs] = 0.0
            out.terms[envs] = 0.0
            if len(envs) == 1:     # one world (the mission world): no loop kernel to compile
                self._rules_one(s, int(envs[0]), prev, moved, self.world.rules, out, self.scratch)
            else:
                step_worlds_rules(s, prev, moved, self.world.rules, envs, out, self.scratch)
        out = self.out
        running = np.zeros(self.num_envs, bool)
        running[envs] = True
        reward = np.where(running[:, None], out.reward, 0.0)
        self._returns += reward
        alive = s.alive
        collided = (out.collided & alive).any(1) & running
        depleted = (out.depleted & alive[:, : self.n_muav]).any(1) & running
        terminated = collided | depleted
        truncated = running & ~terminated & (s.t >= self.profile.world.max_steps)
        ended = np.flatnonzero(terminated | truncated)
        result = StepResult(
            obs=None, reward=reward, terminated=terminated, truncated=truncated,
            terms=np.where(running[:, None, None], out.terms, 0.0),
            info={"collected": out.collected.copy(), "stored": out.stored.copy(),
                  "wasted": out.wasted.copy(), "charge_target": out.target.copy(),
                  "dilemma": out.dilemma.copy(), "moved": moved,
                  # (B, M) the MUAVs that ran dry this step (their world's episode ends)
                  "depleted": out.depleted & alive[:, : self.n_muav] & running[:, None]},
        )
        if len(ended):
            result.final = self._observation(ended)
            result.final_envs = ended
            result.episodes = self._records(ended, terminated, collided, depleted)
            self._done[ended] = True
            if self.auto_reset:
                for b in ended:
                    self._reset_world(int(b), None)
                self._observe(ended.astype(np.int64))
                self._done[ended] = False
        result.obs = self._observation()
        return result

    @property
    def done(self) -> np.ndarray:
        """(B,) True for worlds whose episode has ended and that wait for a reset."""
        return self._done.copy()

    @property
    def obs_sizes(self) -> dict[str, int]:
        """``muav``/``cuav`` observation sizes, the local graph's ``slots`` and ``node`` features."""
        return learner_sizes(self.profile)

    @property
    def layout(self) -> str:
        """The observation layout, ``"slots"`` or ``"set"`` (``observation.layout`` of the profile)."""
        return self.profile.observation.layout

    # --- internals --------------------------------------------------------------------
    def _observe(self, envs: np.ndarray) -> None:
        if self.observe:
            observe_worlds(self.state, self.world.rules, self.world.obs, self.world.dirs, envs, self.out, self.scratch)

    def _observation(self, rows: np.ndarray | None = None) -> Observation | None:
        if not self.observe:
            return None
        o = self.out
        if rows is None:
            return Observation(o.obs_muav.copy(), o.obs_cuav.copy(), o.graph.copy(),
                               o.graph_mask.copy(), self.state.alive.copy(), self._link(self._all))
        return Observation(o.obs_muav[rows], o.obs_cuav[rows], o.graph[rows], o.graph_mask[rows],
                           self.state.alive[rows], self._link(rows))

    def _link(self, rows: np.ndarray) -> np.ndarray:
        """(len(rows), U, 3) :attr:`Observation.link` of the worlds ``rows``: from
        ``LINK_SILENT_STEPS`` steps after the last step a mate was heard (the one before the
        dropout) to its end, a CUAV's offset to where it was when the link dropped, a MUAV's to the
        nearest CUAV that was alive then, as the link last placed it (a MUAV of a team with no such
        CUAV has no rendezvous: zeros; a UAV lost since the drop is flagged too, and never flies)."""
        s, m = self.state, self.n_muav
        out = np.zeros((len(rows), self.n_uav, 3))
        t = s.t[rows]
        for i in np.flatnonzero((t < s.link_until[rows]) & (t >= self._link_from[rows] - 1 + LINK_SILENT_STEPS)):
            b = rows[i]
            out[i, m:, 0] = 1.0
            out[i, m:, 1:] = s.stale_pos[b, m:] - s.pos[b, m:]
            cuavs = np.flatnonzero(self._link_alive[b, m:]) + m
            if len(cuavs) == 0:
                continue
            out[i, :m, 0] = 1.0
            to_cuav = s.stale_pos[b, cuavs][None, :, :] - s.pos[b, :m, None, :]       # (M, C alive, 2)
            nearest = np.argmin(np.linalg.norm(to_cuav, axis=-1), axis=1)
            out[i, :m, 1:] = to_cuav[np.arange(m), nearest]
        return out

    def _records(self, ended: np.ndarray, terminated, collided, depleted) -> list[EpisodeRecord]:
        s = self.state
        metrics = batch_episode_metrics(
            s.poi_data0[ended], s.poi_data[ended], s.poi_on[ended], s.e_init[ended], s.e_con[ended],
            s.e_chg[ended], s.c_active[ended], s.t[ended], self.profile.energy.battery_max,
        )
        records = []
        for k, b in enumerate(ended.tolist()):
            cause = "collision" if collided[b] else ("depleted" if depleted[b] else "time limit")
            records.append(EpisodeRecord(b, int(self.episode_seed[b]), int(s.t[b]), bool(terminated[b]), cause,
                                         {name: float(v[k]) for name, v in metrics.items()},
                                         self._returns[b].copy()))
        return records

    def _reset_world(self, b: int, seed: int | None) -> None:
        if seed is None:
            seed = training_episode_seed(self.seed, self._started)
        self._started += 1
        self.episode_seed[b] = seed
        rng = episode_rng(seed)
        self._rngs[b] = rng
        lay = sample_layout(self.profile, rng, python=self.light_compile)
        s, p = self.state, self.profile
        kc, kb = len(lay.cylinders), len(lay.boxes)
        s.pos[b] = lay.start
        s.vel[b] = 0.0
        s.alive[b] = True
        s.poi_pos[b] = lay.poi_pos
        s.poi_data0[b] = lay.poi_data
        s.poi_data[b] = lay.poi_data
        s.poi_appear[b] = lay.poi_appear
        s.poi_on[b] = lay.poi_appear == 0
        s.cyl[b] = 0.0
        s.cyl_on[b] = False
        s.cyl[b, :kc] = lay.cylinders
        s.cyl_on[b, :kc] = True
        s.box[b] = 0.0
        s.box_on[b] = False
        s.box[b, :kb] = lay.boxes
        s.box_on[b, :kb] = True
        s.e_rem[b] = p.energy.battery_initial
        s.e_init[b] = p.energy.battery_initial
        s.e_chg[b] = 0.0
        s.e_con[b] = 0.0
        s.c_stored[b] = 0.0
        s.c_wasted[b] = 0.0
        s.c_active[b] = 0
        s.collected[b] = 0.0
        s.t[b] = 0
        s.hist[b] = 0.0
        s.n_hist[b] = 0
        s.target_poi[b] = -1
        s.visited[b] = False
        s.link_until[b] = 0
        self._wind_until[b] = 0
        self._gust[b] = 0.0
        mark_cells(s.visited[b], lay.start[: self.n_muav], np.ones(self.n_muav, bool), *p.world.size[:2])
        self._returns[b] = 0.0

    def _apply_events(self, envs: np.ndarray) -> None:
        if not self.profile.events:
            return
        s = self.state
        next_step = s.t[envs] + 1
        for event in self.profile.events:
            for b in envs[next_step == event.step]:
                self._apply_event(int(b), event)

    def _apply_event(self, b: int, event) -> None:
        s = self.state
        if isinstance(event, NewPoisEvent):
            s.poi_on[b] |= s.poi_appear[b] == event.step
        elif isinstance(event, UavLostEvent):
            role, index = event.uav.split("_")
            j = int(index) + (0 if role == "muav" else self.n_muav)
            s.alive[b, j] = False
            s.vel[b, j] = 0.0
        elif isinstance(event, ObstacleEvent):
            self._place_obstacle(b, event)
        elif isinstance(event, WindEvent):
            angle = (np.deg2rad(event.direction_deg) if event.direction_deg is not None
                     else self._rngs[b].uniform(0.0, 2.0 * np.pi))
            self._wind[b] = event.speed * np.array([np.cos(angle), np.sin(angle)])
            self._gust[b] = 0.0
            self._gust_std[b], self._gust_steps[b] = event.gust, event.gust_steps
            self._wind_until[b] = np.iinfo(np.int64).max if event.duration is None else event.step + event.duration
        elif isinstance(event, LinkDropoutEvent):
            s.link_until[b] = event.step + event.duration
            self._link_from[b], self._link_alive[b] = event.step, s.alive[b]
            s.stale_pos[b], s.stale_vel[b] = s.pos[b], s.vel[b]
            s.stale_rem[b], s.stale_chg[b] = s.e_rem[b], s.e_chg[b]

    def _blow(self, envs: np.ndarray) -> None:
        """The wind's drift on this step's kinematic moves: mean plus gust, on every alive UAV of the
        worlds in ``envs`` where it blows (step numbers as the events': the step being taken)."""
        s = self.state
        step = s.t + 1
        for b in envs[(step[envs] < self._wind_until[envs]) & (self._wind_until[envs] > 0)]:
            drift = self._wind[b] + self._gust[b]
            alive = s.alive[b]
            s.pos[b, alive] += drift
            s.vel[b, alive] += drift
            if self._gust_std[b] > 0:
                # Ornstein-Uhlenbeck: relaxes over gust_steps, stationary std gust_std
                k = 1.0 / self._gust_steps[b]
                noise = self._rngs[b].standard_normal(2)
                self._gust[b] += -k * self._gust[b] + self._gust_std[b] * np.sqrt(2.0 * k) * noise

    def _place_obstacle(self, b: int, event: ObstacleEvent) -> None:
        s, p = self.state, self.profile
        rng = self._rngs[b]
        width, height, _ = p.world.size
        size = event.size
        alive_pos = s.pos[b][s.alive[b]]
        keep_off = p.obstacles.clearance_from_start + p.uav.radius
        if event.at is not None:
            cx, cy = event.at
        else:
            # Anywhere it neither swallows a UAV nor buries PoIs that still hold data: an obstacle
            # that appears is a surprise to avoid, not an instant collision or lost data. If no
            # such place turns up in 1000 draws, the draw that kept farthest from both is used.
            pois = s.poi_pos[b][s.poi_on[b] & (s.poi_data[b] > 0)]
            best, best_score = None, -np.inf
            for _ in range(1000):
                cx, cy = rng.uniform(size, width - size), rng.uniform(size, height - size)
                shape = np.array([[cx, cy, size]]) if event.shape == "cylinder" else np.zeros((0, 3))
                boxes = np.array([[cx, cy, size, size]]) if event.shape == "box" else np.zeros((0, 4))
                # initial=inf: with every UAV lost, any place will do (and min() of nothing raises).
                score = min(points_clearance(alive_pos, shape, boxes).min(initial=np.inf) - keep_off,
                            points_clearance(pois, shape, boxes).min(initial=np.inf) - p.pois.clearance)
                if score > best_score:
                    best, best_score = (cx, cy), score
                if score >= 0:
                    break
            cx, cy = best
        if event.shape == "cylinder":
            k = int(np.argmin(s.cyl_on[b]))
            s.cyl[b, k] = (cx, cy, size)
            s.cyl_on[b, k] = True
        else:
            k = int(np.argmin(s.box_on[b]))
            s.box[b, k] = (cx, cy, size, size)
            s.box_on[b, k] = True


__all__ = ["TERMS", "BatchedEnv", "EpisodeRecord", "Observation", "StepResult"]
