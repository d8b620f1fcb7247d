"""Participant-facing texts never name a condition, a model or a method, and only whole words count."""

from __future__ import annotations

from pathlib import Path

import pytest
from session_helpers import write_protocol

from study.definition.protocol import load_protocol
from study.definition.schema import SpecError


@pytest.mark.parametrize("model", ["models/m.zip", "models/haru.zip", "models/ma.zip", "models/haru_a.zip"])
def test_a_model_file_name_is_forbidden_only_as_a_whole_word(tmp_path: Path, model: str):
    path = write_protocol(tmp_path)
    path.write_text(path.read_text().replace("agent: s2", f"agent: {model}"))
    protocol = load_protocol(path, agents=False)  # "minutes", "may", "Haru A" stay allowed
    assert protocol.condition("self_learned").agent == model


@pytest.mark.parametrize(
    ("old", "new", "word"),
    [
        ("agent: s2", "agent: models/champion.zip\n    instruction: Beat the champion!", "champion"),
        ("agent: s2", "agent: models/haru_v2.zip\n    instruction: This is haru-v2.", "haru-v2"),
        ("agent: s2", "agent: models/haru.zip\n    instruction: Haru learned this by imitation.", "imitat"),
        ("labels: [Haru A, Haru B]", "labels: [Haru A, Self-learned Haru]", "self-learn"),
        ("stored under a code", "stored under the code Imitated", "imitat"),
    ],
)
def test_words_that_reveal_the_condition_are_still_refused(tmp_path: Path, old: str, new: str, word: str):
    path = write_protocol(tmp_path)
    text = path.read_text()
    assert old in text
    path.write_text(text.replace(old, new, 1))
    with pytest.raises(SpecError, match=f"mentions '{word}'"):
        load_protocol(path, agents=False)


@pytest.mark.parametrize("shown", ["the warm_up Haru", "the warm up Haru", "the Warm-Up Haru"])
def test_a_condition_id_is_refused_as_a_whole_word(tmp_path: Path, shown: str):
    path = write_protocol(tmp_path)
    path.write_text(path.read_text().replace("imitated", "warm_up"))
    assert load_protocol(path, agents=False).condition_ids == ("warm_up", "self_learned")
    path.write_text(path.read_text().replace("stored under a code", f"stored with {shown}", 1))
    with pytest.raises(SpecError, match="'consent' mentions 'warm"):
        load_protocol(path, agents=False)
