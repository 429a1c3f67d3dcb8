"""Reactive steering shared by the non-learned policies: head for a goal, keep off obstacles.

Works from what a UAV senses (its laser ranges), so the same code can fly a real vehicle:
beams shorter than ``safe`` push the heading away from what they see and, when the goal lies
behind an obstacle, slide the UAV along its surface on the side nearer the goal.
"""

from __future__ import annotations

import numpy as np


def steer(goal: np.ndarray, ranges: np.ndarray, dirs: np.ndarray, safe: float) -> np.ndarray:
    """A unit heading towards ``goal`` that avoids obstacles.

    goal (..., 2) vector to the goal (zero keeps zero: hover); ranges (..., N) laser ranges in
    units; dirs (N, 2) beam unit vectors; safe: distance below which a beam repels.
    Returns (..., 2): unit headings, or zeros where the goal is zero and nothing is near.
    """
    norm = np.linalg.norm(goal, axis=-1, keepdims=True)
    g = np.where(norm > 1e-9, goal / np.maximum(norm, 1e-9), 0.0)
    push = np.clip((safe - ranges) / safe, 0.0, 1.0) ** 2           # (..., N)
    repulse = -(push[..., None] * dirs).sum(-2)                     # (..., 2) away from obstacles
    # Slide: the tangent of the repulsion on the side the goal lies.
    tangent = np.stack([-repulse[..., 1], repulse[..., 0]], -1)
    side = np.sign((tangent * g).sum(-1, keepdims=True))
    side = np.where(side == 0, 1.0, side)
    heading = g + 2.0 * repulse + 1.0 * side * tangent * (np.linalg.norm(repulse, axis=-1, keepdims=True) > 0.05)
    h_norm = np.linalg.norm(heading, axis=-1, keepdims=True)
    moving = (h_norm > 1e-6) & ((norm > 1e-9) | (np.linalg.norm(repulse, axis=-1, keepdims=True) > 1e-6))
    return np.where(moving, heading / np.maximum(h_norm, 1e-9), 0.0)


class Shield:
    """The same steering as a fixed last stage behind a learned actor (an action shield).

    ``shield(obs, actions)``: obs (..., D) a role's observations (laser ranges over the view
    range first, as every role's observation starts), actions (..., 2) headings in [-1, 1]^2.
    Returns headings turned by :func:`steer` away from what the lasers see, with the actor's
    magnitude kept (so hovering stays hovering and a partial step stays partial). Learned
    policies trained with it carry it in their manifests; every place that runs them applies it.
    """

    def __init__(self, laser_beams: int, view_range: float, safe: float):
        from hgam_fly.world.geometry import beam_directions

        self.beams = int(laser_beams)
        self.view = float(view_range)
        self.safe = float(safe)
        self.dirs = beam_directions(self.beams)

    @classmethod
    def from_profile(cls, profile) -> Shield:
        return cls(profile.sensors.laser_beams, profile.view_range,
                   2.5 * profile.uav.radius + profile.uav.step_length)

    @classmethod
    def from_dict(cls, d: dict) -> Shield:
        return cls(d["laser_beams"], d["view_range"], d["safe"])

    def to_dict(self) -> dict:
        return {"laser_beams": self.beams, "view_range": self.view, "safe": self.safe,
                "meaning": "heading = steer(actor heading, laser ranges) * min(|actor heading|, 1): the actor's "
                           "heading turned off obstacles closer than `safe` units, its magnitude kept"}

    def __call__(self, obs: np.ndarray, actions: np.ndarray) -> np.ndarray:
        ranges = obs[..., : self.beams] * self.view
        mag = np.minimum(np.linalg.norm(actions, axis=-1, keepdims=True), 1.0)
        return steer(actions, ranges, self.dirs, self.safe) * mag

    def team(self, obs, actions: np.ndarray) -> np.ndarray:
        """Shield a whole team's actions (B, U, 2) from an env Observation (MUAVs first)."""
        m = obs.muav.shape[1]
        out = np.empty_like(actions, dtype=np.float64)
        out[:, :m] = self(obs.muav, actions[:, :m])
        if actions.shape[1] > m:
            out[:, m:] = self(obs.cuav, actions[:, m:])
        return out
