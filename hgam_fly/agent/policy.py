"""Policies for one flying UAV: a decentralized batch policy seen through a world of one, or exported actors.

    policy = load_agent_policy("greedy", profile, index=0)        # or an exported folder, or "hgam"
    action = policy.act(obs, graph, mask)                         # (2,) heading in [-1, 1]

A batch policy (:mod:`hgam_fly.baselines`) acts on ``(B, U, ...)`` observations; a UAV has only its
own. :class:`OneWorldPolicy` places the UAV's observation in its row of a batch of one world
(the other rows of its role hold copies of it, rows of the other role zeros: a decentralized
policy computes each row from that row alone) and returns that row's action. Only policies that
read nothing but ``obs`` can fly this way (``greedy``, ``random``); ``planner`` plans the
episode's layout before take-off and flies the plan (:class:`PlannerAgentPolicy`).

``greedy`` flies through :class:`GreedyAgentPolicy` instead: the baseline's per-role step
(``GreedyPolicy._muav`` / ``_cuav``, the code its batch ``act`` runs for each role) on this UAV's
row alone, with this UAV's own exploration heading, so a decision computes one role for one UAV
(about 110 us) rather than both roles for a whole team (about 290 us); a test checks both give the
same heading.

Exported actors (``muav.pt`` / ``cuav.pt`` + ``manifest.json``, :mod:`hgam_fly.runtime.actors`)
are called directly with a batch of one, through input tensors that share memory with numpy
buffers held here, in ``torch.inference_mode``. Nothing here imports the training code.
"""

from __future__ import annotations

from pathlib import Path
from typing import Protocol

import numpy as np

from hgam_fly.errors import PolicyError
from hgam_fly.profile import Profile
from hgam_fly.registry import resolve
from hgam_fly.world.observation import graph_shape, observation_specs

OBS_ONLY_POLICIES = ("greedy", "greedy-cover", "random")


class AgentPolicy(Protocol):
    name: str

    def act(self, obs: np.ndarray, graph: np.ndarray, mask: np.ndarray) -> np.ndarray:
        """Heading (2,) in [-1, 1] from one UAV's observation (D,), graph (2, Dn) and mask (2,)."""


class _WorldOfOne:
    """What a decentralized batch policy may read of the env: its size and profile."""

    num_envs = 1

    def __init__(self, profile: Profile):
        self.profile = profile
        self.n_uav = profile.team.size
        self.n_muav, self.n_cuav = profile.team.muavs, profile.team.cuavs


class OneWorldPolicy:
    """A batch policy that reads observations only, run for one UAV (see the module docstring)."""

    def __init__(self, batch_policy, profile: Profile, index: int):
        from hgam_fly.env.batched import Observation

        self._observation = Observation
        self.policy = batch_policy
        self.name = getattr(batch_policy, "name", type(batch_policy).__name__)
        self.index = int(index)
        m, c = profile.team.muavs, profile.team.cuavs
        self.role = "muav" if self.index < m else "cuav"
        self.row = self.index if self.role == "muav" else self.index - m
        specs = observation_specs(profile)
        self.env = _WorldOfOne(profile)
        self.muav = np.zeros((1, m, specs["muav"].size), np.float32)
        self.cuav = np.zeros((1, c, specs["cuav"].size), np.float32)
        self.graph = np.zeros((1, m + c, *graph_shape(profile)), np.float32)
        self.graph_mask = np.zeros((1, m + c, graph_shape(profile)[0]), bool)
        self.alive = np.ones((1, m + c), bool)
        batch_policy.reset(self.env, np.arange(1))

    def act(self, obs: np.ndarray, graph: np.ndarray, mask: np.ndarray) -> np.ndarray:
        rows = self.muav if self.role == "muav" else self.cuav
        rows[0, :] = obs
        self.graph[0, :] = graph
        self.graph_mask[0, :] = mask
        batch = self._observation(self.muav, self.cuav, self.graph, self.graph_mask, self.alive)
        actions = np.asarray(self.policy.act(self.env, batch), dtype=np.float64)
        return actions[0, self.index]


