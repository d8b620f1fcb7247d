"""``haru demo`` end to end on a small budget: simulate, export, report."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_demo_simulates_a_study_and_writes_its_report(tmp_path):
    out = tmp_path / "demo"
    protocol = ROOT / "protocols" / "user_study.yaml"
    run = subprocess.run(
        [
            sys.executable,
            "-c",
            "from study.cli import main; main()",
            "demo",
            "--participants",
            "2",
            "--points",
            "1",
            "--protocol",
            str(protocol),
            "--out",
            "demo",  # relative: the report is still printed as an absolute file:// link
        ],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=tmp_path,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )
    assert run.returncode == 0, run.stderr
    report = out / "report" / "report.html"
    last = run.stdout.strip().splitlines()[-1]
    assert last == f"report (SIMULATED DATA): {report.resolve().as_uri()}" and last.count("file:///") == 1
    assert "SIMULATED DATA" in report.read_text()
    sessions = (out / "export" / "sessions.csv").read_text().splitlines()
    assert len(sessions) == 3 and all(",complete," in line or "status" in line for line in sessions)
    # a second run replaces its own folder, but refuses a folder that is not a demo's
    other = tmp_path / "precious"
    other.mkdir()
    (other / "notes.txt").write_text("keep me")
    run = subprocess.run(
        [sys.executable, "-m", "study.cli", "demo", "--out", str(other)],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=ROOT,
    )
    assert run.returncode == 2 and "not a haru demo folder" in run.stderr
    assert (other / "notes.txt").read_text() == "keep me"
