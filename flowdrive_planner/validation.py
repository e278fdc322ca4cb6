"""Checks shared by the dataclasses: every message names the field, the expected and the received.

Arrays (the scene and feature boundaries): :func:`check_array`, :func:`check_finite`, :func:`check_enum`;
:func:`owned_array` (a checked, read-only copy (:func:`read_only`): what a scene object validated is what it keeps) and
:func:`check_magnitude` (a plausibility bound, named in the message: :data:`MAX_SPEED_MPS` and the other limits
below).
Scalars and sequences (the settings dataclasses' ``__post_init__``): :func:`check_bool`, :func:`check_int`,
:func:`check_number` (with :func:`check_positive`, :func:`check_non_negative`, :func:`check_probability`),
:func:`check_one_of`, :func:`check_numbers`; :func:`check_fields` applies one of them to several fields.
Types of mappings (YAML nodes) are checked earlier, by :func:`flowdrive_planner.config_mapping.from_mapping`.
"""

from __future__ import annotations

import collections.abc
import dataclasses
import math
import numbers
from enum import IntEnum
from typing import Any, Callable, Dict, Mapping, Optional, Sequence, Tuple, Type, TypeVar

import numpy as np

__all__ = [
    "MAX_ACCELERATION_MPS2",
    "MAX_COORDINATE_M",
    "MAX_HEADING_RAD",
    "MAX_OBJECT_SIZE_M",
    "MAX_SPEED_MPS",
    "MAX_STEERING_ANGLE_RAD",
    "MAX_TIME_S",
    "MAX_YAW_RATE_RADPS",
    "MIN_FRAME_INTERVAL_S",
    "check_array",
    "check_bool",
    "check_bool_mask",
    "check_box_sizes",
    "check_enum",
    "check_enum_codes",
    "check_fields",
    "check_finite",
    "check_global_poses",
    "check_ids",
    "check_int",
    "check_magnitude",
    "check_non_negative",
    "check_number",
    "check_numbers",
    "check_one_of",
    "check_positive",
    "check_probability",
    "known_fields",
    "owned_array",
    "read_only",
    "set_field",
]

V = TypeVar("V")

# Plausibility limits of the scene objects (``scene.py``, ``map_view.py``): far beyond any road vehicle or map, so
# that they refuse only garbage (a sensor glitch, a unit error, a fuzzer) with a message naming the limit.
MAX_SPEED_MPS = 100.0  # [m/s] ego and agent speeds (360 km/h) and lane speed limits
MAX_ACCELERATION_MPS2 = 100.0  # [m/s^2] ego acceleration magnitude (about 10 g)
MAX_YAW_RATE_RADPS = 50.0  # [rad/s] ego yaw rate
MAX_STEERING_ANGLE_RAD = 0.5 * math.pi  # [rad] ego front-wheel steering angle
MAX_OBJECT_SIZE_M = 100.0  # [m] agent and static-object box width / length, ego vehicle dimensions
MAX_COORDINATE_M = 1.0e7  # [m] |x|, |y| of every global position (UTM coordinates are below 1e7 m)
MAX_HEADING_RAD = 1.0e3  # [rad] |heading| (wrapped or not; beyond this cos / sin lose their precision)
MAX_TIME_S = 1.0e10  # [s] |timestamp| (the devkit's UNIX times are about 1.7e9 s)
MIN_FRAME_INTERVAL_S = 1.0e-3  # [s] smallest step between two ego history frames


def _shape_text(shape: Sequence[Optional[int]]) -> str:
    return "[" + ", ".join("*" if size is None else str(size) for size in shape) + "]"


def check_array(
    name: str,
    value: object,
    shape: Sequence[Optional[int]],
    dtype: type | np.dtype = np.float64,
    finite: bool = True,
) -> np.ndarray:
    """Convert ``value`` to an array of ``dtype`` and check its shape (``None`` = any size) and finiteness.

    Raises:
        ValueError: naming ``name`` when the rank, a dimension or a value (NaN, inf) is wrong.
    """
    if isinstance(value, np.ndarray) and value.dtype.kind == "c" and np.dtype(dtype).kind != "c":
        raise ValueError(f"{name}: expected real values of shape {_shape_text(shape)}, got complex {value.dtype}")
    try:
        array = np.asarray(value, dtype=dtype)
    except (TypeError, ValueError, OverflowError) as error:
        kind = np.dtype(dtype).name
        dtype_of = getattr(value, "dtype", None)
        got = type(value).__name__ if dtype_of is None else f"{type(value).__name__} of dtype {dtype_of}"
        raise ValueError(
            f"{name}: expected an array of {kind} values of shape {_shape_text(shape)}, got {got} ({error})"
        ) from error
    expected_rank = len(shape)
    if array.ndim != expected_rank or any(
        size is not None and size != actual for size, actual in zip(shape, array.shape)
    ):
        raise ValueError(f"{name}: expected shape {_shape_text(shape)}, got {list(array.shape)}")
    if finite:
        check_finite(name, array)
    return array


