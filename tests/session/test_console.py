"""``haru session run`` and ``resume`` driven through a real pseudo-terminal, bad input along the way.

The rounds are played in the real game window (SDL's dummy video driver, nobody at
the keys but a Space press at each start prompt); the questionnaire is answered key by
key as a participant would.
"""

from __future__ import annotations

import io
import re
import sys
from pathlib import Path

import pexpect
import pytest
from session_helpers import ROOT

from study.store import round_rows, session_rows
from study.store.db import open_db

DRIVER = Path(__file__).resolve().with_name("window_driver.py")
ITEMS_1 = ["q1_humanlike", "q2_overall", "q3_continue"]
ITEMS_2 = ["expression", "intelligence", "anthropomorphism", "amity"]
ITEMS_3 = ["wonderfulness", "pleasantness", "like", "satisfaction"]


def spawn(args: list[str], env: dict, log: io.StringIO) -> pexpect.spawn:
    """``haru`` (through ``window_driver.py``: Space at each window's start prompt) in a pseudo-terminal."""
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
    return child


def answer(child: pexpect.spawn, question: int, value: str) -> None:
    child.expect(f"Question {question} of")
    child.expect("your answer: ")
    child.send(value + "\r")
    child.expect(r"answer: \d")


def rejected(child: pexpect.spawn, keys: str, message: str) -> None:
    child.send(keys)
    child.expect(re.escape(message))


def play_round(child: pexpect.spawn) -> None:
    child.expect("press Enter when the participant is ready")
    child.send("\r")
    child.expect("finished: Haru", timeout=90)


def submit(child: pexpect.spawn) -> None:
    child.expect("Press Enter to submit them")
    child.send("\r")


@pytest.mark.slow
def test_a_session_by_keyboard_stores_exactly_what_was_answered(
    tmp_path: Path, protocol_file: Path, env: dict
):
    db = tmp_path / "study.db"
    log = io.StringIO()
    run = spawn(
        ["session", "run", "--protocol", str(protocol_file), "--participant", "P01", "--db", str(db)],
        env,
        log,
    )
    run.expect(r"given consent\? \[y/n\]")
    run.sendline("maybe")
    run.expect("type y")
    run.sendline("y")
    run.expect("Age in years: ")
    run.sendline("twenty")
    run.expect("type a whole number from 16 to 99")
    run.sendline("23")
    run.expect("Gender: ")
    run.sendline("9")
    run.expect("type the number of one of the choices")
    run.sendline("2")
    run.expect("background: ")
    run.sendline("4")
    run.expect("video games\\?: ")
    run.sendline("weekly")
    run.expect("Press Enter to continue")  # briefing
    run.sendline("")
    run.expect("Press Enter to continue")  # Haru A's introduction
    run.sendline("")
    play_round(run)
    # Part 1, question 1: every kind of wrong input first.
    run.expect("Question 1 of 3")
    run.expect("your answer: ")
    rejected(run, "\r", "nothing was typed")
    rejected(run, "0\r", "0 is outside the scale")
    rejected(run, "8\r", "8 is outside the scale")
    rejected(run, "x\r", "'x' is not a whole number")
    rejected(run, "4.5\r", "'4.5' is not a whole number")
    rejected(run, "\r", "nothing was typed")  # the 4 typed before the '.' is not taken as an answer
    rejected(run, "1234567890123456\r", "a paste")
    rejected(run, "\x04", "Ctrl-D does not skip a question")
    run.send("5\r")
    run.expect("answer: 5")
    # Question 2: go back and change question 1 to 6.
    run.expect("Question 2 of 3")
    run.expect("your answer: ")
    run.send("b\r")
    run.expect("your answer so far: 5")
    run.expect("your answer: ")
    run.send("6\r")
    run.expect("answer: 6")
    # Question 2 by the arrow keys: right from the middle twice is 5.
    run.expect("Question 2 of 3")
    run.expect("your answer: ")
    run.send("\x1b[C")
    run.send("\x1b[C")
    run.expect(r"\[5\]")
    run.send("\r")
    run.expect("answer: 5")
    answer(run, 3, "3")
    # Review: change question 1 once more (to 2), then submit.
    run.expect("Press Enter to submit them")
    run.sendline("9")
    run.expect("is not a question number")
    run.sendline("1")
    run.expect("your answer so far: 6")
    run.expect("your answer: ")
    run.send("2\r")
    submit(run)
    # Part 2: Ctrl-C, continue, then answer.
    run.expect("Question 1 of 4")
    run.expect("your answer: ")
    run.sendcontrol("c")
    run.expect(r"Interrupted\. \[c\] continue")
    run.sendline("c")
    run.expect("your answer: ")
    run.send("7\r")
    for n, value in zip((2, 3, 4), ("1", "2", "3"), strict=True):
        answer(run, n, value)
    submit(run)
    # Part 3: two answers, then pause with Ctrl-C.
    answer(run, 1, "4")
    answer(run, 2, "5")
    run.expect("Question 3 of 4")
    run.expect("your answer: ")
    run.sendcontrol("c")
    run.expect(r"\[p\] pause")
    run.sendline("p")
    run.expect("haru session resume P01")
    run.expect(pexpect.EOF)
    run.close()
    assert run.exitstatus == 3

    conn = open_db(db)
    session = session_rows.session_for(conn, "P01")
    assert session["status"] == "paused" and not session["simulated"]
    first, second = session["order"]
    expected = dict(zip(ITEMS_1, (2, 5, 3), strict=True)) | dict(zip(ITEMS_2, (7, 1, 2, 3), strict=True))
    expected |= {"wonderfulness": 4, "pleasantness": 5}
    assert session_rows.answers_for(conn, session["id"]) == {(first, k): v for k, v in expected.items()}
    demographics = session_rows.participants(conn).iloc[0]
    assert (demographics["demo_age"], demographics["demo_gender"], demographics["demo_gaming"]) == (
        23,
        "male",
        "weekly",
    )

    resume = spawn(["session", "resume", "P01", "--db", str(db)], env, log)
    resume.expect("Resuming P01 at questionnaire part 'experience' for Haru A")
    answer(resume, 3, "6")
    answer(resume, 4, "7")
    submit(resume)
    resume.expect("Press Enter to continue")  # Haru B's introduction
    resume.expect("")
    resume.sendline("")
    play_round(resume)
    values = {}
    for items in (ITEMS_1, ITEMS_2, ITEMS_3):
        for n, item in enumerate(items, 1):
            values[item] = (n % 7) + 1
            answer(resume, n, str(values[item]))
        submit(resume)
    resume.expect("Press Enter to continue")  # debriefing
    resume.sendline("")
    resume.expect("complete and saved")
    resume.expect(pexpect.EOF)
    resume.close()
    assert resume.exitstatus == 0

    conn = open_db(db)
    assert session_rows.session_for(conn, "P01")["status"] == "complete"
    expected |= {"like": 6, "satisfaction": 7}
    stored = session_rows.answers_for(conn, session["id"])
    assert stored == {(first, k): v for k, v in expected.items()} | {
        (second, k): v for k, v in values.items()
    }
    rounds = round_rows.rounds(conn)
    assert list(rounds["status"]) == ["complete", "complete"] and list(rounds["condition"]) == [first, second]
    # The participant saw only neutral labels.
    screen = log.getvalue().lower()
    for hidden in ("imitated", "self_learned", "self-learned", "gail", "ppo"):
        assert not re.search(r"\b" + hidden, screen), hidden
    assert "haru a" in screen and "haru b" in screen


