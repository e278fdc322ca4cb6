"""A smoke run of ``benchmarks/fuzz.py`` (30 inputs over every defect class): no escapes."""

from __future__ import annotations

import importlib
from pathlib import Path

import pytest

BENCHMARKS = Path(__file__).resolve().parents[2] / "benchmarks"


def test_fuzz_smoke_run_has_no_escapes(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.syspath_prepend(str(BENCHMARKS))
    fuzz = importlib.import_module("fuzz")
    counts = fuzz.fuzz(30, seed=0, generated=False, progress=False)
    classes = {name: row for name, row in counts.items() if not name.startswith("_")}
    assert set(classes) == set(fuzz.CLASSES)  # the round robin reaches every class
    assert sum(sum(row.values()) for row in classes.values()) == 30
    assert not counts.get("_escapes"), dict(counts["_escapes"])
    totals = {outcome: sum(row[outcome] for row in classes.values()) for outcome in fuzz.OUTCOMES}
    assert totals["refused"] and totals["ok"] and totals["fallback"], totals
    assert "| **all** |" in fuzz.format_table(counts)
