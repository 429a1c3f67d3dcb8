"""The paper's kinematic motion: every step a UAV flies ``step_length`` in its action's direction.

The action ``a`` in ``[-1, 1]^2`` (the paper's "2-D angular velocity") is used as a heading:
only its direction matters, and every UAV moves the same distance per step. An action whose norm
is below ``uav.hover_below_norm`` (a zero action included) makes the UAV hold its position for
that step; it then flies no distance and spends no movement energy. Lost UAVs do not move.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from hgam_fly.errors import EnvUsageError
from hgam_fly.profile import Profile


class MotionModel(Protocol):
    def move(self, state, actions: np.ndarray, envs: np.ndarray) -> np.ndarray: ...


class KinematicMotion:
    """Fixed-length steps along the action's direction; hover below a small norm."""

    def __init__(self, profile: Profile):
        self.step_length = profile.uav.step_length
        self.hover_below = profile.uav.hover_below_norm

    def move(self, state, actions: np.ndarray, envs: np.ndarray) -> np.ndarray:
        """actions (B, U, 2) in [-1, 1] (clipped); returns moved (B, U) in units."""
        a = np.clip(actions[envs], -1.0, 1.0)
        norm = np.sqrt((a * a).sum(-1))
        flying = (norm >= self.hover_below) & (norm > 0) & state.alive[envs]
        step = np.where(flying[..., None], a / np.maximum(norm, 1e-12)[..., None], 0.0) * self.step_length
        state.pos[envs] += step
        state.vel[envs] = step
        moved = np.zeros(state.alive.shape)
        moved[envs] = np.where(flying, self.step_length, 0.0)
        return moved


def make_motion(name: str, profile: Profile) -> MotionModel:
    if name == "kinematic":
        return KinematicMotion(profile)
    if name == "multirotor":
        # imported here: the multirotor kernel (numba) loads only when a user asks for it
        from hgam_fly.dynamics.multirotor import MultirotorMotion

        return MultirotorMotion(profile)
    raise EnvUsageError(
        f"Unknown motion model {name!r}. Available: 'kinematic' (the paper's fixed steps) and "
        "'multirotor' (the MAVLink simulator's multirotor under velocity control)."
    )


def check_actions(actions: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    """Validate an action array: the right shape, finite. Returns it as float64."""
    actions = np.asarray(actions, dtype=np.float64)
    if actions.shape != shape:
        raise EnvUsageError(f"actions must have shape {shape} (worlds, UAVs, 2), got {actions.shape}.")
    if not np.isfinite(actions).all():
        bad = np.argwhere(~np.isfinite(actions))[0]
        raise EnvUsageError(
            f"actions contain NaN or inf (first at world {bad[0]}, UAV {bad[1]}); a policy must "
            "output finite headings in [-1, 1]."
        )
    return actions
