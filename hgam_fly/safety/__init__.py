"""The safety layer between a policy's heading and the vehicle: a CasADi CBF-QP (see ``cbf``)."""

from hgam_fly.safety.cbf import SafetyFilter, SafetyParams, SafetyState, mission_safety_params

__all__ = ["SafetyFilter", "SafetyParams", "SafetyState", "mission_safety_params"]
