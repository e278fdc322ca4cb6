"""The loss curve of a ``losses.csv``: the loss, its running mean and the learning rate."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from flowdrive_planner.cli import main
from flowdrive_planner.training.loss_chart import loss_curve_figure
from flowdrive_planner.training.loss_log import LossLog

ROWS = [
    {
        "step": float(i),
        "epoch": 0.0,
        "loss": float(i),
        "lr": 1e-3,
        "grad_norm": 1.0,
        "samples": 8.0 * i,
        "elapsed_s": 0.1,
    }
    for i in range(1, 6)
]


def test_the_curve_has_the_loss_its_running_mean_and_the_rate() -> None:
    figure = loss_curve_figure(ROWS, window=2)
    loss_axes, rate_axes = figure.axes
    raw, mean = loss_axes.get_lines()
    np.testing.assert_array_equal(raw.get_ydata(), [1, 2, 3, 4, 5])
    np.testing.assert_array_equal(mean.get_xdata(), [2, 3, 4, 5])
    np.testing.assert_array_equal(mean.get_ydata(), [1.5, 2.5, 3.5, 4.5])
    np.testing.assert_array_equal(rate_axes.get_lines()[0].get_ydata(), [1e-3] * 5)
    assert loss_axes.get_yscale() == "log"
    assert len(loss_curve_figure(ROWS, window=50).axes[0].get_lines()[1].get_ydata()) == 1  # window cut to 5 rows


def test_no_rows_or_a_bad_window_is_refused() -> None:
    with pytest.raises(ValueError, match="at least one loss row"):
        loss_curve_figure([])
    with pytest.raises(ValueError, match="window: expected >= 1, got 0"):
        loss_curve_figure(ROWS, window=0)


def test_plot_losses_writes_the_png(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    log = LossLog(tmp_path / "losses.csv")
    for row in ROWS:
        log.append(row)
    assert main(["plot", "--losses", str(tmp_path / "losses.csv"), "--output", str(tmp_path / "l.png")]) == 0
    from matplotlib.image import imread

    assert imread(tmp_path / "l.png").shape[:2] == (400, 800)
    assert "(800 x 400 px)" in capsys.readouterr().out
    assert main(["plot", "--losses", str(tmp_path / "none.csv"), "--output", str(tmp_path / "m.png")]) == 1
    assert "no file" in capsys.readouterr().err
