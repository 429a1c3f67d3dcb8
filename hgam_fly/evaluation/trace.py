"""Recording one episode of one world for figures: positions, charging, PoIs, obstacles.

    recorder = TraceRecorder(env, world=0)    # after env.reset()
    result = env.step(actions); recorder.record(result)
    trace = recorder.finish(policy="greedy")  # an EpisodeTrace
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class EpisodeTrace:
    """One world's episode, everything a trajectory figure needs.

    pos: (T+1, U, 2) positions from the start to the end;  roles: (U,) "muav"/"cuav";
    charge_target: (T, C) MUAV charged by each CUAV at each step (-1 none);
    charge_stored: (T, C) energy stored;  poi_pos (P, 2), poi_data0 (P,), poi_data (P,) final,
    poi_on (P,) appeared by the end;  cylinders (Kc, 3) / boxes (Kb, 4) active at the end,
    cylinders_t0 / boxes_t0 those present from the start;  size (W, H);  lost: (U,) step at
    which each UAV was lost or -1.
    """

    policy: str
    profile: str
    seed: int
    pos: np.ndarray
    roles: tuple[str, ...]
    charge_target: np.ndarray
    charge_stored: np.ndarray
    poi_pos: np.ndarray
    poi_data0: np.ndarray
    poi_data: np.ndarray
    poi_on: np.ndarray
    cylinders: np.ndarray
    boxes: np.ndarray
    cylinders_t0: np.ndarray
    boxes_t0: np.ndarray
    size: tuple[float, float]
    lost: np.ndarray
    metrics: dict[str, float] = field(default_factory=dict)
    cause: str = ""
    poi_appear: np.ndarray | None = None   # (P,) step at which each PoI appeared (0: from the start)


class TraceRecorder:
    """Records world ``world`` of a BatchedEnv from the current step until its episode ends."""

    def __init__(self, env, world: int = 0):
        self.env = env
        self.b = world
        s = env.state
        self.seed = int(env.episode_seed[world])
        self.pos = [s.pos[world].copy()]
        self.targets: list[np.ndarray] = []
        self.stored: list[np.ndarray] = []
        self.cyl0 = s.cyl[world][s.cyl_on[world]].copy()
        self.box0 = s.box[world][s.box_on[world]].copy()
        self.lost = np.full(env.n_uav, -1, np.int64)
        self.done = False
        self.final: dict | None = None

    def record(self, result) -> None:
        """Take one step's result; stops by itself when the recorded episode ends."""
        if self.done:
            return
        b, s = self.b, self.env.state
        ended = bool(result.terminated[b] or result.truncated[b])
        self.targets.append(result.info["charge_target"][b].copy())
        self.stored.append(result.info["stored"][b].copy())
        if ended and self.env.auto_reset:
            raise RuntimeError("TraceRecorder needs an env with auto_reset=False")
        self.pos.append(s.pos[b].copy())
        newly_lost = (~s.alive[b]) & (self.lost < 0)
        self.lost[newly_lost] = len(self.pos) - 1
        if ended:
            self.done = True
            rec = next(e for e in result.episodes if e.env == b)
            self.final = {"metrics": rec.metrics, "cause": rec.cause}

    def finish(self, policy: str) -> EpisodeTrace:
        b, s, env = self.b, self.env.state, self.env
        roles = ("muav",) * env.n_muav + ("cuav",) * env.n_cuav
        c = env.n_cuav
        w, h, _ = env.profile.world.size
        return EpisodeTrace(
            policy=policy, profile=env.profile.name, seed=self.seed, pos=np.array(self.pos),
            roles=roles,
            charge_target=np.array(self.targets, np.int64).reshape(len(self.targets), c),
            charge_stored=np.array(self.stored, np.float64).reshape(len(self.stored), c),
            poi_pos=s.poi_pos[b].copy(), poi_data0=s.poi_data0[b].copy(),
            poi_data=s.poi_data[b].copy(), poi_on=s.poi_on[b].copy(),
            cylinders=s.cyl[b][s.cyl_on[b]].copy(), boxes=s.box[b][s.box_on[b]].copy(),
            cylinders_t0=self.cyl0, boxes_t0=self.box0, size=(float(w), float(h)), lost=self.lost,
            metrics=(self.final or {}).get("metrics", {}), cause=(self.final or {}).get("cause", ""),
            poi_appear=s.poi_appear[b].copy(),
        )
