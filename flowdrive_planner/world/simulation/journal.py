"""The journal of a suite run: every finished scenario on disk at once, so an interrupted run can be resumed.

``flowdrive simulate --output OUT`` appends each scenario's score to ``OUT.partial.jsonl`` as it arrives and removes
the file once ``OUT`` is written. The first line holds the run's identity (planner, suite, settings: the meta keys
that decide the scores); every further line holds one finished case and its :class:`ScenarioScore`, with the
invocation it came from and the seconds since that invocation started. ``--resume`` reads the file back, checks that
the identity is the same and runs only the cases not in it. A last line cut short by a kill is dropped with a
warning (and cut from the file before new lines are appended); that scenario runs again.
"""

from __future__ import annotations

import json
import logging
import os
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import IO, Any, Dict, Mapping, Optional, Tuple

from flowdrive_planner.atomic_files import atomic_write_bytes
from flowdrive_planner.world.simulation.score import ScenarioScore, scenario_score_from_dict
from flowdrive_planner.world.simulation.suite import SuiteCase

__all__ = ["JOURNAL_SUFFIX", "JournalState", "RunJournal", "journal_path", "read_journal"]

LOGGER = logging.getLogger(__name__)
JOURNAL_SUFFIX = ".partial.jsonl"


def journal_path(output: Path) -> Path:
    """The journal beside the results file ``output`` (``OUT`` -> ``OUT.partial.jsonl``)."""
    return output.with_name(output.name + JOURNAL_SUFFIX)


@dataclass(frozen=True)
class JournalState:
    """What a journal holds: the run's identity, the finished cases (in the order they finished), how many
    invocations wrote it and the wall seconds they took together."""

    identity: Dict[str, Any]
    done: Dict[SuiteCase, ScenarioScore]
    invocations: int
    seconds: float
    kept_lines: int = 0  # the lines read (identity included); fewer than the file's when a torn line was dropped


def _case_from_dict(values: Mapping[str, Any]) -> SuiteCase:
    return SuiteCase(int(values["seed"]), str(values["scenario_type"]), str(values["map_style"]))


def read_journal(path: Path) -> JournalState:
    """Read the journal at ``path``; a torn last line is dropped (with a warning).

    Raises:
        ValueError: the file does not start with an identity line, or a line before the last is not a finished case.
    """
    lines = path.read_text(encoding="utf-8").splitlines()
    try:
        header = json.loads(lines[0]) if lines else None
    except json.JSONDecodeError:
        header = None
    if not isinstance(header, dict) or not isinstance(header.get("identity"), dict):
        raise ValueError(f"{path}: not a run journal (its first line is not an identity record); delete it")
    done: Dict[SuiteCase, ScenarioScore] = {}
    elapsed: Dict[int, float] = {}
    for number, line in enumerate(lines[1:], start=2):
        try:
            entry = json.loads(line)
            case = _case_from_dict(entry["case"])
            score = scenario_score_from_dict(entry["score"])
            invocation, seconds = int(entry["invocation"]), float(entry["elapsed_s"])
        except (json.JSONDecodeError, KeyError, TypeError, ValueError) as error:
            if number == len(lines):
                LOGGER.warning("%s: dropped a torn last line (%s); that scenario runs again", path, error)
                break
            raise ValueError(f"{path}:{number}: not a finished case ({error}); delete the journal") from None
        done[case] = score
        elapsed[invocation] = max(elapsed.get(invocation, 0.0), seconds)
    kept = 1 + len(done)
    return JournalState(dict(header["identity"]), done, len(elapsed), sum(elapsed.values()), kept)


def _difference(key: str, before: Any, now: Any) -> str:
    if key == "cases" and isinstance(before, list) and isinstance(now, list):
        return f"cases: {len(before)} scenarios there, {len(now)} now, {len(set(before) ^ set(now))} not in both"
    return f"{key}: {before!r} there, {now!r} now"


class RunJournal:
    """An open journal: :meth:`append` writes one finished case, flushed to disk before it returns."""

    def __init__(self, path: Path, stream: IO[str], invocation: int, started_s: float) -> None:
        self.path = path
        self._stream = stream
        self._invocation = invocation
        self._started_s = started_s

    @classmethod
    def open(
        cls, path: Path, identity: Mapping[str, Any], resume: bool, started_s: float
    ) -> Tuple[RunJournal, Optional[JournalState]]:
        """Open the journal at ``path`` for a run with ``identity`` that started at ``started_s``
        (``time.perf_counter()``); with ``resume`` also return what an earlier run of the same identity left
        there (None when there is no journal).

        Raises:
            FileExistsError: a journal is there and ``resume`` is off (nothing is overwritten).
            ValueError: ``resume`` and the journal's identity differs from ``identity`` (the keys are named).
        """
        identity = json.loads(json.dumps(dict(identity)))  # the form it takes on disk (tuples become lists)
        state = None
        if path.exists():
            if not resume:
                raise FileExistsError(
                    f"{path} holds the finished scenarios of an interrupted run: add --resume to go on with it, "
                    "or delete the file to start again"
                )
            state = read_journal(path)
            differ = sorted(
                key for key in set(identity) | set(state.identity) if identity.get(key) != state.identity.get(key)
            )
            if differ:
                detail = ", ".join(_difference(key, state.identity.get(key), identity.get(key)) for key in differ)
                raise ValueError(f"{path}: the interrupted run had other settings ({detail}); delete it to start again")
            text = path.read_text(encoding="utf-8")
            lines = text.splitlines()
            if state.kept_lines < len(lines) or not text.endswith("\n"):  # cut the torn tail before appending
                atomic_write_bytes(path, ("\n".join(lines[: state.kept_lines]) + "\n").encode("utf-8"))
            stream = path.open("a", encoding="utf-8")
        else:
            stream = path.open("w", encoding="utf-8")
            stream.write(json.dumps({"identity": identity}, sort_keys=True) + "\n")
            stream.flush()
        invocation = 0 if state is None else state.invocations
        return cls(path, stream, invocation, started_s), state

    def append(self, case: SuiteCase, score: ScenarioScore, now_s: float) -> None:
        """Write ``case`` and its ``score`` (``now_s``: ``time.perf_counter()`` when it finished)."""
        entry = {
            "case": asdict(case),
            "score": asdict(score),
            "invocation": self._invocation,
            "elapsed_s": round(now_s - self._started_s, 3),
        }
        self._stream.write(json.dumps(entry, sort_keys=True) + "\n")
        self._stream.flush()
        os.fsync(self._stream.fileno())

    def close(self) -> None:
        """Close the file (it stays on disk)."""
        self._stream.close()

    def remove(self) -> None:
        """Close and delete the journal (the results file holds everything now)."""
        self.close()
        self.path.unlink()
