"""Figures of the controller-in-the-loop simulator's vehicles: fleet speed and the velocity step.

    result = run_fleet_bench(n_vehicles=64, seconds=10)   # physics steps/s, real-time factor
    curve = step_response(speed_m_s=5.0)                    # t, v arrays, rise time, overshoot
    plot_step_response([curve, step_response(drag_feedforward=0.0)], "step.png")

What ``run_fleet_bench`` times: ``n_vehicles`` vehicles start flying (trimmed hover at 10 m, in
Hold), enter Offboard, then fly ``seconds`` of simulation time while every vehicle gets a new
velocity setpoint (a slowly turning 5 m/s heading, different per vehicle) at MAVSDK's 20 Hz and
the fleet steps at 50 Hz (``step(0.02)``): the autopilot logic, the failsafe checks and 250 Hz
physics for everyone, in one Python process, the way the lockstep runner drives it. The first
simulated second is a warm-up (numba compilation, caches) and is not timed. No MAVLink I/O.

What ``step_response`` measures: one vehicle in trimmed hover at 10 m in Offboard with a zero
velocity setpoint, then a horizontal velocity step to ``speed_m_s`` north (MAVSDK's
``set_velocity_ned`` mask), sampled every physics step. Rise time is the time to first reach 90%
of the step; overshoot is ``(max v - step) / step``.
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from hgam_fly.errors import EnvUsageError
from hgam_fly.link.px4 import (
    MAV_CMD_DO_SET_MODE,
    MAV_FRAME_LOCAL_NED,
    MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    PX4_MAIN,
    TYPEMASK_VELOCITY_NED,
)
from hgam_fly.sim.fleet import Fleet

BENCH_ALT_M = 10.0
BENCH_SPEED_M_S = 5.0
SETPOINT_HZ = 20          # MAVSDK's offboard stream rate
STEP_S = 0.02             # the lockstep runner's 50 Hz
WARMUP_S = 1.0


def _flying_fleet(n: int, airframe: str = "sih-quad") -> Fleet:
    start = np.zeros((n, 3))
    start[:, 1] = 5.0 * np.arange(n)
    start[:, 2] = -BENCH_ALT_M
    return Fleet(n_vehicles=n, airframe=airframe, start_ned_m=start)


def _offboard(fleet: Fleet, vel_ned: np.ndarray) -> None:
    for i in range(fleet.n_vehicles):
        fleet.set_position_target_local_ned(i, MAV_FRAME_LOCAL_NED, TYPEMASK_VELOCITY_NED, np.zeros(3),
                                            vel_ned[i], np.zeros(3), 0.0, 0.0)
        result = fleet.command_long(i, MAV_CMD_DO_SET_MODE,
                                    (MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, PX4_MAIN["OFFBOARD"], 0, 0, 0, 0, 0))
        if result != 0:
            raise EnvUsageError(f"vehicle {i} refused Offboard (MAV_RESULT {result}); the benchmark cannot run.")


def run_fleet_bench(n_vehicles: int = 64, seconds: float = 10.0, airframe: str = "sih-quad") -> dict[str, Any]:
    """Time ``seconds`` of simulated Offboard flight of ``n_vehicles`` vehicles.

    Returns ``n_vehicles``, ``sim_seconds``, ``wall_seconds``, ``physics_hz``,
    ``physics_steps_per_s`` (fleet physics steps per wall second), ``vehicle_steps_per_s``
    (the same times the vehicles), ``real_time_factor`` (simulated over wall seconds) and
    ``setpoints_per_s`` (setpoints taken per wall second).
    """
    if n_vehicles < 1 or not seconds > 0:
        raise EnvUsageError(f"the benchmark needs n_vehicles >= 1 and seconds > 0, got {n_vehicles}, {seconds}.")
    fleet = _flying_fleet(n_vehicles, airframe)
    phase = np.linspace(0, 2 * math.pi, n_vehicles, endpoint=False)

    def velocity(t: float) -> np.ndarray:
        heading = phase + 0.2 * t
        return np.stack([BENCH_SPEED_M_S * np.cos(heading), BENCH_SPEED_M_S * np.sin(heading),
                         np.zeros(n_vehicles)], axis=1)

    _offboard(fleet, velocity(0.0))
    zeros = np.zeros(3)
    every = round(1.0 / (SETPOINT_HZ * STEP_S))

    def fly(n_steps: int, k0: int) -> int:
        sent = 0
        for k in range(k0, k0 + n_steps):
            if k % every == 0:
                vel = velocity(fleet.time_s)
                for i in range(n_vehicles):
                    fleet.set_position_target_local_ned(i, MAV_FRAME_LOCAL_NED, TYPEMASK_VELOCITY_NED, zeros,
                                                        vel[i], zeros, 0.0, 0.0)
                sent += n_vehicles
            fleet.step(STEP_S)
        return sent

    warm = round(WARMUP_S / STEP_S)
    fly(warm, 0)
    steps = max(1, round(seconds / STEP_S))
    start = time.perf_counter()
    sent = fly(steps, warm)
    wall = time.perf_counter() - start
    sim = steps * STEP_S
    hz = fleet.airframe.simulation.physics_hz
    return {
        "n_vehicles": n_vehicles, "sim_seconds": sim, "wall_seconds": wall, "physics_hz": hz,
        "physics_steps_per_s": sim * hz / wall, "vehicle_steps_per_s": sim * hz * n_vehicles / wall,
        "real_time_factor": sim / wall, "setpoints_per_s": sent / wall,
    }


def step_response(speed_m_s: float = BENCH_SPEED_M_S, seconds: float = 6.0, airframe: str = "sih-quad",
                  drag_feedforward: float | None = None) -> dict[str, Any]:
    """A horizontal velocity step 0 -> ``speed_m_s`` (north) in Offboard.

    ``drag_feedforward`` overrides the airframe's ``SIM_DRAG_FF`` (0 gives PX4's loop). Returns
    ``t_s`` (N,) and ``v_m_s`` (N,) (north velocity after the step, t = 0 at the step),
    ``rise_time_s`` (first time at 90%; None if never), ``overshoot`` (fraction of the step),
    ``final_m_s`` (velocity at the end) and ``speed_m_s``.
    """
    fleet = _flying_fleet(1, airframe)
    if drag_feedforward is not None and not fleet.set_param(0, "SIM_DRAG_FF", drag_feedforward):
        raise EnvUsageError(f"SIM_DRAG_FF must be in [0, 1], got {drag_feedforward}.")
    _offboard(fleet, np.zeros((1, 3)))
    fleet.step(1.0)
    zeros = np.zeros(3)
    fleet.set_position_target_local_ned(0, MAV_FRAME_LOCAL_NED, TYPEMASK_VELOCITY_NED, zeros,
                                        np.array([speed_m_s, 0.0, 0.0]), zeros, 0.0, 0.0)
    h = 1.0 / fleet.airframe.simulation.physics_hz
    n = round(seconds / h)
    t0 = fleet.time_s
    t = np.empty(n + 1)
    v = np.empty(n + 1)
    t[0], v[0] = 0.0, fleet.vel_ned_m_s[0, 0]
    resend = round(1.0 / (SETPOINT_HZ * h))
    for k in range(1, n + 1):
        if k % resend == 0:
            fleet.set_position_target_local_ned(0, MAV_FRAME_LOCAL_NED, TYPEMASK_VELOCITY_NED, zeros,
                                                np.array([speed_m_s, 0.0, 0.0]), zeros, 0.0, 0.0)
        fleet.step(h)
        t[k], v[k] = fleet.time_s - t0, fleet.vel_ned_m_s[0, 0]
    above = np.flatnonzero(v >= 0.9 * speed_m_s)
    return {
        "t_s": t, "v_m_s": v, "speed_m_s": speed_m_s,
        "rise_time_s": float(t[above[0]]) if len(above) else None,
        "overshoot": float(max(v.max() - speed_m_s, 0.0) / speed_m_s),
        "final_m_s": float(v[-1]),
    }


def format_sim_bench(bench: dict[str, Any] | None = None, step: dict[str, Any] | None = None) -> str:
    """The figures as text lines, for the CLI."""
    lines = []
    if bench is not None:
        lines.append(
            f"fleet: {bench['n_vehicles']} vehicles, {bench['physics_hz']} Hz physics: "
            f"{bench['physics_steps_per_s']:,.0f} physics steps/s "
            f"({bench['vehicle_steps_per_s']:,.0f} vehicle-steps/s), "
            f"{bench['real_time_factor']:.1f}x real time")
    if step is not None:
        rise = "not reached" if step["rise_time_s"] is None else f"{step['rise_time_s']:.2f} s"
        lines.append(
            f"velocity step 0 -> {step['speed_m_s']:g} m/s: 90% at {rise}, overshoot {100 * step['overshoot']:.1f}%, "
            f"final {step['final_m_s']:.2f} m/s")
    return "\n".join(lines)


def plot_step_response(curves: list[dict[str, Any]], path: str | Path, labels: list[str] | None = None) -> Path:
    """Draw velocity-step curves (from :func:`step_response`) with the 90% line and the +-10%
    band into a PNG at ``path``; returns the path. Agg canvas, no pyplot: needs no display."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    if not curves:
        raise EnvUsageError("plot_step_response needs at least one curve from step_response().")
    fig = Figure(figsize=(6.4, 3.6))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    speed = curves[0]["speed_m_s"]
    ax.axhspan(0.9 * speed, 1.1 * speed, color="0.92", label="90% .. 110%")
    ax.axhline(speed, color="0.5", lw=0.8)
    for k, c in enumerate(curves):
        rise = "not reached" if c["rise_time_s"] is None else f"{c['rise_time_s']:.2f} s"
        label = labels[k] if labels else f"90% at {rise}, overshoot {100 * c['overshoot']:.1f}%"
        ax.plot(c["t_s"], c["v_m_s"], lw=1.5, label=label)
    ax.axvline(2.5, color="0.6", ls=":", lw=0.8)
    ax.set_xlabel("time after the step (s)")
    ax.set_ylabel("north velocity (m/s)")
    ax.set_title(f"Offboard velocity step 0 -> {speed:g} m/s")
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    return path
