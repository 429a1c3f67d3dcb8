"""The controller-in-the-loop multirotor simulator: PX4-like vehicles behind MAVLink endpoints.

- ``airframe``: airframe files (``sim/airframes/*.yaml``), validated when loaded.
- ``fleet``: batched multirotor dynamics and an emulated PX4-like autopilot for V vehicles
  (modes, arming, cascaded controllers, offboard handling, failsafes). No I/O.
- ``endpoint`` and friends: one MAVLink 2 endpoint per vehicle over UDP (pymavlink framing).

The mission world (PoIs, energy, charging, collisions, metrics) stays in ``hgam_fly.world``.
"""
