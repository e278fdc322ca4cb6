"""Dataset export: planning instants of generated scenarios -> FlowDrive features (the one feature path) + the
expert's 4 s future + the scenario type, in sharded float32 ``.npz`` files with a JSON index.

Shard ``k`` holds the scenarios with seeds ``first_seed + k * scenarios_per_shard ...`` and is computed on its own
(on a worker of a local process pool or of Ray, :mod:`flowdrive_planner.world.parallel`), so the files depend on
neither the backend nor the number of workers. Archives are written with fixed zip timestamps, hence the
same settings give byte-identical files. Every file is written atomically (no temporary file is left behind by an
error; those of a killed run are removed by the next export into the folder). An output folder that is not empty
is refused unless ``overwrite``, which deletes its old ``index.json`` and shards first.
Each scenario's map style is drawn per seed from ``map_styles`` (:func:`~.map_styles.draw_map_style`; with the
default, ``standard`` alone, nothing is drawn and the data are those made before map styles existed); held-out
styles are refused unless ``allow_held_out``.
Other writers of this format (the DAgger rollouts) use the same pieces:
:func:`append_sample`, :func:`stack_samples`, :func:`write_npz`, :func:`shard_entry` and :func:`write_index`.
:func:`combine_exports` makes one export of several (an index over their shards, nothing copied).
"""

from __future__ import annotations

import json
import logging
import os
import zipfile
from contextlib import closing
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import BinaryIO, Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np
from tqdm import tqdm

from flowdrive_planner.atomic_files import atomic_write, atomic_write_bytes, remove_stale_temporaries
from flowdrive_planner.config_mapping import check_types
from flowdrive_planner.features.build import build_features
from flowdrive_planner.features.config import FeatureConfig
from flowdrive_planner.features.layout import FlowDriveFeatures
from flowdrive_planner.geometry import global_to_local_poses
from flowdrive_planner.state_index import StateIndex
from flowdrive_planner.validation import check_fields, check_int, check_positive
from flowdrive_planner.world.parallel import Backend, map_tasks
from flowdrive_planner.world.synthetic.map_styles import DEFAULT_MAP_STYLE, check_training_map_styles, draw_map_style
from flowdrive_planner.world.synthetic.scenario import Scenario
from flowdrive_planner.world.synthetic.scenarios import generate_scenario

__all__ = [
    "FUTURE_STEPS",
    "ExportConfig",
    "append_sample",
    "combine_exports",
    "count_types",
    "export_dataset",
    "load_shard",
    "planning_instants",
    "read_index",
    "sample_features",
    "scenario_samples",
    "shard_entry",
    "stack_samples",
    "write_index",
    "write_npz",
]

LOGGER = logging.getLogger(__name__)
FORMAT = "flowdrive-synthetic-v1"
FUTURE_STEPS = 40  # expert future poses (4 s at 0.1 s)
INDEX_NAME = "index.json"
SHARD_PATTERN = "shard_*.npz"


@dataclass(frozen=True)
class ExportConfig:
    """Settings of :func:`export_dataset`.

    Attributes:
        num_scenarios: scenarios to generate.
        first_seed: seed of the first scenario (training seeds must stay below the suites' seed offsets).
        scenarios_per_shard: scenarios per ``.npz`` shard.
        instant_stride_s: spacing of the planning instants within a scenario [s].
        first_instant_s / last_instant_s: scenario times [s] of the first and last instant (the last one must
            leave ``FUTURE_STEPS`` logged frames).
        workers: worker processes (1 = in-process with the pool backend).
        features: the feature settings.
        backend: ``"pool"`` (a local process pool) or ``"ray"`` (Ray tasks; the ``ray`` extra).
        ray_address: the Ray cluster to connect to (None: an initialized or a new local Ray).
        map_styles: the map styles of the scenarios (registered names; with several, each seed's style is drawn
            from its own stream, :func:`~flowdrive_planner.world.synthetic.map_styles.draw_map_style`).
        allow_held_out: accept a held-out (evaluation-only) style in ``map_styles``.
    """

    num_scenarios: int
    first_seed: int = 0
    scenarios_per_shard: int = 16
    instant_stride_s: float = 1.0
    first_instant_s: float = 0.0
    last_instant_s: float = 11.0
    workers: int = 1
    features: FeatureConfig = field(default_factory=FeatureConfig)
    backend: Backend = "pool"
    ray_address: Optional[str] = None
    map_styles: Tuple[str, ...] = (DEFAULT_MAP_STYLE,)
    allow_held_out: bool = False

    def __post_init__(self) -> None:
        check_types(self)
        check_fields(self, check_int, ("num_scenarios", "scenarios_per_shard", "workers"), minimum=1)
        check_training_map_styles(self.map_styles, self.allow_held_out)
        check_positive("ExportConfig.instant_stride_s", self.instant_stride_s)
        if not 0.0 <= self.first_instant_s <= self.last_instant_s <= 11.0:
            raise ValueError(
                "ExportConfig: expected 0 <= first_instant_s <= last_instant_s <= 11 s, got "
                f"{self.first_instant_s} and {self.last_instant_s}"
            )


