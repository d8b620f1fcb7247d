"""A round cut with Esc in the game window is kept ``interrupted`` and played again.

``haru session run`` is driven through a real pseudo-terminal; the rounds are played in
the real pygame window (SDL's dummy video driver) and Esc is a real key event in the
window's queue during the first round.
"""

from __future__ import annotations

import io
import sys
from pathlib import Path

import pexpect
import pytest
from session_helpers import ROOT, write_protocol

from study.store import round_rows, session_rows
from study.store.db import open_db

DRIVER = Path(__file__).resolve().with_name("esc_driver.py")


@pytest.mark.slow
def test_a_round_cut_with_esc_is_stored_interrupted_and_played_again(tmp_path: Path, env: dict):
    protocol = write_protocol(tmp_path, rounds=2, points=1)
    db = tmp_path / "study.db"
    log = io.StringIO()
    args = ["session", "run", "--protocol", str(protocol), "--participant", "P09", "--db", str(db)]
    child = pexpect.spawn(
        sys.executable,
        [str(DRIVER), *args],
        env=env,
        cwd=str(ROOT),
        encoding="utf-8",
        timeout=40,
        dimensions=(40, 120),
    )
    child.logfile_read = log
    try:
        child.expect(r"given consent\? \[y/n\]")
        child.sendline("y")
        for prompt, value in (("Age in years: ", "30"), ("Gender: ", "1"), ("background: ", "2")):
            child.expect(prompt)
            child.sendline(value)
        child.expect("video games\\?: ")
        child.sendline("never")
        for _ in range(2):  # briefing, Haru A's introduction
            child.expect("Press Enter to continue")
            child.sendline("")
        child.expect("round 1 of 2: press Enter when the participant is ready")
        child.send("\r")
        child.expect("round 1 of 2 with Haru A was cut before the end")
        child.expect(r"\[p\] pause the session: ")
        child.sendline("x")
        child.expect("type r or p")
        child.sendline("r")  # play it again now
        for index in (1, 2):
            child.expect(f"round {index} of 2: press Enter when the participant is ready")
            child.send("\r")
            child.expect(f"round {index} of 2 finished: Haru", timeout=60)
        # Haru A's two rounds are done; pause at its questionnaire.
        child.expect("Question 1 of")
        child.expect("your answer: ")
        child.sendcontrol("c")
        child.expect(r"\[p\] pause")
        child.sendline("p")
        child.expect("haru session resume P09")
        child.expect(pexpect.EOF)
    finally:
        child.close(force=True)
    assert child.exitstatus == 3, log.getvalue()[-2000:]

    conn = open_db(db)
    session = session_rows.session_for(conn, "P09")
    first = session["order"][0]
    rounds = round_rows.rounds(conn)
    assert rounds["condition"].tolist() == [first] * 3
    assert rounds["round"].tolist() == [1, 1, 2]
    assert rounds["status"].tolist() == ["interrupted", "complete", "complete"]
    cut = rounds.iloc[0]
    frames = conn.execute("SELECT COUNT(*), MAX(idx) FROM frames WHERE round_id = ?", (int(cut["round_id"]),))
    count, last = frames.fetchone()
    assert count > 0 and last < 40  # cut soon after frame 20, its frames kept
    complete = rounds[(rounds["condition"] == first) & (rounds["status"] == "complete")]
    assert complete["round"].tolist() == [1, 2]
    assert "1:" + first + ":round:1" in session_rows.session_steps(conn, session["id"])
