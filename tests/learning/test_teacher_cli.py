"""The CLI of teachers and plug-ins: a demonstration file from a plug-in strategy, bad names in one line."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from study.learning.data import load_npz

PLUGINS = Path(__file__).resolve().parents[1] / "plugins"


def _cli(*args: str):
    """The ``haru`` app run in this process."""
    from typer.testing import CliRunner

    from study.cli import app

    return CliRunner().invoke(app, list(args))


def test_demonstrations_record_writes_a_multi_round_file_from_a_plugin(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(PLUGINS))
    out = tmp_path / "stay.npz"
    run = _cli(
        "demonstrations", "record", "--strategy", "haru_lab:StayHome", "--rounds", "2", "--points", "1"
    )
    assert run.exit_code != 0  # --out is required
    args = ["--strategy", "haru_lab:StayHome", "--rounds", "2", "--points", "1", "--out", str(out)]
    run = _cli("demonstrations", "record", *args)
    assert run.exit_code == 0, (run.output, run.exception)
    assert "2 simulated rounds of haru_lab:StayHome" in run.output
    demos, feedback = load_npz(out)
    assert demos.simulated and len(demos.round_starts) == 2 and len(feedback.values) == 0
    assert np.isin(demos.actions, [0, 1, 2, 3]).all()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["demonstrations", "record", "--strategy", "s3", "--out", "x.npz"], "unknown strategy 's3'"),
        (["demonstrations", "record", "--out", "x.csv"], "ending in .npz"),
        (
            ["train", "gailhf", "--simulate", "s1", "--teacher", "skilled", "--out", "m.zip"],
            "unknown teacher",
        ),
        (["train", "gail", "--simulate", "s1", "--teacher", "skill", "--out", "m.zip"], "only gailhf"),
        (["train", "gailhf", "--simulate", "no_lab:X", "--out", "m.zip"], "--simulate: strategy 'no_lab:X'"),
        (["experiment", "preliminary", "--quick", "--teacher", "nobody", "--out", "o"], "unknown teacher"),
        (
            ["experiment", "preliminary", "--quick", "--players", "S9", "--out", "o"],
            "unknown simulated player",
        ),
        (
            ["train", "gailhf", "--simulate", "s1", "--teacher", "haru_lab:NotAPlayer", "--out", "m.zip"],
            "not a TeacherRule subclass",
        ),
        (["experiment", "preliminary", "--quick", "--teacher", "no_lab:X", "--out", "o"], "cannot import"),
        (
            ["experiment", "preliminary", "--quick", "--teacher", "haru_lab:NotAPlayer", "--out", "o"],
            "teacher 'haru_lab:NotAPlayer' is not a TeacherRule subclass",
        ),
        (
            ["experiment", "preliminary", "--quick", "--measure", "waits_high", "--out", "o"],
            "measure 'waits_high' must look like 'package.module:function_name'",
        ),
        (
            ["experiment", "preliminary", "--quick", "--measure", "no_lab:f", "--out", "o"],
            "measure 'no_lab:f': cannot import module 'no_lab'",
        ),
        (
            ["experiment", "preliminary", "--quick", "--measure", "haru_lab:nope", "--out", "o"],
            "module 'haru_lab' has no function 'nope'",
        ),
        (
            ["experiment", "preliminary", "--quick", "--measure", "haru_lab:StayHome", "--out", "o"],
            "'StayHome' in module 'haru_lab' is not a function",
        ),
        (
            [
                "experiment",
                "preliminary",
                "--quick",
                "--measure",
                "haru_lab:margin",
                "--measure",
                "haru_lab:margin",
                "--out",
                "o",
            ],
            "two measures are named 'margin'",
        ),
    ],
)
def test_bad_names_are_refused_in_one_line(tmp_path, monkeypatch, args, message):
    monkeypatch.chdir(tmp_path)
    monkeypatch.syspath_prepend(str(PLUGINS))
    run = _cli(*args)
    assert isinstance(run.exception, ValueError), (run.output, run.exception)
    text = str(run.exception)
    assert message in text and "\n" not in text
    assert not (tmp_path / "o").exists() and not (tmp_path / "m.zip").exists()  # refused before any run
