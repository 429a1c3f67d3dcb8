"""The exceptions hgam-fly raises on purpose, in one tree.

    HgamFlyError                 everything below; catch this to catch all of ours
    ├── ProfileError             a mission profile is missing, malformed or out of range
    │   └── FamilyError          a mission family file is missing, malformed or out of range
    ├── AirframeError            an airframe or sim world file is missing, malformed or out of range
    ├── TeamSpecError            a team string such as "2m1c" cannot be read
    ├── ResourceNotFoundError    a shipped default (profile, policy, airframe) cannot be found
    ├── PolicyError              a policy name or file cannot be resolved or does not fit the env
    ├── EnvUsageError            the environment is used out of order (step before reset, ...)
    ├── MissionError             a mission world or team relay is set up or fed out of range
    ├── MavlinkError             the MAVLink side that vehicles and agents share (hgam_fly.link)
    │   ├── LinkConfigError      a signing key file or link option is unusable
    │   ├── DialectError         the hgam MAVLink dialect cannot be generated or loaded
    │   ├── PlanFileError        a QGroundControl .plan file cannot be read as a mission
    │   └── LinkError            a MAVLink client exchange failed
    │       ├── LinkTimeoutError a wait (message, COMMAND_ACK, lockstep) ran past its timeout
    │       └── MissionTransferError  the vehicle refused a mission upload (its MAV_MISSION_RESULT)
    ├── SimError                 the controller-in-the-loop simulator (hgam_fly.sim)
    │   └── SimConfigError       a port plan, stream rate, clock or run option is unusable
    └── TrainingError            a training run, its seeds or a sweep cannot be run as asked
        ├── SeedsError           Ray missing or unreachable, a run folder no node sees
        └── SweepFileError       a sweep file is missing, not YAML, or has an invalid field

    ProfileWarning               (a UserWarning) a profile field that has no meaning any more;
                                 the message names its replacement

Every message is a full sentence naming what was wrong, where, and what would be accepted. Bad
input arriving over the network is never raised: the endpoint drops it and counts it.
"""

from __future__ import annotations


class HgamFlyError(Exception):
    """Base class of every error hgam-fly raises on purpose."""


class ProfileError(HgamFlyError, ValueError):
    """A mission profile is missing, malformed, or holds a value out of range."""


class FamilyError(ProfileError):
    """A mission family file is missing, malformed or out of range (the message names the field)."""


class AirframeError(HgamFlyError, ValueError):
    """An airframe file (``sim/airframes/*.yaml``) or sim world file is missing, malformed, or out of range."""


class TeamSpecError(HgamFlyError, ValueError):
    """A team string (``<M>m<C>c``, e.g. ``2m1c``) cannot be read."""


class ResourceNotFoundError(HgamFlyError, FileNotFoundError):
    """A shipped default (profile, policy, airframe) cannot be found."""


class PolicyError(HgamFlyError, ValueError):
    """A policy name or file cannot be resolved, or does not fit the environment."""


class EnvUsageError(HgamFlyError, RuntimeError):
    """The environment was called out of order or with arrays of the wrong shape."""


class MissionError(HgamFlyError, ValueError):
    """A mission world or team relay was given an option or a position out of range."""


class MavlinkError(HgamFlyError):
    """Base class of the errors of the MAVLink side that vehicles and agents share."""


class LinkConfigError(MavlinkError, ValueError):
    """A signing key file or another link option is missing, malformed or out of range."""


class DialectError(MavlinkError, RuntimeError):
    """The hgam MAVLink dialect XML cannot be turned into a Python module."""


class LinkError(MavlinkError, RuntimeError):
    """A MAVLink exchange with a vehicle did not give the expected answer."""


class LinkTimeoutError(LinkError, TimeoutError):
    """A wait for a message, an acknowledgement or a lockstep step ran past its timeout."""


class PlanFileError(MavlinkError, ValueError):
    """A QGroundControl ``.plan`` file that is missing, not JSON, or holds items that cannot be flown."""


class MissionTransferError(LinkError):
    """The vehicle refused a mission transfer; ``result`` is its MAV_MISSION_RESULT."""

    def __init__(self, message: str, result: int) -> None:
        super().__init__(message)
        self.result = result


class SimError(HgamFlyError):
    """Base class of the errors the controller-in-the-loop simulator raises on purpose."""


class SimConfigError(SimError, ValueError):
    """A simulator option (ports, rates, clock, run option) is missing, malformed or out of range."""


class TrainingError(HgamFlyError):
    """A training run, its seeds or a sweep could not be run as asked."""


class SeedsError(TrainingError):
    """Several seeds could not be run (Ray missing or unreachable, an output folder no node sees)."""


class SweepFileError(TrainingError, ValueError):
    """A sweep file is missing, is not YAML, or a field is invalid (the message names it)."""


class ProfileWarning(UserWarning):
    """A profile or family file field that is accepted but has no meaning any more; the message
    names what replaces it."""
