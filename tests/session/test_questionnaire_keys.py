"""The questionnaire typed key by key in a real pseudo-terminal: digits, mistakes, Ctrl-C, arrows.

``questionnaire_driver.py`` asks part 1 (three items) through the real ``Console`` at
its terminal and prints what was stored, so each case takes a second, not a session.
"""

from __future__ import annotations

import io
import re
import sys
from pathlib import Path

import pexpect
import pytest
from session_helpers import INSTRUMENT, ROOT

from study.definition.instrument import load_instrument, parse_answer
from study.session.console import Console
from study.session.contract import SectionRequest

DRIVER = Path(__file__).resolve().with_name("questionnaire_driver.py")
QUESTION_1 = "Question 1 of 3"


def ask(env: dict) -> tuple[pexpect.spawn, io.StringIO]:
    log = io.StringIO()
    child = pexpect.spawn(
        sys.executable,
        [str(DRIVER)],
        env=env,
        cwd=str(ROOT),
        encoding="utf-8",
        timeout=10,
        dimensions=(40, 80),
    )
    child.logfile_read = log
    child.expect("your answer: ")
    return child, log


def finish(child: pexpect.spawn, log: io.StringIO) -> str:
    """The stored answers, once the driver has ended; no traceback on the screen."""
    child.expect("submitted")
    child.expect(pexpect.EOF)
    child.close()
    assert child.exitstatus == 0, log.getvalue()[-2000:]
    assert "Traceback" not in log.getvalue()
    return re.search(r"stored: (.*)", log.getvalue()).group(1).strip()


@pytest.mark.parametrize("text", ["²", "①", "-1", "٣٣"])
def test_digits_that_are_not_a_scale_answer_are_refused_with_a_line_not_a_crash(env: dict, text: str):
    child, log = ask(env)
    child.send(text + "\r")
    child.expect(re.escape(f"'{text}' is not a whole number") + "|" + re.escape("is outside the scale"))
    child.expect(QUESTION_1)  # the question is shown again under the message
    child.expect("your answer: ")
    child.send("3\r")
    child.expect("answer: 3")
    for value in ("4", "5"):
        child.expect("your answer: ")
        child.send(value + "\r")
    child.expect("to change it")
    child.send("①\r")  # at the review too
    child.expect("'①' is not a question number")
    child.send("\r")
    assert finish(child, log) == "q1_humanlike=3 q2_overall=4 q3_continue=5"


def test_decimal_digits_of_any_script_are_one_rule_for_items_and_review(env: dict):
    child, log = ask(env)
    child.send("３\r")  # full-width 3, as a Japanese input method types it
    child.expect("answer: 3")
    child.expect("your answer: ")
    child.send("٥\r")  # Arabic-Indic 5
    child.expect("answer: 5")
    child.expect("your answer: ")
    child.send("7\r")
    child.expect("to change it")
    child.send("２\r")  # change question 2
    child.expect("your answer so far: 5")
    child.expect("your answer: ")
    child.send("2\r")
    child.expect("to change it")
    child.send("\r")
    assert finish(child, log) == "q1_humanlike=3 q2_overall=5 q3_continue=7 q2_overall=2"


def test_the_question_is_shown_again_after_mistakes_and_after_ctrl_c(env: dict):
    child, log = ask(env)
    for keys, message in (("0\r", "0 is outside the scale"), ("x\r", "'x' is not a whole number")):
        child.send(keys)
        child.expect(re.escape(message))
        child.expect(QUESTION_1)
        child.expect("like a person")  # the labelled ends too
        child.expect("your answer: ")
    child.sendcontrol("c")
    child.expect(r"\[c\] continue")
    child.sendline("c")
    child.expect(QUESTION_1)
    child.expect("your answer: ")
    child.send("6\r")
    child.expect("answer: 6")
    for value in ("1", "2"):
        child.expect("your answer: ")
        child.send(value + "\r")
    child.expect("to change it")
    child.send("\r")
    assert finish(child, log) == "q1_humanlike=6 q2_overall=1 q3_continue=2"
    assert log.getvalue().count(QUESTION_1) == 4