def planning_instants(scenario: Scenario, config: ExportConfig) -> List[int]:
    """Frame indices of the planning instants (each with 2 s of history and 4 s of logged future)."""
    times = np.arange(config.first_instant_s, config.last_instant_s + 1e-9, config.instant_stride_s)
    frames = [scenario.start_index + round(t / 0.1) for t in times]
    return [f for f in frames if f + FUTURE_STEPS < scenario.num_frames]


def expert_future(scenario: Scenario, index: int) -> np.ndarray:
    """``[40, 3]`` expert rear-axle poses at ``index + 1 ... index + 40`` in the ego frame at ``index``."""
    anchor = scenario.ego[index, StateIndex.X : StateIndex.HEADING + 1]
    future = scenario.ego[index + 1 : index + 1 + FUTURE_STEPS, StateIndex.X : StateIndex.HEADING + 1]
    return global_to_local_poses(future, anchor)


def append_sample(
    columns: Dict[str, List[np.ndarray]],
    features: FlowDriveFeatures,
    future: np.ndarray,
    scenario_type: str,
    token: str,
    frame: int,
) -> None:
    """Append one sample to per-key lists: the raw unbatched ``features`` (official keys, float32), the ego
    ``future`` ``[FUTURE_STEPS, 3]`` (x, y [m], heading [rad] at 0.1 ... 4.0 s in the ego frame) and the metadata
    (scenario type, token, frame index)."""
    future = np.asarray(future)
    if future.shape != (FUTURE_STEPS, 3):
        raise ValueError(f"append_sample.future: expected shape [{FUTURE_STEPS}, 3], got {list(future.shape)}")
    arrays = features.to_official_dict()
    arrays["ego_agent_future"] = future
    for key, value in arrays.items():
        columns.setdefault(key, []).append(np.asarray(value, dtype=np.float32))
    columns.setdefault("scenario_type", []).append(np.array(scenario_type))
    columns.setdefault("token", []).append(np.array(token))
    columns.setdefault("frame", []).append(np.array(frame, dtype=np.int32))


def stack_samples(columns: Mapping[str, List[np.ndarray]]) -> Dict[str, np.ndarray]:
    """The arrays of a shard: every per-key list of :func:`append_sample` stacked along a new first axis."""
    if not columns:
        raise ValueError("stack_samples: expected at least one sample, got none")
    return {key: np.stack(values) for key, values in columns.items()}


def scenario_samples(scenario: Scenario, config: ExportConfig) -> Dict[str, List[np.ndarray]]:
    """Per-key lists of float32 arrays (features in raw units, ``ego_agent_future``) plus metadata lists."""
    columns: Dict[str, List[np.ndarray]] = {}
    for index in planning_instants(scenario, config):
        features = build_features(scenario.scene_at(index), config.features)
        append_sample(columns, features, expert_future(scenario, index), scenario.scenario_type, scenario.token, index)
    return columns


def write_npz(path: Path, arrays: Mapping[str, np.ndarray]) -> None:
    """An uncompressed ``.npz`` with fixed zip timestamps (byte-identical for equal arrays); atomic."""

    def write(stream: BinaryIO) -> None:
        with zipfile.ZipFile(stream, "w", compression=zipfile.ZIP_STORED, allowZip64=True) as archive:
            for name in sorted(arrays):
                info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
                info.external_attr = 0o644 << 16
                with archive.open(info, "w", force_zip64=True) as handle:
                    np.lib.format.write_array(handle, np.ascontiguousarray(arrays[name]), allow_pickle=False)

    atomic_write(path, write)


