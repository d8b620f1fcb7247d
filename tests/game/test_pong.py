"""The pong_v3 adapter: sides, actions and RAM addresses, checked against the pixels."""

import numpy as np
import pytest

from study.game.pong import (
    AGENT_OF_SIDE,
    OBS_DIM,
    PLAY_TOP,
    Action,
    PongGame,
    _raw_coordinates,
    mirror_state,
    observation,
)

ORANGE, GREEN, WHITE = (213, 130, 74), (92, 186, 92), (236, 236, 236)


def _pixels(rgb: np.ndarray, colour, cols=None):
    play = rgb[PLAY_TOP:194]
    mask = (play == colour).all(-1)
    if cols is not None:
        mask[:, : cols[0]] = False
        mask[:, cols[1] + 1 :] = False
    ys, xs = np.nonzero(mask)
    return xs, ys


@pytest.fixture(scope="module")
def game():
    g = PongGame(seed=3, render=True)
    g.reset()
    yield g
    g.close()


def test_right_agent_is_the_green_paddle_and_left_the_orange(game):
    assert AGENT_OF_SIDE == {"left": "second_0", "right": "first_0"}
    game.reset()
    for _ in range(30):
        game.step(Action.NOOP, Action.NOOP)
    before_g, before_o = _pixels(game.rgb(), GREEN)[1].mean(), _pixels(game.rgb(), ORANGE)[1].mean()
    for _ in range(12):
        game.step(Action.NOOP, Action.UP)  # right side only
    after_g, after_o = _pixels(game.rgb(), GREEN)[1].mean(), _pixels(game.rgb(), ORANGE)[1].mean()
    assert after_g < before_g - 10  # green moved up the screen
    assert after_o == pytest.approx(before_o)
    xs, _ = _pixels(game.rgb(), GREEN)
    assert xs.min() >= 140 and xs.max() <= 143
    xs, _ = _pixels(game.rgb(), ORANGE)
    assert xs.min() >= 16 and xs.max() <= 19


@pytest.mark.parametrize("side", ["left", "right"])
def test_up_and_down_mean_the_same_for_both_sides_in_ego_state(game, side):
    game.reset()
    for _ in range(20):
        game.step(Action.NOOP, Action.NOOP)
    y0 = game.state(side)[4]
    for _ in range(8):
        game.step(*((Action.DOWN, Action.NOOP) if side == "left" else (Action.NOOP, Action.DOWN)))
    for _ in range(12):
        game.step(Action.NOOP, Action.NOOP)
    y1 = game.state(side)[4]
    for _ in range(8):
        game.step(*((Action.UP, Action.NOOP) if side == "left" else (Action.NOOP, Action.UP)))
    for _ in range(12):
        game.step(Action.NOOP, Action.NOOP)
    y2 = game.state(side)[4]
    assert y1 > y0 + 10  # DOWN moves the own paddle down (y grows)
    assert y2 < y1 - 10  # UP moves it up


@pytest.mark.slow
def test_ram_coordinates_match_the_rendered_frame(game):
    """Ball and paddle centres from RAM agree with those found in the RGB frame."""
    rng = np.random.default_rng(0)
    game.reset(seed=5)
    checked = {"ball": 0, "left": 0, "right": 0}
    actions = (0, 0)
    for frame in range(1500):
        if frame % 8 == 0:
            actions = tuple(int(a) for a in rng.integers(0, 4, 2))
        game.step(*actions)
        bx, by, ly, ry, in_play = _raw_coordinates(game.ram)
        rgb = game.rgb()
        for name, colour, cols, y in (("left", ORANGE, (16, 19), ly), ("right", GREEN, (140, 143), ry)):
            _, ys = _pixels(rgb, colour, cols)
            if len(ys) and ys.max() - ys.min() == 15:  # paddle wholly visible
                assert (ys.min() + ys.max() + 1) / 2 == pytest.approx(y, abs=1.5), name
                checked[name] += 1
        xs, ys = _pixels(rgb, WHITE)
        if in_play and len(ys) and ys.max() - ys.min() == 3:
            assert (xs.min() + xs.max() + 1) / 2 == pytest.approx(bx, abs=0.01)
            assert (ys.min() + ys.max() + 1) / 2 == pytest.approx(by, abs=3.0)
            checked["ball"] += 1
    assert min(checked.values()) > 200, checked


def test_scores_live_at_ram_13_and_14_and_a_late_serve_costs_a_reward_not_a_point(game):
    game.reset(seed=1)
    rewards = []
    for _ in range(3000):
        result = game.step(Action.FIRE, Action.NOOP)  # the right side never moves or serves
        if result.reward_left or result.reward_right:
            rewards.append((result.reward_left, result.reward_right))
    last = (result.score_left, result.score_right)
    points = [r for r in rewards if r in ((1, -1), (-1, 1))]
    penalties = [r for r in rewards if r == (0, -1)]
    assert last == (sum(r[0] > 0 for r in points), sum(r[1] > 0 for r in points))
    # the server that does not FIRE within 120 frames is penalised again and again
    assert len(penalties) >= 10
    assert set(rewards) <= {(1, -1), (-1, 1), (0, -1), (-1, 0)}


def test_mirroring_swaps_the_point_of_view(game):
    game.reset(seed=2)
    rng = np.random.default_rng(1)
    for _ in range(400):
        game.step(*(int(a) for a in rng.integers(0, 4, 2)))
        left, right = game.state("left"), game.state("right")
        np.testing.assert_allclose(mirror_state(left), right)
        np.testing.assert_allclose(mirror_state(mirror_state(left)), left)
    obs = observation(game.state("left"))
    assert obs.shape == (OBS_DIM,) == (12,) and np.all(np.abs(obs) <= 4.0)


def test_bad_action_is_refused_with_a_clear_message(game):
    with pytest.raises(ValueError, match="actions must be 0..3"):
        game.step(7, 0)
