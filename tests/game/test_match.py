"""The match runner: recorded scores equal the game's, pacing, listeners and the CLI."""

import subprocess
import sys

import numpy as np
import pytest

from study.game.match import MatchConfig, play_match
from study.game.players import ScriptedConfig, Strategy1, Strategy2, make_player
from study.game.pong import STATE_DIM, PongGame, mirror_state


class Recorder:
    def __init__(self):
        self.frames, self.points, self.ended = [], [], None

    def on_frame(self, frame):
        self.frames.append(frame)

    def on_point(self, scorer, left, right):
        self.points.append((scorer, left, right))

    def on_feedback(self, event):
        pass

    def on_end(self, trajectory):
        self.ended = trajectory


def test_recorded_scores_and_rewards_equal_the_games():
    game = PongGame(seed=2)
    rec = Recorder()
    t = play_match(
        make_player("s1", seed=1),
        make_player("s2", seed=2),
        config=MatchConfig(points=3, seed=2),
        listeners=(rec,),
        game=game,
    )
    assert max(t.final_score) == 3
    assert t.final_score == game.scores  # what the ROM holds at the end
    assert t.final_score == (int((t.reward_left > 0).sum()), int((t.reward_right > 0).sum()))
    assert len(rec.points) == sum(t.final_score) and rec.ended is t
    assert [f.index for f in rec.frames] == list(range(len(t)))
    assert t.state_left.shape == (len(t), STATE_DIM)
    np.testing.assert_allclose(mirror_state(t.state_left), t.state_right)
    assert np.all(np.diff(t.time) >= 0)


def test_headless_is_deterministic_under_a_seed():
    def run():
        return play_match(
            Strategy1(ScriptedConfig(seed=3)),
            Strategy2(ScriptedConfig(seed=4)),
            config=MatchConfig(points=2, seed=9),
        )

    a, b = run(), run()
    np.testing.assert_array_equal(a.action_left, b.action_left)
    np.testing.assert_array_equal(a.state_right, b.state_right)


def test_paced_mode_runs_at_60_frames_a_second():
    t = play_match(
        make_player("s1"), make_player("s2"), config=MatchConfig(points=21, paced=True, max_frames=90, seed=0)
    )
    assert t.interrupted and len(t) == 90
    assert 89 / 60 * 0.95 < t.time[-1] < 89 / 60 * 1.25


def test_points_outside_1_to_21_are_refused():
    with pytest.raises(ValueError, match="points to win must be 1..21"):
        MatchConfig(points=30)


def test_haru_play_headless_prints_the_final_score():
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "study.cli",
            "play",
            "--headless",
            "--left",
            "s1",
            "--right",
            "s2",
            "--points",
            "3",
            "--seed",
            "1",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 0, out.stderr
    last = out.stdout.strip().splitlines()[-1]
    left, right = last.removeprefix("left ").removesuffix(" right").split(" - ")
    assert max(int(left), int(right)) == 3


def test_haru_play_rejects_a_bad_player_in_one_line():
    out = subprocess.run(
        [sys.executable, "-m", "study.cli", "play", "--headless", "--left", "nobody", "--right", "s2"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 2
    assert out.stderr.strip().count("\n") == 0 and "unknown player 'nobody'" in out.stderr


def test_a_saved_trajectory_loads_back_identical(tmp_path):
    from study.game.match import FeedbackEvent, Trajectory

    t = play_match(make_player("s1", seed=1), make_player("s2", seed=2), config=MatchConfig(points=1, seed=5))
    t.feedback.append(FeedbackEvent(3, 0.1, t.state_left[3], simulated=True))
    t.save(tmp_path / "round.npz")
    back = Trajectory.load(tmp_path / "round.npz")
    np.testing.assert_array_equal(back.state_right, t.state_right)
    np.testing.assert_array_equal(back.action_left, t.action_left)
    assert back.final_score == t.final_score and back.right_name == "s2"
    assert [(e.frame, e.value, e.simulated) for e in back.feedback] == [(3, pytest.approx(0.1), True)]
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="not a trajectory file"):
        Trajectory.load(tmp_path / "junk.npz")
