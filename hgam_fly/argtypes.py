"""Argument types for the command lines: each turns a bad value into a one-line error that names
what was expected (argparse prefixes the option's name: ``argument --episodes: ...``)."""

from __future__ import annotations

import argparse
import math


def _number(text: str, kind: type, what: str):
    try:
        value = kind(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not {what}") from None
    if kind is float and not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} is not {what}")
    return value


def positive_int(text: str) -> int:
    """An integer >= 1 (a count of episodes, worlds, steps ...)."""
    value = _number(text, int, "a whole number")
    if value < 1:
        raise argparse.ArgumentTypeError(f"{value} must be at least 1")
    return value


def nonneg_int(text: str) -> int:
    """An integer >= 0 (a seed, a count that may be zero)."""
    value = _number(text, int, "a whole number")
    if value < 0:
        raise argparse.ArgumentTypeError(f"{value} must be 0 or more")
    return value


def positive_float(text: str) -> float:
    """A finite number > 0 (seconds, rates)."""
    value = _number(text, float, "a finite number")
    if value <= 0:
        raise argparse.ArgumentTypeError(f"{value:g} must be greater than 0")
    return value


def nonneg_float(text: str) -> float:
    """A finite number >= 0 (latencies, margins)."""
    value = _number(text, float, "a finite number")
    if value < 0:
        raise argparse.ArgumentTypeError(f"{value:g} must be 0 or more")
    return value


def fraction(text: str) -> float:
    """A probability in [0, 1]."""
    value = _number(text, float, "a number in [0, 1]")
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"{value:g} is not in [0, 1]")
    return value


def team(text: str) -> str:
    """A team string ``<M>m<C>c`` (``2m1c``: 2 MUAVs, 1 CUAV), returned normalised."""
    from hgam_fly.errors import TeamSpecError
    from hgam_fly.profile import parse_team

    try:
        return str(parse_team(text.replace(" ", "").lower()))
    except TeamSpecError as err:
        raise argparse.ArgumentTypeError(str(err)) from None
