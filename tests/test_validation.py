"""The shared scalar and sequence checks: what they accept, and messages naming the field, the expected, the value."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Tuple

import numpy as np
import pytest

from flowdrive_planner.validation import (
    check_bool,
    check_fields,
    check_int,
    check_non_negative,
    check_number,
    check_numbers,
    check_one_of,
    check_positive,
    check_probability,
)


def test_accepted_values_come_back_unchanged() -> None:
    assert check_bool("a", False) is False
    assert check_int("a", 3, minimum=1) == 3 and check_int("a", np.int64(0), minimum=0) == 0
    assert check_int("a", 5, minimum=1, maximum=5) == 5
    assert check_positive("a", 1e-12) == 1e-12 and check_positive("a", 2) == 2
    assert check_non_negative("a", 0.0) == 0.0
    assert check_number("a", -3.8, at_most=0.0) == -3.8
    assert check_probability("a", 1.0) == 1.0 and check_probability("a", 0.0, include_one=False) == 0.0
    assert check_one_of("a", "x", ("x", "y")) == "x"


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: check_bool("C.f", 1), r"^C\.f: expected a bool, got 1$"),
        (lambda: check_int("C.f", 0, minimum=1), r"^C\.f: expected a positive int, got 0$"),
        (lambda: check_int("C.f", True, minimum=0), r"^C\.f: expected an int >= 0, got True$"),
        (lambda: check_int("C.f", 2.0, minimum=2), r"^C\.f: expected an int >= 2, got 2\.0$"),
        (lambda: check_int("C.f", 151, minimum=1, maximum=150), r"^C\.f: expected an int in \[1, 150\], got 151$"),
        (lambda: check_positive("C.f", 0.0), r"^C\.f: expected a finite number > 0, got 0\.0$"),
        (lambda: check_positive("C.f", float("inf")), r"^C\.f: expected a finite number > 0, got inf$"),
        (lambda: check_positive("C.f", True), r"^C\.f: expected a finite number > 0, got True$"),
        (lambda: check_non_negative("C.f", float("nan")), r"^C\.f: expected a finite number >= 0, got nan$"),
        (lambda: check_number("C.f", 1.0, at_most=0.0), r"^C\.f: expected a finite number <= 0, got 1\.0$"),
        (lambda: check_probability("C.f", 1.5), r"^C\.f: expected a probability in \[0, 1\], got 1\.5$"),
        (
            lambda: check_probability("C.f", 1.0, include_one=False),
            r"^C\.f: expected a probability in \[0, 1\), got 1\.0$",
        ),
        (lambda: check_one_of("C.f", "z", ("x", "y")), r"^C\.f: expected one of \['x', 'y'\], got 'z'$"),
        (lambda: check_one_of("C.f", True, (1, 2)), r"^C\.f: expected one of \[1, 2\], got True$"),
    ],
)
def test_rejections_name_the_field_the_expectation_and_the_value(call: Any, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        call()


def test_sequences_become_tuples_after_the_count_bound_and_order_checks() -> None:
    assert check_numbers("s", [1, 2.5]) == (1.0, 2.5)
    assert check_numbers("s", (0, 3, 3), integer=True, non_decreasing=True, at_least=0) == (0, 3, 3)
    assert check_numbers("s", (), increasing=True) == ()
    assert check_numbers("s", [0.5, 1.0], increasing=True, above=0.0, at_most=1.0) == (0.5, 1.0)
    cases = [
        (lambda: check_numbers("C.s", "12"), r"^C\.s: expected a sequence of finite numbers, got '12'$"),
        (lambda: check_numbers("C.s", [1.0], length=2), r"^C\.s: expected 2 values, got 1$"),
        (lambda: check_numbers("C.s", [1.0], labels=("x", "y")), r"^C\.s: expected 2 values \(x, y\), got 1$"),
        (lambda: check_numbers("C.s", [], min_length=1), r"^C\.s: expected at least 1 value, got 0$"),
        (lambda: check_numbers("C.s", [float("nan")]), r"^C\.s: expected finite numbers, got \[nan\]$"),
        (
            lambda: check_numbers("C.s", [0.6, 0.5], increasing=True, above=0.0, at_most=1.0),
            r"^C\.s: expected increasing finite numbers in \(0, 1\], got \[0\.6, 0\.5\]$",
        ),
        (
            lambda: check_numbers("C.s", [3, 0], integer=True, non_decreasing=True, at_least=0),
            r"^C\.s: expected non-decreasing ints >= 0, got \[3, 0\]$",
        ),
        (lambda: check_numbers("C.s", [1.5], integer=True), r"^C\.s: expected ints, got \[1\.5\]$"),
    ]
    for call, message in cases:
        with pytest.raises(ValueError, match=message):
            call()


@dataclass(frozen=True)
class _Settings:
    a: int = 1
    b: int = 2
    values: Tuple[float, ...] = (1.0,)


def test_check_fields_names_the_owner_and_stores_the_checked_value() -> None:
    settings = _Settings(values=[1, 2])  # type: ignore[arg-type]
    check_fields(settings, check_numbers, ("values",), min_length=1)
    assert settings.values == (1.0, 2.0)  # a frozen dataclass gets the tuple
    with pytest.raises(ValueError, match=r"^_Settings\.a: expected an int >= 2, got 1$"):
        check_fields(_Settings(), check_int, ("b", "a"), minimum=2)
