"""hgam-fly: learn and fly real-time coordination of mission (MUAV) and charging (CUAV) UAV teams.

Layers, with dependencies pointing one way:

- ``hgam_fly.profile``: mission profiles (YAML), validated when loaded; the single source of truth
  for every parameter of a mission.
- ``hgam_fly.world``: the mission world (PoIs, obstacles, energy, charging, collisions, rewards,
  metrics, observations) as arrays in, arrays out.
- ``hgam_fly.dynamics``: motion models that move the world's UAVs (``kinematic``, ``multirotor``).
- ``hgam_fly.env``: the batched environment and the PettingZoo wrapper.
- ``hgam_fly.baselines``: non-learned policies (``greedy``, ``planner``).
- ``hgam_fly.evaluation``: running policies for many episodes, tables, JSON and figures.
- ``hgam_fly.learning``: training HGAM, MADDPG and MAAC (never imported by a flying agent).
- ``hgam_fly.runtime``: exported TorchScript actors and their manifests (what an agent loads).
- ``hgam_fly.safety``: the CBF-QP safety filter between a heading and the vehicle.
- ``hgam_fly.sim``: the MAVLink multirotor simulator (vehicles, autopilot, endpoints).
"""

__version__ = "0.1.0"
