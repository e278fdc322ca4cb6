"""The structure-level defect classes of ``benchmarks/fuzz_cases.py``: agents without frames, degenerate lanes, an
empty map, a missing route, huge counts, odd traffic lights, ego off the map, odd vehicle dimensions, duplicate ids and
broken links, and crowding. Each edits a :class:`~fuzz_scenes.Parts` with its variant drawn from a numpy generator."""

from __future__ import annotations

import dataclasses
from typing import Any, Dict, List

import numpy as np
from fuzz_scenes import HISTORY, Parts, Rng

from flowdrive_planner.scene import AgentType, TrafficLightStatus, VehicleParameters


def frameless_agents(parts: Parts, rng: Rng) -> None:
    """Agents with 0 history frames, agents never valid, valid only in the past, or a one-frame history."""
    agents = parts.agents
    count = max(len(agents["track_ids"]), 1 + int(rng.integers(4)))
    choice = int(rng.integers(4))
    if choice == 0:
        frames = 0
    elif choice == 3:
        frames = 1
    else:
        frames = HISTORY
    parts.agents = {
        "track_ids": tuple(f"z{index}" for index in range(count)),
        "types": rng.integers(0, 3, count),
        "poses": np.concatenate([rng.normal(10.0, 10.0, (count, frames, 2)), np.zeros((count, frames, 1))], -1),
        "velocities": rng.normal(0.0, 3.0, (count, frames, 2)),
        "sizes": np.ones((count, frames, 2)),
        "valid": np.ones((count, frames), dtype=bool),
    }
    if choice == 1:
        parts.agents["valid"][:] = False
    elif choice == 2:
        parts.agents["valid"][:, -1] = False
    return None


def _collapse(lane: Dict[str, Any], rng: Rng) -> None:
    choice = int(rng.integers(7))
    first = np.array(lane["centerline"][0], dtype=np.float64)
    if choice == 0:  # every polyline collapses to one point
        for key in ("centerline", "left_boundary", "right_boundary"):
            lane[key] = np.tile(first, (int(rng.integers(2, 5)), 1))
    elif choice == 1:  # the boundaries on one line
        lane["left_boundary"] = np.array(lane["centerline"])
        lane["right_boundary"] = np.array(lane["centerline"])
    elif choice == 2:  # only the centreline collapses
        lane["centerline"] = np.tile(first, (2, 1))
    elif choice == 3:  # crossing boundaries (a bow tie)
        lane["left_boundary"] = np.array(lane["left_boundary"])[::-1]
    elif choice == 4:  # two points only
        for key in ("centerline", "left_boundary", "right_boundary"):
            lane[key] = np.array(lane[key])[[0, -1]]
    elif choice == 5:  # duplicated vertices everywhere
        for key in ("centerline", "left_boundary", "right_boundary"):
            lane[key] = np.repeat(np.array(lane[key]), 3, axis=0)
    else:  # a one-point polyline
        key = ("centerline", "left_boundary", "right_boundary")[int(rng.integers(3))]
        lane[key] = np.array(lane[key])[:1]


def degenerate_lanes(parts: Parts, rng: Rng) -> None:
    """One to three lanes collapsed (to a point, a line), crossed, shortened or with duplicated vertices."""
    lanes = parts.lane_list()
    for _ in range(1 + int(rng.integers(3))):
        if lanes:
            _collapse(lanes[int(rng.integers(len(lanes)))], rng)
    return None


def empty_map(parts: Parts, rng: Rng) -> None:
    """No lanes; lanes only far away; or no drivable area."""
    choice = int(rng.integers(3))
    if choice == 0:
        parts.lanes, parts.drivable_area = [], ()
    elif choice == 1:
        for lane in parts.lane_list():
            for key in ("centerline", "left_boundary", "right_boundary"):
                lane[key] = lane[key] + 500.0
    else:
        parts.drivable_area = ()
    return None


def missing_route(parts: Parts, rng: Rng) -> None:
    """An empty route, unknown roadblocks, a reversed or repeated route, or a route of the wrong type."""
    route = list(parts.route)
    options: List[Any] = [
        (),
        ("nowhere", "none"),
        tuple(reversed(route)),
        tuple(route * 3),
        tuple(route[1:]),
        "rb0",
        None,
        [1, 2, 3],
        (None,),
        7,
    ]
    parts.route = options[int(rng.integers(len(options)))]
    return None


