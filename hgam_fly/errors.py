"""The exceptions hgam-fly raises on purpose, in one tree.

    HgamFlyError                 everything below; catch this to catch all of ours
    ├── ProfileError             a mission profile is missing, malformed or out of range
    ├── AirframeError            an airframe or sim world file is missing, malformed or out of range
    ├── TeamSpecError            a team string such as "2m1c" cannot be read
    ├── ResourceNotFoundError    a shipped default (profile, policy, airframe) cannot be found
    ├── PolicyError              a policy name or file cannot be resolved or does not fit the env
    └── EnvUsageError            the environment is used out of order (step before reset, ...)

Every message is a full sentence naming what was wrong, where, and what would be accepted.
"""

from __future__ import annotations


class HgamFlyError(Exception):
    """Base class of every error hgam-fly raises on purpose."""


class ProfileError(HgamFlyError, ValueError):
    """A mission profile is missing, malformed, or holds a value out of range."""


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
