"""The paper's kinematic motion: every step a UAV flies ``step_length`` in its action's direction.

The action ``a`` in ``[-1, 1]^2`` (the paper's "2-D angular velocity") is a heading: the UAV
flies along its direction, and every UAV whose action has norm at least ``uav.full_step_norm``
moves the same distance, ``step_length``, per step (the paper's fixed step). The paper's "up to
0.13 units" is read as a ramp below that norm (:func:`step_fraction`):

    |a| <= hover_below_norm        -> hover: no distance, no movement energy (a zero action hovers)
    hover_below_norm < |a| < full  -> a fraction (|a| - hover) / (full - hover) of the step
    |a| >= full_step_norm          -> the full step

so that how far a UAV flies is a continuous function of its action: with a pure heading the
hover region is a point a gradient-trained actor cannot find. Lost UAVs do not move.
"""

from __future__ import annotations

import numpy as np

from hgam_fly.profile import Profile


def step_fraction(norm: np.ndarray, hover_below: float, full_step: float) -> np.ndarray:
    """Fraction of the full step flown for actions of norm ``norm`` (any shape), in [0, 1]."""
    return np.clip((norm - hover_below) / (full_step - hover_below), 0.0, 1.0)


def headings(actions: np.ndarray, profile: Profile) -> tuple[np.ndarray, np.ndarray]:
    """Unit directions (..., 2) (zero where hovering) and step fractions (...) of actions (..., 2)."""
    a = np.clip(actions, -1.0, 1.0)
    norm = np.sqrt((a * a).sum(-1))
    frac = step_fraction(norm, profile.uav.hover_below_norm, profile.uav.full_step_norm)
    unit = np.where((frac > 0)[..., None], a / np.maximum(norm, 1e-12)[..., None], 0.0)
    return unit, frac


class KinematicMotion:
    """Steps along the action's direction: full length above ``full_step_norm``, a ramp below,
    hover below ``hover_below_norm``."""

    def __init__(self, profile: Profile):
        self.profile = profile
        self.step_length = profile.uav.step_length

    def move(self, state, actions: np.ndarray, envs: np.ndarray) -> np.ndarray:
        """actions (B, U, 2) in [-1, 1] (clipped); returns moved (B, U) in units."""
        unit, frac = headings(actions[envs], self.profile)
        frac = np.where(state.alive[envs], frac, 0.0)
        step = unit * (frac * self.step_length)[..., None]
        state.pos[envs] += step
        state.vel[envs] = step
        moved = np.zeros(state.alive.shape)
        moved[envs] = frac * self.step_length
        return moved
