"""The credit rule for delayed feedback in a live round: the stored row is the window's middle state
(training credits the whole window: tests/learning/test_feedback_shaping.py)."""

from __future__ import annotations

import numpy as np
import pytest

from study.game.feedback import CreditWindow, StateHistory
from study.game.match import MatchConfig, play_match
from study.game.players import RandomPlayer
from study.game.pong import PongGame


class PressAt:
    """A feedback source (a real ``FeedbackSource``) that presses +0.1 at the given frames."""

    simulated = True

    def __init__(self, frames: set[int]) -> None:
        self.frames = frames

    def reset(self) -> None:
        pass

    def poll(self, frame: int, haru_state: np.ndarray, haru_action: int) -> float | None:
        return 0.1 if frame in self.frames else None


def _s(y: float) -> np.ndarray:
    return np.array([80.0, y, -1.0, 0.0, 80.0, 80.0, 1.0], np.float32)


def test_the_window_credits_its_middle_and_never_before_the_round():
    window = CreditWindow()
    assert (window.earliest, window.latest, window.delay) == (60, 18, 39)  # 1 s .. 0.3 s at 60 Hz
    assert window.credited_frame(100) == 61 and window.credited_frame(10) == 0
    history = StateHistory(window)
    for f in range(0, 200, 4):  # a training env: one state every 4 frames
        history.push(f, _s(f))
    assert history.credited(199)[1] == 160  # frame 160 is the latest at or before 199 - 39
    assert len(history) <= 12  # what the window cannot reach any more is forgotten
    young = StateHistory(window)
    young.push(0, _s(0.0))
    young.push(1, _s(1.0))
    assert young.credited(5)[1] == 0.0  # the round is younger than the delay: its first state
    assert StateHistory(CreditWindow(0, 0)).window.delay == 0
    with pytest.raises(ValueError, match="earliest >= latest"):
        CreditWindow(earliest=10, latest=20)
    with pytest.raises(ValueError, match="push in frame order"):
        history.push(10, _s(0.0))


def test_a_live_press_labels_the_state_the_window_picks():
    game = PongGame(seed=3)
    traj = play_match(
        RandomPlayer(1),
        RandomPlayer(2),
        config=MatchConfig(points=1, seed=3, max_frames=150),
        feedback_sources=(PressAt({10, 120}),),
        game=game,
    )
    first, second = traj.feedback
    assert (first.frame, second.frame) == (10, 120)
    np.testing.assert_array_equal(first.state, traj.state_left[0])
    np.testing.assert_array_equal(second.state, traj.state_left[120 - 39])
    now = play_match(
        RandomPlayer(1),
        RandomPlayer(2),
        config=MatchConfig(points=1, seed=3, max_frames=150, credit=CreditWindow(0, 0)),
        feedback_sources=(PressAt({120}),),
        game=game,
    )
    game.close()
    np.testing.assert_array_equal(now.feedback[0].state, now.state_left[120])
