"""The mission world: one implementation of PoIs, obstacles, energy, charging, collisions,
rewards, observations and metrics, shared by training, evaluation and flight.

Everything here is arrays in, arrays out, with no I/O. Axis names used throughout:

- ``B`` worlds (environments) stepped together, ``U`` UAVs per world (MUAVs first, then CUAVs),
  ``M`` MUAVs, ``C`` CUAVs, ``P`` PoI slots, ``Kc`` cylinder slots, ``Kb`` box slots,
  ``N`` laser beams.
- Positions are ``(x, y)`` in mission units in the world frame (``x`` to the right, ``y`` up in
  the figures; the MAVLink side maps them to NED), the workspace is ``[0, W] x [0, H]``.
"""
