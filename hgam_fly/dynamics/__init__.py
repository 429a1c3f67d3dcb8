"""Motion models: how the world's UAVs move in response to actions.

A motion model has one method, ``move(state, actions, envs) -> moved``: it updates
``state.pos`` and ``state.vel`` of the listed worlds in place and returns the distance each UAV
flew ``(B, U)``. The world never looks inside it: ``kinematic`` is the paper's fixed-length step,
``multirotor`` the simulator's vehicle dynamics and velocity controller, ``external`` positions
set from outside (the simulator's vehicles, an autopilot's telemetry; :mod:`.external`), all
built by ``make_motion`` (:mod:`.motion`). ``airframe`` reads the airframe files
(``sim/airframes/*.yaml``) and sim world files (``sim/worlds/*.yaml``) the multirotor model flies.
"""

from hgam_fly.dynamics.kinematic import KinematicMotion
from hgam_fly.dynamics.motion import MotionModel, make_motion

__all__ = ["KinematicMotion", "MotionModel", "make_motion"]
