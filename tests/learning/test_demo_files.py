"""``haru train --demos FILE``: a trajectory saved by ``haru play --save`` is learned from; others refused."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from typer.testing import CliRunner

from study.cli import app
from study.game.match import MatchConfig, play_match
from study.game.players import ScriptedConfig, Strategy1, make_player
from study.learning.data import from_trajectories, load_npz
from study.learning.simulated import EvaluatorConfig, SimulatedEvaluator

HARU = [sys.executable, "-c", "from study.cli import main; main()"]


class _Person(Strategy1):
    """Stands in for a person at the keys: the match records the right side as not simulated."""

    simulated = False


@pytest.fixture(scope="module")
def played(tmp_path_factory):
    """A short headless match saved the way ``haru play --save`` saves it, with feedback on Haru."""
    traj = play_match(
        make_player("random", seed=1),
        _Person(ScriptedConfig(seed=5)),
        config=MatchConfig(points=2, seed=2, max_frames=1500),
        feedback_sources=(SimulatedEvaluator(EvaluatorConfig(strategy="s1", rate=0.05, seed=3)),),
    )
    assert not traj.right_simulated and traj.feedback
    path = tmp_path_factory.mktemp("play") / "me.npz"
    traj.save(path)
    return traj, path


def test_a_saved_trajectory_loads_as_the_right_sides_demonstrations(played):
    traj, path = played
    demos, fb = load_npz(path)
    np.testing.assert_array_equal(demos.states, traj.state_right)
    np.testing.assert_array_equal(demos.actions, traj.action_right)
    np.testing.assert_array_equal(demos.round_starts, [0])
    assert demos.simulated is False and demos.source == str(path)
    assert len(fb.values) == len(traj.feedback) and fb.simulated
    np.testing.assert_array_equal(fb.states, np.stack([e.state for e in traj.feedback]))


def test_demonstrations_are_simulated_if_any_rounds_right_side_was(played):
    person, _ = played
    scripted = play_match(
        make_player("random", seed=2),
        Strategy1(ScriptedConfig(seed=6)),
        config=MatchConfig(points=1, seed=4, max_frames=600),
    )
    assert from_trajectories([person]).simulated is False
    assert from_trajectories([person, scripted]).simulated is True


def test_train_gailhf_from_a_played_file_through_the_cli(played, tmp_path):
    traj, path = played
    out = tmp_path / "haru_gailhf_me.zip"
    args = ["train", "gailhf", "--demos", str(path), "--steps", "256", "--n-envs", "1", "--points", "1"]
    args += ["--out", str(out), "--no-progress"]
    refused = CliRunner().invoke(app, args)  # its few labels cannot train H(s'): never a silent GAIL
    assert refused.exit_code != 0 and "needs 200 labels for H(s')" in str(refused.exception)
    run = CliRunner().invoke(app, [*args, "--feedback", "s1"])
    assert run.exit_code == 0, (run.output, run.exception)
    side = json.loads(out.with_suffix(".json").read_text())
    data = side["data"]
    assert data["demonstrations"] == str(path) and data["feedback_samples"] == len(traj.feedback) > 0
    assert (
        data["simulated"] is True
    )  # a person demonstrated, but the feedback came from a simulated evaluator
    assert side["metrics"]["bc_accuracy"] is not None


@pytest.mark.slow
def test_any_other_npz_is_refused_in_one_line(tmp_path):
    junk = tmp_path / "junk.npz"
    np.savez(junk, weights=np.zeros(3))
    with pytest.raises(ValueError, match="junk.npz is not a demonstration file: it holds weights"):
        load_npz(junk)
    bad = subprocess.run(
        [*HARU, "train", "gail", "--demos", str(junk), "--steps", "10", "--out", str(tmp_path / "m.zip")],
        capture_output=True,
        text=True,
        timeout=300,
    )
    lines = bad.stderr.strip().splitlines()
    assert bad.returncode == 2 and len(lines) == 1, bad.stderr
    assert lines[0].startswith(f"haru: error: {junk}") and "state_right" in lines[0] and "states" in lines[0]
    text = tmp_path / "notes.npz"
    text.write_text("not numpy")
    with pytest.raises(ValueError, match="notes.npz is not an .npz file"):
        load_npz(text)