def _prepare_output(output: Path, overwrite: bool) -> None:
    """Create ``output``; refuse it when it is not empty, unless ``overwrite`` (old index first, then the shards)."""
    output.mkdir(parents=True, exist_ok=True)
    for stale in remove_stale_temporaries(output):
        LOGGER.warning("removed %s, left by a killed export", stale)
    existing = sorted(path.name for path in output.iterdir())
    if not existing:
        return
    if not overwrite:
        shown = ", ".join(existing[:5]) + (f", ... ({len(existing)} entries)" if len(existing) > 5 else "")
        raise FileExistsError(
            f"export_dataset: {output} is not empty ({shown}); choose an empty or new folder, or overwrite "
            "(flowdrive generate --overwrite) to delete its index.json and shards first"
        )
    (output / INDEX_NAME).unlink(missing_ok=True)  # first: a half-replaced dataset never has an index
    old = sorted(output.glob(SHARD_PATTERN))
    for path in old:
        path.unlink()
    LOGGER.info("overwrite: removed the index and %d shards of %s", len(old), output)


def _shard(task: Tuple[int, int, ExportConfig]) -> Tuple[Dict[str, np.ndarray], int]:
    """Stacked arrays of the scenarios ``[first, first + count)`` and the scenario count."""
    first, count, config = task
    columns: Dict[str, List[np.ndarray]] = {}
    for seed in range(first, first + count):
        scenario = generate_scenario(seed, None, draw_map_style(seed, config.map_styles))
        for key, values in scenario_samples(scenario, config).items():
            columns.setdefault(key, []).extend(values)
    return stack_samples(columns), count


def shard_entry(name: str, arrays: Mapping[str, np.ndarray], first_seed: int, num_scenarios: int) -> Dict[str, object]:
    """The index record of a shard file ``name`` holding ``arrays`` (its scenarios' seeds start at ``first_seed``)."""
    return {
        "file": name,
        "num_samples": int(arrays["ego_agent_future"].shape[0]),
        "first_seed": int(first_seed),
        "num_scenarios": int(num_scenarios),
    }


def count_types(kinds: np.ndarray, counts: Dict[str, int]) -> None:
    """Add the samples per scenario type of ``kinds`` ``[N]`` (a shard's ``scenario_type``) to ``counts``."""
    types, numbers = np.unique(kinds, return_counts=True)
    for type_name, number in zip(types.tolist(), numbers.tolist()):
        counts[type_name] = counts.get(type_name, 0) + int(number)


def write_index(
    output: Path, shards: Sequence[Mapping[str, object]], type_counts: Mapping[str, int], header: Mapping[str, object]
) -> Path:
    """Write ``output/index.json`` atomically: the ``header`` fields (``num_scenarios``, ``first_seed``,
    ``instants``, ``feature_config``, ...), the shard records (:func:`shard_entry`), the sample count, the samples
    per scenario type and the format and future description; returns its path."""
    index = {
        **header,
        "format": FORMAT,
        "num_samples": sum(int(s["num_samples"]) for s in shards),  # type: ignore[call-overload]
        "future": {"key": "ego_agent_future", "steps": FUTURE_STEPS, "dt_s": 0.1, "channels": ["x", "y", "heading"]},
        "scenario_types": dict(sorted(type_counts.items())),
        "shards": [dict(s) for s in shards],
    }
    path = Path(output) / INDEX_NAME
    return atomic_write_bytes(path, (json.dumps(index, indent=2, sort_keys=True) + "\n").encode())


