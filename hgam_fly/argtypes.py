"""Argument types for the command lines: each turns a bad value into a one-line error that names
what was expected (argparse prefixes the option's name: ``argument --episodes: ...``)."""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable


def _number(text: str, kind: type, what: str, ok: Callable[[float], bool], need: str):
    try:
        value = kind(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not {what}") from None
    if (kind is float and not math.isfinite(value)) or not ok(value):
        raise argparse.ArgumentTypeError(f"{text!r} {need}")
    return value


def positive_int(text: str) -> int:
    """An integer >= 1 (a count of episodes, worlds, steps ...)."""
    return _number(text, int, "a whole number", lambda v: v >= 1, "must be at least 1")


def nonneg_int(text: str) -> int:
    """An integer >= 0 (a seed, a count that may be zero)."""
    return _number(text, int, "a whole number", lambda v: v >= 0, "must be 0 or more")


def positive_float(text: str) -> float:
    """A finite number > 0 (seconds, rates)."""
    return _number(text, float, "a finite number", lambda v: v > 0, "must be a finite number greater than 0")


def nonneg_float(text: str) -> float:
    """A finite number >= 0 (latencies, margins)."""
    return _number(text, float, "a finite number", lambda v: v >= 0, "must be a finite number, 0 or more")


def fraction(text: str) -> float:
    """A probability in [0, 1]."""
    return _number(text, float, "a number in [0, 1]", lambda v: 0.0 <= v <= 1.0, "is not in [0, 1]")


def team(text: str) -> str:
    """A team string ``<M>m<C>c`` (``2m1c``: 2 MUAVs, 1 CUAV), returned normalised."""
    from hgam_fly.errors import TeamSpecError
    from hgam_fly.profile import parse_team

    try:
        return str(parse_team(text.replace(" ", "").lower()))
    except TeamSpecError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def seed_list(text: str) -> list[int]:
    """Distinct run seeds, comma-separated (``0,1,2``) or a range (``0-4``)."""
    seeds: list[int] = []
    for part in text.replace(" ", "").split(","):
        lo, dash, hi = part.partition("-")
        try:
            span = range(int(lo), int(hi) + 1) if dash else [int(lo)]
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a list of seeds, e.g. 0,1,2 or 0-4") from None
        seeds.extend(span)
    if not seeds or min(seeds) < 0 or len(set(seeds)) != len(seeds):
        raise argparse.ArgumentTypeError(f"{text!r}: seeds are distinct integers >= 0, e.g. 0,1,2")
    return seeds
