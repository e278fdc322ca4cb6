"""The ego state array shared by the tracker and the scorer, and the ego box it sweeps.

A state array has 11 channels in the order of :class:`StateIndex` (rear-axle reference, body-frame velocity and
acceleration); candidates are stacked as ``[K, T+1, 11]`` with row 0 the current ego state and a fixed step ``dt``.
"""

from __future__ import annotations

from dataclasses import replace
from enum import IntEnum

import numpy as np

from flowdrive_planner.scene import VehicleParameters
from flowdrive_planner.state_index import StateIndex

__all__ = ["BoxPoint", "ego_box_coords", "grown_vehicle", "speeds"]


class BoxPoint(IntEnum):
    """Points of the ego box in :func:`ego_box_coords`; 0 -> 3 is the front bumper."""

    FRONT_LEFT = 0
    REAR_LEFT = 1
    REAR_RIGHT = 2
    FRONT_RIGHT = 3
    CENTER = 4


def grown_vehicle(vehicle: VehicleParameters, margin_m: float) -> VehicleParameters:
    """``vehicle`` with its box grown by ``margin_m`` [m] on every side; the box centre stays where it was."""
    return replace(
        vehicle,
        width=vehicle.width + 2.0 * margin_m,
        front_length=vehicle.front_length + margin_m,
        rear_length=vehicle.rear_length + margin_m,
    )


def ego_box_coords(states: np.ndarray, vehicle: VehicleParameters) -> np.ndarray:
    """Corners and centre ``[..., 5, 2]`` [m] (order :class:`BoxPoint`) of the ego box for states ``[..., 11]``.

    The box centre lies ``rear_axle_to_center`` ahead of the rear axle; the box is ``length`` x ``width``.
    """
    heading = states[..., StateIndex.HEADING]
    cos, sin = np.cos(heading), np.sin(heading)
    # cos/sin of the left normal, written as heading + pi/2 (bitwise the same boxes as the reference scorer).
    normal_cos, normal_sin = np.cos(heading + np.pi / 2.0), np.sin(heading + np.pi / 2.0)
    center_x = states[..., StateIndex.X] + vehicle.rear_axle_to_center * cos
    center_y = states[..., StateIndex.Y] + vehicle.rear_axle_to_center * sin
    half_length, half_width = vehicle.length / 2.0, vehicle.width / 2.0
    coords = np.empty((*states.shape[:-1], 5, 2), dtype=np.float64)
    signs = {
        BoxPoint.FRONT_LEFT: (1.0, 1.0),
        BoxPoint.REAR_LEFT: (-1.0, 1.0),
        BoxPoint.REAR_RIGHT: (-1.0, -1.0),
        BoxPoint.FRONT_RIGHT: (1.0, -1.0),
    }
    for point, (lon_sign, lat_sign) in signs.items():
        lon, lat = lon_sign * half_length, lat_sign * half_width
        coords[..., point, 0] = center_x + (lat * normal_cos + lon * cos)
        coords[..., point, 1] = center_y + (lat * normal_sin + lon * sin)
    coords[..., BoxPoint.CENTER, 0] = center_x
    coords[..., BoxPoint.CENTER, 1] = center_y
    return coords


def speeds(states: np.ndarray) -> np.ndarray:
    """Speed ``[...]`` [m/s]: norm of the body-frame velocity of states ``[..., 11]``."""
    return np.hypot(states[..., StateIndex.VELOCITY_X], states[..., StateIndex.VELOCITY_Y])
