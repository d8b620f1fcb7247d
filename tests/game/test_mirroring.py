"""A mirrored right-side (state, action) pair is a valid left-side one.

Strategy 1 plays on the right; a nearest-neighbour replay of its ego (state, action)
pairs then plays on the left, where it must reproduce Strategy 1's behaviour:
returning balls and going home after each. With UP and DOWN swapped (a wrong
mirroring) the same replay hardly touches the ball.
"""

import numpy as np
import pytest
from scipy.spatial import cKDTree

from study.game.match import MatchConfig, play_match
from study.game.players import ScriptedConfig, Strategy1, Strategy2
from study.game.pong import HOME_Y, Action


def _features(states: np.ndarray) -> np.ndarray:
    """Ego states, centred and scaled, with the ball's offsets from both paddles (for the tree)."""
    s = np.asarray(states, np.float32)
    rel = np.stack([s[..., 1] - s[..., 4], s[..., 1] - s[..., 5]], -1) / 80.0
    return np.concatenate([(s - [80, 80, 0, 0, 80, 80, 0]) / [80, 80, 4, 4, 80, 80, 1], rel], -1).astype(
        np.float32
    )


class Replay:
    """Plays the action of the nearest demonstrated ego state."""

    name, simulated = "replay", True

    def __init__(self, states: np.ndarray, actions: np.ndarray, *, swap_up_down: bool = False) -> None:
        self.tree = cKDTree(_features(states))
        self.actions = actions.copy()
        if swap_up_down:
            up, down = actions == Action.UP, actions == Action.DOWN
            self.actions[up], self.actions[down] = Action.DOWN, Action.UP

    def reset(self) -> None:
        pass

    def act(self, state: np.ndarray) -> int:
        return int(self.actions[self.tree.query(_features(state))[1]])


def _returns_and_home_rate(states: np.ndarray) -> tuple[int, float]:
    dx, x, live = states[:, 2], states[:, 0], states[:, 6] > 0
    hits = np.nonzero((dx[:-1] < 0) & (dx[1:] > 0) & (x[1:] < 40) & live[1:])[0] + 1
    home = []
    for h in hits:
        back = np.nonzero(states[h:, 2] < 0)[0]
        end = h + (back[0] if len(back) else len(states) - h)
        home.append(np.abs(states[h:end, 4] - HOME_Y).min() < 8)
    return len(hits), float(np.mean(home)) if home else 0.0


@pytest.fixture(scope="module")
def right_side_demo():
    demo = play_match(
        Strategy2(ScriptedConfig(seed=1)),
        Strategy1(ScriptedConfig(noise=0.0, seed=2)),
        config=MatchConfig(points=5, seed=3),
    )
    return demo.demonstrations("right")


def test_replaying_mirrored_strategy1_on_the_left_reproduces_it(right_side_demo):
    states, actions = right_side_demo
    t = play_match(
        Replay(states, actions), Strategy2(ScriptedConfig(seed=4)), config=MatchConfig(points=5, seed=5)
    )
    returns, home = _returns_and_home_rate(t.state_left)
    assert returns >= 8
    assert home >= 0.8


def test_a_wrong_mirroring_does_not(right_side_demo):
    states, actions = right_side_demo
    t = play_match(
        Replay(states, actions, swap_up_down=True),
        Strategy2(ScriptedConfig(seed=4)),
        config=MatchConfig(points=5, seed=5),
    )
    returns, _ = _returns_and_home_rate(t.state_left)
    assert returns <= 3
