"""The learning study's frame skip and behaviour measures: one frame skip with ``haru train``, measures
loaded by name, bad plug-in names refused in one line by the real ``haru`` command."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from study.game.match import Trajectory
from study.game.pong import PLAY_HEIGHT
from study.learning.experiment import PLAYERS, ExperimentConfig, study_frame_skip, train_config
from study.learning.measures import apply_measure, load_measure, waits_high

HARU = [sys.executable, "-c", "from study.cli import main; main()"]
PLUGINS = Path(__file__).resolve().parents[1] / "plugins"


def _round(ball_dx: list[float], own_y: list[float], in_play: list[float]) -> Trajectory:
    """A round of ``len(ball_dx)`` frames with Haru's ego state set where a measure reads it."""
    n = len(ball_dx)
    states = np.zeros((n, 7), np.float32)
    states[:, 2], states[:, 4], states[:, 6] = ball_dx, own_y, in_play
    columns = [np.zeros(n, np.int64) for _ in range(6)]  # actions, rewards, scores: left and right
    return Trajectory(np.arange(n) / 60, states, states.copy(), *columns)


def test_waits_high_is_the_share_of_approaching_frames_with_the_paddle_high():
    high, low = PLAY_HEIGHT / 3 - 1, PLAY_HEIGHT / 3 + 1
    traj = _round(
        ball_dx=[-1, -1, -1, -1, 1, 1, -1],
        own_y=[high, low, low, low, high, high, high],
        in_play=[1, 1, 1, 1, 1, 1, 0],  # the last frame has no ball: not counted, nor are the receding ones
    )
    assert waits_high(traj) == pytest.approx(0.25)
    assert np.isnan(waits_high(_round([1, 1], [high, high], [1, 1])))  # no ball came: no evidence


def test_a_measure_value_must_be_one_real_number():
    traj = _round([-1], [10.0], [1])
    assert apply_measure(lambda t: np.float32(0.5), "x:f", traj) == 0.5
    assert apply_measure(lambda t: True, "x:f", traj) == 1.0
    assert apply_measure(lambda t: float("nan"), "x:f", traj) is None  # JSON has no NaN
    for bad in ("0.5", [0.5], 1j, None):
        with pytest.raises(ValueError, match="return one real number per round") as err:
            apply_measure(lambda t, bad=bad: bad, "x:f", traj)
        assert "'x:f'" in str(err.value) and "\n" not in str(err.value)


def test_a_plugin_measure_loads_by_name(monkeypatch):
    monkeypatch.syspath_prepend(str(PLUGINS))
    margin = load_measure("haru_lab:margin")
    traj = _round([-1, -1], [0.0, 0.0], [1, 1])
    traj.score_left[-1], traj.score_right[-1] = 2, 5
    assert apply_measure(margin, "haru_lab:margin", traj) == -3.0
    assert load_measure("study.learning.measures:waits_high") is waits_high
    config = ExperimentConfig.quick()
    with pytest.raises(ValueError, match="is not a function"):
        ExperimentConfig(**{**config.as_kwargs(), "measures": ("haru_lab:StayHome",)})


@pytest.mark.slow
def test_the_experiment_trains_at_the_frame_skip_haru_train_uses(tmp_path):
    """Issue 26, item 5: the experiment built EnvConfig at frame skip 4 while haru train used 1."""
    model = tmp_path / "gailhf.zip"
    args = ["train", "gailhf", "--simulate", "s1", "--steps", "64", "--eval-every", "0", "--no-progress"]
    run = subprocess.run([*HARU, *args, "--out", str(model)], capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr
    trained = json.loads(model.with_suffix(".json").read_text())["frame_skip"]
    config = ExperimentConfig.quick()
    for method in ("gail", "gailhf"):
        assert train_config(config, PLAYERS[0], method, seed=0).env.frame_skip == trained
    assert study_frame_skip() == trained


@pytest.mark.parametrize(
    ("flag", "value", "says"),
    [  # the other bad names: tests/learning/test_teacher_cli.py, in this process
        ("--measure", "haru_lab:StayHome", "is not a function"),
        ("--teacher", "no_lab:X", "cannot import module 'no_lab'"),
    ],
)
def test_a_bad_plugin_is_refused_in_one_line_before_any_run(tmp_path, flag, value, says):
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(PLUGINS), *sys.path])}
    out = tmp_path / "out"
    args = ["experiment", "preliminary", "--quick", flag, value, "--out", str(out), "--no-progress"]
    run = subprocess.run([*HARU, *args], capture_output=True, text=True, env=env, timeout=300)
    assert run.returncode == 2, (run.stdout, run.stderr)
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("haru: error: "), run.stderr
    assert repr(value) in lines[0] and says in lines[0]
    assert not out.exists()  # nothing was run
