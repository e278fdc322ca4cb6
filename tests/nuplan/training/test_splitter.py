"""FractionSplitter: a deterministic, disjoint, order-independent split by fractions of log names or tokens."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, List

import pytest

pytest.importorskip("nuplan")

from flowdrive_planner.nuplan.training.splitter import FractionSplitter


@dataclass(frozen=True)
class Scenario:
    log_name: str
    token: str


def _scenarios(logs: int, per_log: int = 2) -> List[Any]:
    return [Scenario(f"synthetic_{i}", f"{i:04d}{j:02d}") for i in range(logs) for j in range(per_log)]


def _splits(splitter: FractionSplitter, scenarios: List[Any]) -> List[List[Any]]:
    return [
        splitter.get_train_samples(scenarios, None),
        splitter.get_val_samples(scenarios, None),  # type: ignore[arg-type]
        splitter.get_test_samples(scenarios, None),
    ]  # type: ignore[arg-type]


def test_the_split_is_disjoint_complete_and_keeps_logs_together() -> None:
    scenarios = _scenarios(20)
    train, val, test = _splits(FractionSplitter(val_fraction=0.2, test_fraction=0.1), scenarios)
    assert len(train) + len(val) + len(test) == len(scenarios)
    assert sorted(map(id, train + val + test)) == sorted(map(id, scenarios))
    logs = [{s.log_name for s in part} for part in (train, val, test)]
    assert [len(part) for part in logs] == [14, 4, 2]  # round(0.2 * 20) and round(0.1 * 20) logs
    assert not (logs[0] & logs[1] or logs[0] & logs[2] or logs[1] & logs[2])


def test_the_split_does_not_depend_on_the_order_and_changes_with_the_seed() -> None:
    scenarios = _scenarios(30, per_log=1)
    splitter = FractionSplitter(val_fraction=0.3)
    val = {s.token for s in splitter.get_val_samples(scenarios, None)}  # type: ignore[arg-type]
    assert val == {s.token for s in splitter.get_val_samples(scenarios[::-1], None)}  # type: ignore[arg-type]
    other = {s.token for s in FractionSplitter(val_fraction=0.3, seed=1).get_val_samples(scenarios, None)}  # type: ignore[arg-type]
    assert len(val) == len(other) == 9 and val != other


def test_a_positive_fraction_gets_at_least_one_key_while_train_keeps_one() -> None:
    train, val, _ = _splits(FractionSplitter(val_fraction=0.01), _scenarios(3, per_log=1))
    assert (len(train), len(val)) == (2, 1)
    train, val, _ = _splits(FractionSplitter(val_fraction=0.5), _scenarios(1))
    assert (len(train), len(val)) == (2, 0)  # one log: everything trains
    by_token = FractionSplitter(val_fraction=0.5, key="token")
    assert len(by_token.get_val_samples(_scenarios(1), None)) == 1  # type: ignore[arg-type]


BAD_SETTINGS = [
    ({"val_fraction": 1.0}, "val_fraction"),
    ({"test_fraction": -0.1}, "test_fraction"),
    ({"val_fraction": 0.6, "test_fraction": 0.5}, r"val_fraction \+ test_fraction"),
    ({"key": "map_name"}, "key"),
]


@pytest.mark.parametrize(("kwargs", "field"), BAD_SETTINGS)
def test_bad_settings_name_the_field(kwargs: Any, field: str) -> None:
    with pytest.raises(ValueError, match=field):
        FractionSplitter(**kwargs)
