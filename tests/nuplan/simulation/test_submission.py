"""The leaderboard submission path: docker/entrypoint.sh's server configuration, composed as the devkit's
run_submission_planner composes it, builds FlowDrive* through the devkit's planner builder without a scenario; the
devkit's challenge servicer initializes it and serves trajectories for the messages the devkit's RemotePlanner sends,
in process and over gRPC; the image's build-time check (docker/check_image.py) passes."""

from __future__ import annotations

import importlib.util
import os
import pickle
import re
import sys
from concurrent import futures
from pathlib import Path
from types import ModuleType
from typing import Any, Iterator, List

import pytest

pytest.importorskip("nuplan")

# The devkit's generated challenge_pb2 predates protobuf 4; newer protobuf loads it with its pure-Python backend only,
# which has to be chosen before protobuf is first imported (the choice is process-wide and harmless elsewhere).
if "google.protobuf" not in sys.modules:
    os.environ.setdefault("PROTOCOL_BUFFERS_PYTHON_IMPLEMENTATION", "python")
try:
    from nuplan.submission import challenge_pb2 as chpb
    from nuplan.submission import challenge_pb2_grpc as chpb_grpc
except TypeError as error:  # protobuf >= 4 with a compiled backend already loaded in this process
    pytest.skip(f"the devkit's challenge_pb2 does not load here ({error})", allow_module_level=True)

import grpc
import numpy as np
import nuplan
import torch
from nuplan.common.maps.map_manager import MapManager
from nuplan.planning.simulation.controller.perfect_tracking import PerfectTrackingController
from nuplan.planning.simulation.observation.tracks_observation import TracksObservation
from nuplan.planning.simulation.planner.abstract_planner import PlannerInput
from nuplan.planning.simulation.simulation import Simulation
from nuplan.planning.simulation.simulation_setup import SimulationSetup
from nuplan.planning.simulation.simulation_time_controller.step_simulation_time_controller import (
    StepSimulationTimeController,
)
from nuplan.submission.challenge_servicers import DetectionTracksChallengeServicer
from nuplan.submission.proto_converters import (
    interp_traj_from_proto_traj,
    proto_se2_from_se2,
    proto_tl_status_data_from_tl_status_data,
)

from flowdrive_planner.model import FlowDriveNet, ModelConfig, save_checkpoint
from flowdrive_planner.nuplan.simulation.planner import FlowDrivePlanner
from flowdrive_planner.nuplan.synthetic.scenario import SyntheticScenario
from flowdrive_planner.nuplan.synthetic.scenario_builder import SyntheticMapFactory

DOCKER_DIR = Path(__file__).resolve().parents[3] / "docker"
DEVKIT_ROOT = Path(nuplan.__file__).resolve().parents[1]
SCENARIO = (7, "starting_straight_traffic_light_intersection_traversal")  # a synthetic scenario with traffic lights
STEPS = 3
OUTPUT_STATES = 81  # 8 s at 0.1 s, the current state first


def _load_check_image() -> ModuleType:
    spec = importlib.util.spec_from_file_location("check_image", DOCKER_DIR / "check_image.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


check_image = _load_check_image()


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory: pytest.TempPathFactory) -> Path:
    config = ModelConfig(
        hidden_dim=32,
        num_heads=2,
        encoder_depth=1,
        decoder_depth=1,
        mixer_token_dim=16,
        mixer_channel_dim=32,
        time_frequency_dim=64,
        dropout=0.0,
        drop_path=0.0,
    )
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(0)
        net = FlowDriveNet(config)
    return save_checkpoint(tmp_path_factory.mktemp("submission") / "small.pt", net)


