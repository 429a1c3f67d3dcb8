"""The mission world over any source of positions.

- ``world``: :class:`MissionWorld`, one batched-env world moved by positions set from outside (the
  simulator's vehicles, an external autopilot's telemetry): PoIs, energy, charging, metrics;
- ``payload``: what the mission adds to MAVLink (lasers, PoIs in view, mission status, team state);
- ``relay``: the team relay between UAVs, with loss and latency.

The simulator, the shadow world of ``hgam-fly fly`` and the team link all use it; the rules stay in
``hgam_fly.world``.
"""
