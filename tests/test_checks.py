"""swarm_patrol.checks: the validators of option values, at and beyond their bounds."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

from swarm_patrol.checks import check_bools, check_choice, check_int, check_number


@pytest.mark.parametrize("value", [1, 7, np.int64(3), np.int32(1)])
def test_integers_at_or_above_the_bound_pass(value) -> None:
    check_int("n", value)


@pytest.mark.parametrize("value", [0, -2, True, False, 1.0, "2", None, np.float64(2.0)])
def test_anything_else_is_refused_by_name(value) -> None:
    with pytest.raises(ValueError, match=r"^n must be an int >= 1, got "):
        check_int("n", value)


def test_an_int_range_names_both_ends() -> None:
    check_int("k", 2, 2, 16)
    check_int("k", 16, 2, 16)
    for value in (1, 17):
        with pytest.raises(ValueError, match=rf"^k must be an int in \[2, 16\], got {value}$"):
            check_int("k", value, 2, 16)


def test_numbers_closed_and_half_open() -> None:
    check_number("p", 0.0, 0.0, 1.0)
    check_number("p", 1, 0.0, 1.0)
    check_number("lr", 1e-9, 0.0, 1.0, low_open=True)
    with pytest.raises(ValueError, match=r"^lr must be a number in \(0.0, 1.0\], got 0.0$"):
        check_number("lr", 0.0, 0.0, 1.0, low_open=True)
    for bad in (-0.1, 1.1, math.nan, True, "0.5", None):
        with pytest.raises(ValueError, match=r"^p must be a number in \[0.0, 1.0\], got "):
            check_number("p", bad, 0.0, 1.0)
    # No upper bound: any finite number above the lower one, never infinity.
    check_number("delta", 1e300, 0.0, low_open=True)
    with pytest.raises(ValueError, match="delta"):
        check_number("delta", math.inf, 0.0, low_open=True)


def test_a_choice_lists_what_is_allowed_as_given() -> None:
    check_choice("mode", "static", ("static", "dynamic"))
    with pytest.raises(ValueError, match=r"^mode must be one of \('static', 'dynamic'\), got 'x'$"):
        check_choice("mode", "x", ("static", "dynamic"))
    with pytest.raises(ValueError, match=r"one of \['a', 'b'\]"):
        check_choice("name", "c", ["a", "b"])


def test_bools_name_the_dataclass_and_the_field() -> None:
    @dataclass
    class Options:
        fast: object = True
        quiet: object = False

    check_bools(Options(), ("fast", "quiet"))
    with pytest.raises(ValueError, match=r"^Options\.quiet must be a bool, got 0$"):
        check_bools(Options(quiet=0), ("fast", "quiet"))
