"""Motion from outside: the world's UAVs are where someone else says they are.

The third motion source of the design (DESIGN.md §2): positions come from the simulator's
vehicles or from an external autopilot's telemetry, and the mission world only applies its rules
to them. The caller hands the positions in first, then the env steps as usual:

    env = BatchedEnv(profile, num_envs=1, motion="external", auto_reset=False)
    env.motion.set_positions(pos)           # (B, U, 2) mission units (x east, y north)
    env.step(np.zeros((1, U, 2)))           # actions are ignored: the vehicles decided already

``move`` copies the positions into ``state.pos`` for the stepped worlds, sets ``state.vel`` to the
displacement since the last step (units per step, as the kinematic model does) and returns the
distance flown ``(B, U)`` in units, which the world charges as movement energy: the horizontal
path the caller measured between world steps (``path``, e.g. summed over the simulator's control
periods), or the straight-line displacement when it gives none. Lost UAVs (``state.alive`` False)
keep their position and fly nothing, as in every motion model. Positions are used once: a second
``move`` without new positions leaves the UAVs where they are (zero distance).
"""

from __future__ import annotations

import numpy as np

from hgam_fly.errors import EnvUsageError
from hgam_fly.profile import Profile


class ExternalMotion:
    """Positions set from outside (:meth:`set_positions`), copied into the world by :meth:`move`."""

    def __init__(self, profile: Profile):
        self.profile = profile
        self.n_uav = profile.team.size
        self._pos: np.ndarray | None = None
        self._path: np.ndarray | None = None
        self._ever_set = False

    def set_positions(self, pos: np.ndarray, path: np.ndarray | None = None) -> None:
        """The UAVs' positions for the next step: pos (B, U, 2) mission units; optional path (B, U)
        units flown since the previous step (default: the straight-line displacement)."""
        pos = np.asarray(pos, dtype=np.float64)
        if pos.ndim != 3 or pos.shape[1:] != (self.n_uav, 2):
            raise EnvUsageError(
                f"external positions must have shape (worlds, {self.n_uav}, 2) in mission units, got {pos.shape}.")
        if not np.isfinite(pos).all():
            raise EnvUsageError("external positions contain NaN or inf; pass the vehicles' last known positions.")
        if path is not None:
            path = np.asarray(path, dtype=np.float64)
            if path.shape != pos.shape[:2] or not np.isfinite(path).all() or (path < 0).any():
                raise EnvUsageError(
                    f"external path lengths must be finite, non-negative and of shape {pos.shape[:2]}, "
                    f"got shape {path.shape}.")
            path = path.copy()
        self._pos, self._path = pos.copy(), path
        self._ever_set = True

    def move(self, state, actions: np.ndarray, envs: np.ndarray) -> np.ndarray:
        """Copy the positions set last into the worlds ``envs``; returns moved (B, U) in units."""
        moved = np.zeros(state.alive.shape)
        if self._pos is None:
            if not self._ever_set:
                raise EnvUsageError(
                    "the external motion model has no positions: call env.motion.set_positions(pos) before step().")
            state.vel[envs] = 0.0       # positions used already: the UAVs stay where they are
            return moved
        if self._pos.shape[0] != state.pos.shape[0]:
            raise EnvUsageError(
                f"external positions are for {self._pos.shape[0]} worlds, the env has {state.pos.shape[0]}.")
        alive = state.alive[envs]
        new = np.where(alive[..., None], self._pos[envs], state.pos[envs])
        step = new - state.pos[envs]
        state.vel[envs] = step
        state.pos[envs] = new
        if self._path is None:
            flown = np.sqrt((step * step).sum(-1))
        else:
            flown = np.where(alive, self._path[envs], 0.0)
        moved[envs] = flown
        self._pos, self._path = None, None
        return moved
