"""The devkit path against the embedded world: one FlowDrive* step through ``FlowDrivePlanner`` and the same step of
``FlowDriveCore.plan`` in the embedded world, interleaved (issue #14: the devkit step at <= 1.2x the embedded one).

Each ``--cases`` entry (``type:seed``, a generated scenario of the embedded world; the defaults are the first
synthetic-val case of their type) runs open loop along the expert log: at iteration ``i``, first

(a) the devkit path: ``FlowDrivePlanner.compute_planner_trajectory(planner_input)`` over the ``SyntheticScenario`` of
    the case (``nuplan/synthetic``), the ``PlannerInput`` as nuPlan's ``Simulation`` builds it (a 22-frame
    ``SimulationHistoryBuffer`` of the scenario's past with iteration ``i``'s ego state and objects appended, the
    iteration's lights). The step converts the input (``SceneConverter``), plans and builds the 81-state
    ``InterpolatedTrajectory``; then
(b) the embedded path: ``FlowDriveCore.plan`` on ``Scenario.scene_at(start_index + i)``, the scene the embedded
    closed-loop runner (``run_scenario``) builds at that frame under log replay with the expert's states, with the
    core of ``--planner flowdrive_star`` (``world/simulation/flowdrive.py``).

Both use the shipped network (one object), the ``default`` core preset, the noise ``step_generator(seed, i)`` and
``--threads`` torch threads (``configure_process``). Iteration 0 of each case is its warm-up: left out of the
statistics, its times printed apart (the devkit path converts the map and repairs the route there). Wall time is
``time.perf_counter``, CPU time ``time.process_time`` (the whole process) around each call.

The plans are compared at every step, warm-up included: the devkit trajectory's first 41 rear-axle poses against
the embedded plan's (max of |dx|, |dy| [m] and the wrapped |dheading| [rad]). They are equal except where the two
scenes differ by a conversion convention: YELLOW lights become UNKNOWN in the devkit scene
(``conversion.keep_yellow_lights: false``, the devkit encoding); ``--keep-yellow-lights`` keeps them.

    PYTHONPATH=. OMP_NUM_THREADS=1 python benchmarks/devkit_step.py
        [--cases starting_left_turn:1000010000,following_lane_with_lead:1000001000] [--steps 20]
        [--mode flowdrive_star] [--seed 0] [--threads 1] [--keep-yellow-lights] [--profile 0]

Needs the nuPlan devkit. ``--profile N`` adds a cProfile of N devkit steps of the first case (top functions by
cumulative time).
"""

from __future__ import annotations

import argparse
import cProfile
import io
import os
import pstats
import time
from dataclasses import dataclass, field
from typing import Any, Dict, List, Mapping, Sequence, Tuple

import numpy as np
from nuplan.planning.simulation.history.simulation_history_buffer import SimulationHistoryBuffer
from nuplan.planning.simulation.observation.observation_type import DetectionsTracks
from nuplan.planning.simulation.planner.abstract_planner import PlannerInitialization, PlannerInput
from nuplan.planning.simulation.simulation_time_controller.simulation_iteration import SimulationIteration

from flowdrive_planner.cpu_runtime import configure_process
from flowdrive_planner.geometry import wrap_angle
from flowdrive_planner.nuplan.simulation.planner import FlowDrivePlanner
from flowdrive_planner.nuplan.synthetic.scenario import SyntheticScenario
from flowdrive_planner.planning import Plan
from flowdrive_planner.planning.presets import compose_core_mapping
from flowdrive_planner.planning.seeding import step_generator
from flowdrive_planner.planning.stages import CORE_STAGES
from flowdrive_planner.scene import TrafficLightStatus
from flowdrive_planner.world.simulation.flowdrive import flowdrive_planner

DEFAULT_CASES = "starting_left_turn:1000010000,following_lane_with_lead:1000001000"
BUFFER_FRAMES = 22  # nuPlan's Simulation: int((2 s + 0.1 s) / 0.1 s) + 1
EQUAL_TOLERANCE = 1e-6  # [m], [rad]
ROWS = ("conversion", *CORE_STAGES, "core total", "rest of the step", "step")


def parse_cases(text: str) -> List[Tuple[str, int]]:
    """``type:seed,type:seed`` -> ``[(type, seed), ...]``."""
    cases = []
    for item in (part.strip() for part in text.split(",")):
        if not item:
            continue
        scenario_type, sep, seed = item.rpartition(":")
        if not sep or not scenario_type or not seed.strip().lstrip("-").isdigit():
            raise SystemExit(f"--cases: expected type:seed entries, got {item!r}")
        cases.append((scenario_type, int(seed)))
    if not cases:
        raise SystemExit("--cases: no case given")
    return cases


