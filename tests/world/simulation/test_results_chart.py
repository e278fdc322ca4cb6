"""The per-type bar chart of results files: one bar per file and type present, heights = the mean scores."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from flowdrive_planner.cli import main
from flowdrive_planner.world.simulation.results_chart import type_score_figure

A = {"changing_lane": {"count": 2.0, "score": 0.25}, "all": {"count": 2.0, "score": 0.25}}
B = {
    "changing_lane": {"count": 2.0, "score": 0.75},
    "starting_left_turn": {"count": 1.0, "score": 0.5},
    "all": {"count": 3.0, "score": 2.0 / 3.0},
}


def test_grouped_bars_one_per_file_and_type_with_the_scores() -> None:
    figure = type_score_figure([("a", A), ("b", B)])
    axes = figure.axes[0]
    heights = [[round(bar.get_width(), 6) for bar in container] for container in axes.containers]
    assert heights == [[0.25, 0.25], [0.75, 0.5, round(2.0 / 3.0, 6)]]  # a has no starting_left_turn bar
    labels = [tick.get_text() for tick in axes.get_yticklabels()]
    assert labels == ["changing_lane (n=2)", "starting_left_turn (n=1)", "all (n=2/3)"]
    assert [text.get_text() for text in axes.get_legend().get_texts()] == ["a", "b"]
    assert "0.750" in [text.get_text() for text in axes.texts]


@pytest.mark.parametrize(
    ("series", "message"),
    [([], "at least one"), ([("x", {})], "x: the per-type table is empty"), ([("x", {"all": {"score": 1.5}})], "1.5")],
)
def test_bad_tables_are_refused(series: list, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        type_score_figure(series)


def test_plot_writes_a_png_of_the_figure_size(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    for name, table in (("a", A), ("b", B)):
        (tmp_path / f"{name}.json").write_text(json.dumps({"meta": {"planner": name}, "types": table}))
    output = tmp_path / "charts" / "chart.png"
    argv = ["plot", str(tmp_path / "a.json"), str(tmp_path / "b.json"), "--output", str(output), "--dpi", "50"]
    assert main(argv) == 0
    from matplotlib.image import imread

    height, width = imread(output).shape[:2]
    expected = (type_score_figure([("a", A), ("b", B)]).get_size_inches() * 50).round().astype(int)
    assert (width, height) == tuple(expected)
    assert capsys.readouterr().out == f"wrote {output} ({width} x {height} px)\n"


def test_plot_needs_results_or_losses_and_refuses_other_json(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit, match="one of the two"):
        main(["plot", "--output", str(tmp_path / "x.png")])
    (tmp_path / "x.json").write_text("[1, 2]")
    assert main(["plot", str(tmp_path / "x.json"), "--output", str(tmp_path / "x.png")]) == 1
    assert "not a results file" in capsys.readouterr().err and not (tmp_path / "x.png").exists()
