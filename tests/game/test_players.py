"""Scripted demonstrators do what they say, measured on the real game."""

import numpy as np
import pytest

from study.game.match import MatchConfig, play_match
from study.game.players import (
    RandomPlayer,
    ScriptedConfig,
    Strategy1,
    Strategy2,
    make_player,
    predict_intercept,
)
from study.game.pong import HOME_Y, Action


def _hits(states: np.ndarray) -> np.ndarray:
    """Frames at which the own paddle returned the ball (ego dx turns positive near it)."""
    dx, x, live = states[:, 2], states[:, 0], states[:, 6] > 0
    return np.nonzero((dx[:-1] < 0) & (dx[1:] > 0) & (x[1:] < 40) & live[1:])[0] + 1


@pytest.fixture(scope="module")
def s1_vs_s2():
    cfg = ScriptedConfig(reaction_frames=4, noise=0.02, seed=11)
    return play_match(
        Strategy1(cfg), Strategy2(ScriptedConfig(seed=12)), config=MatchConfig(points=7, seed=4)
    )


def test_strategy1_goes_home_after_each_return(s1_vs_s2):
    s = s1_vs_s2.state_left
    hits = _hits(s)
    assert len(hits) >= 10
    home = []
    for h in hits:
        back = np.nonzero(s[h:, 2] < 0)[0]  # until the ball comes back
        end = h + (back[0] if len(back) else len(s) - h)
        home.append(np.abs(s[h:end, 4] - HOME_Y).min() < 8)
    assert np.mean(home) >= 0.9


def test_strategy2_keeps_still_while_the_ball_moves_away(s1_vs_s2):
    s = s1_vs_s2.state_right
    away = (s[1:, 2] > 0) & (s[1:, 6] > 0) & (s[:-1, 2] > 0)
    for h in _hits(s):  # the paddle coasts a few frames after the hit
        away[h : h + 12] = False
    moved = np.abs(np.diff(s[:, 4])) > 0.5
    assert away.sum() > 300
    assert moved[away].mean() < 0.05
    # ... whereas Strategy 1 moves (home) in those same circumstances
    t = s1_vs_s2.state_left
    away1 = (t[1:, 2] > 0) & (t[1:, 6] > 0)
    assert (np.abs(np.diff(t[:, 4])) > 0.5)[away1].mean() > 0.1


def test_strategy2_stays_where_it_hit_the_ball(s1_vs_s2):
    s = s1_vs_s2.state_right
    hits = _hits(s)
    assert len(hits) >= 10
    drift = [abs(s[h + 40, 4] - s[h + 5, 4]) for h in hits if h + 40 < len(s)]
    assert np.median(drift) < 3


@pytest.mark.parametrize("spec", ["s1", "s2"])
def test_scripted_players_serve_and_never_take_the_serve_penalty(spec):
    for seed in range(3):
        player = make_player(spec, config=ScriptedConfig(noise=0.1, reaction_frames=8, seed=seed))
        t = play_match(player, RandomPlayer(seed), config=MatchConfig(points=5, seed=seed))
        penalties = (t.reward_left == -1) & (t.reward_right == 0)
        assert not penalties.any()
        assert t.final_score[0] == 5  # it beat a random player, so it served every time


def test_a_player_that_never_serves_is_penalised():
    """The detector above can fail: a NOOP server collects the -1 serve penalties."""

    class Idle:
        name, simulated = "idle", True

        def reset(self):
            pass

        def act(self, state):
            return int(Action.NOOP)

    t = play_match(Idle(), Idle(), config=MatchConfig(points=2, seed=0, max_frames=2000))
    assert ((t.reward_left == -1) & (t.reward_right == 0)).any() or (
        (t.reward_right == -1) & (t.reward_left == 0)
    ).any()


def test_predicted_intercept_bounces_off_the_walls():
    # ball at x=100 moving left 2 px/frame and up 1 px/frame from y=10: bounces off the top
    state = np.array([100.0, 10.0, -2.0, -1.0, 80.0, 80.0, 1.0], dtype=np.float32)
    t = (100.0 - 20.0) / 2.0
    assert predict_intercept(state) == pytest.approx(abs(10.0 - t))


def test_skill_knobs_change_play():
    good = play_match(
        Strategy1(ScriptedConfig(noise=0.0, seed=1)),
        Strategy2(ScriptedConfig(seed=2)),
        config=MatchConfig(points=5, seed=1),
    )
    poor = play_match(
        Strategy1(ScriptedConfig(noise=0.5, aim_sd=10, seed=1)),
        Strategy2(ScriptedConfig(seed=2)),
        config=MatchConfig(points=5, seed=1),
    )
    margin = lambda t: t.final_score[0] - t.final_score[1]  # noqa: E731
    assert margin(good) > margin(poor)


