"""Protocols and instruments load from YAML, and every mistake is one line naming file and field."""

from __future__ import annotations

from pathlib import Path

import pytest
from session_helpers import INSTRUMENT, ROOT, write_protocol

from study.definition.instrument import load_instrument, parse_answer
from study.definition.protocol import load_protocol
from study.definition.schema import SpecError

ITEMS = [
    "q1_humanlike", "q2_overall", "q3_continue",
    "expression", "intelligence", "anthropomorphism", "amity",
    "wonderfulness", "pleasantness", "like", "satisfaction",
]  # fmt: skip


def test_instrument_has_the_papers_three_sections_and_eleven_items():
    instrument = load_instrument(INSTRUMENT)
    assert [len(s.items) for s in instrument.sections] == [3, 4, 4]
    assert list(instrument.item_ids) == ITEMS
    assert instrument.points == 7
    assert all(i.low and i.high for i in instrument.items)
    answers = dict.fromkeys(ITEMS, 3) | {"amity": 7}
    assert instrument.score(answers)["game_performance"] == pytest.approx((3 + 3 + 3 + 7) / 4)


def test_reverse_scored_items_turn_round(tmp_path: Path):
    text = INSTRUMENT.read_text().replace(
        "        low: not at all friendly", "        reverse: true\n        low: not at all friendly"
    )
    path = tmp_path / "rev.yaml"
    path.write_text(text)
    instrument = load_instrument(path)
    assert instrument.item("amity").reverse
    assert instrument.scored("amity", 2) == 6
    assert instrument.score(dict.fromkeys(ITEMS, 2))["game_performance"] == pytest.approx((2 + 2 + 2 + 6) / 4)


def test_shipped_protocols_load():
    user = load_protocol(ROOT / "protocols" / "user_study.yaml", agents=False)
    assert user.condition_ids == ("imitated", "self_learned")
    assert (user.rounds_per_condition, user.points, user.counterbalance.scheme) == (2, 21, "permuted_blocks")
    assert user.instrument is not None and len(user.instrument.items) == 11
    prelim = load_protocol(ROOT / "protocols" / "preliminary_study.yaml")
    assert prelim.rounds_per_condition == 4 and prelim.feedback and prelim.instrument is None
    assert all(c.instruction for c in prelim.conditions)


@pytest.mark.parametrize(
    ("old", "new", "expected"),
    [
        ("rounds_per_condition: 1", "rounds_per_condition: two", "field 'rounds_per_condition'"),
        ("rounds_per_condition: 1", "rounds_per_condition: 1\nroundz: 3", "field 'roundz': unknown field"),
        ("  scheme: permuted_blocks", "  scheme: latin", "field 'counterbalance.scheme'"),
        ("    kind: int\n", "    kind: number\n", "field 'demographics[0].kind'"),
        ("points: 1", "points: 40", "field 'points'"),
        ("labels: [Haru A, Haru B]", "labels: [Haru A, PPO Haru]", "mentions 'ppo'"),
        ("    intelligence: 0.35", "    intelect: 0.35", "unknown item(s) ['intelect']"),
        ("  - id: imitated", "  - id: Imitated!", "field 'conditions[0].id'"),
    ],
)
def test_a_wrong_field_is_one_line_naming_file_and_field(tmp_path: Path, old: str, new: str, expected: str):
    path = write_protocol(tmp_path)
    text = path.read_text()
    assert old in text
    path.write_text(text.replace(old, new, 1))
    with pytest.raises(SpecError) as info:
        load_protocol(path)
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith(str(path))
    assert expected in message


def test_broken_yaml_names_the_line(tmp_path: Path):
    path = write_protocol(tmp_path)
    path.write_text(path.read_text().replace("points: 1", "points: [1"))
    with pytest.raises(SpecError, match=r"broken YAML at line \d+"):
        load_protocol(path)


def test_a_missing_model_stops_loading_with_the_condition_named(tmp_path: Path):
    path = write_protocol(tmp_path)
    path.write_text(path.read_text().replace("agent: s2", "agent: models/no_such_model.zip"))
    with pytest.raises(
        SpecError, match=r"condition 'self_learned' agent: model file models/no_such_model.zip not found"
    ):
        load_protocol(path)
    assert load_protocol(path, agents=False).condition("self_learned").agent == "models/no_such_model.zip"


def test_missing_protocol_file_says_so(tmp_path: Path):
    with pytest.raises(SpecError, match="protocol file .*nope.yaml not found"):
        load_protocol(tmp_path / "nope.yaml")


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("", "nothing was typed"),
        ("0", "0 is outside the scale"),
        ("8", "8 is outside the scale"),
        ("x", "'x' is not a whole number"),
        ("4.5", "'4.5' is not a whole number"),
        ("4" * 40, "a paste"),
    ],
)
def test_bad_answers_say_what_to_type(text: str, message: str):
    with pytest.raises(ValueError, match=message):
        parse_answer(text, 7)


def test_good_answers_parse():
    assert [parse_answer(t) for t in ("1", " 7 ", "4\n")] == [1, 7, 4]
