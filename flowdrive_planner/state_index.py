"""The channels of an ego state array, shared by the scorer, the tracker and the embedded world.

A state array has 11 channels in the order of :class:`StateIndex`: rear-axle pose in the global frame, body-frame
velocity and acceleration, steering and yaw rates.
"""

from __future__ import annotations

from enum import IntEnum

__all__ = ["NUM_STATE_CHANNELS", "StateIndex"]

NUM_STATE_CHANNELS = 11


class StateIndex(IntEnum):
    """Channels of an ego state array (PDM order)."""

    X = 0  # rear axle x [m], global
    Y = 1  # rear axle y [m], global
    HEADING = 2  # [rad]
    VELOCITY_X = 3  # body frame [m/s]
    VELOCITY_Y = 4  # body frame [m/s]
    ACCELERATION_X = 5  # body frame [m/s^2]
    ACCELERATION_Y = 6  # body frame [m/s^2]
    STEERING_ANGLE = 7  # front wheel [rad]
    STEERING_RATE = 8  # [rad/s]
    ANGULAR_VELOCITY = 9  # yaw rate [rad/s]
    ANGULAR_ACCELERATION = 10  # [rad/s^2]
