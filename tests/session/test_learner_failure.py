"""Issue 32, item 3: a learner that keeps failing is part of the record, never a quiet stand-in.

A real simulated teaching session whose model folder is blocked (a file where the folder
should be): the learner fails, says so in one line, stores the failure; the watch and test
rounds say they play a random stand-in, and ``haru db check`` fails on them.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from session_helpers import ROOT
from test_teaching import tiny_teach

from study.store.db import open_db
from study.store.protocol_rows import study_id
from study.store.session_rows import learner_errors


@pytest.mark.slow
def test_a_blocked_model_folder_is_reported_and_every_stand_in_round_flagged(tmp_path: Path):
    db = tmp_path / "t.db"
    conn = open_db(db)
    blocked = tmp_path / "taught_models" / study_id(conn) / "SIM01"
    conn.close()
    blocked.parent.mkdir(parents=True)
    blocked.write_text("not a folder")
    protocol = tiny_teach(tmp_path, rounds=1, round_steps=512, chunk=256)
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    cmd = [sys.executable, "-m", "study.cli", "simulate", "--protocol", str(protocol), "--participants", "1",
           "--seed", "3", "--db", str(db), "--points", "2", "--no-progress"]  # fmt: skip
    run = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, env=env, timeout=240)
    assert run.returncode == 0, run.stderr
    assert "Traceback" not in run.stderr
    failed = [line for line in run.stderr.splitlines() if line.startswith("haru learner: error: ")]
    assert failed and "exists and is not a folder" in failed[0]
    assert "recorded in the study database" in failed[0]
    assert "haru session: the learner failed: NotADirectoryError" in run.stderr
    said = [line for line in run.stderr.splitlines() if "Haru plays a random stand-in" in line]
    assert len(said) == 2  # the watch round and the test round
    conn = open_db(db)
    assert learner_errors(conn) and all("NotADirectoryError" in e[2] for e in learner_errors(conn))
    conn.close()
    check = subprocess.run([sys.executable, "-m", "study.cli", "db", "check", "--strict", "--db", str(db)],
                           capture_output=True, text=True, cwd=ROOT, env=env)  # fmt: skip
    assert check.returncode == 1
    assert "rounds 2, 3 were watch or test rounds played by a random stand-in" in check.stdout
    assert "learner failed in session #1: NotADirectoryError" in check.stdout