class GreedyAgentPolicy:
    """The greedy baseline (or its stateless ``greedy-cover`` variant) for one UAV: its role's step on
    its own row (see the module docstring)."""

    name = "greedy"

    def __init__(self, profile: Profile, index: int, seed: int = 0, cover: bool = False):
        from hgam_fly.baselines.cover import CoverPolicy
        from hgam_fly.baselines.greedy import GreedyPolicy

        self.policy = CoverPolicy(profile, seed=seed) if cover else GreedyPolicy(profile, seed=seed)
        self.name = self.policy.name
        self.role = "muav" if index < profile.team.muavs else "cuav"
        # (B, M) = (1, 1): the exploration heading and its age of this UAV alone
        self.policy.heading = self.policy._draw((1, 1))
        self.policy.age = np.zeros((1, 1), np.int64)
        self._step = self.policy._muav if self.role == "muav" else self.policy._cuav
        size = observation_specs(profile)[self.role].size
        self._obs = np.zeros((1, 1, size), np.float32)
        self._graph = np.zeros((1, 1, *graph_shape(profile)), np.float32)

    def act(self, obs: np.ndarray, graph: np.ndarray, mask: np.ndarray) -> np.ndarray:
        self._obs[0, 0] = obs
        self._graph[0, 0] = graph
        return np.asarray(self._step(self._obs, self._graph), dtype=np.float64)[0, 0]


class ExportedActorPolicy:
    """Exported actors (one role's actor used), checked against the profile.

    When the folder has the role's ``.npz`` weights (``hgam-fly export`` writes them; the manifest
    holds their sha256), the actor runs in numba from them, checked at load against the
    TorchScript outputs recorded beside the weights, and torch is never imported (~2 s less
    start-up per agent). Otherwise the TorchScript file is loaded, and the numba forward is used
    when it reproduces the module within 1e-5: ~50 µs a decision instead of torch's ~120-500 µs.
    """

    def __init__(self, folder: str | Path, profile: Profile, index: int, name: str | None = None):
        from hgam_fly.baselines.shield import Shield
        from hgam_fly.runtime.actors import read_manifest, verified_file
        from hgam_fly.runtime.numpy_actor import load_numpy_actor

        folder = Path(folder)
        manifest = read_manifest(folder, profile)
        self.role = "muav" if index < profile.team.muavs else "cuav"
        self.name = name or manifest.get("algo", "actor")
        shield = manifest.get("action", {}).get("shield")
        self.shield = None if shield is None else Shield.from_dict(shield)
        size = observation_specs(profile)[self.role].size
        self._slots, self._feats = graph_shape(profile)
        self._obs = np.zeros((1, size), np.float32)
        self._graph = np.zeros((1, self._slots, self._feats), np.float32)
        self._mask = np.zeros((1, self._slots), bool)
        self._fast = None
        self.perception = None
        self.runs_on = "torch"
        if f"{self.role}.npz" in manifest.get("files", {}):
            self._fast = load_numpy_actor(verified_file(folder, manifest, f"{self.role}.npz"))
            self.runs_on = "numba (npz)"
        if self._fast is None:
            self._load_torch(folder, profile, size)

    def _load_torch(self, folder: Path, profile: Profile, size: int) -> None:
        import torch

        from hgam_fly.runtime.actors import load_actors
        from hgam_fly.runtime.numpy_actor import numpy_actor

        self._torch = torch
        self._actor = load_actors(folder, profile).actors[self.role]
        # batch-of-one inputs; the tensors share these buffers' memory
        self._inputs = tuple(torch.from_numpy(x) for x in (self._obs, self._graph, self._mask))
        self._fast = numpy_actor(self._actor, size, self._feats, slots=self._slots)
        self.runs_on = "torch" if self._fast is None else "numba (pt)"

    def bind(self, perception) -> None:
        """The :class:`~hgam_fly.agent.perception.Perception` whose team link (``team_link()``) the
        shield's rendezvous reads at each decision; unbound, the stage never acts."""
        self.perception = perception

    def act(self, obs: np.ndarray, graph: np.ndarray, mask: np.ndarray) -> np.ndarray:
        self._obs[0] = obs
        self._graph[0] = graph
        self._mask[0] = mask
        if self._fast is not None:
            out = self._fast(self._obs, self._graph, self._mask).astype(np.float64)
        else:
            with self._torch.inference_mode():
                out = self._actor(*self._inputs).numpy().astype(np.float64)
        # the action shield the manifest names, as ExportedActors.act_role applies it
        if self.shield is None:
            return out[0]
        link = None if self.perception is None else self.perception.team_link()[None]
        return self.shield(self._obs.astype(np.float64), out, self.role, link)[0]