@pytest.fixture(scope="module")
def server_env(checkpoint: Path, tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict]:
    """The container's settings: this devkit, a small checkpoint, one CPU thread."""
    env = {
        "NUPLAN_DEVKIT_ROOT": str(DEVKIT_ROOT),
        "FLOWDRIVE_CHECKPOINT": str(checkpoint),
        "FLOWDRIVE_DEVICE": "cpu",
        "FLOWDRIVE_NUM_THREADS": "1",
        "FLOWDRIVE_OUTPUT_DIR": str(tmp_path_factory.mktemp("submission_output")),
    }
    with pytest.MonkeyPatch.context() as patch:
        for name, value in env.items():
            patch.setenv(name, value)
        for name in ("NUPLAN_DATA_ROOT", "NUPLAN_MAPS_ROOT", "NUPLAN_EXP_ROOT"):
            patch.setenv(name, env["FLOWDRIVE_OUTPUT_DIR"])
        yield env


@pytest.fixture(scope="module")
def command(server_env: dict) -> List[str]:
    return check_image.entrypoint_command(DOCKER_DIR / "entrypoint.sh")


@pytest.fixture(scope="module")
def submission_config(command: List[str]) -> Any:
    return check_image.compose_submission_config(check_image.server_overrides(command))


def _planner_input_message(planner_input: PlannerInput, full_history: bool) -> Any:
    """What the devkit's RemotePlanner sends: the whole history with its sample interval first, then only the newest
    (ego state, observation); pickled devkit objects, traffic lights as messages."""
    history = planner_input.history
    if full_history:
        buffer = chpb.SimulationHistoryBuffer(
            ego_states=[pickle.dumps(state) for state in history.ego_states],
            observations=[pickle.dumps(observation) for observation in history.observations],
            sample_interval=history.sample_interval,
        )
    else:
        ego_state, observation = history.current_state
        buffer = chpb.SimulationHistoryBuffer(
            ego_states=[pickle.dumps(ego_state)], observations=[pickle.dumps(observation)]
        )
    lights = [proto_tl_status_data_from_tl_status_data(light) for light in planner_input.traffic_light_data or []]
    iteration = chpb.SimulationIteration(time_us=planner_input.iteration.time_us, index=planner_input.iteration.index)
    return chpb.PlannerInput(
        simulation_iteration=iteration, simulation_history_buffer=buffer, traffic_light_data=lights
    )


def _simulation() -> Simulation:
    scenario = SyntheticScenario(*SCENARIO)
    setup = SimulationSetup(
        StepSimulationTimeController(scenario),
        TracksObservation(scenario),
        PerfectTrackingController(scenario),
        scenario,
    )
    return Simulation(setup)


def _initialization_message(simulation: Simulation) -> Any:
    initialization = simulation.initialize()
    return chpb.PlannerInitializationLight(
        route_roadblock_ids=initialization.route_roadblock_ids,
        mission_goal=proto_se2_from_se2(initialization.mission_goal),
        map_name=initialization.map_api.map_name,
    )


def _poses(states: List[Any]) -> np.ndarray:
    return np.array([[s.rear_axle.x, s.rear_axle.y, s.rear_axle.heading] for s in states])


def test_the_entrypoint_runs_the_devkit_submission_server(command: List[str]) -> None:
    assert command[:2] == ["python", "-u"]
    assert Path(command[2]) == DEVKIT_ROOT / "nuplan" / "planning" / "script" / "run_submission_planner.py"
    assert Path(command[2]).is_file()


def test_the_submission_config_builds_one_light_picklable_flowdrive_star(
    submission_config: Any, server_env: dict
) -> None:
    assert list(submission_config.planner) == ["flow_drive_star"]
    assert submission_config.output_dir == server_env["FLOWDRIVE_OUTPUT_DIR"] and submission_config.seed == 0
    planner = check_image.build_submission_planner(submission_config.planner)
    assert isinstance(planner, FlowDrivePlanner) and type(planner).requires_scenario is False
    assert planner.name() == "flow_drive_star" and planner.mode == "flowdrive_star"
    assert planner.core is None  # nothing loaded before InitializePlanner
    settings = (planner._checkpoint_path, planner._device, planner._num_threads)
    assert settings == (server_env["FLOWDRIVE_CHECKPOINT"], "cpu", 1)
    clone = pickle.loads(pickle.dumps(planner))
    assert (clone._checkpoint_path, clone._device, clone._num_threads, clone.name()) == (*settings, "flow_drive_star")


