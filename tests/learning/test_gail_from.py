"""``haru experiment preliminary --gail-from``: a study takes the GAIL runs of another teacher's study.

GAIL learns no feedback, so the premise is checked first: two studies that differ only in the
teacher train the same GAIL tables on this machine. Then a study that reuses the first one's
GAIL runs gives the tables the second one trained, and a study of another budget is refused.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from study.cli import app

TINY = ["--quick", "--players", "S1", "--seeds", "1", "--steps", "1280", "--rounds", "1", "--no-progress"]


def _study(out: Path, *extra: str) -> tuple[list[list[str]], list[list[str]], dict]:
    """The study's scores and curves rows by method (GAIL's, GAILHF's) and its summary."""
    run = CliRunner().invoke(app, ["experiment", "preliminary", *TINY, "--out", str(out), *extra])
    assert run.exit_code == 0, (run.output, run.exception)
    rows = list(csv.reader((out / "scores.csv").open())) + list(csv.reader((out / "curves.csv").open()))
    by = {m: [r for r in rows if m in r] for m in ("gail", "gailhf")}
    return by["gail"], by["gailhf"], json.loads((out / "summary.json").read_text())


@pytest.mark.slow
def test_the_gail_runs_of_another_teachers_study_are_reused_and_give_the_same_tables(tmp_path):
    gail_style, _, _ = _study(tmp_path / "style", "--teacher", "style")
    gail_skill, gailhf_skill, _ = _study(tmp_path / "skill", "--teacher", "skill")
    assert gail_style and gail_style == gail_skill  # the teacher changes nothing GAIL learns

    gail, gailhf, summary = _study(
        tmp_path / "reused", "--teacher", "skill", "--gail-from", str(tmp_path / "style")
    )
    assert (gail, gailhf) == (gail_skill, gailhf_skill)
    assert summary["runs"]["S1_gail_seed0"]["status"] == "reused"
    assert summary["runs"]["S1_gailhf_seed0"]["status"] == "done"
    record = json.loads((tmp_path / "reused" / "runs" / "S1_gail_seed0.json").read_text())
    assert record["reused_from"] == str(tmp_path / "style") and record["config"]["teacher"] == "skill"
    assert (tmp_path / "reused" / "models" / "S1_gail_seed0.zip").exists()

    run = CliRunner().invoke(
        app,
        ["experiment", "preliminary", *TINY, "--steps", "1536", "--out", str(tmp_path / "other"),
         "--gail-from", str(tmp_path / "style")],
    )  # fmt: skip
    assert run.exit_code != 0 and "--gail-from" in str(run.exception)
    assert "another budget" in str(run.exception) and "\n" not in str(run.exception)