def owned_array(
    name: str,
    value: object,
    shape: Sequence[Optional[int]],
    dtype: type | np.dtype = np.float64,
    finite: bool = True,
) -> np.ndarray:
    """:func:`check_array`, then a read-only copy: later writes by the caller do not reach it, and writes through
    it raise ``ValueError: assignment destination is read-only`` (it is a view of a read-only copy, so its
    ``WRITEABLE`` flag cannot be set back either)."""
    return read_only(np.array(check_array(name, value, shape, dtype, finite), copy=True))


def read_only(array: np.ndarray) -> np.ndarray:
    """A read-only view of ``array``, which is made read-only too (no copy: pass an array nobody else holds); the
    view's ``WRITEABLE`` flag cannot be set back, since its base is read-only."""
    array.setflags(write=False)
    view = array.view()
    view.setflags(write=False)
    return view


def check_magnitude(
    name: str, array: np.ndarray, limit: float, limit_name: str, unit: str, what: str = "|values|", axis: bool = False
) -> None:
    """Raise ``ValueError`` naming ``name`` and the limit ``limit_name = limit unit`` if an entry of ``array``
    exceeds it in absolute value (``axis``: the Euclidean norm over the last axis, e.g. a speed from a velocity)."""
    magnitude = np.hypot.reduce(array, axis=-1) if axis and array.size else np.abs(array)
    if magnitude.size and not np.all(magnitude <= limit):
        bad = np.argwhere(~(magnitude <= limit))[0].tolist()
        raise ValueError(
            f"{name}: expected {what} <= {limit_name} = {limit:g} {unit}, "
            f"got {magnitude[tuple(bad)]:g} {unit} at index {bad}"
        )


def check_finite(name: str, array: np.ndarray) -> None:
    """Raise ``ValueError`` naming ``name`` if ``array`` holds NaN or inf."""
    if array.dtype.kind == "f" and not np.all(np.isfinite(array)):
        bad = np.argwhere(~np.isfinite(array))[0].tolist()
        raise ValueError(f"{name}: expected finite values, got {array[tuple(bad)]} at index {bad}")


def check_enum(name: str, values: np.ndarray, enum: Type[IntEnum]) -> np.ndarray:
    """Integer enum codes from ``values`` (any numeric dtype); a non-integral or unknown code raises ``ValueError``."""
    allowed = np.array([member.value for member in enum])
    unknown = values[~np.isin(values, allowed)]
    if unknown.size:
        raise ValueError(f"{name}: expected values in {[m.name for m in enum]}, got unknown type {unknown[0]}")
    return values.astype(np.int64)


def check_ids(name: str, value: object, what: str = "ids") -> Tuple[str, ...]:
    """``value`` (a sequence of identifiers, not a string) as a tuple of ``str``; else ``ValueError``."""
    if isinstance(value, (str, bytes)) or not isinstance(value, collections.abc.Iterable):
        shown = f"the string {value!r}" if isinstance(value, (str, bytes)) else type(value).__name__
        raise ValueError(f"{name}: expected a sequence of {what}, got {shown}")
    return tuple(str(item) for item in value)


def set_field(obj: object, name: str, value: object) -> None:
    """Assign a converted field of a frozen dataclass during its ``__post_init__``."""
    object.__setattr__(obj, name, value)