def test_a_missing_checkpoint_fails_the_image_check_naming_it(command: List[str]) -> None:
    overrides = [*check_image.server_overrides(command), "planner.flow_drive_star.checkpoint_path=/nowhere/x.pt"]
    planner = check_image.build_submission_planner(check_image.compose_submission_config(overrides).planner)
    with pytest.raises(FileNotFoundError, match=re.escape("/nowhere/x.pt")):
        check_image.load_planner_network(planner)


def test_the_servicer_serves_the_remote_planner_protocol_like_the_planner_itself(submission_config: Any) -> None:
    simulation = _simulation()
    servicer = DetectionTracksChallengeServicer(submission_config.planner, MapManager(SyntheticMapFactory()))
    init_message = _initialization_message(simulation)
    servicer.InitializePlanner(init_message, None)
    assert isinstance(servicer.planner, FlowDrivePlanner) and servicer.planner.core is not None
    assert list(servicer.map_manager.maps) == [init_message.map_name]  # the map, built by name on the server

    twin = check_image.build_submission_planner(submission_config.planner)  # the same planner, given the objects
    twin.initialize(simulation.initialize())
    first_size = 0
    for step in range(STEPS):
        planner_input = simulation.get_planner_input()
        message = _planner_input_message(planner_input, full_history=step == 0)
        assert len(message.traffic_light_data) > 0
        reply = servicer.ComputeTrajectory(message, None)
        remote = interp_traj_from_proto_traj(reply).get_sampled_trajectory()
        local = twin.compute_trajectory(planner_input).get_sampled_trajectory()

        current = planner_input.history.current_state[0]
        assert len(reply.ego_states) == OUTPUT_STATES
        assert [s.time_us - current.time_us for s in remote] == [100_000 * k for k in range(OUTPUT_STATES)]
        np.testing.assert_allclose(_poses(remote), _poses(local), atol=1e-3)  # float32 on the wire
        buffer = servicer.simulation_history_buffer  # rolling, as long as the first message's history
        sent = len(message.simulation_history_buffer.ego_states)
        if step == 0:
            first_size = sent
        assert buffer is not None and buffer.size == first_size == len(planner_input.history.ego_states[:first_size])
        assert sent == (len(planner_input.history.ego_states) if step == 0 else 1)
        assert buffer.current_state[0].time_us == current.time_us
        simulation.propagate(interp_traj_from_proto_traj(reply))
    served, reference = servicer.planner.generate_planner_report(), twin.generate_planner_report()
    assert len(served.planning_runtimes) == STEPS
    assert served.fallback_flags == reference.fallback_flags == [0.0] * STEPS  # planned, not braked


def test_the_server_answers_over_grpc_on_an_ephemeral_port(submission_config: Any) -> None:
    simulation = _simulation()
    server = grpc.server(futures.ThreadPoolExecutor(max_workers=1))
    servicer = DetectionTracksChallengeServicer(submission_config.planner, MapManager(SyntheticMapFactory()))
    chpb_grpc.add_DetectionTracksChallengeServicer_to_server(servicer, server)
    port = server.add_insecure_port("localhost:0")
    assert port > 0
    server.start()
    try:
        with grpc.insecure_channel(f"localhost:{port}") as channel:
            stub = chpb_grpc.DetectionTracksChallengeStub(channel)
            stub.InitializePlanner(_initialization_message(simulation), timeout=60)
            planner_input = simulation.get_planner_input()
            reply = stub.ComputeTrajectory(_planner_input_message(planner_input, full_history=True), timeout=60)
    finally:
        server.stop(None)
    states = interp_traj_from_proto_traj(reply).get_sampled_trajectory()
    current = planner_input.history.current_state[0]
    assert len(states) == OUTPUT_STATES and states[0].time_us == current.time_us
    np.testing.assert_allclose(_poses(states[:1]), _poses([current]), atol=1e-3)


def test_the_image_check_passes_with_the_entrypoint_settings(server_env: dict) -> None:
    assert check_image.main(["--entrypoint", str(DOCKER_DIR / "entrypoint.sh")]) == 0
