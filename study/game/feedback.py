"""Credit assignment for delayed feedback: which of Haru's states a key press labels.

A person presses +0.1 or -0.1 some 0.3 to 1 s after the behaviour they judge. As in
Deep TAMER (Warnell et al. 2018), a press at frame ``t`` credits every step whose frames
lie in its delay window ``[t - earliest, t - latest]`` (``CreditWindow``, frames at
60 Hz), each weighted by the delay density over its frames (``CreditWindow.weights``).
The density is uniform, as a simulated teacher's delay is and as Deep TAMER assumes for
a person, and scaled to 1 inside the window: a step wholly inside gets the press's full
value, a step half inside half of it.

This is the one rule for every phase and every source of feedback: before H(s')
predicts, a press's raw value rewards its credited steps by these weights; H's samples
are the same steps' ``[s', r_h]`` with the same weights (``study.learning.human_reward``);
live keys and simulated teachers are credited alike (``study.learning.adversarial``
during training, ``study.learning.live`` from stored rounds). One row per press is
stored with a live round: Haru's state at the window's middle (``credited_frame``,
``StateHistory``), for reading; learners credit the window from the press's frame. It
lives in the game room because the game must not import the learner, and both read it
from here.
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

    def weights(self, press_frame: int, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
        """Each step's credit from a press at ``press_frame``: the share of the step's frames
        ``[start, end)`` that lie in the window (the uniform delay density, 1 inside)."""
        starts = np.asarray(starts, np.int64)
        ends = np.maximum(np.asarray(ends, np.int64), starts + 1)
        lo, hi = int(press_frame) - self.earliest, int(press_frame) - self.latest + 1
        inside = np.clip(np.minimum(ends, hi) - np.maximum(starts, lo), 0, None)
        return (inside / (ends - starts)).astype(np.float32)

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