# --- scalars and sequences ------------------------------------------------------------------------------------------
def _bounds(above: Optional[float], at_least: Optional[float], at_most: Optional[float], below: Optional[float]) -> str:
    """`` > 0``, `` in [0, 1)`` ... (empty without bounds)."""
    low, low_open = (above, True) if above is not None else (at_least, False)
    high, high_open = (below, True) if below is not None else (at_most, False)
    if low is not None and high is not None:
        return f" in {'(' if low_open else '['}{low:g}, {high:g}{')' if high_open else ']'}"
    if low is not None:
        return f" {'>' if low_open else '>='} {low:g}"
    if high is not None:
        return f" {'<' if high_open else '<='} {high:g}"
    return ""


def _within(
    value: Any, above: Optional[float], at_least: Optional[float], at_most: Optional[float], below: Optional[float]
) -> bool:
    return (
        (above is None or value > above)
        and (at_least is None or value >= at_least)
        and (at_most is None or value <= at_most)
        and (below is None or value < below)
    )


def _is_number(value: object) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(value)


def _is_int(value: object) -> bool:
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


def check_bool(name: str, value: V) -> V:
    """``value`` if it is a ``bool`` (not 0 / 1), else ``ValueError`` naming ``name``."""
    if not isinstance(value, bool):
        raise ValueError(f"{name}: expected a bool, got {value!r}")
    return value


def check_int(name: str, value: V, minimum: Optional[int] = None, maximum: Optional[int] = None) -> V:
    """``value`` if it is an integer (not a bool) in ``[minimum, maximum]`` (either bound optional)."""
    if not (_is_int(value) and _within(value, None, minimum, maximum, None)):
        what = (
            "a positive int" if minimum == 1 and maximum is None else "an int" + _bounds(None, minimum, maximum, None)
        )
        raise ValueError(f"{name}: expected {what}, got {value!r}")
    return value


def check_number(
    name: str,
    value: V,
    *,
    above: Optional[float] = None,
    at_least: Optional[float] = None,
    at_most: Optional[float] = None,
    below: Optional[float] = None,
    what: str = "a finite number",
) -> V:
    """``value`` if it is a finite real number (not a bool) within the given bounds (``above`` / ``below``
    exclusive, ``at_least`` / ``at_most`` inclusive); ``what`` words the expectation in the message."""
    if not (_is_number(value) and _within(value, above, at_least, at_most, below)):
        raise ValueError(f"{name}: expected {what}{_bounds(above, at_least, at_most, below)}, got {value!r}")
    return value


def check_positive(name: str, value: V) -> V:
    """``value`` if it is a finite number > 0."""
    return check_number(name, value, above=0.0)


def check_non_negative(name: str, value: V) -> V:
    """``value`` if it is a finite number >= 0."""
    return check_number(name, value, at_least=0.0)


def check_probability(name: str, value: V, include_one: bool = True) -> V:
    """``value`` if it lies in ``[0, 1]`` (``[0, 1)`` with ``include_one=False``)."""
    if include_one:
        return check_number(name, value, at_least=0.0, at_most=1.0, what="a probability")
    return check_number(name, value, at_least=0.0, below=1.0, what="a probability")


def check_one_of(name: str, value: V, allowed: Sequence[Any]) -> V:
    """``value`` if it is one of ``allowed`` (a bool never counts as 0 / 1)."""
    if not any(type(value) is type(option) and value == option for option in allowed):
        raise ValueError(f"{name}: expected one of {list(allowed)}, got {value!r}")
    return value


def check_numbers(
    name: str,
    values: Any,
    *,
    length: Optional[int] = None,
    min_length: int = 0,
    labels: Sequence[str] = (),
    integer: bool = False,
    increasing: bool = False,
    non_decreasing: bool = False,
    above: Optional[float] = None,
    at_least: Optional[float] = None,
    at_most: Optional[float] = None,
    below: Optional[float] = None,
) -> Tuple[Any, ...]:
    """``values`` (a list, tuple or other sequence of finite numbers, or of ints with ``integer``) as a tuple
    (floats unless ``integer``), after checking the count (``length``, or ``len(labels)`` with the labels in the
    message; at least ``min_length``), the bounds of every value and the order (strictly ``increasing`` or
    ``non_decreasing``)."""
    kind = "ints" if integer else "finite numbers"
    if isinstance(values, (str, bytes)) or not isinstance(values, collections.abc.Sequence):
        raise ValueError(f"{name}: expected a sequence of {kind}, got {values!r}")
    if labels:
        length = len(labels)
    if length is not None and len(values) != length:
        named = f" ({', '.join(labels)})" if labels else ""
        raise ValueError(f"{name}: expected {length} values{named}, got {len(values)}")
    if len(values) < min_length:
        raise ValueError(f"{name}: expected at least {min_length} value{'s' * (min_length > 1)}, got {len(values)}")
    valid = _is_int if integer else _is_number
    pairs = list(zip(values, values[1:]))
    good = (
        all(valid(v) and _within(v, above, at_least, at_most, below) for v in values)
        and not (increasing and any(b <= a for a, b in pairs))
        and not (non_decreasing and any(b < a for a, b in pairs))
    )
    if not good:
        order = "increasing " if increasing else "non-decreasing " if non_decreasing else ""
        raise ValueError(
            f"{name}: expected {order}{kind}{_bounds(above, at_least, at_most, below)}, got {list(values)}"
        )
    return tuple(int(v) for v in values) if integer else tuple(float(v) for v in values)


