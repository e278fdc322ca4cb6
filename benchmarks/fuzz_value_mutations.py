"""The value-level defect classes of ``benchmarks/fuzz_cases.py``: single numbers and whole fields made non-finite
(before or after construction), absurd or just-inside-the-limit, of the wrong dtype or shape, names instead of codes,
and odd timestamps. Each edits a :class:`~fuzz_scenes.Parts` with its variant drawn from a numpy generator."""

from __future__ import annotations

import contextlib
from typing import Any, Callable, Dict, List, Tuple

import numpy as np
import torch
from fuzz_scenes import Parts, Rng
from fuzz_structure_mutations import frameless_agents

from flowdrive_planner.scene import AgentType, Scene
from flowdrive_planner.validation import (
    MAX_ACCELERATION_MPS2,
    MAX_COORDINATE_M,
    MAX_OBJECT_SIZE_M,
    MAX_SPEED_MPS,
    MAX_YAW_RATE_RADPS,
)

FLOAT_FIELDS = (
    ("ego", "time_s"),
    ("ego", "rear_axle"),
    ("ego", "velocity"),
    ("ego", "acceleration"),
    ("ego", "steering_angle"),
    ("ego", "yaw_rate"),
    ("agents", "poses"),
    ("agents", "velocities"),
    ("agents", "sizes"),
    ("statics", "poses"),
    ("statics", "sizes"),
    ("lane", "centerline"),
    ("lane", "left_boundary"),
    ("lane", "right_boundary"),
)


def _pick_array(parts: Parts, rng: Rng) -> Tuple[Dict[str, Any], str]:
    """A random non-empty float array field of ``parts`` (its owning dict and key)."""
    while True:
        group, name = FLOAT_FIELDS[int(rng.integers(len(FLOAT_FIELDS)))]
        if group == "lane":
            lanes = parts.lane_list()
            if not lanes:
                continue
            owner = lanes[int(rng.integers(len(lanes)))]
        else:
            owner = getattr(parts, group)
        if np.asarray(owner[name]).size:
            return owner, name


def _set_random(array: np.ndarray, rng: Rng, value: float) -> None:
    array[tuple(int(rng.integers(size)) for size in array.shape)] = value


def _special(rng: Rng) -> float:
    return float(rng.choice([np.nan, np.inf, -np.inf]))


def nan_before(parts: Parts, rng: Rng) -> None:
    """NaN / inf in one entry of a float field (or a lane speed limit) before construction."""
    if rng.random() < 0.1 and parts.lane_list():
        parts.lane_list()[0]["speed_limit_mps"] = _special(rng)
        return None
    owner, name = _pick_array(parts, rng)
    array = np.array(owner[name], dtype=np.float64)
    _set_random(array, rng, _special(rng))
    owner[name] = array
    return None


AFTER_TARGETS = (
    "ego.time_s",
    "ego.yaw_rate",
    "ego.rear_axle",
    "ego.velocity",
    "ego.steering_angle",
    "agents.poses",
    "agents.valid",
    "static_objects.poses",
    "map.centerline",
    "map.resampled",
    "traffic_lights.status",
)


def nan_after(parts: Parts, rng: Rng) -> Callable[[Scene, Parts], None]:
    """NaN / inf written after construction: into the caller's arrays and through the scene's own."""
    target = AFTER_TARGETS[int(rng.integers(len(AFTER_TARGETS)))]
    value = _special(rng)
    how = int(rng.integers(3))

    def write(scene: Scene, source: Parts) -> None:
        group, name = target.split(".")
        if group == "traffic_lights":
            for status in (scene.traffic_lights.status, source.lights):
                with contextlib.suppress(TypeError):  # a read-only mapping: the expected outcome
                    status[scene.map.lanes[0].id if scene.map.lanes else "x"] = "garbage"  # type: ignore[index]
            return
        if group == "map":
            if not scene.map.lanes:
                return
            arrays = [scene.map.lanes[0].centerline] if name == "centerline" else list(scene.map.resampled(20))
            caller = None
        else:
            holder = getattr(scene, group)
            arrays = [getattr(holder, name)]
            caller = {"ego": source.ego, "agents": source.agents, "static_objects": source.statics}[group].get(name)
        for array in arrays:
            if array.size == 0:
                continue
            written = True if array.dtype == bool else value
            try:
                if how == 0:
                    array[-1] = written
                elif how == 1:
                    array.setflags(write=True)
                    array[...] = written
                else:
                    np.copyto(array, written)
            except ValueError:
                pass  # the scene refuses writes (read-only): the expected outcome
        if isinstance(caller, np.ndarray) and caller.size and caller.flags.writeable:
            caller[...] = True if caller.dtype == bool else value  # the caller's own array, after construction

    return write


def absurd_magnitude(parts: Parts, rng: Rng) -> None:
    """One entry, or a whole field, multiplied by 10^k or set to +-10^k (k up to 308)."""
    owner, name = _pick_array(parts, rng)
    array = np.array(owner[name], dtype=np.float64)
    magnitude = 10.0 ** float(rng.uniform(2, 308))
    if rng.random() < 0.5:
        _set_random(array, rng, magnitude * float(rng.choice([-1.0, 1.0])))
    else:
        with np.errstate(over="ignore"):
            array = array * magnitude
    owner[name] = array
    return None


