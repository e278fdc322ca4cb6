"""The training loss curve of a ``losses.csv`` (:mod:`.loss_log`), drawn with matplotlib's object API."""

from __future__ import annotations

from typing import Any, Mapping, Sequence

import numpy as np

__all__ = ["loss_curve_figure"]


def loss_curve_figure(rows: Sequence[Mapping[str, float]], window: int = 50, title: str = "training loss") -> Any:
    """The loss per optimizer step (thin) and its running mean over ``window`` steps (thick), log scale, with the
    learning rate on a second axis (a ``matplotlib.figure.Figure`` with those three lines).

    Args:
        rows: :func:`~flowdrive_planner.training.loss_log.read_loss_log` rows (``step``, ``loss``, ``lr``, ...).
        window: steps in the running mean (>= 1; shortened to the number of rows).

    Raises:
        ValueError: no rows, or ``window`` below 1.
    """
    from matplotlib.figure import Figure

    if not rows:
        raise ValueError("loss_curve_figure: expected at least one loss row, got none")
    if window < 1:
        raise ValueError(f"loss_curve_figure.window: expected >= 1, got {window}")
    steps = np.array([row["step"] for row in rows], dtype=float)
    losses = np.array([row["loss"] for row in rows], dtype=float)
    width = min(int(window), len(rows))
    running = np.convolve(losses, np.ones(width) / width, mode="valid")
    figure = Figure(figsize=(8.0, 4.0))
    axes = figure.add_subplot(1, 1, 1)
    axes.plot(steps, losses, linewidth=0.6, alpha=0.5, label="loss per step")
    axes.plot(steps[width - 1 :], running, linewidth=2.0, label=f"running mean ({width} steps)")
    if np.all(losses > 0):
        axes.set_yscale("log")
    axes.set_xlabel("optimizer step")
    axes.set_ylabel("flow-matching loss")
    axes.set_title(title)
    axes.grid(alpha=0.3)
    rates = axes.twinx()
    rates.plot(steps, [row["lr"] for row in rows], color="gray", linewidth=1.0, linestyle="--", label="learning rate")
    rates.set_ylabel("learning rate")
    rates.ticklabel_format(axis="y", style="sci", scilimits=(0, 0))
    lines = [*axes.get_lines(), *rates.get_lines()]
    axes.legend(lines, [str(line.get_label()) for line in lines], loc="upper right", fontsize=8)
    figure.tight_layout()
    return figure