def test_bad_player_names_and_configs_say_what_to_do():
    with pytest.raises(ValueError, match="unknown player 'x3'"):
        make_player("x3")
    with pytest.raises(ValueError, match="serve limit"):
        ScriptedConfig(serve_frames=130)


def test_policy_player_checks_files_at_once_and_reports_a_bad_model_before_the_round(tmp_path):
    import json

    from study.game.model_file import ModelFileError, file_sha256
    from study.game.players import PolicyPlayer

    with pytest.raises(ModelFileError, match="not found"):
        PolicyPlayer(tmp_path / "missing.zip")
    model = tmp_path / "broken.zip"
    model.write_bytes(b"not a zip at all")
    (tmp_path / "broken.json").write_text("{not json")
    with pytest.raises(ModelFileError, match="not valid JSON"):
        PolicyPlayer(model)
    (tmp_path / "broken.json").write_text(json.dumps({"sha256": "0" * 64}))
    with pytest.raises(ModelFileError, match="changed since it was made"):
        PolicyPlayer(model)
    (tmp_path / "broken.json").write_text(json.dumps({"sha256": file_sha256(model)}))
    player = PolicyPlayer(model, background=True)  # files check out; the slow load runs in a thread
    with pytest.raises(ModelFileError, match="could not be loaded as a PPO model"):
        player.reset()  # ... and a round's reset reports its failure before play starts


def test_policy_player_loads_at_once_by_default_and_reports_a_bad_model_then(tmp_path):
    import json

    from study.game.model_file import ModelFileError, file_sha256
    from study.game.players import PolicyPlayer

    model = tmp_path / "broken.zip"
    model.write_bytes(b"not a zip at all")
    (tmp_path / "broken.json").write_text(json.dumps({"sha256": file_sha256(model)}))
    with pytest.raises(ModelFileError, match="could not be loaded as a PPO model"):
        PolicyPlayer(model)  # no thread racing the caller's imports


def test_a_plugin_strategy_loads_by_name_and_plays(monkeypatch):
    from pathlib import Path

    from study.game.players import ScriptedPlayer, scripted_class

    monkeypatch.syspath_prepend(str(Path(__file__).resolve().parents[1] / "plugins"))
    player = make_player("haru_lab:StayHome", seed=1)
    assert isinstance(player, ScriptedPlayer) and player.simulated and player.name == "stay-home"
    traj = play_match(make_player("s1", seed=2), player, config=MatchConfig(points=1, seed=1, max_frames=400))
    assert np.abs(traj.state_right[-100:, 4] - HOME_Y).max() < 12  # it keeps to the middle
    with pytest.raises(ValueError, match="not a ScriptedPlayer subclass"):
        scripted_class("haru_lab:NotAPlayer")
    with pytest.raises(ValueError, match="has no class 'Nope'"):
        make_player("haru_lab:Nope")
    with pytest.raises(ValueError, match="package.module:Class"):
        make_player("s3")


def _flat_rally(player, hits: int) -> list[int]:
    """The player's actions while a flat ball along the top wall goes back and forth ``hits`` times."""
    actions = []
    for hit in range(hits):
        dx = -4.0 if hit % 2 else 4.0
        for x in (40.0, 80.0, 120.0):
            actions.append(player.act(np.array([x, 0.0, dx, 0.0, -1.0, -1.0, 1.0], np.float32)))
    return actions


def test_a_player_with_patience_ends_a_rally_that_never_ends_and_one_without_keeps_still():
    still = Strategy2(ScriptedConfig(reaction_frames=0, noise=0.0, aim_sd=0.0, seed=1))
    assert set(_flat_rally(still, 30)) == {int(Action.NOOP)}  # pinned at the wall, returning it flat
    tired = Strategy2(ScriptedConfig(reaction_frames=0, noise=0.0, aim_sd=0.0, patience=10, seed=1))
    acts = _flat_rally(tired, 30)
    assert set(acts[: 10 * 3]) == {int(Action.NOOP)}  # patient for 10 hits ...
    assert int(Action.DOWN) in acts[10 * 3 :]  # ... then moves to meet the ball with an edge
    with pytest.raises(ValueError, match="patience=0 must be a positive number of hits"):
        ScriptedConfig(patience=0)
