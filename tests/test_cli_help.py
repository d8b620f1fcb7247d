"""Every ``haru`` command's ``--help``, walked from the top: no ``<bool>``, every option explained."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest
from typer.core import TyperArgument, TyperOption
from typer.main import get_command
from typer.testing import CliRunner

from study.cli import app


def _commands(command, path: tuple[str, ...] = ()):
    yield path, command
    for name, sub in sorted(getattr(command, "commands", {}).items()):
        yield from _commands(sub, (*path, name))


COMMANDS = list(_commands(get_command(app)))


def test_the_walk_reaches_every_command():
    names = {" ".join(path) for path, _ in COMMANDS}
    assert {"", "session run", "session resume", "db check", "experiment preliminary", "analyze"} <= names
    assert len(names) >= 18


@pytest.mark.parametrize("path", [p for p, _ in COMMANDS], ids=lambda p: " ".join(p) or "haru")
def test_help_shows_no_bool_and_explains_every_option(path):
    result = CliRunner().invoke(app, [*path, "--help"], env={"COLUMNS": "250"})
    assert result.exit_code == 0, result.output
    assert "<bool>" not in result.output  # a flag takes no value; Typer printed its type
    command = dict(COMMANDS)[path]
    for param in command.params:
        if isinstance(param, TyperOption | TyperArgument):
            assert (param.help or "").strip(), f"haru {' '.join(path)} {param.opts[0]} has no help text"
    text = " ".join(result.output.split())
    for param in command.params:
        if isinstance(param, TyperOption):  # each option's first words are shown beside it
            first = " ".join(param.help.split()[:2])
            assert re.search(re.escape(first), text), (param.opts, first)
    assert "Show this message and exit." in text


BENCH_DIR = Path(__file__).resolve().parents[1] / "bench"
HELPERS = {"machine.py", "run_files.py", "speed_parts.py"}  # imported by the benchmarks, not run
BENCH = sorted(p for p in BENCH_DIR.glob("*.py") if p.name not in HELPERS)


@pytest.mark.slow
@pytest.mark.parametrize("script", BENCH, ids=lambda p: p.name)
def test_every_benchmark_answers_help_without_running(script):
    argv = [sys.executable, str(script), "--help"]
    done = subprocess.run(argv, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0 and "usage" in done.stdout.lower(), (done.stdout[-500:], done.stderr[-500:])
