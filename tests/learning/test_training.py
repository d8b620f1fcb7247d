"""Training end to end at tiny budgets: determinism, save/load, evaluation, fidelity, the CLI."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from study.game.match import MatchConfig, play_match
from study.game.model_file import ModelFileError
from study.game.players import PolicyActor, PolicyPlayer, ScriptedConfig, Strategy1, Strategy2
from study.game.pong import observation
from study.learning.config import PPOConfig, TrainConfig
from study.learning.data import save_npz
from study.learning.env import EnvConfig
from study.learning.evaluate import EvalConfig, evaluate
from study.learning.fidelity import default_classifier, round_features
from study.learning.saved import save_model
from study.learning.train import train

HARU = [sys.executable, "-c", "from study.cli import main; main()"]


def _tiny(method: str, seed: int = 0, steps: int = 512) -> TrainConfig:
    return TrainConfig(
        method=method,
        steps=steps,
        seed=seed,
        n_envs=1,
        subproc=False,
        env=EnvConfig(points=1, max_frames=600),
        ppo=PPOConfig(n_steps=128, batch_size=64, n_epochs=2),
        feedback_strategy="s1" if method == "gailhf" else None,
        feedback_rate=0.5,
        eval_every=0,
    )


@pytest.mark.slow
@pytest.mark.parametrize("method", ["ppo", "gailhf"])
def test_fixed_seed_gives_the_same_training_curve(method, s1_demos):
    a = train(_tiny(method), s1_demos)
    b = train(_tiny(method), s1_demos)
    assert len(a.curve) >= 2
    assert a.curve == b.curve
    for pa, pb in zip(a.model.policy.parameters(), b.model.policy.parameters(), strict=True):
        np.testing.assert_array_equal(pa.detach().numpy(), pb.detach().numpy())
    if method == "gailhf":
        assert a.feedback_labels > 0 and a.feedback_labels == b.feedback_labels


def test_save_and_load_give_the_same_actions_and_a_changed_file_is_refused(tmp_path, s1_demos):
    result = train(_tiny("gail", steps=256), s1_demos)
    path = tmp_path / "haru_gail_test.zip"
    meta = save_model(result, path, name="t", data={"simulated": True}, command="test")
    side = json.loads(path.with_suffix(".json").read_text())
    assert side["sha256"] == meta["sha256"] and side["frame_skip"] == 4 and side["kind"] == "gail"
    loaded = PolicyPlayer(path)
    assert side["serve"]["source"] == "demonstrations" and min(side["serve"]["delays"]) > 0
    live = PolicyActor(result.model, 4, serve=result.config.env.serve, seed=0)
    states = s1_demos.states[::7][:200]
    for s in states:
        assert loaded.act(s) == live.act(s)
    path.write_bytes(path.read_bytes() + b"\0")
    with pytest.raises(ModelFileError, match="changed since"):
        PolicyPlayer(path)


def test_init_starts_from_the_saved_policy_and_refuses_another_net(tmp_path, s1_demos):
    first = train(_tiny("ppo", steps=128), s1_demos)
    path = tmp_path / "first.zip"
    save_model(first, path, name="first", data={}, command="test")
    config = dataclasses.replace(_tiny("ppo", steps=128), init=str(path), seed=5)
    again = train(dataclasses.replace(config, steps=1))  # one rollout of 128 steps, then one update
    fresh = train(dataclasses.replace(config, init=None, steps=1))
    start = first.model.policy.state_dict()

    def distance(result) -> float:
        return max(float((p - start[k]).abs().max()) for k, p in result.model.policy.state_dict().items())

    assert distance(again) < 0.05 < distance(fresh)  # one update from the saved weights, not seed 5's
    wide = dataclasses.replace(config, ppo=PPOConfig(net_arch=(128, 128), n_steps=128, batch_size=64))
    with pytest.raises(ValueError, match="is not this run's"):
        train(wide)


@pytest.mark.slow
def test_evaluation_scores_equal_the_games(s1_demos):
    result = train(_tiny("ppo", steps=256), s1_demos)
    haru = PolicyActor(result.model, 4)
    cfg = EvalConfig(rounds=2, points=2, max_frames=3000, seed=4)
    res = evaluate(haru, "s2", cfg, keep_trajectories=True)
    for score, traj, (own, other) in zip(res.scores, res.trajectories, res.points, strict=True):
        left, right = traj.final_score
        assert score == left - right == own - other
        assert left == int(traj.reward_left.clip(min=0).sum())
        assert right == int(traj.reward_right.clip(min=0).sum())
    # the same seeds replayed outside evaluate give the same game
    again = evaluate(haru, "s2", cfg)
    assert again.scores == res.scores
    summary = res.summary()
    assert summary["rounds"] == 2 and set(summary["strategy_fractions"]) == {"s1", "s2"}


@pytest.mark.slow
def test_fidelity_classifier_tells_the_scripted_strategies_apart():
    clf = default_classifier()
    labels = []
    for strategy, cls in (("s1", Strategy1), ("s2", Strategy2)):
        for seed in range(2):
            traj = play_match(
                cls(ScriptedConfig(reaction_frames=5, noise=0.05, seed=50 + seed)),
                Strategy1(ScriptedConfig(seed=seed)),
                config=MatchConfig(points=2, seed=60 + seed, max_frames=2500),
            )
            labels.append((strategy, clf.predict(round_features(traj.state_left))[0]))
    assert all(truth == got for truth, got in labels), labels


def test_observation_is_the_one_definition():
    state = np.array([40.0, 100.0, -1.0, 2.0, 70.0, 90.0, 1.0], np.float32)
    obs = observation(state)
    assert obs.shape == (12,) and abs(obs[6] - (100 - 70) / 16) < 1e-6  # ball below the paddle
    assert obs[4] == obs[5] == 0.0  # no frames before: the paddle is still
    # the ball meets the face (x 20) in 20 frames, 40 px lower: 140, 4.375 paddle heights, clipped
    assert obs[8] == 4.0 and obs[10] == (80 - 70) / 16
    before = state.copy()
    before[4] = 66.0
    moving = observation(state, before, before)
    assert moving[4] == 1.0 and moving[5] == 0.0  # 4 px down in the last frame
    assert abs(moving[7] - (100 - 78) / 16) < 1e-6  # the coasting paddle stops 8 px lower
    away = observation(np.array([40.0, 100.0, 1.0, 2.0, 70.0, 90.0, 1.0], np.float32))
    assert away[8] == away[6]  # a ball going away crosses nowhere: its y now
    idle = observation(np.array([80.0, 80.0, 0.0, 0.0, 50.0, 90.0, 0.0], np.float32))
    assert idle[6] == idle[8] == idle[10] == (80 - 50) / 16  # no ball: offsets to the middle


def _haru(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([*HARU, *args], capture_output=True, text=True, cwd=cwd, timeout=600)


@pytest.mark.slow
def test_cli_bad_input_gives_one_clear_line(tmp_path):
    bad = _haru("train", "ppo", "--steps", "0", "--out", str(tmp_path / "m.zip"))
    assert bad.returncode == 2 and bad.stderr.strip().startswith("haru: error: --steps 0")
    missing = _haru("evaluate", str(tmp_path / "none.zip"))
    assert missing.returncode == 2 and "not found" in missing.stderr
    nodemo = _haru("train", "gail", "--steps", "10", "--out", str(tmp_path / "m.zip"))
    assert nodemo.returncode == 2 and "needs demonstrations" in nodemo.stderr


def _cli(*args: str):
    """The ``haru`` app run in this process (same commands and options, no interpreter start-up)."""
    from typer.testing import CliRunner

    from study.cli import app

    return CliRunner().invoke(app, list(args))


@pytest.mark.slow
def test_cli_train_then_evaluate_json(tmp_path, monkeypatch, s1_demos):
    out = tmp_path / "haru_gailhf_s1.zip"
    save_npz(tmp_path / "demos.npz", s1_demos)
    args = ["train", "gailhf", "--demos", str(tmp_path / "demos.npz"), "--feedback", "s1", "--steps", "256"]
    args += ["--teacher", "mixed", "--human-weight", "0.5"]
    args += ["--seed", "0", "--n-envs", "1", "--points", "1", "--out", str(out), "--no-progress"]
    monkeypatch.setattr(sys, "argv", ["haru", *args])
    run = _cli(*args)
    assert run.exit_code == 0, (run.output, run.exception)
    side = json.loads(out.with_suffix(".json").read_text())
    assert side["data"]["simulated"] is True and side["config"]["env"]["points"] == 1
    assert "--feedback s1" in side["command"] and side["metrics"]["feedback_labels"] > 0
    assert side["config"]["teacher"] == "mixed" and side["data"]["teacher"] == "mixed"
    assert side["config"]["human"]["weight"] == 0.5 and side["config"]["credit"] == {
        "earliest": 60,
        "latest": 18,
    }
    diag = side["metrics"]["diagnostics"]
    assert 0 <= diag["discriminator"]["final"]["accuracy"] <= 1 and diag["rewards"]["human_weight"] == 0.5
    assert diag["critic"]["explained_variance_first"] <= 1 and diag["rewards"]["normalizer_scale"] > 0
    assert diag["rewards"]["disc_reward_sd_normalized"] == pytest.approx(
        diag["rewards"]["disc_reward_sd"] * diag["rewards"]["normalizer_scale"]
    )
    assert out.with_suffix(".csv").read_text().startswith("method,strategy,seed,step,episode_reward")
    ev = _cli("evaluate", str(out), "--opponent", "s2", "--rounds", "2", "--points", "1", "--json")
    assert ev.exit_code == 0, (ev.output, ev.exception)
    last = json.loads(ev.stdout)  # stdout is the JSON alone; the text went to stderr
    assert "round 1:" in ev.stderr and "round 1:" not in ev.stdout
    assert last["rounds"] == 2 and {"mean_score", "sd", "strategy_fractions"} <= set(last)
    assert abs(sum(last["strategy_fractions"].values()) - 1) < 1e-9


@pytest.mark.slow
def test_cli_ppo_epochs_and_batch_size_change_what_is_learned_and_eval_every_does_not(tmp_path):
    """--n-epochs/--batch-size reach PPO and the sidecar and change what is learned; --eval-every does not."""
    import zipfile

    def trained(name: str, *extra: str) -> tuple[dict, bytes]:
        out = tmp_path / f"{name}.zip"
        args = ["train", "ppo", "--steps", "512", "--n-envs", "2", "--points", "1", "--seed", "3"]
        run = _cli(*args, *extra, "--out", str(out), "--no-progress")
        assert run.exit_code == 0, (run.output, run.exception)
        with zipfile.ZipFile(out) as z:
            return json.loads(out.with_suffix(".json").read_text()), z.read("policy.pth")

    (default, default_weights), (tuned, tuned_weights) = (
        trained("default"),
        trained("tuned", "--n-epochs", "3", "--batch-size", "128"),
    )
    assert (default["config"]["ppo"]["n_epochs"], default["config"]["ppo"]["batch_size"]) == (4, 256)
    assert (tuned["config"]["ppo"]["n_epochs"], tuned["config"]["ppo"]["batch_size"]) == (3, 128)
    assert tuned_weights != default_weights
    # the same again, with evaluations between the rollouts: they change nothing that is learned
    again, again_weights = trained("again", "--n-epochs", "3", "--batch-size", "128", "--eval-every", "256")
    assert again_weights == tuned_weights and len(again["metrics"]["evals"]) > len(tuned["metrics"]["evals"])
    bad = _cli("train", "ppo", "--n-epochs", "0", "--out", str(tmp_path / "bad.zip"))
    assert bad.exit_code == 2 and "--n-epochs" in bad.output


@pytest.mark.slow
def test_experiment_preliminary_quick(tmp_path, monkeypatch):
    """Issue 11's command from a fresh clone (the Ray tests run the random teacher), with issue 26's
    measures: the shipped one and a plug-in (haru_lab:margin, a round's score, so its column and
    its block must repeat the scores and gailhf_vs_gail)."""
    monkeypatch.syspath_prepend(str(Path(__file__).resolve().parents[1] / "plugins"))
    measures = ["--measure", "study.learning.measures:waits_high", "--measure", "haru_lab:margin"]
    run = _cli(
        "experiment", "preliminary", "--quick", "--teacher", "skill", *measures, "--out", str(tmp_path)
    )
    assert run.exit_code == 0, (run.output, run.exception)
    scores = (tmp_path / "scores.csv").read_text().splitlines()
    assert scores[0] == "player,method,round,score,waits_high,margin"
    rows = [line.split(",") for line in scores[1:]]
    assert {r[1] for r in rows} == {"demonstrations", "gail", "gailhf"}
    assert {r[0] for r in rows} == {"S1", "P2"}
    for _, method, _, score, waits, margin in rows:
        if method == "demonstrations":
            assert waits == margin == ""  # measured on Haru's test rounds only
        else:
            assert float(margin) == int(score) and (waits == "" or 0 <= float(waits) <= 1)
    curves = (tmp_path / "curves.csv").read_text().splitlines()
    assert curves[0] == "method,strategy,seed,step,episode_reward"
    assert {tuple(line.split(",")[:2]) for line in curves[1:]} == {  # every run ended an episode
        (m, p) for m in ("gail", "gailhf") for p in ("S1", "P2")
    }
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["simulated"] is True and summary["teacher"] == "skill"
    assert (summary["frame_skip"], summary["steps"], summary["seeds"]) == (1, 1280, 1)
    assert {"mean_diff", "t", "p", "test"} <= set(summary["gailhf_vs_gail"])
    # paired over the players whose GAIL and GAILHF both finished a test round (a tiny budget's
    # rallies may all run to the frame cap)
    both = [e for e in summary["players"].values() if e["gail"] is not None and e["gailhf"] is not None]
    assert 1 <= summary["gailhf_vs_gail"]["n_players"] == len(both)
    assert set(summary["means"]) >= {"demonstrations", "gail", "gailhf"}
    assert set(summary["measures"]) == {"waits_high", "margin"}
    for block in summary["measures"].values():
        assert {"gail", "gailhf", "mean_diff", "t", "p"} <= set(block) and 1 <= block["n_players"] <= 2
    margin = summary["measures"]["margin"]
    assert margin["n_players"] == len(both)
    for method in ("gail", "gailhf"):
        assert margin[method] == pytest.approx(np.mean([p[method] for p in both]))
    assert margin["mean_diff"] == pytest.approx(summary["gailhf_vs_gail"]["mean_diff"])
    assert all(p["measures"]["margin"]["gail"] == pytest.approx(p["gail"]) for p in both)
    for side in (tmp_path / "models").glob("*.json"):  # the models were trained at the study's frame skip
        assert json.loads(side.read_text())["frame_skip"] == summary["frame_skip"]


def test_an_early_error_leaves_no_env_workers(monkeypatch, s1_demos):
    import study.learning.train as train_module
    from study.learning.data import Demonstrations

    made = []

    def spy(*args, **kwargs):
        made.append(real(*args, **kwargs))
        return made[-1]

    real = train_module.make_vec_env
    monkeypatch.setattr(train_module, "make_vec_env", spy)
    short = Demonstrations(s1_demos.states[:3], s1_demos.actions[:3], np.array([0]))
    with pytest.raises(ValueError, match="shorter than one frame_skip window"):
        train(_tiny("gail"), short)
    assert made == []  # the demonstrations are checked before any worker starts
    bad = dataclasses.replace(_tiny("gailhf"), n_envs=2, subproc=True, feedback_strategy="s9")
    with pytest.raises(ValueError, match="unknown strategy 's9'"):
        train(bad, s1_demos)
    (venv,) = made
    assert venv.closed and not any(proc.is_alive() for proc in venv.processes)


def test_one_name_for_an_in_memory_policy_player():
    import study.learning.train as train_module

    assert not hasattr(train_module, "ModelPlayer")  # use study.game.players.PolicyActor


def test_periodic_evaluations_are_ten_a_run_at_most_every_10000_steps():
    assert TrainConfig(steps=300_000).eval_interval() == 30_000
    assert TrainConfig(steps=20_000).eval_interval() == 10_000
    assert TrainConfig(steps=300_000, eval_every=5_000).eval_interval() == 5_000
    assert TrainConfig(steps=300_000, eval_every=0).eval_interval() == 0


def test_for_method_is_the_methods_defaults_under_what_is_given():
    from study.learning.config import IMITATION_PPO, defaults_for

    for method in ("gail", "gailhf", "ppo"):
        d = defaults_for(method)
        plain = TrainConfig.for_method(method)
        assert (plain.env.opponents, plain.env.frame_skip, plain.ppo) == (d.opponents, d.frame_skip, d.ppo)
        assert plain.env.points == EnvConfig().points and plain.steps == TrainConfig().steps
    given = TrainConfig.for_method(
        "gail",
        env={"opponents": ("s2",), "frame_skip": None},
        ppo={"n_epochs": 9, "batch_size": None},
        seed=3,
    )
    assert (given.env.opponents, given.env.frame_skip, given.seed) == (("s2",), 1, 3)
    assert given.ppo == dataclasses.replace(IMITATION_PPO, n_epochs=9)
    with pytest.raises(ValueError, match="unknown method 'bc'"):
        TrainConfig.for_method("bc")


def test_a_preset_sits_over_the_methods_defaults_and_under_what_is_given():
    from study.learning.config import PRESETS, BCConfig
    from study.learning.human_reward import HumanRewardConfig

    teachable = PRESETS["teachable"]
    c = TrainConfig.for_method("gailhf", preset="teachable")
    assert c.preset == "teachable" and TrainConfig.for_method("gailhf").preset is None
    assert {k: getattr(c.ppo, k) for k in teachable.ppo} == dict(teachable.ppo)
    assert c.ppo.net_arch == TrainConfig.for_method("gailhf").ppo.net_arch  # the rest: the method's
    assert c.bc == BCConfig(**teachable.bc) and c.human == HumanRewardConfig(**teachable.human)
    assert c.bc != BCConfig() and c.human != HumanRewardConfig()
    given = TrainConfig.for_method("gail", preset="teachable", ppo={"learning_rate": 5e-4}, bc=None)
    assert given.ppo.learning_rate == 5e-4 and given.ppo.ent_coef == teachable.ppo["ent_coef"]
    assert given.bc is None
    with pytest.raises(ValueError, match="preset 'loud' unknown; use one of teachable"):
        TrainConfig.for_method("gailhf", preset="loud")
    with pytest.raises(ValueError, match="is for gail and gailhf"):
        TrainConfig.for_method("ppo", preset="teachable")
