"""Does the safety layer keep random flyers off obstacles and walls? ``hgam-fly bench safety``.

    result = run_safety_bench(episodes=200, motion="kinematic")
    print(format_safety_bench(result))

Every UAV of every world draws a uniform random action in ``[-1, 1]^2`` each step (the
``random`` baseline), for ``episodes`` seeded episodes (seeds ``seed .. seed + episodes - 1``),
twice with the same episodes and the same draws: once as drawn (safety off), once through the
safety layer (safety on). With it on, each action becomes the velocity a flying agent would
command (heading x step fraction x mission speed, in m/s), the real CasADi filter
(:class:`~hgam_fly.safety.cbf.SafetyFilter` with :func:`~hgam_fly.safety.cbf.mission_safety_params`,
the parameters every agent flies with) certifies it from the UAV's position, velocity, laser
ranges and the mates on its layer, and the certified velocity goes back to the world as the
action that flies it (direction, and the step fraction ``|v| / speed``).

This runs in the batched world (:class:`~hgam_fly.env.batched.BatchedEnv`), not through the
MAVLink loop: ``motion="kinematic"`` is the paper's fixed steps (a velocity held for one step,
no lag); ``motion="multirotor"`` flies the simulator's multirotor model under PX4-like velocity
control, with its acceleration limit and lag. As in a flying agent, each UAV's filter measures
the acceleration limit from its previous certified setpoint (:class:`~hgam_fly.safety.cbf.SafetyState`).
A collision is the world's own: a UAV's centre within ``uav.radius`` of an obstacle or a wall
after a step; it ends the episode.
"""

from __future__ import annotations

import os
import time
from typing import Any

import numpy as np

from hgam_fly.dynamics.kinematic import headings

BINDING_KINDS = ("obstacle", "wall", "mate", "speed", "accel")


def velocity_to_action(v_m_s: np.ndarray, speed_m_s: float, hover_below: float, full_step: float) -> np.ndarray:
    """The action (2,) that flies velocity ``v_m_s`` (2,) (east, north) for one step: its direction
    with the norm whose step fraction is ``|v| / speed`` (:func:`~hgam_fly.dynamics.kinematic.step_fraction`
    inverted); zero for zero."""
    speed = float(np.hypot(v_m_s[0], v_m_s[1]))
    if speed <= 1e-12:
        return np.zeros(2)
    frac = min(speed / speed_m_s, 1.0)
    return v_m_s / speed * (hover_below + frac * (full_step - hover_below))


class BatchedSafetyLayer:
    """The flying agents' safety layer over a batched env (module docstring): ``layer(actions)``
    returns the actions (B, U, 2) that fly each running UAV's certified velocity, and counts what
    the filter did in ``counts``. One filter (stateless between calls) per UAV index; each UAV's
    previous certified setpoint is kept in ``setpoint`` (B, U, 2), east/north m/s."""

    def __init__(self, env, motion: str, world: str = "paper", airframe: str = "sih-quad"):
        from hgam_fly.dynamics.airframe import load_airframe, load_world_scale
        from hgam_fly.safety.cbf import SafetyFilter, mission_safety_params

        scale = load_world_scale(world)
        self.env, self.motion, self.profile = env, motion, env.profile
        self.unit_m, self.step_s = float(scale.unit_m), float(scale.step_s)
        acc = float(load_airframe(airframe).autopilot.MPC_ACC_HOR)
        self.params = mission_safety_params(self.profile, self.unit_m, self.step_s, acc)
        self.speed = self.profile.uav.step_length * self.unit_m / self.step_s
        self.filters = [SafetyFilter(self.params) for _ in range(env.n_uav)]
        self.setpoint = np.zeros((env.num_envs, env.n_uav, 2))
        self.counts = {"decisions": 0, "interventions": 0, "fallbacks": 0, "solves": 0, "change_m_s": 0.0,
                       **{f"binding_{kind}": 0 for kind in BINDING_KINDS}}

    def __call__(self, actions: np.ndarray) -> np.ndarray:
        from hgam_fly.safety.cbf import SafetyState

        env, p, counts = self.env, self.profile, self.counts
        s, u, unit_m = env.state, env.n_uav, self.unit_m
        hover, full = p.uav.hover_below_norm, p.uav.full_step_norm
        layers = env.altitudes
        out = np.array(actions, dtype=np.float64)
        vel_m_s = _velocities(env, self.motion, unit_m, self.step_s)    # of the mates
        for b in np.flatnonzero(~env.done):
            for j in range(u):
                if not s.alive[b, j]:
                    continue
                unit, frac = headings(out[b, j], p)
                v_cmd = unit * (float(frac) * self.speed)
                mates = np.flatnonzero(s.alive[b] & (np.abs(layers - layers[j]) <= 2 * p.uav.radius))
                mates = mates[mates != j]
                # own: the previous certified setpoint, as a flying agent passes it (SafetyState)
                state = SafetyState(pos=s.pos[b, j] * unit_m, vel=self.setpoint[b, j], ranges=s.lasers[b, j] * unit_m,
                                    others_pos=s.pos[b, mates] * unit_m, others_vel=vel_m_s[b, mates])
                solves0 = self.filters[j].solves
                v, info = self.filters[j].certify(state, v_cmd)
                counts["decisions"] += 1
                counts["interventions"] += int(info["intervened"])
                counts["fallbacks"] += int(info["fallback"])
                counts["solves"] += self.filters[j].solves - solves0
                counts["change_m_s"] += info["change"]
                for kind in info["binding"]:
                    counts[f"binding_{kind}"] += 1
                self.setpoint[b, j] = v
                out[b, j] = velocity_to_action(v, self.speed, hover, full)
        return out


