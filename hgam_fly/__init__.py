"""hgam-fly: learn and fly real-time coordination of mission (MUAV) and charging (CUAV) UAV teams.

Layers, with dependencies pointing one way:

- ``hgam_fly.profile``: mission profiles (YAML), validated when loaded; the single source of truth
  for every parameter of a mission.
- ``hgam_fly.world``: the mission world (PoIs, obstacles, energy, charging, collisions, rewards,
  metrics, observations) as arrays in, arrays out.
- ``hgam_fly.dynamics``: motion models that move the world's UAVs (``kinematic`` now).
- ``hgam_fly.env``: the batched environment and the PettingZoo wrapper.
- ``hgam_fly.baselines``: non-learned policies (``greedy``, ``planner``).
- ``hgam_fly.evaluation``: running policies for many episodes, tables, JSON and figures.
"""

__version__ = "0.1.0"
