"""Oriented boxes: corners and a vectorized separating-axis overlap test (numpy, no shapely)."""

from __future__ import annotations

import numpy as np

__all__ = ["box_corners", "boxes_overlap"]


def box_corners(centers: np.ndarray, headings: np.ndarray, sizes: np.ndarray) -> np.ndarray:
    """Corners ``[..., 4, 2]`` (front-left, rear-left, rear-right, front-right) of boxes with centres
    ``[..., 2]`` [m], headings ``[...]`` [rad] and sizes ``[..., 2]`` = (width, length) [m]."""
    centers = np.asarray(centers, dtype=np.float64)
    headings = np.asarray(headings, dtype=np.float64)
    sizes = np.asarray(sizes, dtype=np.float64)
    cos, sin = np.cos(headings), np.sin(headings)
    forward = np.stack([cos, sin], -1) * (sizes[..., 1:2] / 2.0)
    left = np.stack([-sin, cos], -1) * (sizes[..., 0:1] / 2.0)
    return np.stack(
        [centers + forward + left, centers - forward + left, centers - forward - left, centers + forward - left],
        axis=-2,
    )


def _axes(corners: np.ndarray) -> np.ndarray:
    """The two edge normals ``[..., 2, 2]`` of boxes ``[..., 4, 2]``."""
    edges = np.stack([corners[..., 0, :] - corners[..., 1, :], corners[..., 1, :] - corners[..., 2, :]], axis=-2)
    norm = np.maximum(np.linalg.norm(edges, axis=-1, keepdims=True), 1e-12)
    return edges / norm


def boxes_overlap(first: np.ndarray, second: np.ndarray) -> np.ndarray:
    """``[...]`` True where box ``first`` ``[..., 4, 2]`` and box ``second`` ``[..., 4, 2]`` intersect (touching
    counts); shapes broadcast."""
    first, second = np.broadcast_arrays(np.asarray(first, dtype=np.float64), np.asarray(second, dtype=np.float64))
    axes = np.concatenate([_axes(first), _axes(second)], axis=-2)  # [..., 4, 2]
    project_first = np.einsum("...kd,...pd->...kp", axes, first)  # [..., 4 axes, 4 points]
    project_second = np.einsum("...kd,...pd->...kp", axes, second)
    separated = (project_first.max(-1) < project_second.min(-1)) | (project_second.max(-1) < project_first.min(-1))
    return ~np.any(separated, axis=-1)