@dataclass
class PathRecord:
    """One path's timed steps: wall and CPU time [ms] and the stage rows of :data:`ROWS` [ms]."""

    wall_ms: List[float] = field(default_factory=list)
    cpu_ms: List[float] = field(default_factory=list)
    rows_ms: List[Dict[str, float]] = field(default_factory=list)

    def extend(self, other: PathRecord) -> None:
        self.wall_ms += other.wall_ms
        self.cpu_ms += other.cpu_ms
        self.rows_ms += other.rows_ms


@dataclass
class CaseRecord:
    """What one case measured: both paths' timed steps, the warm-up times and the plan comparison."""

    label: str
    devkit: PathRecord = field(default_factory=PathRecord)
    embedded: PathRecord = field(default_factory=PathRecord)
    warmup_ms: Tuple[float, float] = (0.0, 0.0)  # (devkit, embedded) wall
    differences: List[float] = field(default_factory=list)  # per step, warm-up included
    yellow: List[bool] = field(default_factory=list)  # per step: a YELLOW light in the embedded scene


def stage_rows(timings_ms: Mapping[str, float], wall_ms: float, conversion_ms: float) -> Dict[str, float]:
    """The rows of :data:`ROWS` of one step [ms] (a stage the step did not run counts 0)."""
    rows = {stage: float(timings_ms.get(stage, 0.0)) for stage in CORE_STAGES}
    total = float(timings_ms["total"])
    rows.update({"conversion": conversion_ms, "core total": total, "step": wall_ms})
    rows["rest of the step"] = wall_ms - conversion_ms - total
    return rows


def devkit_poses(trajectory: Any, count: int) -> np.ndarray:
    """``[count, 3]`` rear-axle poses of the first ``count`` states of a devkit trajectory."""
    states = trajectory.get_sampled_trajectory()[:count]
    return np.array([[s.rear_axle.x, s.rear_axle.y, s.rear_axle.heading] for s in states])


def pose_difference(a: np.ndarray, b: np.ndarray) -> float:
    """max over poses of |dx|, |dy| [m] and the wrapped |dheading| [rad] of two ``[N, 3]`` plans."""
    delta = np.asarray(a, dtype=np.float64) - np.asarray(b, dtype=np.float64)
    delta[:, 2] = wrap_angle(delta[:, 2])
    return float(np.max(np.abs(delta)))


class DevkitStepper:
    """The devkit side of one case: the scenario, its history buffer and an initialized :class:`FlowDrivePlanner`
    whose core hands every step's ``Plan`` to :attr:`last_plan`."""

    def __init__(self, scenario: SyntheticScenario, mode: str, seed: int, threads: int, keep_yellow: bool) -> None:
        self.scenario = scenario
        self.initialization = PlannerInitialization(
            scenario.get_route_roadblock_ids(), scenario.get_mission_goal(), scenario.map_api
        )
        self.planner = FlowDrivePlanner(
            checkpoint_path=None,
            mode=mode,
            num_threads=threads,
            seed=seed,
            core=compose_core_mapping("default"),
            conversion={"keep_yellow_lights": keep_yellow},
        )
        self.planner.initialize(self.initialization)
        self.buffer = SimulationHistoryBuffer.initialize_from_scenario(BUFFER_FRAMES, scenario, DetectionsTracks)
        self.last_plan: Any = None
        core = self.planner.core
        assert core is not None
        real_plan = core.plan

        def recorded_plan(scene: Any, generator: Any = None) -> Plan:
            self.last_plan = real_plan(scene, generator)
            return self.last_plan

        setattr(core, "plan", recorded_plan)  # noqa: B010 -- an instance attribute over the method

    def planner_input(self, iteration: int) -> PlannerInput:
        """Append iteration ``iteration``'s ego state and objects and build its input (as ``Simulation`` does)."""
        scenario = self.scenario
        self.buffer.append(
            scenario.get_ego_state_at_iteration(iteration), scenario.get_tracked_objects_at_iteration(iteration)
        )
        return PlannerInput(
            SimulationIteration(scenario.get_time_point(iteration), iteration),
            self.buffer,
            list(scenario.get_traffic_light_status_at_iteration(iteration)),
        )


