"""Haru's expressive behaviour on game events, behind one small interface.

``Robot`` is a match listener: it turns points and the match's end into an
``Emotion`` and a spoken line, and hands both to its backends (the on-screen face,
console text, espeak-ng speech, or the real robot: see ``study.robot.sdk``).
Lines come from ``lines.yaml`` beside this file (or a file you pass), not from code.
"""

from __future__ import annotations

import random
from enum import StrEnum
from pathlib import Path
from typing import Protocol

import yaml

__all__ = ["Emotion", "RobotBackend", "Robot", "load_lines", "LINES_FILE", "EVENTS"]

LINES_FILE = Path(__file__).with_name("lines.yaml")
EVENTS = ("haru_scores", "haru_concedes", "haru_wins", "haru_loses", "round_start")


class Emotion(StrEnum):
    """Haru's expressions."""

    NEUTRAL = "neutral"
    HAPPY = "happy"
    SAD = "sad"
    EXCITED = "excited"  # match won
    DISAPPOINTED = "disappointed"  # match lost


EMOTION_OF_EVENT = {
    "haru_scores": Emotion.HAPPY,
    "haru_concedes": Emotion.SAD,
    "haru_wins": Emotion.EXCITED,
    "haru_loses": Emotion.DISAPPOINTED,
    "round_start": Emotion.NEUTRAL,
}


class RobotBackend(Protocol):
    """Something that shows Haru's expression and voices its lines."""

    def express(self, emotion: Emotion) -> None:
        """Show ``emotion`` (returns at once; never blocks the game loop)."""

    def say(self, text: str) -> None:
        """Speak or show ``text`` (returns at once)."""


def load_lines(path: str | Path = LINES_FILE) -> dict[str, list[str]]:
    """Speech lines per event from a YAML file; every event in ``EVENTS`` must have one line."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except FileNotFoundError as exc:
        raise ValueError(f"speech lines file {path} not found") from exc
    except yaml.YAMLError as exc:
        raise ValueError(f"{path} is not valid YAML ({exc.__class__.__name__}); fix or restore it") from exc
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a mapping of event to a list of lines")
    lines: dict[str, list[str]] = {}
    for event in EVENTS:
        value = data.get(event)
        if not value or not isinstance(value, list) or not all(isinstance(v, str) for v in value):
            raise ValueError(f"{path}: '{event}' needs a list of at least one line of text")
        lines[event] = value
    return lines


class Robot:
    """Haru reacting to the match: a listener for ``study.game.match.play_match``."""

    def __init__(
        self,
        backends: tuple[RobotBackend, ...] | list[RobotBackend],
        *,
        lines: dict[str, list[str]] | None = None,
        seed: int | None = None,
    ) -> None:
        self.backends = tuple(backends)
        self.lines = lines or load_lines()
        self.rng = random.Random(seed)
        self.emotion = Emotion.NEUTRAL
        self.events: list[tuple[str, Emotion, str]] = []

    def react(self, event: str) -> None:
        """Express and say what fits ``event`` (one of ``EVENTS``)."""
        self.emotion = EMOTION_OF_EVENT[event]
        text = self.rng.choice(self.lines[event])
        self.events.append((event, self.emotion, text))
        for backend in self.backends:
            backend.express(self.emotion)
            backend.say(text)

    # Match listener -----------------------------------------------------------
    def on_frame(self, frame) -> None:
        pass

    def on_feedback(self, event) -> None:
        pass

    def on_point(self, scorer: str, score_left: int, score_right: int) -> None:
        self.react("haru_scores" if scorer == "left" else "haru_concedes")

    def on_end(self, trajectory) -> None:
        if trajectory.interrupted or not len(trajectory):
            return
        left, right = trajectory.final_score
        self.react("haru_wins" if left > right else "haru_loses")
