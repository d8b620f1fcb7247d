"""Evaluation keeps capped and stalled rounds apart from scores, and measures skill the same for all."""

from __future__ import annotations

import json
from pathlib import Path

from study.game.match import MatchConfig, play_match
from study.game.players import make_player
from study.learning.evaluate import EvalConfig, evaluate, round_skill

ROOT = Path(__file__).resolve().parents[2]


def test_a_capped_round_is_reported_capped_not_scored():
    res = evaluate(make_player("s1", seed=1), "s1", EvalConfig(rounds=2, points=5, max_frames=900, seed=3))
    assert res.statuses == ["capped", "capped"]
    assert res.scores == [] and res.points  # the points are kept, but they are no score
    summary = res.summary()
    assert summary["capped"] == 2 and summary["complete"] == 0 and summary["mean_score"] is None
    json.dumps(summary, allow_nan=False)  # valid JSON: nothing measured is null, not NaN


def test_skill_counts_returns_points_and_serves_for_either_side():
    t = play_match(make_player("s1", seed=2), make_player("s2", seed=3), config=MatchConfig(points=3, seed=5))
    left, right = round_skill(t, "left"), round_skill(t, "right")
    assert (left["won"], left["lost"]) == t.final_score == (right["lost"], right["won"])
    assert left["returns"] > 0 and right["returns"] > 0
    served = [v for v in t.serves if v.side == "left"]
    assert left["serve_delays"] == [v.delay_frames for v in served]
    assert all(0 < d < 120 for d in left["serve_delays"] + right["serve_delays"])


def test_training_evaluations_play_to_the_test_rounds_cap_not_the_episodes():
    """A round that outlasts a training episode (here 60 frames: no point is that quick) is still scored."""
    from study.game.players import PolicyPlayer
    from study.learning.config import TrainConfig
    from study.learning.env import EnvConfig
    from study.learning.train import quick_eval

    model = PolicyPlayer(ROOT / "models" / "haru_ppo.zip", background=False).model
    short = TrainConfig(method="ppo", env=EnvConfig(opponents=("random",), points=1, max_frames=60))
    out = quick_eval(model, short)
    assert out["rounds"] == short.eval_rounds and out["mean_score"] is not None


def test_evaluate_json_writes_json_alone_to_stdout_with_null_where_nothing_was_measured():
    """Issue 30: the text goes to stderr, and a 1-point round has no serve to time (null, not nan)."""
    from typer.testing import CliRunner

    from study.cli import app

    model = str(ROOT / "models" / "haru_ppo.zip")
    args = ["evaluate", model, "--opponent", "s1", "--rounds", "1", "--points", "1", "--json"]
    run = CliRunner().invoke(app, args)
    assert run.exit_code == 0, run.output
    out = json.loads(run.stdout)
    assert out["rounds"] == 1 and out["serves"] == 0
    assert out["serve_delay_s"] is None and out["serves_within_2s"] is None
    assert "round 1:" in run.stderr and "no serves" in run.stderr and "nan" not in run.stderr
