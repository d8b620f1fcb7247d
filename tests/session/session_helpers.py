"""Helpers shared by the session tests (imported as ``session_helpers``)."""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
HARU = str(Path(sys.executable).with_name("haru"))
INSTRUMENT = ROOT / "questionnaires" / "haru_experience.yaml"


def write_protocol(
    folder: Path, *, rounds: int = 1, points: int = 1, name: str = "user_study", extra: str = ""
) -> Path:
    """The user study protocol with scripted agents (s1, s2), few rounds and points: fast to play."""
    text = (ROOT / "protocols" / "user_study.yaml").read_text()
    text = text.replace("agent: models/haru_gailhf_s1.zip", "agent: s1")
    text = text.replace("agent: models/haru_ppo.zip", "agent: s2")
    text = text.replace("rounds_per_condition: 2", f"rounds_per_condition: {rounds}")
    text = text.replace("points: 21", f"points: {points}")
    text = text.replace("name: user_study", f"name: {name}")
    text = text.replace("instrument: questionnaires/haru_experience.yaml", f"instrument: {INSTRUMENT}")
    path = folder / f"{name}.yaml"
    path.write_text(text + extra)
    return path
