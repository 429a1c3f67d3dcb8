"""The controller-in-the-loop multirotor simulator: PX4-like vehicles behind MAVLink endpoints.

- ``airframe``: airframe files (``sim/airframes/*.yaml``) and sim world files
  (``sim/worlds/*.yaml``: mission units and steps in metres and seconds), validated when loaded.
- ``fleet``: an emulated PX4-like autopilot for V vehicles (modes, arming, offboard handling,
  failsafes) over the batched multirotor dynamics and cascaded controllers of
  ``hgam_fly.dynamics.multirotor``. No I/O.
- ``fleet_api``: the seam the MAVLink side uses, and the MAVLink numbers both sides share.
- ``endpoint`` and friends: one MAVLink 2 endpoint per vehicle over UDP (pymavlink framing).

- ``mission``: the mission world beside the vehicles (one ``BatchedEnv`` world moved by their
  positions) and the payload and laser providers the endpoints send from.

The mission world's rules (PoIs, energy, charging, collisions, metrics) stay in ``hgam_fly.world``.
"""
