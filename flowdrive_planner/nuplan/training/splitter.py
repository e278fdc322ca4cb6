""":class:`FractionSplitter`: a deterministic train / val / test split by fractions, for any scenario builder.

The devkit's only splitter (``splitter=nuplan``, a ``LogSplitter``) selects scenarios by nuPlan log names, so it
leaves nothing of the synthetic world (logs ``synthetic_<seed>``). This one splits whatever the builder returns:
the distinct keys (log names by default, so that no log is shared between splits) are ranked by a seeded SHA-256
hash; the first ``round(val_fraction * n)`` go to val, the next ``round(test_fraction * n)`` to test, the rest to
train. A fraction above 0 always gets at least one key while two or more keys remain for train. The split is a
function of the set of keys only (not of the order the builder lists them in).
"""

from __future__ import annotations

import hashlib
from typing import Dict, List, Sequence

from nuplan.planning.scenario_builder.abstract_scenario import AbstractScenario
from nuplan.planning.training.data_loader.splitter import AbstractSplitter
from nuplan.planning.utils.multithreading.worker_pool import WorkerPool

__all__ = ["FractionSplitter"]

_KEYS = ("log_name", "token")


def _count(fraction: float, total: int, available: int) -> int:
    if fraction <= 0.0 or available < 2:
        return 0
    return min(max(1, round(fraction * total)), available - 1)


class FractionSplitter(AbstractSplitter):
    """Train / val / test by fractions of the distinct ``key`` values (module docstring).

    Args:
        val_fraction: share of keys for validation, in [0, 1).
        test_fraction: share of keys for testing, in [0, 1); ``val_fraction + test_fraction < 1``.
        key: ``log_name`` (no log in two splits) or ``token`` (per scenario).
        seed: seed of the hash ranking.
    """

    def __init__(
        self, val_fraction: float = 0.2, test_fraction: float = 0.0, key: str = "log_name", seed: int = 0
    ) -> None:
        for name, value in (("val_fraction", val_fraction), ("test_fraction", test_fraction)):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0.0 <= value < 1.0:
                raise ValueError(f"FractionSplitter.{name}: expected a fraction in [0, 1), got {value!r}")
        if val_fraction + test_fraction >= 1.0:
            raise ValueError(
                f"FractionSplitter: expected val_fraction + test_fraction < 1, got {val_fraction} + {test_fraction}"
            )
        if key not in _KEYS:
            raise ValueError(f"FractionSplitter.key: expected one of {_KEYS}, got {key!r}")
        self.val_fraction = float(val_fraction)
        self.test_fraction = float(test_fraction)
        self.key = key
        self.seed = int(seed)

    def assign(self, keys: Sequence[str]) -> Dict[str, str]:
        """Split name (``train``, ``val`` or ``test``) of each distinct key."""
        distinct = sorted(set(keys))
        ranked = sorted(distinct, key=lambda k: hashlib.sha256(f"{self.seed}:{k}".encode()).hexdigest())
        total = len(ranked)
        n_val = _count(self.val_fraction, total, total)
        n_test = _count(self.test_fraction, total, total - n_val)
        names = ["val"] * n_val + ["test"] * n_test + ["train"] * (total - n_val - n_test)
        return dict(zip(ranked, names))

    def _select(self, scenarios: List[AbstractScenario], split: str) -> List[AbstractScenario]:
        keys = [str(getattr(scenario, self.key)) for scenario in scenarios]
        assignment = self.assign(keys)
        return [scenario for scenario, key in zip(scenarios, keys) if assignment[key] == split]

    def get_train_samples(self, scenarios: List[AbstractScenario], worker: WorkerPool) -> List[AbstractScenario]:
        """Inherited: the train scenarios."""
        return self._select(scenarios, "train")

    def get_val_samples(self, scenarios: List[AbstractScenario], worker: WorkerPool) -> List[AbstractScenario]:
        """Inherited: the validation scenarios."""
        return self._select(scenarios, "val")

    def get_test_samples(self, scenarios: List[AbstractScenario], worker: WorkerPool) -> List[AbstractScenario]:
        """Inherited: the test scenarios."""
        return self._select(scenarios, "test")
