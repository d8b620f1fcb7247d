"""Teacher models on hand-made states, human timing, the null control, plug-in teachers, H and D held out."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from study.game.pong import HOME_Y, OBS_DIM, Action, intercept_y
from study.learning.config import TrainConfig
from study.learning.discriminator import DiscConfig, DiscriminatorTrainer
from study.learning.human_reward import HumanReward, HumanRewardConfig
from study.learning.simulated import EvaluatorConfig, SimulatedEvaluator
from study.learning.teachers import MixedRule, RandomRule, SkillRule, StyleRule, make_rule

PLUGINS = Path(__file__).resolve().parents[1] / "plugins"
NOOP, FIRE, UP, DOWN = int(Action.NOOP), int(Action.FIRE), int(Action.UP), int(Action.DOWN)


def _state(bx=60.0, by=120.0, dx=-1.0, dy=0.0, own=60.0, opp=80.0, in_play=1.0) -> np.ndarray:
    """An ego state: ball (x, y, dx, dy), own and opponent paddle y, in play."""
    return np.array([bx, by, dx, dy, own, opp, in_play], np.float32)


@pytest.fixture
def lab(monkeypatch):
    monkeypatch.syspath_prepend(str(PLUGINS))


def test_style_judges_conformity_to_the_strategy():
    rule = StyleRule(strategy="s1")
    coming_below = _state(by=120.0, own=60.0)  # Strategy 1 follows the ball: down
    assert rule.judge(coming_below, DOWN) == 0.1
    assert rule.judge(coming_below, UP) == -0.1
    assert rule.judge(coming_below, NOOP) == -0.1
    assert rule.judge(_state(in_play=0.0), FIRE) is None  # when to serve is taste


def test_skill_rewards_moving_to_where_the_ball_will_arrive():
    rule = SkillRule()
    # Ball at (60, 40) coming down-left: it bounces off the bottom wall? No: it arrives at y ~ 80.
    state = _state(bx=60.0, by=40.0, dx=-2.0, dy=2.0, own=20.0)
    arrive = float(intercept_y(state))
    assert arrive > 60  # well below the paddle at 20
    assert rule.judge(state, DOWN) == 0.1
    assert rule.judge(state, UP) == -0.1
    assert rule.judge(state, NOOP) == -0.1  # still, while the ball would be missed
    rule.reset()
    there = _state(bx=60.0, by=40.0, dx=-2.0, dy=2.0, own=arrive)
    assert rule.judge(there, NOOP) == 0.1
    assert rule.judge(there, UP) is None  # small moves in place: no opinion
    rule.reset()
    assert rule.judge(_state(dx=2.0, own=20.0), UP) is None  # ball going away: style, not skill
    assert rule.judge(_state(in_play=0.0), NOOP) is None


def test_skill_rewards_a_return_and_punishes_a_conceded_point():
    rule = SkillRule()
    rule.judge(_state(bx=22.0, dx=-2.0), NOOP)
    assert rule.judge(_state(bx=24.0, dx=2.0), UP) == 0.1  # the ball turned back off the paddle
    rule.reset()
    rule.judge(_state(bx=6.0, dx=-2.0), UP)
    assert rule.judge(_state(in_play=0.0), UP) == -0.1  # it left play on Haru's side
    rule.reset()
    rule.judge(_state(bx=150.0, dx=2.0), UP)
    assert rule.judge(_state(in_play=0.0), UP) is None  # the opponent conceded


def test_mixed_takes_skill_where_it_has_a_view_and_style_elsewhere():
    rule = MixedRule(strategy="s1")
    assert rule.judge(_state(bx=60.0, by=40.0, dx=-2.0, dy=2.0, own=20.0), DOWN) == 0.1  # skill
    going = _state(bx=60.0, dx=2.0, own=HOME_Y - 40)  # Strategy 1 goes home: down
    assert rule.judge(going, DOWN) == 0.1
    assert rule.judge(going, UP) == -0.1


def test_the_null_teacher_is_independent_of_harus_action():
    states = [_state(by=float(y), in_play=float(y % 50 != 0)) for y in range(20, 140)] * 5
    rng = np.random.default_rng(1)
    runs = []
    for actions in (np.full(len(states), UP), rng.integers(0, 4, len(states))):
        ev = SimulatedEvaluator(EvaluatorConfig(teacher="random", rate=0.2, mistake_rate=0.1, seed=4))
        runs.append(
            [(f, ev.poll(f, s, int(a))) for f, (s, a) in enumerate(zip(states, actions, strict=True))]
        )
    assert runs[0] == runs[1]
    values = [v for _, v in runs[0] if v is not None]
    assert len(values) > 50 and 0.3 < np.mean(np.array(values) > 0) < 0.7
    rule = RandomRule(seed=0)
    assert rule.judge(_state(in_play=0.0), UP) is None


def test_presses_come_with_human_delay_rate_and_mistakes():
    state = _state(by=120.0, own=60.0)
    ev = SimulatedEvaluator(EvaluatorConfig(strategy="s1", rate=1.0, budget=1, seed=0))
    first = [f for f in range(100) if ev.poll(f, state, DOWN) is not None]
    assert len(first) == 1 and 18 <= first[0] <= 60  # 0.3-1 s after the behaviour at frame 0
    ev = SimulatedEvaluator(EvaluatorConfig(strategy="s1", rate=0.05, seed=1))
    given = [ev.poll(f, state, DOWN) for f in range(4000)]
    assert 150 < sum(v is not None for v in given) < 250  # about rate x polls
    wrong = SimulatedEvaluator(EvaluatorConfig(strategy="s1", rate=0.5, mistake_rate=1.0, seed=1))
    assert {wrong.poll(f, state, DOWN) for f in range(200)} == {None, -0.1}
    ev.reset()
    assert not ev.pending  # a round's pending presses go with it


def test_a_plugin_teacher_loads_by_name(lab):
    rule = make_rule("haru_lab:LikesUp")
    assert rule.name == "likes-up" and rule.judge(_state(), UP) == 0.1 and rule.judge(_state(), DOWN) == -0.1
    ev = SimulatedEvaluator(EvaluatorConfig(teacher="haru_lab:LikesUp", rate=1.0, delay_frames=(0, 0)))
    assert ev.poll(0, _state(), UP) == 0.1 and ev.simulated
    assert TrainConfig(teacher="haru_lab:LikesUp").teacher == "haru_lab:LikesUp"
    with pytest.raises(ValueError, match="not a TeacherRule subclass"):
        make_rule("haru_lab:NotAPlayer")
    with pytest.raises(ValueError, match="cannot import module 'no_such_lab'"):
        make_rule("no_such_lab:Teacher")
    with pytest.raises(ValueError, match="unknown teacher 'skilled'"):
        TrainConfig(teacher="skilled")
    with pytest.raises(ValueError, match="delay_frames"):
        EvaluatorConfig(delay_frames=(30, 10))


def test_human_reward_is_measured_on_held_out_labels():
    rng = np.random.default_rng(0)
    states = np.stack([_state(by=float(y), own=float(o)) for y, o in rng.uniform(10, 150, (120, 2))])
    values = np.where(states[:, 1] > states[:, 4], 0.1, -0.1).astype(np.float32)  # ball below the paddle
    human = HumanReward(HumanRewardConfig(seed=0, steps_per_fit=40, lr=1e-2))
    human.add_states(states, values)
    human.fit()
    held = human.heldout(folds=3)
    assert held["labels"] == 120 and held["fit_steps"] == 40
    assert held["accuracy"] > held["majority"]  # H learned the rule, not just the commoner label
    assert held["beats_majority"] and held["rank_correlation"] > 0.5
    constant = HumanReward(HumanRewardConfig(seed=0, steps_per_fit=40))
    constant.add_states(states, np.full(len(states), 0.1, np.float32))  # a teacher who only ever says "good"
    constant.fit()
    same = constant.heldout(folds=3)
    assert same["majority"] == 1.0 and not same["beats_majority"] and same["rank_correlation"] is None
    assert HumanReward().heldout() == {}  # too few labels to hold any out
    with pytest.raises(ValueError, match="weight"):
        HumanRewardConfig(weight=-1.0)


def test_discriminator_keeps_a_block_of_demonstrations_out_to_measure_on():
    rng = np.random.default_rng(0)
    demo = rng.normal(1.0, 0.3, (400, OBS_DIM)).astype(np.float32)
    gen = rng.normal(-1.0, 0.3, (400, OBS_DIM)).astype(np.float32)
    acts = np.zeros(400, np.int64)
    disc = DiscriminatorTrainer(demo, acts, DiscConfig(seed=0, batch_size=32, holdout=0.1, lr=3e-3))
    assert len(disc.demo_obs) == 360 and len(disc.held_obs) == 40
    np.testing.assert_array_equal(disc.held_obs, demo[360:])
    before = disc.heldout(gen, acts)
    disc.update(gen, acts, steps=8)
    after = disc.heldout(gen[:50], acts[:50])
    assert after["accuracy"] > 0.9 and after["reward_demo_mean"] > after["reward_gen_mean"]
    assert after["reward_sd"] > before["reward_sd"] and after["heldout_pairs"] == 40
    with pytest.raises(ValueError, match="holdout"):
        DiscConfig(holdout=0.7)