def export_dataset(output: Path, config: ExportConfig, progress: bool = True, overwrite: bool = False) -> Path:
    """Generate ``config.num_scenarios`` scenarios into ``output`` (shards + ``index.json``); returns the index.

    Raises:
        FileExistsError: ``output`` is not empty and ``overwrite`` is False (with ``overwrite`` the old
            ``index.json`` and ``shard_*.npz`` are deleted first; other files are kept).
    """
    output = Path(output)
    _prepare_output(output, overwrite)
    tasks = []
    for first in range(0, config.num_scenarios, config.scenarios_per_shard):
        count = min(config.scenarios_per_shard, config.num_scenarios - first)
        tasks.append((config.first_seed + first, count, config))
    shards: List[Dict[str, object]] = []
    type_counts: Dict[str, int] = {}
    # Features are numpy (torch only wraps them): the workers keep torch's thread setting.
    results = map_tasks(_shard, tasks, config.workers, config.backend, threads=None, ray_address=config.ray_address)
    bar = tqdm(total=config.num_scenarios, unit="scenario", disable=not progress, desc="generate")
    with closing(results), bar:
        for shard, ((arrays, count), task) in enumerate(zip(results, tasks)):
            name = f"shard_{shard:05d}.npz"
            write_npz(output / name, arrays)
            count_types(arrays["scenario_type"], type_counts)
            shards.append(shard_entry(name, arrays, task[0], count))
            bar.update(count)
    header: Dict[str, object] = {
        "num_scenarios": config.num_scenarios,
        "first_seed": config.first_seed,
        "instants": {
            "first_s": config.first_instant_s,
            "last_s": config.last_instant_s,
            "stride_s": config.instant_stride_s,
        },
        "feature_config": asdict(config.features),
        "map_styles": list(config.map_styles),
    }
    path = write_index(output, shards, type_counts, header)
    samples = sum(int(s["num_samples"]) for s in shards)  # type: ignore[call-overload]
    LOGGER.info("wrote %d samples of %d scenarios to %s", samples, config.num_scenarios, output)
    return path


def read_index(path: Path) -> Dict[str, object]:
    """The JSON index of an exported dataset (``index.json`` or its folder)."""
    path = Path(path)
    if path.is_dir():
        path = path / INDEX_NAME
    index = json.loads(path.read_text())
    if index.get("format") != FORMAT:
        raise ValueError(f"read_index: expected format {FORMAT!r} in {path}, got {index.get('format')!r}")
    return dict(index)


def combine_exports(output: Path, sources: Sequence[Path]) -> Path:
    """An export at ``output`` that reads the shards of every export in ``sources``, in order, without copying
    them: its ``index.json`` names each shard by its path relative to ``output``, so the sources must stay where
    they are (relative to ``output``). The sources must share the feature settings. Returns the index path."""
    output = Path(output)
    output.mkdir(parents=True, exist_ok=True)
    if not sources:
        raise ValueError("combine_exports.sources: expected at least one export folder, got none")
    shards: List[Dict[str, object]] = []
    type_counts: Dict[str, int] = {}
    folders: List[str] = []
    scenarios = 0
    features: object = None
    for source in sources:
        index = read_index(source)
        root = Path(source) if Path(source).is_dir() else Path(source).parent
        if features is None:
            features = index["feature_config"]
        elif index["feature_config"] != features:
            raise ValueError(
                f"combine_exports: {source} was built with feature_config {index['feature_config']}, "
                f"{sources[0]} with {features}"
            )
        for shard in index["shards"]:  # type: ignore[attr-defined]
            shards.append({**shard, "file": os.path.relpath(root / str(shard["file"]), output)})
        for type_name, number in index["scenario_types"].items():  # type: ignore[attr-defined]
            type_counts[type_name] = type_counts.get(type_name, 0) + int(number)
        scenarios += int(index["num_scenarios"])  # type: ignore[call-overload]
        folders.append(os.path.relpath(root, output))
    header = {"num_scenarios": scenarios, "feature_config": features, "sources": folders}
    return write_index(output, shards, type_counts, header)


def load_shard(path: Path) -> Dict[str, np.ndarray]:
    """All arrays of one shard (no pickles)."""
    with np.load(path, allow_pickle=False) as archive:
        return {key: archive[key] for key in archive.files}


def sample_features(arrays: Mapping[str, np.ndarray], row: int) -> FlowDriveFeatures:
    """The unbatched features of sample ``row`` of a loaded shard (official dtypes restored)."""
    return FlowDriveFeatures.from_official_dict(
        {key: value[row] for key, value in arrays.items() if key not in ("scenario_type", "token", "frame")}
    )
