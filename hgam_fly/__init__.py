"""hgam-fly: learn and fly real-time coordination of mission (MUAV) and charging (CUAV) UAV teams.

Layers, with dependencies pointing one way (``tests/test_layers.py`` holds them):

- ``hgam_fly.profile``: mission profiles (YAML), validated when loaded; the single source of truth
  for every parameter of a mission.
- ``hgam_fly.world``: the mission world's rules (PoIs, obstacles, energy, charging, collisions,
  rewards, metrics, observations) as arrays in, arrays out.
- ``hgam_fly.dynamics``: motion models that move the world's UAVs (``kinematic``, ``multirotor``,
  ``external``) and the airframe files the multirotor flies.
- ``hgam_fly.env``: the batched environment and the PettingZoo wrapper.
- ``hgam_fly.baselines``: non-learned policies (``greedy``, ``greedy-cover``, ``planner``).
- ``hgam_fly.runtime``: exported TorchScript actors and their manifests (what an agent loads).
- ``hgam_fly.registry``: policy names to policies, above baselines, runtime and learning.
- ``hgam_fly.evaluation``: running policies for many episodes, tables, JSON and figures.
- ``hgam_fly.learning``: training HGAM, MADDPG and MAAC (never imported by a flying agent).
- ``hgam_fly.safety``: the CBF-QP safety filter between a heading and the vehicle.
- ``hgam_fly.link``: the MAVLink both ends share (client, dialect, framing, signing, tlogs, PX4 numbers).
- ``hgam_fly.mission``: the mission world over any source of positions (payload, team relay).
- ``hgam_fly.sim``: the MAVLink multirotor simulator (vehicles, autopilot, endpoints) and the
  missions it flies with one agent process per UAV.
- ``hgam_fly.agent``: the companion computer's flying agent; never imports ``sim`` or ``learning``.
- ``hgam_fly.cli``: the ``hgam-fly`` command, one module per command group.
"""

__version__ = "0.1.0"
