"""The motion-model seam: the protocol every model follows, the factory that builds one by name,
and the check every action array passes before a model sees it.

The kinematic model is imported here; the multirotor (numba kernels) and external models load only
when asked for, so that a kinematic training run compiles no vehicle dynamics.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from hgam_fly.dynamics.kinematic import KinematicMotion
from hgam_fly.errors import EnvUsageError
from hgam_fly.profile import Profile


class MotionModel(Protocol):
    def move(self, state, actions: np.ndarray, envs: np.ndarray) -> np.ndarray:
        """Move worlds ``envs`` by ``actions`` (B, U, 2) in place; returns the distance flown (B, U)."""


def make_motion(name: str, profile: Profile) -> MotionModel:
    if name == "kinematic":
        return KinematicMotion(profile)
    if name == "multirotor":
        from hgam_fly.dynamics.multirotor import MultirotorMotion

        return MultirotorMotion(profile)
    if name == "external":
        from hgam_fly.dynamics.external import ExternalMotion

        return ExternalMotion(profile)
    raise EnvUsageError(
        f"Unknown motion model {name!r}. Available: 'kinematic' (the paper's fixed steps), "
        "'multirotor' (the MAVLink simulator's multirotor under velocity control) and 'external' "
        "(positions set from outside: the simulator's vehicles or an autopilot's telemetry)."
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
