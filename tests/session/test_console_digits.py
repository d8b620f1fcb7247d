"""The console's demographics take whole numbers by the one digit rule; wrong answers are echoed cut."""

from __future__ import annotations

import io

import pytest

from study.definition.protocol import Demographic
from study.session.console import Console, _parse_field

AGE = Demographic(id="age", prompt="Age in years", kind="int", min=16, max=99)
GAMING = Demographic(id="gaming", prompt="Games", kind="choice", choices=("never", "daily"))


@pytest.mark.parametrize("text", ["²3", "²", "①", "2²", "+23", "23.0", "2_3"])
def test_a_number_that_is_no_whole_number_says_what_to_type(text):
    with pytest.raises(ValueError) as caught:
        _parse_field(AGE, text)
    assert str(caught.value) == f"{text!r}: type a whole number from 16 to 99"
    with pytest.raises(ValueError, match="type the number of one of the choices"):
        _parse_field(GAMING, text)


def test_decimal_digits_of_any_script_are_numbers():
    assert _parse_field(AGE, "٣٤") == 34 and _parse_field(AGE, "２５") == 25
    assert _parse_field(GAMING, "２") == "daily"


def test_the_demographics_ask_again_after_a_superscript_digit():
    out = io.StringIO()
    console = Console(io.StringIO("²\n" + "7" * 300 + "\n23\n"), out)
    assert console.demographics((AGE,)) == {"age": 23}
    text = out.getvalue()
    assert "invalid literal" not in text
    assert "'²': type a whole number from 16 to 99" in text
    assert f"'{'7' * 17}...': type a whole number" in text and "7" * 21 not in text


def test_consent_and_replay_warnings_echo_at_most_20_characters():
    out = io.StringIO()
    console = Console(io.StringIO("x" * 300 + "\ny\n"), out)
    assert console.consent("Consent text.") is True
    assert f"'{'x' * 17}...': type y" in out.getvalue() and "x" * 21 not in out.getvalue()
    out = io.StringIO()
    console = Console(io.StringIO("z" * 300 + "\nr\n"), out)
    assert console.replay_interrupted("round 1 of 2 with Haru A") is True
    assert f"'{'z' * 17}...': type r or p" in out.getvalue() and "z" * 21 not in out.getvalue()
