"""The controller-in-the-loop multirotor simulator: PX4-like vehicles behind MAVLink endpoints.

- ``fleet``: an emulated PX4-like autopilot for V vehicles (modes, arming, offboard handling,
  failsafes) over the batched multirotor dynamics and cascaded controllers of
  ``hgam_fly.dynamics.multirotor``. No I/O.
- ``fleet_api``: the seam the MAVLink side uses.
- ``endpoint``, ``clock``, ``runner``: one MAVLink 2 endpoint per vehicle over UDP, real time or lockstep.
- ``team``: :func:`fly_mission`, the simulator with one agent process per UAV.

The MAVLink both ends share is ``hgam_fly.link``; the mission beside the vehicles is ``hgam_fly.mission``.
"""