def run_case(scenario_type: str, seed: int, args: argparse.Namespace) -> CaseRecord:
    """Both paths, interleaved, over iterations 0 (warm-up) ... ``args.steps``."""
    scenario = SyntheticScenario(seed, scenario_type)
    source = scenario.source
    if args.steps + 1 > scenario.get_number_of_iterations():
        raise SystemExit(f"--steps: at most {scenario.get_number_of_iterations() - 1}, got {args.steps}")
    devkit = DevkitStepper(scenario, args.mode, args.seed, args.threads, args.keep_yellow_lights)
    embedded = flowdrive_planner(args.mode, {"seed": str(args.seed)})
    core = embedded.core
    assert devkit.planner.core is not None
    if core.net is not devkit.planner.core.net or core.config != devkit.planner.core.config:
        raise SystemExit("the two paths do not share the network and the core settings")
    core.reset()
    record = CaseRecord(f"{scenario_type}:{seed}")
    steps = core.config.horizon_steps + 1
    for iteration in range(args.steps + 1):
        current_input = devkit.planner_input(iteration)
        scene = source.scene_at(source.start_index + iteration)
        wall, cpu = time.perf_counter(), time.process_time()
        trajectory = devkit.planner.compute_planner_trajectory(current_input)
        wall_a, cpu_a = (time.perf_counter() - wall) * 1e3, (time.process_time() - cpu) * 1e3
        wall, cpu = time.perf_counter(), time.process_time()
        plan = core.plan(scene, step_generator(embedded.seed, iteration))
        wall_b, cpu_b = (time.perf_counter() - wall) * 1e3, (time.process_time() - cpu) * 1e3
        devkit_plan = devkit.last_plan
        if plan.fallback or devkit_plan is None or devkit_plan.fallback:
            print(f"warning: {record.label} iteration {iteration} fell back")
        record.differences.append(pose_difference(devkit_poses(trajectory, steps), plan.poses))
        record.yellow.append(TrafficLightStatus.YELLOW in scene.traffic_lights.status.values())
        if iteration == 0:
            record.warmup_ms = (wall_a, wall_b)
            continue
        conversion_ms = devkit.planner.generate_planner_report(clear_stats=True).scene_conversion_runtimes[-1] * 1e3
        record.devkit.wall_ms.append(wall_a)
        record.devkit.cpu_ms.append(cpu_a)
        record.devkit.rows_ms.append(stage_rows(devkit_plan.timings_ms, wall_a, conversion_ms))
        record.embedded.wall_ms.append(wall_b)
        record.embedded.cpu_ms.append(cpu_b)
        record.embedded.rows_ms.append(stage_rows(plan.timings_ms, wall_b, 0.0))
    return record


def spread(values: Sequence[float]) -> str:
    """``median [p5, p95]``."""
    array = np.asarray(values, dtype=np.float64)
    return f"{np.median(array):.3f} [{np.percentile(array, 5):.3f}, {np.percentile(array, 95):.3f}]"


def summary_rows(label: str, devkit: PathRecord, embedded: PathRecord) -> str:
    """One Markdown row of the timing table."""
    a, b = np.asarray(devkit.wall_ms), np.asarray(embedded.wall_ms)
    ca, cb = np.asarray(devkit.cpu_ms), np.asarray(embedded.cpu_ms)
    return (
        f"| {label} | {a.size} | {np.median(a):.1f} / {np.percentile(a, 95):.1f} "
        f"| {np.median(b):.1f} / {np.percentile(b, 95):.1f} | {spread(a / b)} | {np.median(a) / np.median(b):.3f} "
        f"| {np.median(ca):.1f} / {np.median(cb):.1f} | {spread(ca / cb)} |"
    )


def stage_table(columns: Mapping[str, PathRecord]) -> List[str]:
    """Markdown rows: the median [ms] of every row of :data:`ROWS`, one column per path and case."""
    lines = ["| stage [median ms] | " + " | ".join(columns) + " |", "|---" * (len(columns) + 1) + "|"]
    for row in ROWS:
        cells = []
        for record in columns.values():
            values = [step[row] for step in record.rows_ms]
            cells.append("–" if row == "conversion" and not any(values) else f"{np.median(values):.1f}")
        lines.append(f"| {row} | " + " | ".join(cells) + " |")
    return lines


def plan_rows(records: Sequence[CaseRecord]) -> List[str]:
    """Markdown rows: per case, how many steps gave equal plans and the largest difference of the others."""
    lines = [
        "| case | steps compared | equal (<= 1e-6) | max difference | unequal steps with a YELLOW light |",
        "|---" * 5 + "|",
    ]
    for record in records:
        differences = np.asarray(record.differences)
        unequal = differences > EQUAL_TOLERANCE
        yellow = int(np.sum(unequal & np.asarray(record.yellow)))
        lines.append(
            f"| {record.label} | {differences.size} | {int(np.sum(~unequal))} | {differences.max():.3g} "
            f"| {yellow} / {int(np.sum(unequal))} |"
        )
    return lines


