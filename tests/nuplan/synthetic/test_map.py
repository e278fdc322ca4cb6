"""The devkit map over a synthetic network answers like our MapView (ids translated through the map)."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("nuplan")

import shapely
from nuplan.common.actor_state.state_representation import Point2D
from nuplan.common.maps.abstract_map import AbstractMap
from nuplan.common.maps.maps_datatypes import SemanticMapLayer

from flowdrive_planner.nuplan.simulation.maps import MapConverter
from flowdrive_planner.nuplan.synthetic.map import SyntheticLaneConnector, SyntheticMap
from flowdrive_planner.nuplan.synthetic.scenario import synthetic_world
from flowdrive_planner.state_index import StateIndex

SEED, TYPE = 1_000_010_000, "starting_left_turn"  # a signalised junction of the synthetic-val suite


@pytest.fixture(scope="module")
def world():  # type: ignore[no-untyped-def]
    return synthetic_world(SEED, TYPE)


def _ego_point(world, frame: int = 20) -> Point2D:  # type: ignore[no-untyped-def]
    row = world[0].ego[frame]
    return Point2D(float(row[StateIndex.X]), float(row[StateIndex.Y]))


def test_proximal_lanes_are_the_map_view_lanes_meeting_the_square_window(world) -> None:  # type: ignore[no-untyped-def]
    scenario, devkit_map = world
    assert isinstance(devkit_map, AbstractMap)
    view = scenario.road_network.map
    for radius in (5.0, 30.0, 80.0):
        point = _ego_point(world)
        window = shapely.box(point.x - radius, point.y - radius, point.x + radius, point.y + radius)
        found = devkit_map.get_proximal_map_objects(
            point, radius, [SemanticMapLayer.LANE, SemanticMapLayer.LANE_CONNECTOR]
        )
        lanes = {devkit_map.source_id(obj.id) for obj in found[SemanticMapLayer.LANE]}
        connectors = {devkit_map.source_id(obj.id) for obj in found[SemanticMapLayer.LANE_CONNECTOR]}
        expected = {lane.id for lane in view.lanes if lane.polygon.intersects(window)}
        assert lanes | connectors == expected and not lanes & connectors
        assert all(view.lane(i).is_connector for i in connectors)
        assert not any(view.lane(i).is_connector for i in lanes)
        disk = {view.lanes[i].id for i in view.lanes_within(np.array([point.x, point.y]), radius)}
        assert disk <= expected  # the disk lies inside the square


def test_converted_lanes_round_trip_to_the_network_lanes(world) -> None:  # type: ignore[no-untyped-def]
    scenario, devkit_map = world
    point = _ego_point(world)
    converted = MapConverter(radius_m=60.0).map_view(devkit_map, point.x, point.y)
    assert len(converted.lanes) > 4
    for lane in converted.lanes:
        source = scenario.road_network.map.lane(devkit_map.source_id(lane.id))
        np.testing.assert_allclose(lane.centerline, source.centerline)
        np.testing.assert_allclose(lane.left_boundary, source.left_boundary)
        assert devkit_map.source_id(lane.roadblock_id) == source.roadblock_id
        assert tuple(devkit_map.source_id(i) for i in lane.successors) == source.successors
        assert tuple(devkit_map.source_id(i) for i in lane.predecessors) == source.predecessors
        assert lane.is_connector == source.is_connector and lane.speed_limit_mps == source.speed_limit_mps


def test_blocks_group_lanes_by_roadblock_and_the_route_resolves(world) -> None:  # type: ignore[no-untyped-def]
    scenario, devkit_map = world
    for source_block in scenario.route_roadblock_ids:
        block_id = devkit_map.devkit_id(source_block)
        block = devkit_map.get_map_object(block_id, SemanticMapLayer.ROADBLOCK) or devkit_map.get_map_object(
            block_id, SemanticMapLayer.ROADBLOCK_CONNECTOR
        )
        assert block is not None
        members = {lane.id for lane in scenario.road_network.map.lanes if lane.roadblock_id == source_block}
        assert {devkit_map.source_id(lane.id) for lane in block.interior_edges} == members
        assert all(lane.get_roadblock_id() == block_id and lane.parent() is block for lane in block.interior_edges)
    route = [devkit_map.devkit_id(b) for b in scenario.route_roadblock_ids]
    for first, second in zip(route[:-1], route[1:]):  # consecutive route blocks are linked both ways
        block = devkit_map.block_object(devkit_map.source_id(first))
        assert second in [edge.id for edge in block.outgoing_edges]
        assert first in [edge.id for edge in devkit_map.block_object(devkit_map.source_id(second)).incoming_edges]


def test_drivable_area_intersections_and_lights(world) -> None:  # type: ignore[no-untyped-def]
    scenario, devkit_map = world
    point = _ego_point(world)
    assert devkit_map.is_in_layer(point, SemanticMapLayer.DRIVABLE_AREA)
    far = Point2D(point.x + 5000.0, point.y)
    assert not devkit_map.is_in_layer(far, SemanticMapLayer.DRIVABLE_AREA)
    _, distance = devkit_map.get_distance_to_nearest_map_object(far, SemanticMapLayer.DRIVABLE_AREA)
    union = shapely.union_all(list(scenario.road_network.map.drivable_area))
    assert distance == pytest.approx(union.distance(shapely.Point(far.x, far.y)))
    assert devkit_map.get_distance_to_nearest_map_object(point, SemanticMapLayer.STOP_LINE) == (None, None)
    centre = scenario.road_network.intersections[0].representative_point()
    assert devkit_map.is_in_layer(Point2D(centre.x, centre.y), SemanticMapLayer.INTERSECTION)
    for lane_id in scenario.road_network.signals.lane_ids:
        connector = devkit_map.get_map_object(devkit_map.devkit_id(lane_id), SemanticMapLayer.LANE_CONNECTOR)
        assert isinstance(connector, SyntheticLaneConnector) and connector.has_traffic_lights()
        assert int(connector.id) > 0  # numeric ids, as TrafficLightStatusData keeps them
    assert all(
        obj.id.isdigit()
        for layer in (SemanticMapLayer.LANE, SemanticMapLayer.ROADBLOCK)
        for obj in devkit_map.get_proximal_map_objects(point, 50.0, [layer])[layer]
    )


def test_baseline_paths_answer_nearest_queries_and_bad_ids_fail_by_name(world) -> None:  # type: ignore[no-untyped-def]
    scenario, devkit_map = world
    lane = devkit_map.get_one_map_object(_ego_point(world), SemanticMapLayer.LANE)
    assert lane is not None
    path = lane.baseline_path
    middle = path.linestring.interpolate(0.5 * path.length)
    assert path.get_nearest_arc_length_from_position(Point2D(middle.x, middle.y)) == pytest.approx(0.5 * path.length)
    pose = path.get_nearest_pose_from_position(Point2D(middle.x, middle.y))
    assert (pose.x, pose.y) == pytest.approx((middle.x, middle.y))
    assert len(path.discrete_path) == len(scenario.road_network.map.lane(devkit_map.source_id(lane.id)).centerline)
    with pytest.raises(ValueError, match="no-such-lane"):
        devkit_map.devkit_id("no-such-lane")
    assert isinstance(devkit_map, SyntheticMap) and devkit_map.map_name == f"synthetic-{SEED}-{TYPE}"


def test_map_objects_keep_the_devkit_split_between_properties_and_methods() -> None:
    from nuplan.common.maps import abstract_map_objects as devkit

    from flowdrive_planner.nuplan.synthetic import map_objects as ours

    pairs = [
        (ours.SyntheticLane, devkit.Lane),
        (ours.SyntheticLaneConnector, devkit.LaneConnector),
        (ours.SyntheticBlock, devkit.RoadBlockGraphEdgeMapObject),
        (ours.SyntheticPolyline, devkit.PolylineMapObject),
        (ours.SyntheticIntersection, devkit.Intersection),
    ]
    for cls, base in pairs:
        for name in [n for n in dir(base) if not n.startswith("_")]:
            assert isinstance(getattr(base, name), property) == isinstance(getattr(cls, name), property), (cls, name)


def test_the_map_factory_rebuilds_a_map_from_its_name(world) -> None:  # type: ignore[no-untyped-def]
    from flowdrive_planner.nuplan.synthetic.scenario_builder import SyntheticMapFactory

    _, devkit_map = world
    assert SyntheticMapFactory().build_map_from_name(devkit_map.map_name) is devkit_map  # cached per process
    with pytest.raises(ValueError, match="us-nv-las-vegas-strip"):
        SyntheticMapFactory().build_map_from_name("us-nv-las-vegas-strip")