@pytest.mark.slow
def test_session_run_refuses_before_anyone_sits_down(tmp_path: Path, protocol_file: Path, env: dict):
    log = io.StringIO()
    bad = protocol_file.with_name("bad.yaml")
    bad.write_text(protocol_file.read_text().replace("agent: s2", "agent: models/missing.zip"))
    cases = [
        (["--protocol", str(bad), "--participant", "P02"], "condition 'self_learned' agent: model file"),
        (["--protocol", str(protocol_file), "--participant", "SIM5"], "must not start with SIM"),
        (["--protocol", str(protocol_file), "--participant", "Jane Doe"], "not a pseudonymous code"),
    ]
    for args, message in cases:
        child = spawn(["session", "run", *args, "--db", str(tmp_path / "x.db")], env, log)
        child.expect(pexpect.EOF)
        child.close()
        assert child.exitstatus == 2
        assert "haru: error: " in log.getvalue() and message in log.getvalue()
    assert "consent" not in log.getvalue().lower()


@pytest.mark.skipif(sys.platform == "win32", reason="a pseudo-terminal is Unix's")
def test_keys_typed_at_the_terminal_during_a_round_answer_no_prompt():
    import os
    import time

    from study.session.console import Console

    master, slave = os.openpty()
    stdin, out = os.fdopen(slave, "r"), os.fdopen(os.dup(slave), "w")
    try:
        console = Console(stdin=stdin, stdout=out)
        assert console.tty
        os.write(master, b"5\n")  # typed while nothing reads: kept for the next prompt...
        time.sleep(0.1)
        assert console.line("") == "5"
        os.write(master, b"5\n")
        time.sleep(0.1)
        console.discard_typeahead()  # ...unless dropped, as after a round and before "ready"
        os.write(master, b"fresh\n")
        assert console.line("") == "fresh"
    finally:
        stdin.close()
        out.close()
        os.close(master)
