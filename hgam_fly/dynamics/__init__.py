"""Motion models: how the world's UAVs move in response to actions.

A motion model has one method, ``move(state, actions, envs) -> moved``: it updates
``state.pos`` and ``state.vel`` of the listed worlds in place and returns the distance each UAV
flew ``(B, U)``. The world never looks inside it, so the multirotor model of the simulator can
replace the kinematic one without touching the rules.
"""

from hgam_fly.dynamics.kinematic import KinematicMotion, MotionModel, make_motion

__all__ = ["KinematicMotion", "MotionModel", "make_motion"]