def profile_devkit(scenario_type: str, seed: int, args: argparse.Namespace) -> str:
    """cProfile of ``args.profile`` devkit steps (iterations 1 ...) after an unprofiled iteration 0."""
    stepper = DevkitStepper(SyntheticScenario(seed, scenario_type), args.mode, args.seed, args.threads, False)
    stepper.planner.compute_planner_trajectory(stepper.planner_input(0))
    profiler = cProfile.Profile()
    for iteration in range(1, args.profile + 1):  # one shared buffer: plan each input before the next is appended
        current_input = stepper.planner_input(iteration)
        profiler.enable()
        stepper.planner.compute_planner_trajectory(current_input)
        profiler.disable()
    stream = io.StringIO()
    pstats.Stats(profiler, stream=stream).sort_stats("cumulative").print_stats(30)
    return stream.getvalue()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", default=DEFAULT_CASES, help="comma-separated type:seed scenarios")
    parser.add_argument("--steps", type=int, default=20, help="timed iterations per case (after the warm-up)")
    parser.add_argument("--mode", choices=("flowdrive_star", "flowdrive"), default="flowdrive_star")
    parser.add_argument("--seed", type=int, default=0, help="noise seed of both planners")
    parser.add_argument("--threads", type=int, default=1, help="torch threads of this process")
    parser.add_argument("--keep-yellow-lights", action="store_true", help="devkit conversion keeps YELLOW lights")
    parser.add_argument("--profile", type=int, default=0, help="cProfile this many devkit steps of the first case")
    args = parser.parse_args()
    if args.steps < 1:
        raise SystemExit(f"--steps: expected >= 1, got {args.steps}")
    cases = parse_cases(args.cases)
    configure_process(args.threads)
    load = os.getloadavg()[0]
    tic = time.perf_counter()
    records = [run_case(scenario_type, seed, args) for scenario_type, seed in cases]
    elapsed = time.perf_counter() - tic
    print(
        f"devkit step vs embedded step, {args.mode}, default core preset, shipped network, {args.threads} torch "
        f"thread(s); open loop along the expert log, {args.steps} timed iterations per case after 1 warm-up, "
        f"interleaved (devkit, then embedded); load average {load:.1f} -> {os.getloadavg()[0]:.1f}, {elapsed:.0f} s"
    )
    print(
        "embedded scene: Scenario.scene_at (what run_scenario builds along the log); devkit: "
        "compute_planner_trajectory on a SyntheticScenario PlannerInput (conversion and trajectory included)\n"
    )
    print(
        "| case | steps | devkit wall ms median / p95 | embedded wall ms median / p95 | wall ratio per step "
        "median [p5, p95] | ratio of medians | CPU ms median devkit / embedded | CPU ratio per step median [p5, p95] |"
    )
    print("|---" * 8 + "|")
    overall_devkit, overall_embedded = PathRecord(), PathRecord()
    for record in records:
        print(summary_rows(record.label, record.devkit, record.embedded))
        overall_devkit.extend(record.devkit)
        overall_embedded.extend(record.embedded)
    if len(records) > 1:
        print(summary_rows("all", overall_devkit, overall_embedded))
    print(
        "\nwarm-up (iteration 0) wall ms, devkit / embedded: "
        + ", ".join(f"{r.label} {r.warmup_ms[0]:.0f} / {r.warmup_ms[1]:.0f}" for r in records)
    )
    print(
        "\nStages per step (median over the timed steps; conversion: the devkit planner's report; rest of the "
        "step: step - conversion - core total):"
    )
    columns: Dict[str, PathRecord] = {}
    for record in records:
        columns[f"{record.label} devkit"] = record.devkit
        columns[f"{record.label} embedded"] = record.embedded
    if len(records) > 1:
        columns["all devkit"], columns["all embedded"] = overall_devkit, overall_embedded
    print("\n".join(stage_table(columns)))
    print("\nPlans, devkit trajectory (first 41 poses) vs embedded plan, every step incl. the warm-up:")
    print("\n".join(plan_rows(records)))
    if args.profile > 0:
        scenario_type, seed = cases[0]
        print(f"\ncProfile of {args.profile} devkit steps of {scenario_type}:{seed} (cumulative):")
        print(profile_devkit(scenario_type, seed, args))


if __name__ == "__main__":
    main()
