"""Serving and stalls (issue 9): learned players serve, and no round stalls silently."""

import numpy as np
import pytest

from study.game.match import MatchConfig, play_match
from study.game.players import PolicyActor, ScriptedConfig, Strategy1, make_player
from study.game.pong import Action
from study.game.serve import ServeTiming, Serving
from study.robot.robot import Robot


class _NoFire:
    """A scripted player whose FIREs are taken away: it wins points but never serves."""

    name, simulated = "no-fire", True

    def __init__(self, inner):
        self.inner = inner

    def reset(self):
        self.inner.reset()

    def act(self, state):
        a = self.inner.act(state)
        return int(Action.NOOP) if a == Action.FIRE else a


class _Still:
    name, simulated = "still", True

    def reset(self):
        pass

    def act(self, state):
        return int(Action.NOOP)


class _PicksNoopWithoutBall:
    """A 'model' that follows the ball and, like a policy cloned by argmax from
    demonstrations that wait before serving, picks NOOP whenever no ball is in play."""

    def predict(self, obs, deterministic=True):
        if obs[3] < 0.5:
            return np.int64(Action.NOOP), None
        return np.int64(Action.DOWN if obs[6] > 0 else Action.UP), None


def test_serve_clock_fires_at_the_drawn_delay_then_retries():
    serving = Serving(ServeTiming((70,), source="demonstrations", retry_frames=10), seed=0)
    fires = [i + 1 for i in range(100) if serving.fire(False)]
    assert fires == [70, 80, 90, 100]
    assert serving.serve_source == "retry"
    serving.fire(True)  # the ball came back: the next wait starts afresh
    assert [i + 1 for i in range(75) if serving.fire(False)] == [70]
    assert serving.serve_source == "demonstrations"


def test_a_policy_that_never_fires_still_serves_every_point():
    haru = PolicyActor(_PicksNoopWithoutBall(), 4, serve=ServeTiming((70,), source="demonstrations"))
    t = play_match(haru, make_player("random", seed=0), config=MatchConfig(points=5, seed=0))
    assert t.status == "complete" and max(t.final_score) == 5
    mine = [v for v in t.serves if v.side == "left"]
    assert len(mine) >= 2 and all(v.delay_frames < 120 for v in mine)
    assert {v.source for v in mine} == {"demonstrations"}


def test_a_round_without_a_serve_ends_stalled_within_its_limit():
    server = _NoFire(Strategy1(ScriptedConfig(seed=1)))
    t = play_match(server, _Still(), config=MatchConfig(points=5, seed=0, serve_stall_frames=200))
    assert t.status == "stalled" and t.interrupted
    assert t.final_score == (1, 0)
    point = int(np.flatnonzero(np.diff(t.score_left))[0]) + 1
    assert len(t) - point <= 201  # ended at the serve limit, not later


def test_a_round_without_a_point_ends_stalled():
    t = play_match(
        make_player("s1", seed=1),
        make_player("s1", seed=2),
        config=MatchConfig(points=21, seed=3, point_stall_frames=400),
    )
    assert t.status == "stalled" and len(t) <= 400 + 60 * 30


def test_stall_limits_below_the_serve_timer_are_refused():
    with pytest.raises(ValueError, match="serve_stall_frames=60"):
        MatchConfig(serve_stall_frames=60)


def test_the_robot_ignores_serve_timer_penalties():
    """A server that never serves draws a -1 every 2 s with no point: Haru must not react."""
    robot = Robot(backends=(), seed=0)
    t = play_match(
        _NoFire(Strategy1(ScriptedConfig(seed=1))),
        _Still(),
        config=MatchConfig(points=5, seed=0),
        listeners=(robot,),
    )
    assert t.status == "stalled"
    penalties = int(np.sum((t.reward_left < 0) & (np.diff(t.score_right, prepend=0) == 0)))
    assert penalties >= 3  # the game gave serve-timer penalties ...
    reactions = [e for e, _, _ in robot.events if e in ("haru_scores", "haru_concedes")]
    assert reactions == ["haru_scores"]  # ... and Haru reacted only to its one real point


def test_trajectory_keeps_status_and_serves_through_a_file(tmp_path):
    t = play_match(
        PolicyActor(_PicksNoopWithoutBall(), 4),
        make_player("random", seed=1),
        config=MatchConfig(points=2, seed=0),
    )
    assert len(t.serves) == 2
    t.save(tmp_path / "t.npz")
    back = type(t).load(tmp_path / "t.npz")
    assert back.status == t.status == "complete" and back.serves == t.serves
