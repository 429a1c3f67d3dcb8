"""The exceptions of the MAVLink side of the simulator, under :class:`hgam_fly.errors.HgamFlyError`.

    HgamFlyError
    └── SimError                 anything below; catch this for the simulator's MAVLink side
        ├── SimConfigError       a port plan, stream rate, signing key file or run option is unusable
        ├── DialectError         the hgam MAVLink dialect cannot be generated or loaded
        └── LinkError            a MAVLink client exchange failed
            └── LinkTimeoutError a wait (message, COMMAND_ACK, lockstep) ran past its timeout

Every message is a full sentence naming what was wrong and what would be accepted. Bad input
arriving over the network is never raised: the endpoint drops it and counts it.
"""

from __future__ import annotations

from hgam_fly.errors import HgamFlyError


class SimError(HgamFlyError):
    """Base class of the errors the simulator's MAVLink side raises on purpose."""


class SimConfigError(SimError, ValueError):
    """A simulator option (ports, rates, signing key, clock) is missing, malformed or out of range."""


class DialectError(SimError, RuntimeError):
    """The hgam MAVLink dialect XML cannot be turned into a Python module."""


class LinkError(SimError, RuntimeError):
    """A MAVLink exchange with a vehicle did not give the expected answer."""


class LinkTimeoutError(LinkError, TimeoutError):
    """A wait for a message, an acknowledgement or a lockstep step ran past its timeout."""
