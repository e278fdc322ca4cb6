"""FlowDrive features: tensor layout, the scene -> features path (three key groups) and normalization."""

from flowdrive_planner.features.build import (
    LANE_KEYS,
    NEIGHBOR_KEYS,
    STATIC_KEYS,
    build_features,
    lane_arrays,
    neighbor_arrays,
    static_arrays,
)
from flowdrive_planner.features.config import FeatureConfig
from flowdrive_planner.features.layout import AgentChannel, EgoChannel, FlowDriveFeatures, LaneChannel, StaticChannel
from flowdrive_planner.features.normalize import FeatureNormalizer, NormalizationStats, StateNormalizer

__all__ = [
    "LANE_KEYS",
    "NEIGHBOR_KEYS",
    "STATIC_KEYS",
    "AgentChannel",
    "EgoChannel",
    "FeatureConfig",
    "FeatureNormalizer",
    "FlowDriveFeatures",
    "LaneChannel",
    "NormalizationStats",
    "StateNormalizer",
    "StaticChannel",
    "build_features",
    "lane_arrays",
    "neighbor_arrays",
    "static_arrays",
]
