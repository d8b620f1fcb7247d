"""The study as the analysis reads it: from the protocol, with reverse scoring, never from constants."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest

from analysis.design import design_from_file, design_from_stored, reverse_scored
from analysis.stats import scale_scores, within_subjects
from study.definition.protocol import load_protocol

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = ROOT / "protocols" / "user_study.yaml"


def test_the_shipped_study_is_read_from_its_protocol(design):
    assert design.conditions == ("imitated", "self_learned")
    assert design.single_items == ("q1_humanlike", "q2_overall", "q3_continue")  # Fig 7's panels
    assert design.scales == {
        "game_performance": ("expression", "intelligence", "anthropomorphism", "amity"),
        "game_experience": ("wonderfulness", "pleasantness", "like", "satisfaction"),
    }
    assert design.label("q1_humanlike") == "Q1 Human-like" and design.short("expression") == "Exp"
    assert design.label("self_learned") == "Self-learned Haru"
    assert design.short("self_learned") == "Self-learned"
    assert design.points == 7 and design.reverse == frozenset()


def _variant(tmp_path: Path, *, reverse: str = "", rename: str = "") -> Path:
    """The shipped protocol with one item reverse-scored and/or a condition renamed, in ``tmp_path``."""
    (tmp_path / "questionnaires").mkdir(parents=True, exist_ok=True)
    (tmp_path / "protocols").mkdir(exist_ok=True)
    text = (ROOT / "questionnaires" / "haru_experience.yaml").read_text()
    if reverse:
        text = text.replace(f"      - id: {reverse}\n", f"      - id: {reverse}\n        reverse: true\n")
    (tmp_path / "questionnaires" / "haru_experience.yaml").write_text(text)
    proto = SHIPPED.read_text()
    if rename:
        proto = proto.replace("self_learned", rename)
    path = tmp_path / "protocols" / "user_study.yaml"
    path.write_text(proto)
    return path


def test_labels_not_given_are_made_from_the_ids(tmp_path):
    path = _variant(tmp_path)
    path.write_text(path.read_text().replace("    label: Self-learned Haru\n    short: Self-learned\n", ""))
    design = design_from_file(path)
    assert design.label("self_learned") == "Self learned" and design.short("self_learned") == "Self learned"


def test_a_reverse_scored_item_is_turned_round_before_tests_and_scales(synth, tmp_path):
    plain = design_from_file(_variant(tmp_path / "a"))
    design = design_from_file(_variant(tmp_path / "b", reverse="intelligence"))
    assert design.reverse == {"intelligence"} and design != plain
    raw = synth.responses(n=10)
    turned, notes = reverse_scored(raw, design)
    assert len(notes) == 1 and "intelligence" in notes[0] and "8 - answer" in notes[0]
    is_int = raw["item"] == "intelligence"
    pd.testing.assert_series_equal(turned.loc[is_int, "score"], 8 - raw.loc[is_int, "score"])
    pd.testing.assert_series_equal(turned.loc[~is_int, "score"], raw.loc[~is_int, "score"])
    before = within_subjects(raw, plain).set_index("measure")
    after = within_subjects(turned, design).set_index("measure")
    assert after.loc["intelligence", "mean_diff"] == pytest.approx(-before.loc["intelligence", "mean_diff"])
    one = scale_scores(turned, design).set_index(["participant", "condition", "item"])["score"]
    items = design.scales["game_performance"]
    sub = raw[(raw["participant"] == "SIM001") & (raw["condition"] == "imitated") & raw["item"].isin(items)]
    by_hand = sum(8 - v if i == "intelligence" else v for i, v in zip(sub["item"], sub["score"], strict=True))
    assert one[("SIM001", "imitated", "game_performance")] == pytest.approx(by_hand / 4)


def _stored(*paths: Path) -> pd.DataFrame:
    rows = []
    for k, path in enumerate(paths, start=1):
        protocol = load_protocol(path, agents=False)
        rows.append({"protocol_id": k, "name": protocol.name, "yaml_text": protocol.to_yaml()})
    return pd.DataFrame(rows)


def test_the_design_comes_from_the_stored_protocol_text(tmp_path):
    stored = _stored(_variant(tmp_path, rename="scripted"))
    design = design_from_stored(stored, [1, 1], "study.db")
    assert design.conditions == ("imitated", "scripted") and "protocol 1: user_study" in design.source


def test_sessions_of_different_studies_or_without_a_protocol_are_refused(tmp_path):
    stored = _stored(_variant(tmp_path / "a"), _variant(tmp_path / "b", rename="scripted"))
    with pytest.raises(ValueError, match="define different studies") as err:
        design_from_stored(stored, [1, 2], "study.db")
    assert "\n" not in str(err.value)
    with pytest.raises(ValueError, match="1 session\\(s\\) analysed have no protocol stored"):
        design_from_stored(stored, [1, None], "study.db")
    with pytest.raises(ValueError, match="protocol 7 of a session is not among the stored protocols"):
        design_from_stored(stored, [7], "study.db")
    # Two versions of one study (texts changed, the same conditions and items) are one design.
    same = _stored(_variant(tmp_path / "c"), _variant(tmp_path / "d"))
    same.loc[1, "yaml_text"] = same.loc[1, "yaml_text"].replace("version: 1", "version: 2")
    assert design_from_stored(same, [1, 2], "study.db").conditions == ("imitated", "self_learned")


@pytest.mark.parametrize(
    ("golden", "options"),
    [("table2_synthetic.csv", {}), ("table2_synthetic_holm.csv", {"holm": True})]
    + [("table2_synthetic_student.csv", {"test": "student"})],
)
def test_table2_csv_is_byte_identical_to_the_one_before_the_study_came_from_the_protocol(
    golden, options, responses, design, tmp_path
):
    # The golden files are table2.csv as write_report wrote it at commit dc6180c (the analysis'
    # constants CONDITIONS/SCALES, before issue 13) for conftest's make_responses() and
    # make_sessions(); the shipped study's two-condition paired tests must not move a digit.
    from analysis.load import check_design, check_responses
    from analysis.tables import write_table2

    data = check_design(check_responses(responses), design)
    turned, _ = reverse_scored(data, design)
    write_table2(within_subjects(turned, design, **options), tmp_path, design, simulated=True)
    expected = (Path(__file__).parent / "data" / golden).read_bytes()
    assert (tmp_path / "table2.csv").read_bytes() == expected