def _episodes(profile, motion: str, seeds: np.ndarray, safety_on: bool, rng_seed: int,
              hold_steps: int = 1) -> dict[str, Any]:
    from hgam_fly.env.batched import BatchedEnv

    env = BatchedEnv(profile, num_envs=len(seeds), seed=0, motion=motion, auto_reset=False)
    env.reset(seeds=seeds)
    layer = BatchedSafetyLayer(env, motion)
    rng = np.random.default_rng(rng_seed)
    records = []
    drawn = np.zeros((env.num_envs, env.n_uav, 2))
    k = 0
    while not env.done.all():
        if k % hold_steps == 0:
            drawn = rng.uniform(-1.0, 1.0, (env.num_envs, env.n_uav, 2))
        k += 1
        result = env.step(layer(drawn) if safety_on else drawn)
        records += result.episodes
    collided = [r for r in records if r.cause == "collision"]
    return {"episodes": len(records), "collision_episodes": len(collided),
            "mean_length": float(np.mean([r.length for r in records])), **layer.counts}


def _velocities(env, motion: str, unit_m: float, step_s: float) -> np.ndarray:
    """(B, U, 2) each UAV's velocity now, (east, north) m/s: the multirotor bodies' measured
    velocity, or (kinematic) the last step's displacement over the step."""
    if motion == "multirotor" and env.motion.bodies is not None:
        vel_ned = env.motion.bodies.vel.reshape(env.num_envs, env.n_uav, 3)
        return np.stack([vel_ned[..., 1], vel_ned[..., 0]], -1)
    return env.state.vel * (unit_m / step_s)


def run_safety_bench(episodes: int = 200, motion: str = "kinematic", profile: str = "paper-2m1c", seed: int = 0,
                     batch: int = 50, rng_seed: int = 1, hold_steps: int = 1) -> dict[str, Any]:
    """Collisions of random flyers with the safety layer off and on (see the module docstring).
    ``hold_steps``: each random action is held this many steps (1: a new draw every step; more
    flies straight at full speed for longer, into obstacles and walls rather than dithering)."""
    from hgam_fly.profile import load_profile

    prof = load_profile(profile)
    out: dict[str, Any] = {"profile": prof.name, "motion": motion, "episodes": episodes, "seed": seed,
                           "hold_steps": hold_steps,
                           "where": "batched world (BatchedEnv), not the MAVLink loop"}
    for label, on in (("off", False), ("on", True)):
        t0 = time.perf_counter()
        totals: dict[str, float] = {}
        lengths = []
        for k in range(0, episodes, batch):
            seeds = np.arange(seed + k, seed + min(k + batch, episodes), dtype=np.int64)
            part = _episodes(prof, motion, seeds, on, rng_seed + k, hold_steps)
            lengths.append(part.pop("mean_length") * part["episodes"])
            for key, v in part.items():
                totals[key] = totals.get(key, 0) + v
        totals["mean_length"] = sum(lengths) / max(totals["episodes"], 1)
        totals["wall_s"] = time.perf_counter() - t0
        if on:
            d = max(totals["decisions"], 1)
            totals["intervention_rate"] = totals["interventions"] / d
            totals["fallback_rate"] = totals["fallbacks"] / d
            totals["qp_solved_rate"] = totals["solves"] / d
        out[label] = totals
    out["load_avg_1m"] = os.getloadavg()[0]
    return out


def format_safety_bench(r: dict[str, Any]) -> str:
    off, on = r["off"], r["on"]
    hold = "a new draw every step" if r["hold_steps"] == 1 else f"each held {r['hold_steps']} steps"
    lines = [f"random actions from every UAV ({hold}), {r['episodes']} episodes of {r['profile']} (seeds {r['seed']}.."
             f"{r['seed'] + r['episodes'] - 1}), motion {r['motion']}, in the {r['where']}:",
             f"  safety off: {off['collision_episodes']} of {off['episodes']} episodes ended by an obstacle or wall "
             f"collision (mean length {off['mean_length']:.0f} steps)",
             f"  safety on:  {on['collision_episodes']} of {on['episodes']} episodes ended by an obstacle or wall "
             f"collision (mean length {on['mean_length']:.0f} steps)",
             f"  safety layer: {on['decisions']:.0f} decisions, intervened on {on['intervention_rate']:.1%} "
             f"(mean change {on['change_m_s'] / max(on['decisions'], 1):.2f} m/s), QP solved on "
             f"{on['qp_solved_rate']:.1%}, fell back to braking on {on['fallback_rate']:.2%} "
             f"({on['fallbacks']:.0f}); {on['wall_s']:.0f} s wall (load {r['load_avg_1m']:.1f})",
             "  what shaped the certified velocity (share of decisions, a decision may count twice): "
             + ", ".join(f"{kind} {on[f'binding_{kind}'] / max(on['decisions'], 1):.1%}" for kind in BINDING_KINDS)]
    return "\n".join(lines)
