"""Credit assignment for delayed feedback: which of Haru's states a key press labels.

A person presses +0.1 or -0.1 some 0.3 to 1 s after the behaviour they judge (TAMER,
Knox and Stone 2009; Deep TAMER, Warnell et al. 2018, credit the states in such a
window before the press). ``CreditWindow`` is that window in frames at 60 Hz; the
credited state is Haru's ego state ``CreditWindow.delay`` frames before the frame at
which the press was registered (the window's middle: the mean of a delay drawn
uniformly from it), or the round's first state when the round is younger than that.
One state per press keeps the paper's sample ``[s', r_h]`` (one stored row per press).

This is the one rule for every source of feedback: ``match.play_match`` applies it to
the window's keys and to simulated teachers in a live round (the ``FeedbackEvent`` and
so the stored sample carry the credited state), and
``study.learning.adversarial.LearnedRewardVecEnv`` applies it to simulated teachers
during training (the sample added to H's buffer). It lives in the game room because the
game must not import the learner, and both read it from here.
"""

from __future__ import annotations

import collections
from dataclasses import dataclass

import numpy as np

__all__ = ["CreditWindow", "StateHistory", "HUMAN_DELAY_FRAMES"]

HUMAN_DELAY_FRAMES = (18, 60)  # 0.3 to 1 s at 60 Hz: how long after a behaviour a person presses


@dataclass(frozen=True, slots=True)
class CreditWindow:
    """The frames before a key press whose behaviour the press judges.

    ``earliest`` and ``latest`` are how many frames before the press the window opens
    and closes (``earliest >= latest >= 0``); ``(0, 0)`` credits the state at the press.
    """

    earliest: int = HUMAN_DELAY_FRAMES[1]  # frames before the press: the window opens (1 s)
    latest: int = HUMAN_DELAY_FRAMES[0]  # frames before the press: the window closes (0.3 s)

    def __post_init__(self) -> None:
        if not 0 <= self.latest <= self.earliest:
            raise ValueError(
                f"credit window earliest={self.earliest}, latest={self.latest} frames before the press: "
                "need earliest >= latest >= 0, e.g. 60 and 18 (1 s and 0.3 s at 60 Hz)"
            )

    @property
    def delay(self) -> int:
        """Frames between the credited state and the press: the window's middle."""
        return (self.earliest + self.latest) // 2

    def credited_frame(self, press_frame: int, first_frame: int = 0) -> int:
        """The frame whose state a press at ``press_frame`` labels (not before ``first_frame``)."""
        return max(int(first_frame), int(press_frame) - self.delay)


class StateHistory:
    """Haru's recent ego states by frame, for ``CreditWindow`` to look back in.

    ``push`` frames in increasing order (gaps allowed: a training env steps several frames
    at a time); ``credited`` gives the state at the credited frame, or the latest one
    before it when that frame was skipped. ``clear`` at the end of a round.
    """

    def __init__(self, window: CreditWindow | None = None) -> None:
        self.window = window or CreditWindow()
        self.entries: collections.deque[tuple[int, np.ndarray]] = collections.deque()

    def __len__(self) -> int:
        return len(self.entries)

    def clear(self) -> None:
        self.entries.clear()

    def push(self, frame: int, state: np.ndarray) -> None:
        """Remember ``state`` as Haru's ego state at ``frame``; forget what the window can no longer reach."""
        if self.entries and frame <= self.entries[-1][0]:
            raise ValueError(f"frame {frame} pushed after frame {self.entries[-1][0]}; push in frame order")
        self.entries.append((int(frame), np.array(state, dtype=np.float32, copy=True)))
        keep_from = int(frame) - self.window.delay
        while len(self.entries) > 1 and self.entries[1][0] <= keep_from:
            self.entries.popleft()

    def credited(self, press_frame: int) -> np.ndarray:
        """The state a press at ``press_frame`` labels (see the module docstring)."""
        if not self.entries:
            raise ValueError("no state seen yet this round: push Haru's state before crediting a press")
        target = press_frame - self.window.delay
        chosen = self.entries[0][1]
        for frame, state in self.entries:
            if frame > target:
                break
            chosen = state
        return chosen