def huge_counts(parts: Parts, rng: Rng) -> None:
    """Hundreds to thousands of agents or static objects, or hundreds of lanes."""
    choice = int(rng.integers(3))
    if choice == 0:
        count = int(rng.integers(300, 3000))
        frames = HISTORY
        parts.agents = {
            "track_ids": tuple(f"h{index}" for index in range(count)),
            "types": rng.integers(0, 3, count),
            "poses": np.concatenate(
                [rng.uniform(-80, 80, (count, frames, 2)), rng.uniform(-3, 3, (count, frames, 1))], -1
            ),
            "velocities": rng.normal(0.0, 5.0, (count, frames, 2)),
            "sizes": rng.uniform(0.3, 5.0, (count, frames, 2)),
            "valid": rng.random((count, frames)) < 0.9,
        }
    elif choice == 1:
        count = int(rng.integers(100, 2000))
        parts.statics = {
            "types": rng.integers(0, 4, count),
            "poses": np.concatenate([rng.uniform(-80, 80, (count, 2)), rng.uniform(-3, 3, (count, 1))], -1),
            "sizes": rng.uniform(0.1, 3.0, (count, 2)),
        }
    else:
        lanes = parts.lane_list()
        copies = []
        for repeat in range(1, int(rng.integers(5, 40))):
            for lane in lanes:
                shifted = dict(lane, id=f"{lane['id']}#{repeat}", roadblock_id=f"{lane['roadblock_id']}#{repeat}")
                shift = np.array([0.0, repeat * 0.7])
                for key in ("centerline", "left_boundary", "right_boundary"):
                    shifted[key] = lane[key] + shift
                copies.append(shifted)
        lanes.extend(copies)
    return None


def odd_lights(parts: Parts, rng: Rng) -> None:
    """Lights with unknown states, names instead of codes, integer keys, every lane red, or not a mapping."""
    ids = [lane.id for lane in parts.base_map.lanes] or ["x"]
    options: List[Any] = [
        {ids[0]: 9},
        {ids[0]: "RED"},
        {ids[0]: None},
        {index: 2 for index in range(len(ids))},
        dict.fromkeys(ids, TrafficLightStatus.RED),
        dict.fromkeys(ids, TrafficLightStatus.YELLOW),
        [("a", 1)],
        None,
    ]
    parts.lights = options[int(rng.integers(len(options)))]
    return None


def ego_off_map(parts: Parts, rng: Rng) -> None:
    """Ego far from the lanes, reversed, across the road, or inside another agent."""
    ego = parts.ego
    poses = np.array(ego["rear_axle"], dtype=np.float64)
    choice = int(rng.integers(4))
    if choice == 0:
        poses[:, :2] += rng.uniform(60, 5000) * np.array([np.cos(rng.uniform(0, 6.3)), np.sin(rng.uniform(0, 6.3))])
    elif choice == 1:
        poses[:, 2] += np.pi
    elif choice == 2:
        poses[:, 2] += np.pi / 2
    else:
        agent_poses = np.asarray(parts.agents["poses"])
        if agent_poses.size:
            poses[-1, :2] = agent_poses[0, -1, :2]
    ego["rear_axle"] = poses
    return None


def odd_vehicle(parts: Parts, rng: Rng) -> None:
    """Ego vehicle dimensions zero, negative, NaN, huge, tiny, or a wheel base longer than the car."""
    name = [item.name for item in dataclasses.fields(VehicleParameters)][int(rng.integers(7))]
    value: Any = [0.0, -1.0, np.nan, 1e6, 1e-3, 50.0, "2.0", True][int(rng.integers(8))]
    parts.ego["vehicle"] = {name: value}  # VehicleParameters(**...) at construction
    if rng.random() < 0.3:
        parts.ego["vehicle"] = {"wheel_base": 4.0, "front_length": 1.0, "rear_length": 0.5}
    return None


def duplicates_and_links(parts: Parts, rng: Rng) -> None:
    """Duplicate track or lane ids, successors to missing lanes, a lane its own successor, a cycle."""
    choice = int(rng.integers(4))
    ids = list(parts.agents["track_ids"])
    lanes = parts.lane_list()
    if choice == 0 and len(ids) > 1:
        parts.agents["track_ids"] = tuple([ids[0]] * len(ids))
    elif choice == 1 and len(lanes) > 1:
        lanes[1]["id"] = lanes[0]["id"]
    elif choice == 2 and lanes:
        lanes[0]["successors"] = ("missing", lanes[0]["id"])
    elif lanes:
        for lane in lanes:
            lane["successors"] = tuple(other["id"] for other in lanes[:3])
            lane["predecessors"] = tuple(other["id"] for other in lanes[-3:])
    return None


def crowding(parts: Parts, rng: Rng) -> None:
    """Agents and cones on top of ego, zero-size agents, agents moving backwards fast, pedestrians everywhere."""
    ego_pose = np.asarray(parts.ego["rear_axle"], dtype=np.float64)[-1]
    count = 1 + int(rng.integers(20))
    choice = int(rng.integers(3))
    poses = np.tile(ego_pose, (count, HISTORY, 1)) + rng.normal(0.0, 1.0, (count, HISTORY, 3))
    sizes = np.zeros((count, HISTORY, 2)) if choice == 1 else rng.uniform(0.3, 6.0, (count, HISTORY, 2))
    parts.agents = {
        "track_ids": tuple(f"c{index}" for index in range(count)),
        "types": np.full(count, AgentType.PEDESTRIAN) if choice == 2 else rng.integers(0, 3, count),
        "poses": poses,
        "velocities": rng.normal(-20.0 if choice == 0 else 0.0, 5.0, (count, HISTORY, 2)),
        "sizes": sizes,
        "valid": np.ones((count, HISTORY), dtype=bool),
    }
    parts.statics = {
        "types": rng.integers(0, 4, count),
        "poses": poses[:, -1] + rng.normal(0.0, 2.0, (count, 3)),
        "sizes": rng.uniform(0.0, 3.0, (count, 2)),
    }
    return None
