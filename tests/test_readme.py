"""README.md as a new user reads it: every ```python block runs as written, and every ``flowdrive`` command of the
```bash blocks parses with the real command line (sub-command and options)."""

from __future__ import annotations

import re
import shlex
from pathlib import Path
from typing import List, Tuple

import pytest

from flowdrive_planner.cli import SUBCOMMANDS, build_parser

README = Path(__file__).resolve().parents[1] / "README.md"


def _blocks(language: str) -> List[Tuple[int, str]]:
    """``(first line number, code)`` of every fenced block of ``language`` in the README."""
    text = README.read_text(encoding="utf-8")
    found = []
    for match in re.finditer(rf"^```{language}\n(.*?)^```$", text, flags=re.MULTILINE | re.DOTALL):
        found.append((text[: match.start()].count("\n") + 2, match.group(1)))
    return found


def _flowdrive_commands() -> List[Tuple[int, List[str]]]:
    """The ``flowdrive ...`` lines of the bash blocks as argument lists: comments and ``[optional]`` parts cut."""
    commands = []
    for first_line, code in _blocks("bash"):
        for offset, line in enumerate(re.sub(r"\\\n\s*", " ", code).splitlines()):  # continuation lines joined
            words = shlex.split(re.sub(r"\[[^\]]*\]", " ", line.split(" #")[0]), comments=True)
            if words and words[0] == "flowdrive":
                commands.append((first_line + offset, words[1:]))
    return commands


def test_the_readme_has_the_blocks_this_test_reads() -> None:
    assert len(_blocks("python")) >= 1
    commands = _flowdrive_commands()
    assert len(commands) >= 10
    assert commands[0][1] == ["simulate", "--planner", "flowdrive_star", "--quick", "--workers", "2"]  # the first


@pytest.mark.parametrize(("line", "code"), _blocks("python"), ids=lambda value: str(value)[:12])
def test_every_python_block_runs_as_written(
    line: int, code: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    exec(compile(code, f"README.md:{line}", "exec"), {"__name__": "readme"})


@pytest.mark.parametrize(("line", "argv"), _flowdrive_commands(), ids=lambda value: str(value)[:40])
def test_every_flowdrive_command_parses(line: int, argv: List[str], capsys: pytest.CaptureFixture) -> None:
    parser = build_parser()
    if argv == ["--version"]:
        with pytest.raises(SystemExit) as exit_info:
            parser.parse_args(argv)
        assert exit_info.value.code == 0
        return
    command = next(word for word in argv if not word.startswith("-"))
    assert command.replace("-", "_") in SUBCOMMANDS, f"README.md:{line}: no sub-command {command!r}"
    args = parser.parse_args(argv)  # exits (status 2) on an unknown option
    assert args.command == command and callable(args.func)
