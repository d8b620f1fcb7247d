"""The credit rule for delayed feedback: one window, the same state for live rounds and training."""

from __future__ import annotations

import numpy as np
import pytest
from stable_baselines3.common.vec_env import DummyVecEnv

from study.game.feedback import CreditWindow, StateHistory
from study.game.match import MatchConfig, play_match
from study.game.players import RandomPlayer
from study.game.pong import OBS_DIM, PongGame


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


def test_training_stores_the_same_state_as_a_live_round():
    from study.learning.adversarial import LearnedRewardVecEnv
    from study.learning.discriminator import DiscriminatorTrainer
    from study.learning.env import EnvConfig, PongEnv
    from study.learning.human_reward import HumanReward, HumanRewardConfig

    venv = DummyVecEnv([lambda: PongEnv(EnvConfig(points=1, frame_skip=1, max_frames=400), seed=3)])
    disc = DiscriminatorTrainer(np.zeros((4, OBS_DIM), np.float32), np.zeros(4, np.int64))
    human = HumanReward(HumanRewardConfig(threshold=10_000))
    env = LearnedRewardVecEnv(venv, discriminator=disc, human=human, sources=[PressAt({100})])
    env.reset()
    seen = {}
    for _ in range(101):
        _, _, _, infos = env.step(np.array([0]))
        seen[infos[0]["state_frame"]] = infos[0]["state"]
    assert len(human) == 1
    np.testing.assert_array_equal(human.states[0], seen[100 - 39])  # as play_match credits it
    venv.close()
