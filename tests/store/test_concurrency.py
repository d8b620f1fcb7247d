"""Two processes writing one database at the same moment lose no writes."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from concurrent_writer import ANSWERS, FRAMES

from study.store import model_rows, round_rows, session_rows
from study.store.db import open_db

HERE = Path(__file__).resolve().parent  # the child scripts live here
PYTHON = sys.executable


@pytest.mark.slow
@pytest.mark.parametrize("journal", ["wal", "delete"])  # one machine; stations on a network folder
def test_two_writers_at_once_lose_nothing(db_path, tmp_path, journal):
    conn = open_db(db_path, journal=journal)
    go = tmp_path / "go"
    ids = ["SIMA", "SIMB"]
    children = [
        subprocess.Popen(
            [PYTHON, str(HERE / "concurrent_writer.py"), str(db_path), pid, str(go)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for pid in ids
    ]
    for child in children:
        assert child.stdout.readline().strip() == "ready"
    go.touch()  # both start writing together
    spans = []
    for child in children:
        out, err = child.communicate(timeout=120)
        assert child.returncode == 0, err
        word, start, end = out.split()
        assert word == "done"
        spans.append((float(start), float(end)))
    (a0, a1), (b0, b1) = spans
    assert max(a0, b0) < min(a1, b1), f"the writers did not overlap: {spans}"
    assert conn.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    assert conn.execute("PRAGMA journal_mode").fetchone()[0] == journal  # the writers kept the file's mode
    answers = session_rows.responses(conn)
    assert answers.groupby("participant").size().to_dict() == {p: ANSWERS for p in ids}
    rounds = round_rows.rounds(conn)
    assert rounds["frames"].tolist() == [FRAMES, FRAMES] and set(rounds["participant"]) == set(ids)
    assert set(rounds["status"]) == {"complete"}
    for p in ids:
        states, actions = round_rows.demonstrations(conn, participant=p)
        np.testing.assert_array_equal(states[:, 0], np.arange(FRAMES, dtype=np.float32) * -1)
        np.testing.assert_array_equal(actions, (np.arange(FRAMES) + 1) % 4)
    curves = model_rows.curves(conn)
    assert curves.groupby("strategy").size().to_dict() == {p: ANSWERS for p in ids}
