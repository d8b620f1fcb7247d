"""Fault injection: a real paced Pong round writing to the store is killed with SIGKILL."""

from __future__ import annotations

import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from study.store.round_rows import feedback_events, recover_interrupted, rounds

HERE = Path(__file__).resolve().parent  # the child scripts live here
PYTHON = sys.executable

KILLS = 8
MAX_LOST = 60  # one second of play at 60 fps


def _play_and_kill(db_path, session_id: int, round_index: int, delay: float) -> tuple[int, int, list[int]]:
    """(round id, frames handed to the recorder, feedback frames handed) of a killed child."""
    child = subprocess.Popen(
        [
            PYTHON,
            str(HERE / "match_writer.py"),
            str(db_path),
            str(session_id),
            str(round_index),
            str(round_index),
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    lines = []
    try:
        while True:  # wait for the first frame, then let it play for ``delay`` seconds
            line = child.stdout.readline()
            assert line, "the match writer ended before its first frame"
            lines.append(line)
            if line.startswith("F "):
                break
        time.sleep(delay)
    finally:
        child.send_signal(signal.SIGKILL)
        rest, _ = child.communicate(timeout=30)
    assert child.returncode == -signal.SIGKILL
    lines += rest.splitlines()
    round_id = int(next(x for x in lines if x.startswith("R ")).split()[1])
    handed = max(int(x.split()[1]) for x in lines if x.startswith("F ")) + 1
    assert not any(x.startswith("E ") for x in lines), "the round ended before the kill; lower the delay"
    return round_id, handed, [int(x.split()[1]) for x in lines if x.startswith("B ")]


@pytest.mark.slow
def test_sigkill_loses_under_a_second_and_marks_round_interrupted(conn, db_path, session_id):
    rng = random.Random()  # a fresh moment every run: the bound must hold at any moment
    lost_per_kill = []
    for k in range(KILLS):
        delay = rng.uniform(0.3, 3.0)
        round_id, handed, feedback_handed = _play_and_kill(db_path, session_id, k, delay)
        stored = [
            r[0] for r in conn.execute("SELECT idx FROM frames WHERE round_id = ? ORDER BY idx", (round_id,))
        ]
        assert stored == list(range(len(stored))), "frames must be a gap-free, duplicate-free prefix"
        lost = handed - len(stored)
        assert 0 <= lost <= MAX_LOST, f"kill {k} after {delay:.2f}s lost {lost} frames"
        lost_per_kill.append(lost)
        kept = [
            r[0]
            for r in conn.execute("SELECT frame FROM feedback WHERE round_id = ? ORDER BY id", (round_id,))
        ]
        assert kept[: len(feedback_handed)] == feedback_handed, "a feedback event handed over was lost"
        status = conn.execute("SELECT status FROM rounds WHERE id = ?", (round_id,)).fetchone()[0]
        assert status == "running"  # the dead writer could not say so itself
        assert recover_interrupted(conn) == [round_id]
        assert conn.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
        assert conn.execute("PRAGMA foreign_key_check").fetchall() == []
    print(f"frames lost per kill over {KILLS} kills: {lost_per_kill}")

    table = rounds(conn)
    assert list(table["status"]) == ["interrupted"] * KILLS
    assert list(table["round"]) == list(range(KILLS))
    assert recover_interrupted(conn) == []  # nothing marked twice
    # Nothing duplicated: every (round, frame) and every feedback event once.
    dup = conn.execute(
        "SELECT COUNT(*) FROM (SELECT round_id, frame FROM feedback GROUP BY 1, 2 HAVING COUNT(*) > 1)"
    )
    assert dup.fetchone()[0] == 0
    assert len(feedback_events(conn)) == int(table["feedback"].sum())


def test_a_finished_round_after_the_kills_is_complete(conn, db_path, session_id):
    round_id, _, _ = _play_and_kill(db_path, session_id, 0, 0.2)
    assert recover_interrupted(conn) == [round_id]
    done = subprocess.run(
        [PYTHON, str(HERE / "match_writer.py"), str(db_path), str(session_id), "1", "3", "headless"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    handed = int(done.stdout.split("E ")[-1].split()[0])
    table = rounds(conn)
    assert list(table["status"]) == ["interrupted", "complete"]
    last = table.iloc[1]
    assert last["frames"] == handed
    assert max(last["score_haru"], last["score_human"]) == 2
    assert last["winner"] == ("haru" if last["score_haru"] > last["score_human"] else "participant")
