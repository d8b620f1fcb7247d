"""Robot backends: console text, espeak-ng speech, and the face state the window draws."""

from __future__ import annotations

import shutil
import subprocess
import sys
from typing import TextIO

from study.robot.robot import Emotion

__all__ = ["ConsoleBackend", "SpeechBackend", "FaceState"]


class ConsoleBackend:
    """Prints Haru's expression and lines, one line each."""

    def __init__(self, stream: TextIO | None = None) -> None:
        self.stream = stream or sys.stdout

    def express(self, emotion: Emotion) -> None:
        print(f"[Haru looks {emotion.value}]", file=self.stream, flush=True)

    def say(self, text: str) -> None:
        print(f'Haru: "{text}"', file=self.stream, flush=True)


class SpeechBackend:
    """Speaks through espeak-ng when it is installed; otherwise silent, with one notice.

    Speech runs in a child process, so the game loop never waits. A new line while
    the last is still being spoken is dropped rather than queued behind it.
    """

    def __init__(self, *, voice: str = "en", speed: int = 160, notice: TextIO | None = None) -> None:
        self.exe = shutil.which("espeak-ng")
        self.voice, self.speed = voice, speed
        self.process: subprocess.Popen | None = None
        if self.exe is None:
            print(
                "note: espeak-ng is not installed, so Haru will not speak "
                "(install it with 'apt-get install espeak-ng')",
                file=notice or sys.stderr,
            )

    @property
    def available(self) -> bool:
        return self.exe is not None

    def express(self, emotion: Emotion) -> None:
        pass

    def say(self, text: str) -> None:
        if self.exe is None or (self.process is not None and self.process.poll() is None):
            return
        self.process = subprocess.Popen(
            [self.exe, "-v", self.voice, "-s", str(self.speed), text],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )


class FaceState:
    """Holds the expression for the window's face panel (``study.game.window`` draws it)."""

    def __init__(self) -> None:
        self.emotion = Emotion.NEUTRAL
        self.caption = ""

    def express(self, emotion: Emotion) -> None:
        self.emotion = emotion

    def say(self, text: str) -> None:
        self.caption = text