def check_fields(config: object, check: Callable[..., Any], names: Sequence[str], **options: Any) -> None:
    """``check(f"{Type}.{name}", value, **options)`` for each field ``name`` of the dataclass ``config``; the
    returned value is stored back (a frozen dataclass too), so a sequence check leaves a tuple."""
    owner = type(config).__name__
    for name in names:
        set_field(config, name, check(f"{owner}.{name}", getattr(config, name), **options))


def known_fields(config_type: type, values: Mapping[str, Any]) -> Dict[str, Any]:
    """``values`` as a dict, after checking that every key names a field of the dataclass ``config_type``.

    Prefer :func:`flowdrive_planner.config_mapping.from_mapping`, which also checks the types and recurses into
    nested settings; this remains for ``nuplan/flow_objective.py`` until that file moves to it.

    Raises:
        ValueError: naming the unknown keys and the accepted ones.
    """
    known = {item.name for item in dataclasses.fields(config_type)}
    unknown = sorted(set(values) - known)
    if unknown:
        raise ValueError(f"{config_type.__name__}: unknown keys {unknown}; expected a subset of {sorted(known)}")
    return dict(values)


def check_global_poses(name: str, poses: np.ndarray) -> None:
    """Plausibility of global poses ``[..., 3]``: positions within MAX_COORDINATE_M, headings within MAX_HEADING_RAD."""
    check_magnitude(name, poses[..., :2], MAX_COORDINATE_M, "MAX_COORDINATE_M", "m", "|x|, |y|")
    check_magnitude(name, poses[..., 2], MAX_HEADING_RAD, "MAX_HEADING_RAD", "rad", "|heading|")


def check_box_sizes(name: str, sizes: np.ndarray) -> None:
    """Box (width, length) ``[..., 2]`` in [0, MAX_OBJECT_SIZE_M]."""
    if np.any(sizes < 0):
        raise ValueError(f"{name}: expected non-negative (width, length), got a negative size")
    check_magnitude(name, sizes, MAX_OBJECT_SIZE_M, "MAX_OBJECT_SIZE_M", "m", "(width, length)")


def check_enum_codes(name: str, value: object, shape: Tuple[Optional[int], ...], enum: type) -> np.ndarray:
    """Read-only int64 codes of ``enum`` (an IntEnum); strings are refused with the accepted codes named."""
    raw = np.asarray(value) if not isinstance(value, np.ndarray) else value
    if raw.dtype.kind in "USO" and raw.size and not all(isinstance(item, (int, np.integer)) for item in raw.flat):
        members = ", ".join(f"{member.name} = {member.value}" for member in enum)  # type: ignore[attr-defined]
        raise ValueError(f"{name}: expected integer {enum.__name__} codes ({members}), got {raw.dtype} values")
    return read_only(check_enum(name, check_array(name, raw, shape), enum))


def check_bool_mask(name: str, value: object, shape: Tuple[Optional[int], ...]) -> np.ndarray:
    """Read-only bool mask; numbers other than 0 / 1 (NaN included) are refused rather than read as True."""
    raw = np.asarray(value) if not isinstance(value, np.ndarray) else value
    if raw.dtype.kind in "iuf" and raw.size and not np.all((raw == 0) | (raw == 1)):
        raise ValueError(f"{name}: expected booleans (or 0 / 1), got {raw.dtype} values other than 0 / 1")
    return owned_array(name, raw, shape, dtype=bool)
