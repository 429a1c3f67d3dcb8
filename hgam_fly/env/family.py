"""Batched worlds of a mission family: every mission drawn anew, all padded to one team.

    env = FamilyEnv(load_family("generalist"), num_envs=16, seed=0)
    obs = env.reset()                       # arrays as BatchedEnv's, for the family's largest team
    res = env.step(actions)                 # actions (B, M + C, 2) for the padded team

The ``num_envs`` worlds are split into ``groups`` of a few worlds; each group is a
:class:`~hgam_fly.env.batched.BatchedEnv` on one mission drawn from the family (team, PoIs,
obstacles, workspace, events). A group runs its episodes together: a world whose episode has
ended waits, all of its UAVs not alive, until the others of its group end too; the group then
draws its next mission and starts fresh training episodes. Groups of two worlds keep the wait
short and the missions varied.

Observations, rewards and actions are padded to the family's largest team (``M`` MUAVs, ``C``
CUAVs, ``S = M + C - 1`` node slots): a group of a smaller team fills its first MUAV and first
CUAV rows, and the rest are zero and never ``alive``, so learners count them for nothing. The
draws and the training episodes come from the run's seed alone: a group's ``r``-th mission is
drawn from ``(seed, group, r)`` and its worlds take the next episodes of the run's stream.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from itertools import pairwise

import numpy as np

from hgam_fly.env.batched import BatchedEnv, EpisodeRecord, Observation, StepResult
from hgam_fly.errors import EnvUsageError
from hgam_fly.family import Family
from hgam_fly.world.observation import learner_sizes, observation_specs

OBSERVATION_FIELDS = tuple(f.name for f in fields(Observation))


@dataclass
class _Group:
    rows: slice                     # the group's worlds in the padded batch
    index: int
    missions: int = 0               # missions drawn so far
    env: BatchedEnv | None = None
    obs: Observation | None = None  # its last (unpadded) observation
    policies: dict = field(default_factory=dict)   # per-group policies of a FamilyPolicy


class FamilyEnv:
    """``num_envs`` worlds of ``family``'s missions in ``groups`` groups; see the module docstring."""

    def __init__(self, family: Family, num_envs: int = 16, seed: int = 0, groups: int | None = None,
                 first_episode: int = 0, fixed_seeds: np.ndarray | None = None):
        # fixed_seeds (B,): one world per group, group g flies the one mission and episode of seed
        # fixed_seeds[g] (validation and evaluation), then waits
        self.fixed = None if fixed_seeds is None else np.asarray(fixed_seeds, np.int64).reshape(-1)
        if self.fixed is not None:
            num_envs = groups = len(self.fixed)
        groups = groups if groups is not None else max(1, num_envs // 2)
        if num_envs < 1 or not 1 <= groups <= num_envs:
            raise EnvUsageError(f"a family env needs num_envs >= 1 and 1 <= groups <= num_envs; "
                                f"got num_envs={num_envs}, groups={groups}.")
        self.family = family
        self.profile = family.padded_profile()
        self.specs = observation_specs(self.profile)
        self.num_envs = num_envs
        self.seed = int(seed)
        self.n_muav, self.n_cuav = self.profile.team.muavs, self.profile.team.cuavs
        self.n_uav = self.n_muav + self.n_cuav
        self.layout = "set"
        bounds = np.linspace(0, num_envs, groups + 1).round().astype(int)
        self.groups = [_Group(slice(int(a), int(b)), g) for g, (a, b) in enumerate(pairwise(bounds))]
        self._started = int(first_episode)       # training episodes drawn so far (checkpointed)
        self._waiting = np.zeros(num_envs, bool)
        self._was_reset = False
        sz = learner_sizes(self.profile)
        self._slots, self._node = sz["slots"], sz["node"]

    # --- public API --------------------------------------------------------------------
    @property
    def obs_sizes(self) -> dict[str, int]:
        return learner_sizes(self.profile)

    def reset(self) -> Observation:
        """Draw a mission for every group and start its episodes."""
        for g in self.groups:
            self._new_mission(g)
        self._waiting[:] = False
        self._was_reset = True
        return self._padded()

    def step(self, actions: np.ndarray) -> StepResult:
        """Advance every running world one step; ``actions`` (B, M + C, 2) for the padded team
        (rows of absent UAVs and of waiting worlds are ignored)."""
        if not self._was_reset:
            raise EnvUsageError("step() was called before reset(); call env.reset() first.")
        actions = np.asarray(actions, dtype=np.float64)
        if actions.shape != (self.num_envs, self.n_uav, 2):
            raise EnvUsageError(f"actions must have shape {(self.num_envs, self.n_uav, 2)}, got {actions.shape}.")
        b = self.num_envs
        reward = np.zeros((b, self.n_uav))
        terminated, truncated = np.zeros(b, bool), np.zeros(b, bool)
        depleted = np.zeros((b, self.n_muav), bool)
        finals: list[tuple[np.ndarray, Observation]] = []
        episodes: list[EpisodeRecord] = []
        for g in self.groups:
            env, rows = g.env, g.rows
            m, c = env.n_muav, env.n_cuav
            own = self._own_columns(m, c)
            res = env.step(np.clip(np.nan_to_num(actions[rows][:, own]), -1.0, 1.0))
            reward[rows, own] = res.reward
            terminated[rows], truncated[rows] = res.terminated, res.truncated
            depleted[rows, :m] = res.info["depleted"]
            g.obs = res.obs
            if res.final_envs is not None:
                finals.append((res.final_envs + rows.start, self._pad(res.final, m, c)))
                for ep in res.episodes:
                    episodes.append(self._record(ep, rows.start, m, c))
                self._waiting[rows.start + res.final_envs] = True
        result = StepResult(obs=None, reward=reward, terminated=terminated, truncated=truncated,
                            terms=np.zeros((b, self.n_uav, 0)), episodes=episodes, info={"depleted": depleted})
        if finals:
            result.final_envs = np.concatenate([f[0] for f in finals])
            result.final = Observation(*(np.concatenate([getattr(f[1], k) for f in finals])
                                         for k in OBSERVATION_FIELDS))
        for g in self.groups:
            if self.fixed is None and self._waiting[g.rows].all():
                self._new_mission(g)
                self._waiting[g.rows] = False
        result.obs = self._padded()
        return result

    def group_of(self, env_index: int) -> _Group:
        for g in self.groups:
            if g.rows.start <= env_index < g.rows.stop:
                return g
        raise IndexError(env_index)

    # --- internals --------------------------------------------------------------------
    @property
    def done(self) -> np.ndarray:
        """(B,) True for worlds waiting: for the rest of their group, or (fixed seeds) for good."""
        return self._waiting.copy()

    def _new_mission(self, g: _Group) -> None:
        n = g.rows.stop - g.rows.start
        if self.fixed is not None:
            seed = int(self.fixed[g.index])
            profile = self.family.draw(mission_rng(seed))
            g.env = BatchedEnv(profile, num_envs=1, seed=self.seed, auto_reset=False)
            g.obs = g.env.reset(seeds=[seed])
        else:
            rng = np.random.default_rng([self.seed, g.index, g.missions, 0x46414D])
            g.env = BatchedEnv(self.family.draw(rng), num_envs=n, seed=self.seed, auto_reset=False,
                               first_episode=self._started)
            self._started += n
            g.obs = g.env.reset()
        g.missions += 1
        g.policies.clear()

    def _own_columns(self, m: int, c: int) -> np.ndarray:
        return np.r_[0:m, self.n_muav : self.n_muav + c]

    def _pad(self, obs: Observation, m: int, c: int) -> Observation:
        k = obs.muav.shape[0]
        M, C, U = self.n_muav, self.n_cuav, self.n_uav
        muav = np.zeros((k, M, obs.muav.shape[2]), np.float32)
        cuav = np.zeros((k, C, obs.cuav.shape[2]), np.float32)
        graph = np.zeros((k, U, self._slots, self._node), np.float32)
        mask = np.zeros((k, U, self._slots), bool)
        alive = np.zeros((k, U), bool)
        link = np.zeros((k, U, 3))
        own = self._own_columns(m, c)
        s = obs.graph.shape[2]
        muav[:, :m], cuav[:, :c] = obs.muav, obs.cuav
        graph[:, own, :s], mask[:, own, :s] = obs.graph, obs.graph_mask
        alive[:, own] = obs.alive
        if obs.link is not None:
            link[:, own] = obs.link
        return Observation(muav, cuav, graph, mask, alive, link)

    def _padded(self) -> Observation:
        parts = [self._pad(g.obs, g.env.n_muav, g.env.n_cuav) for g in self.groups]
        out = Observation(*(np.concatenate([getattr(p, k) for p in parts]) for k in OBSERVATION_FIELDS))
        out.alive[self._waiting] = False        # a world waiting for its group counts for nothing
        out.link[self._waiting] = 0.0
        return out

    def _record(self, ep: EpisodeRecord, start: int, m: int, c: int) -> EpisodeRecord:
        returns = np.full(self.n_uav, np.nan)
        returns[self._own_columns(m, c)] = ep.returns
        return EpisodeRecord(env=ep.env + start, seed=ep.seed, length=ep.length, terminated=ep.terminated,
                             cause=ep.cause, metrics={**ep.metrics, "muavs": m, "cuavs": c}, returns=returns)


def mission_rng(seed: int) -> np.random.Generator:
    """The draw of the mission that episode ``seed`` of a family flies (validation, evaluation):
    the same mission and episode for the same seed, whatever else runs beside it."""
    return np.random.default_rng([int(seed), 0x4D4953])


class FamilyPolicy:
    """A batch policy for a :class:`FamilyEnv`, from one made per group's mission:
    ``make(profile)`` (a baseline by name, a teacher) is called for each new mission and acts on
    that group's own unpadded observation; the actions come back padded."""

    def __init__(self, make, name: str = "family"):
        self.make = make
        self.name = name

    def _policy(self, g):
        key = id(g.env)
        pol = g.policies.get(key)
        if pol is None:
            pol = g.policies[key] = self.make(g.env.profile)
            pol.reset(g.env, np.arange(g.env.num_envs))
        return pol

    def reset(self, env: FamilyEnv, envs: np.ndarray) -> None:
        for g in env.groups:
            if g.env is None:            # before the env's first reset: made on the first act
                continue
            local = np.asarray([e - g.rows.start for e in envs if g.rows.start <= e < g.rows.stop], np.int64)
            if len(local):
                self._policy(g).reset(g.env, local)

    def act(self, env: FamilyEnv, obs) -> np.ndarray:
        out = np.zeros((env.num_envs, env.n_uav, 2))
        for g in env.groups:
            own = env._own_columns(g.env.n_muav, g.env.n_cuav)
            out[g.rows][:, own] = 0.0
            acts = self._policy(g).act(g.env, g.obs)
            block = out[g.rows]
            block[:, own] = acts
            out[g.rows] = block
        return out


__all__ = ["FamilyEnv", "FamilyPolicy", "mission_rng"]