def plausible_extremes(parts: Parts, rng: Rng) -> None:
    """Values just inside the limits: fast, hard-braking, spinning ego, huge agents, far-away coordinates."""
    choice = int(rng.integers(6))
    ego, agents = parts.ego, parts.agents
    if choice == 0:
        ego["velocity"] = np.array(ego["velocity"]) * 0 + [MAX_SPEED_MPS * 0.99, 0.0]
    elif choice == 1:
        ego["acceleration"] = np.array(ego["acceleration"]) * 0 - [MAX_ACCELERATION_MPS2 * 0.99, 0.0]
    elif choice == 2:
        ego["yaw_rate"] = np.full_like(np.asarray(ego["yaw_rate"], dtype=float), MAX_YAW_RATE_RADPS * 0.99)
        ego["steering_angle"] = np.full_like(np.asarray(ego["steering_angle"], dtype=float), 1.5)
    elif choice == 3 and np.asarray(agents["sizes"]).size:
        agents["sizes"] = np.full_like(np.asarray(agents["sizes"], dtype=float), MAX_OBJECT_SIZE_M * 0.99)
    elif choice == 4 and np.asarray(agents["velocities"]).size:
        agents["velocities"] = np.array(agents["velocities"]) * 0 - MAX_SPEED_MPS * 0.7
    else:  # shift the whole scene near the coordinate limit
        offset = rng.uniform(-1, 1, 2) * MAX_COORDINATE_M * 0.9
        shift = np.array([*offset, 0.0])
        ego["rear_axle"] = np.array(ego["rear_axle"]) + shift
        agents["poses"] = np.array(agents["poses"]) + shift
        parts.statics["poses"] = np.array(parts.statics["poses"]) + shift
        for lane in parts.lane_list():
            for key in ("centerline", "left_boundary", "right_boundary"):
                lane[key] = lane[key] + offset
        parts.drivable_area = ()
    return None


def wrong_dtypes_shapes(parts: Parts, rng: Rng) -> None:
    """A field transposed, cut, given an extra axis, made a scalar, None, a ragged list, strings, complex, objects,
    or a torch tensor; or a non-numeric scalar where a number or a sequence belongs."""
    choice = int(rng.integers(12))
    if choice >= 10:
        scalar_options: List[Tuple[Dict[str, Any], str, Any]] = [
            (parts.ego, "vehicle", (2.0, 4.0)),
            (parts.agents, "track_ids", 5),
            (parts.agents, "track_ids", None),
            (parts.ego, "vehicle", None),
        ]
        if parts.lane_list():
            lane = parts.lane_list()[0]
            scalar_options += [
                (lane, "speed_limit_mps", "fast"),
                (lane, "successors", None),
                (lane, "successors", "l1_0"),
                (lane, "id", None),
            ]
        owner, name, value = scalar_options[int(rng.integers(len(scalar_options)))]
        owner[name] = value
        return None
    owner, name = _pick_array(parts, rng)
    array = np.asarray(owner[name], dtype=np.float64)
    replacements: List[Any] = [
        array.T,
        array[..., :-1] if array.ndim > 1 else array[:-1],
        array[None],
        float(array.flat[0]),
        None,
        [*[list(row) for row in np.atleast_2d(array)][:1], [1.0]],
        array.astype(str),
        array.astype(np.complex128) + 1j,
        np.array([object()] * array.size, dtype=object).reshape(array.shape),
        torch.from_numpy(array.astype(np.float32)),
    ]
    owner[name] = replacements[choice]
    return None


def string_types(parts: Parts, rng: Rng) -> None:
    """Agent or static types as names, unknown codes, fractions, negative codes or booleans."""
    key = "agents" if rng.random() < 0.6 else "statics"
    owner = getattr(parts, key)
    count = len(np.asarray(owner["types"]))
    if count == 0:
        count = 1
        if key == "agents":
            frameless_agents(parts, rng)
            owner = parts.agents
            count = len(owner["track_ids"])
        else:
            owner.update(types=np.zeros(1), poses=np.array([[5.0, 0.0, 0.0]]), sizes=np.ones((1, 2)))
    names = ["VEHICLE", "car", "PEDESTRIAN", "0", "1.0", ""]
    options: List[Any] = [
        np.array([names[int(i)] for i in rng.integers(len(names), size=count)]),
        np.full(count, 7),
        np.full(count, -1),
        np.full(count, 0.5),
        np.ones(count, dtype=bool),
        [AgentType.VEHICLE] * count,
        np.full(count, 2**40),
    ]
    owner["types"] = options[int(rng.integers(len(options)))]
    return None


def time_anomalies(parts: Parts, rng: Rng) -> None:
    """Timestamps reversed, repeated, too close, huge, negative, or a one-frame ego history."""
    ego = parts.ego
    times = np.asarray(ego["time_s"], dtype=np.float64)
    choice = int(rng.integers(6))
    if choice == 0:
        ego["time_s"] = times[::-1]
    elif choice == 1 and times.size > 1:
        times = times.copy()
        times[-1] = times[-2]
        ego["time_s"] = times
    elif choice == 2:
        ego["time_s"] = times * 1e-4
    elif choice == 3:
        ego["time_s"] = times + float(rng.choice([1.7e9, 1e11, -1e9]))
    elif choice == 4:
        for key in ("time_s", "rear_axle", "velocity", "acceleration", "steering_angle", "yaw_rate"):
            ego[key] = np.asarray(ego[key])[-1:]
    else:  # 0.05 s frames (20 Hz) instead of 0.1 s
        ego["time_s"] = times * 0.5
    return None
