"""Command-line values: good ones through, bad ones a one-line error that says what was expected."""

from __future__ import annotations

import argparse

import pytest

from hgam_fly.argtypes import fraction, nonneg_float, nonneg_int, positive_float, positive_int, team


@pytest.mark.parametrize("kind, text, value", [
    (positive_int, "3", 3), (nonneg_int, "0", 0), (positive_float, "0.5", 0.5), (nonneg_float, "0", 0.0),
    (fraction, "1", 1.0), (team, " 4M2C ", "4m2c"),
])
def test_good_values_pass(kind, text, value):
    assert kind(text) == value


@pytest.mark.parametrize("kind, text, needle", [
    (positive_int, "0", "at least 1"), (positive_int, "-3", "at least 1"), (positive_int, "2.5", "whole number"),
    (nonneg_int, "-1", "0 or more"), (positive_float, "0", "greater than 0"), (positive_float, "inf", "finite"),
    (nonneg_float, "nan", "finite"), (fraction, "1.5", "[0, 1]"), (team, "abc", "<M>m<C>c"),
    (team, "0m1c", "out of range"),
])
def test_bad_values_say_what_was_expected(kind, text, needle):
    with pytest.raises(argparse.ArgumentTypeError, match=needle.replace("[", r"\[").replace("]", r"\]")):
        kind(text)