def test_a_long_wrong_answer_is_never_echoed_in_full(env: dict):
    child, log = ask(env)
    child.send("x" * 300 + "\r")
    child.expect("looked like a paste")
    child.expect(QUESTION_1)
    child.expect("your answer: ")
    for value in ("1", "2", "3"):
        child.send(value + "\r")
        child.expect("answer: " + value)
    child.expect("to change it")
    child.send("y" * 300 + "\r")  # at the review as well
    child.expect("looked like a paste")
    child.expect("to change it")  # the answers are listed again
    for chunk in ("12345", "67890", "123"):  # typed, not pasted: the 13th key is too many
        child.send(chunk)
        child.expect(chunk[-1])
    child.expect("that is too long")
    child.send("\r")
    assert finish(child, log) == "q1_humanlike=1 q2_overall=2 q3_continue=3"
    screen = log.getvalue()
    assert "x" * 21 not in screen and "y" * 21 not in screen


def test_arrow_keys_move_from_the_number_shown(env: dict):
    child, log = ask(env)
    assert "arrows start at 4, the middle" in log.getvalue()  # the help line says where they start
    child.send("\x1b[D")  # nothing shown yet: the first press picks the middle
    child.expect(r"\[4\]")
    child.send("\x1b[D")
    child.expect(r"\[3\]")
    child.send("\r")
    child.expect("answer: 3")
    child.expect("your answer: ")
    child.send("6")
    child.expect(r"\[6\]")
    child.send("\x1b[A")  # from the 6 typed, not from the middle
    child.expect(r"\[7\]")
    child.send("\r")
    child.expect("answer: 7")
    child.expect("your answer: ")
    child.send("b\r")  # back to question 2: from the answer so far
    child.expect("your answer so far: 7")
    child.expect("your answer: ")
    child.send("\x1b[B")
    child.expect(r"\[6\]")
    child.send("\r")
    child.expect("answer: 6")
    child.expect("your answer: ")
    child.send("\r")  # Enter alone, nothing shown: not an answer
    child.expect("nothing was typed")
    child.send("1\r")
    child.expect("to change it")
    child.send("\r")
    assert finish(child, log) == "q1_humanlike=3 q2_overall=7 q2_overall=6 q3_continue=1"


def test_without_a_terminal_the_review_cuts_a_long_answer_and_reads_any_digits():
    instrument = load_instrument(INSTRUMENT)
    out = io.StringIO()
    console = Console(io.StringIO("3\n٤\n²\n5\n" + "z" * 300 + "\n①\n\n"), out)
    stored: dict[str, int] = {}
    console.answer_section(
        SectionRequest(
            instrument,
            instrument.sections[0],
            label="Haru A",
            condition="imitated",
            answers={},
            commit=stored.__setitem__,
        )
    )
    screen = out.getvalue()
    assert stored == {"q1_humanlike": 3, "q2_overall": 4, "q3_continue": 5}
    assert "'²' is not a whole number" in screen and "'①' is not a question number" in screen
    assert "'" + "z" * 17 + "...' is not a question number" in screen and "z" * 21 not in screen
    assert screen.count("Question 3 of 3") == 2  # asked again after the '²'


def test_one_digit_rule():
    from study.definition.instrument import whole_number

    assert [whole_number(t) for t in ("7", " 12 ", "３", "٣", "०")] == [7, 12, 3, 3, 0]
    assert [whole_number(t) for t in ("²", "①", "Ⅳ", "-1", "+1", "1_0", "4.5", "", "1 2")] == [None] * 9
    assert parse_answer("３") == 3
    with pytest.raises(ValueError, match="'²' is not a whole number"):
        parse_answer("²")
