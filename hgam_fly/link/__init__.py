"""The MAVLink side that vehicles and agents share.

- ``client``: :class:`VehicleLink`, a typed MAVLink 2 client over UDP where every wait has a timeout;
- ``dialect``: the hgam dialect (``hgam.xml``: mission status, PoIs in view, team state, lockstep),
  generated once into a cache;
- ``framing``: fast MAVLink 2 packing and decoding of the messages both ends send most;
- ``signing``: MAVLink 2 signing keys;
- ``tlog``: telemetry logs (``.tlog``) and run folders;
- ``px4``: PX4's mode encoding and the MAVLink numbers (commands, results, frames, type masks).
"""
