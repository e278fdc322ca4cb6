"""A per-type bar chart of results files (``flowdrive simulate --output``), drawn with matplotlib's object API (no
pyplot, no global backend change).

:func:`type_score_figure` draws one group of horizontal bars per scenario type (plus ``all``, last) and one bar per
results file in each group: the mean nuPlan closed-loop score of that type, written at the bar's end. A type a file
does not hold gets no bar in its group.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any, List, Mapping, Sequence, Tuple, Union

__all__ = ["ChartSeries", "save_figure", "type_score_figure"]

PathLike = Union[str, "os.PathLike[str]"]
ChartSeries = Tuple[str, Mapping[str, Mapping[str, float]]]
"""``(legend label, per-type table)``; the table maps a scenario type (and ``all``) to a row with ``score`` and
``count`` (the ``types`` entry of a results file)."""


def type_score_figure(series: Sequence[ChartSeries], title: str = "nuPlan closed-loop score per scenario type") -> Any:
    """The grouped bar chart of ``series`` (a ``matplotlib.figure.Figure``; one bar per file and type present).

    Raises:
        ValueError: no series, a table without rows, or a row without a finite ``score`` in [0, 1].
    """
    from matplotlib.figure import Figure

    if not series:
        raise ValueError("type_score_figure: expected at least one results table, got none")
    for label, table in series:
        if not table:
            raise ValueError(f"type_score_figure: {label}: the per-type table is empty")
        for name, row in table.items():
            score = row.get("score") if isinstance(row, Mapping) else None
            if not isinstance(score, (int, float)) or not math.isfinite(score) or not 0.0 <= score <= 1.0:
                raise ValueError(
                    f"type_score_figure: {label}: types[{name!r}].score: expected in [0, 1], got {score!r}"
                )
    types: List[str] = sorted({name for _, table in series for name in table if name != "all"})
    if any("all" in table for _, table in series):
        types.append("all")
    count = len(series)
    height = 0.8 / count
    figure = Figure(figsize=(9.0, 1.2 + 0.22 * len(types) * max(count, 2)))
    axes = figure.add_subplot(1, 1, 1)
    for index, (label, table) in enumerate(series):
        rows = [row for row, name in enumerate(types) if name in table]
        positions = [row - 0.4 + height * (index + 0.5) for row in rows]
        scores = [float(table[types[row]]["score"]) for row in rows]
        bars = axes.barh(positions, scores, height=height * 0.92, label=label)
        axes.bar_label(bars, labels=[f"{value:.3f}" for value in scores], padding=2, fontsize=7)
    names = [f"{name} (n={_type_counts(series, name)})" for name in types]
    axes.set_yticks(range(len(types)), labels=names, fontsize=8)
    axes.invert_yaxis()  # the first type on top, "all" at the bottom
    axes.set_xlim(0.0, 1.12)
    axes.set_xlabel("mean score (0 .. 1)")
    axes.set_title(title)
    axes.grid(axis="x", alpha=0.3)
    # below the axes, so that no bar label is hidden
    axes.legend(loc="upper center", bbox_to_anchor=(0.5, -0.05 - 0.4 / len(types)), ncol=1, fontsize=8)
    figure.tight_layout()
    return figure


def _type_counts(series: Sequence[ChartSeries], name: str) -> str:
    counts = sorted({int(table[name].get("count", 0)) for _, table in series if name in table})
    return "/".join(str(value) for value in counts)


def save_figure(figure: Any, path: PathLike, dpi: int = 100) -> Path:
    """Write ``figure`` as PNG to ``path`` (parent folders made) at ``dpi``; the image is
    ``figure.get_size_inches() * dpi`` pixels."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    FigureCanvasAgg(figure)
    figure.savefig(target, dpi=dpi, format="png")
    return target