class PlannerAgentPolicy:
    """The pre-planned ``planner`` flown by one UAV: the mission planned before take-off from the
    layout the profile and the episode seed define (the known map, PoIs and start positions: a
    pre-planned mission is planned from what is known beforehand), then each decision executes
    the plan for this UAV from what the agent perceives. The planner reads the world's state, so
    it gets a shadow world of one, filled at every decision from the perception it is bound to
    (:meth:`bind`): every UAV's position (own, mates predicted to now), alive, the mission step
    and this UAV's lasers. The other UAVs' rows are computed too and dropped."""

    name = "planner"

    def __init__(self, profile: Profile, index: int, episode_seed: int):
        from hgam_fly.baselines.planner import PlannerPolicy
        from hgam_fly.env.batched import BatchedEnv

        self.index = int(index)
        self.env = BatchedEnv(profile, num_envs=1, seed=episode_seed, motion="external", auto_reset=False,
                              observe=False)
        self.env.reset(seeds=np.array([episode_seed]))
        self.planner = PlannerPolicy(profile)
        self.planner.reset(self.env, np.arange(1))       # the plan, from the episode's initial layout
        # Compile the executing kernels now (on a fresh install the first call takes seconds,
        # which mid-flight would read as a lost link), then start the plan over: acting moved it.
        self.planner.act(self.env, None)
        self.planner.rewind(self.env, np.arange(1))
        self.perception = None

    def bind(self, perception) -> None:
        """The :class:`~hgam_fly.agent.perception.Perception` each decision reads."""
        self.perception = perception

    def act(self, obs: np.ndarray, graph: np.ndarray, mask: np.ndarray) -> np.ndarray:
        per, s, i = self.perception, self.env.state, self.index
        if per is None or not per.has_position:           # (the agent's warm-up: no step to execute)
            return np.zeros(2)
        s.pos[0] = per.pred_pos
        s.alive[0] = per.mates_ok
        s.alive[0, i] = per.alive
        s.t[0] = int(per.t)
        s.lasers[0, i] = per.laser
        return self.planner.act(self.env, None)[0, i].astype(np.float64)


def load_agent_policy(spec: str, profile: Profile, index: int, seed: int = 0,
                      episode_seed: int | None = None) -> AgentPolicy:
    """The policy one UAV flies, by any name :func:`hgam_fly.registry.resolve` knows: ``greedy`` /
    ``greedy-cover`` / ``random`` (seeded with ``seed``), ``planner`` (planned from episode
    ``episode_seed``'s layout; a policy with ``bind(perception)``), a shipped learned policy's name
    (``policies/<profile>-<name>/``) or the path of an exported folder."""
    source = resolve(spec, profile)
    if source.kind == "baseline":
        if spec in ("greedy", "greedy-cover"):
            return GreedyAgentPolicy(profile, index, seed=seed, cover=spec == "greedy-cover")
        if spec == "planner-replan":
            raise PolicyError("planner-replan re-plans from the world's full state, which no UAV senses: it is a "
                              "reference for evaluation (hgam-fly eval), not a policy an agent can fly; fly planner.")
        if spec == "planner":
            if episode_seed is None:
                raise PolicyError("the planner plans from the episode's layout: give the episode seed "
                                  f"(or fly one of {', '.join(OBS_ONLY_POLICIES)} or an exported actor folder).")
            return PlannerAgentPolicy(profile, index, episode_seed)
        from hgam_fly.baselines.base import RandomPolicy

        return OneWorldPolicy(RandomPolicy(profile, seed=seed), profile, index)
    if source.kind == "actors":
        return ExportedActorPolicy(source.path, profile, index, name=spec if source.shipped else None)
    raise PolicyError(
        f"{spec}: a training run or checkpoint cannot fly on a companion computer; export its actors first "
        "(`hgam-fly export --checkpoint RUN --out FOLDER`) and fly FOLDER.")
