"""Map styles of the embedded world: the parameter ranges the road and junction generators draw from.

``standard`` is the world every model has been trained on (its numbers are those the generators always used, and
it draws exactly the same random numbers, so its scenarios are byte-identical to those made before styles
existed). ``wide`` widens the training variety. ``tight`` is the held-out style: narrow lanes, tighter and more
frequent curves, junction arms off right angles and smaller corner margins; it is for evaluation only
(``config/suite/synthetic_heldout.yaml``) and refused for training data (``held_out``).

A style is passed explicitly (a name or a :class:`MapStyle`) from ``generate_scenario`` down to
``random_road_spec`` / ``random_intersection_spec``; nothing here is mutable module state.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Dict, Sequence, Tuple, Union

import numpy as np

from flowdrive_planner.config_mapping import check_types
from flowdrive_planner.validation import check_number, check_numbers, check_probability

__all__ = [
    "DEFAULT_MAP_STYLE",
    "MAP_STYLES",
    "MapStyle",
    "check_training_map_styles",
    "draw_map_style",
    "map_style_names",
    "resolve_map_style",
]

MAX_ARM_SKEW_RAD = float(np.deg2rad(30.0))  # junction building tells movements and crossing arms apart at 30 deg
_NAME = re.compile(r"^[a-z][a-z0-9]*$")  # no "_": tokens ``syn_{style}_{seed}`` stay unambiguous


@dataclass(frozen=True)
class MapStyle:
    """The parameters the road and junction generators draw from.

    Attributes:
        name: the style's name (lower-case letters and digits; part of non-standard scenario tokens).
        lane_width_m: ``(low, high)`` range [m] of the uniform lane width (roads and junctions).
        curve_lateral_accel_mps2: lateral acceleration [m/s^2] at the speed limit that sets a curve's smallest
            radius, ``limit^2 / curve_lateral_accel_mps2``.
        curve_min_radius_m: smallest curve radius [m] at any speed limit.
        curve_radius_spread: a curve's radius is uniform in ``[r_min, curve_radius_spread * r_min]`` (>= 1).
        curved_probability: probability that a road (whose family does not fix it) is curved.
        arm_skew_rad: junction skew [rad]: the crossing road of a 4-way junction (the stem of a T) is turned by a
            uniform angle in ``[-arm_skew_rad, arm_skew_rad]`` off the right angle (0: right angles; below 30 deg).
        corner_margin_m: ``(low, high)`` range [m] of the uniform distance from the crossing road's edge to the
            stop line.
        held_out: an evaluation-only style, refused for training data.
    """

    name: str
    lane_width_m: Tuple[float, float] = (3.0, 3.75)
    curve_lateral_accel_mps2: float = 2.0
    curve_min_radius_m: float = 60.0
    curve_radius_spread: float = 2.5
    curved_probability: float = 0.5
    arm_skew_rad: float = 0.0
    corner_margin_m: Tuple[float, float] = (9.0, 12.0)
    held_out: bool = False

    def __post_init__(self) -> None:
        check_types(self)
        if not _NAME.match(self.name):
            raise ValueError(f"MapStyle.name: expected lower-case letters and digits (a-z first), got {self.name!r}")
        check_numbers(
            "MapStyle.lane_width_m",
            self.lane_width_m,
            labels=("low", "high"),
            non_decreasing=True,
            at_least=2.0,
            at_most=6.0,
        )
        check_number("MapStyle.curve_lateral_accel_mps2", self.curve_lateral_accel_mps2, above=0.0, at_most=10.0)
        check_number("MapStyle.curve_min_radius_m", self.curve_min_radius_m, above=0.0)
        check_number("MapStyle.curve_radius_spread", self.curve_radius_spread, at_least=1.0)
        check_probability("MapStyle.curved_probability", self.curved_probability)
        check_number("MapStyle.arm_skew_rad", self.arm_skew_rad, at_least=0.0, below=MAX_ARM_SKEW_RAD)
        check_numbers(
            "MapStyle.corner_margin_m", self.corner_margin_m, labels=("low", "high"), non_decreasing=True, above=0.0
        )

    def min_curve_radius(self, speed_limit: float) -> float:
        """The smallest curve radius [m] at ``speed_limit`` [m/s]."""
        return max(self.curve_min_radius_m, speed_limit**2 / self.curve_lateral_accel_mps2)


MAP_STYLES: Dict[str, MapStyle] = {
    # The world as it always was (roads.py / intersections.py before styles): do not change these numbers.
    "standard": MapStyle("standard"),
    # Training variety: wide lanes, gentler and fewer curves, roomier junction corners.
    "wide": MapStyle(
        "wide",
        lane_width_m=(3.75, 4.3),
        curve_lateral_accel_mps2=1.6,
        curve_min_radius_m=80.0,
        curve_radius_spread=2.5,
        curved_probability=0.4,
        corner_margin_m=(10.0, 14.0),
    ),
    # Held out (evaluation only): narrow lanes, tight and frequent curves, skewed junctions, small corners.
    "tight": MapStyle(
        "tight",
        lane_width_m=(2.75, 3.05),
        curve_lateral_accel_mps2=3.0,
        curve_min_radius_m=38.0,
        curve_radius_spread=1.8,
        curved_probability=0.8,
        arm_skew_rad=float(np.deg2rad(22.0)),
        corner_margin_m=(6.0, 8.5),
        held_out=True,
    ),
}
DEFAULT_MAP_STYLE = "standard"


def map_style_names() -> Tuple[str, ...]:
    """The registered style names (registry order)."""
    return tuple(MAP_STYLES)


def resolve_map_style(style: Union[str, MapStyle]) -> MapStyle:
    """The :class:`MapStyle` of a registered name (or ``style`` itself).

    Raises:
        ValueError: an unknown name (the message lists the registered ones), or a MapStyle under a registered
            name with other parameters (its scenarios would share the registered style's tokens).
    """
    if isinstance(style, MapStyle):
        registered = MAP_STYLES.get(style.name)
        if registered is not None and registered != style:
            raise ValueError(
                f"map_style: {style.name!r} is a registered style name with other parameters; name a new style "
                f"differently (registered: {list(MAP_STYLES)})"
            )
        return style
    if isinstance(style, str) and style in MAP_STYLES:
        return MAP_STYLES[style]
    raise ValueError(f"map_style: expected one of {list(MAP_STYLES)} (or a MapStyle), got {style!r}")


def check_training_map_styles(names: Sequence[str], allow_held_out: bool = False) -> Tuple[str, ...]:
    """``names`` as a tuple after checking each is registered, none repeats, and none is held out (unless
    ``allow_held_out``).

    Raises:
        ValueError: no name, an unknown or repeated name, or a held-out style without ``allow_held_out``.
    """
    styles = tuple(resolve_map_style(name).name for name in names)
    if not styles:
        raise ValueError(f"map_styles: expected at least one of {list(MAP_STYLES)}, got none")
    if len(set(styles)) != len(styles):
        raise ValueError(f"map_styles: expected distinct styles, got {list(styles)}")
    held_out = [name for name in styles if MAP_STYLES[name].held_out]
    if held_out and not allow_held_out:
        raise ValueError(
            f"map_styles: {held_out} is the held-out map style family (evaluation only: the synthetic-heldout "
            "suite); it is refused for training data unless explicitly allowed (flowdrive generate --allow-held-out)"
        )
    return styles


def draw_map_style(seed: int, names: Sequence[str]) -> str:
    """The style of training scenario ``seed`` among ``names``: the only one without drawing, else uniform from
    the seed's own stream ``[seed, 2]`` (independent of the type stream ``[seed, 0]`` and the world streams
    ``[seed, 1, attempt]``), so deterministic per seed."""
    if len(names) == 1:
        return str(names[0])
    if not names:
        raise ValueError("draw_map_style.names: expected at least one style, got none")
    rng = np.random.default_rng([int(seed), 2])
    return str(names[int(rng.integers(len(names)))])
