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
