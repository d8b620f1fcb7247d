"""The opt-in 13th observation feature, the opponent paddle's offset (issue 26, item 6): the env, D,
H and the demonstrations all see it, a model made with it says so and is played with it, and a
model's file and sidecar must agree on it."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from study.game.feedback import CreditWindow
from study.game.match import MatchConfig, play_match
from study.game.model_file import ModelFileError
from study.game.players import PolicyActor, PolicyPlayer, make_player, observes_opponent
from study.game.pong import OBS_DIM, PADDLE_HEIGHT, observation
from study.learning.config import PPOConfig, TrainConfig
from study.learning.data import decision_observations, feedback_samples
from study.learning.env import EnvConfig, PongEnv
from study.learning.human_reward import HumanReward
from study.learning.rollout import NumpyActor
from study.learning.saved import save_model
from study.learning.train import train


def test_the_opponent_feature_is_the_offset_appended_to_the_twelve():
    t = play_match(make_player("s1", seed=1), make_player("s2", seed=2), config=MatchConfig(points=1, seed=0))
    s = t.state_left
    plain = observation(s[2:], s[1:-1], s[:-2])
    both = observation(s[2:], s[1:-1], s[:-2], opponent=True)
    assert plain.shape[1] == OBS_DIM and both.shape[1] == OBS_DIM + 1
    np.testing.assert_array_equal(both[:, :OBS_DIM], plain)
    np.testing.assert_allclose(
        both[:, OBS_DIM], np.clip((s[2:, 5] - s[2:, 4]) / PADDLE_HEIGHT, -4, 4), rtol=1e-6
    )
    assert np.ptp(both[:, OBS_DIM]) > 1  # the opponent moves against the own paddle
    for i in range(0, len(both), 17):  # one state on scalars is the batch row, bit for bit
        one = observation(s[i + 2], s[i + 1], s[i], opponent=True)
        assert one.tobytes() == both[i].tobytes(), i


def test_the_env_observes_the_opponent_only_when_asked():
    plain, seen = PongEnv(EnvConfig(), seed=3), PongEnv(EnvConfig(observe_opponent=True), seed=3)
    a, _ = plain.reset(seed=3)
    b, info = seen.reset(seed=3)
    assert plain.observation_space.shape == (OBS_DIM,) and seen.observation_space.shape == (OBS_DIM + 1,)
    for k in range(60):
        np.testing.assert_array_equal(b[:OBS_DIM], a)
        assert b[OBS_DIM] == np.float32(np.clip((info["state"][5] - info["state"][4]) / PADDLE_HEIGHT, -4, 4))
        assert seen.observation_space.contains(b)
        a, *_ = plain.step(k % 4)
        b, _, _, _, info = seen.step(k % 4)
        info = {"state": info["next_state"]}


def test_demonstrations_and_h_samples_carry_the_feature(s1_demos):
    obs, actions = decision_observations(s1_demos, 1, opponent=True)
    plain, same = decision_observations(s1_demos, 1)
    assert obs.shape[1] == OBS_DIM + 1 and np.array_equal(actions, same)
    np.testing.assert_array_equal(obs[:, :OBS_DIM], plain)
    human = HumanReward(obs_dim=OBS_DIM + 1)
    states, keys = s1_demos.states[:300], s1_demos.actions[:300]
    (press,) = feedback_samples(states, keys, [(200, 0.1)], CreditWindow(), human.features, opponent=True)
    assert press.inputs.shape[1] == OBS_DIM + 1 and len(press.inputs) == len(press.weights) > 1
    human.add_label(press.inputs, press.value, press.weights)
    human.add_states(states[:5], np.full(5, 0.1, np.float32))
    assert human.inputs.shape == (len(press.inputs) + 5, OBS_DIM + 1)
    with pytest.raises(ValueError):
        HumanReward().add(obs[:3], np.zeros(3, np.float32))  # a 12-wide H refuses 13-wide rows


def _tiny(**env) -> TrainConfig:
    return TrainConfig(
        method="gail",
        steps=256,
        n_envs=1,
        subproc=False,
        env=EnvConfig(points=1, max_frames=600, **env),
        ppo=PPOConfig(n_steps=128, batch_size=64, n_epochs=2),
        eval_every=0,
    )


def test_a_model_made_with_the_feature_is_played_with_it_and_its_sidecar_must_agree(tmp_path, s1_demos):
    result = train(_tiny(observe_opponent=True), s1_demos)
    assert result.model.observation_space.shape == (OBS_DIM + 1,)
    path = tmp_path / "watcher.zip"
    save_model(result, path, name="watcher", data={"simulated": True}, command="test")
    side = json.loads(path.with_suffix(".json").read_text())
    assert side["config"]["env"]["observe_opponent"] is True
    loaded = PolicyPlayer(path)
    assert observes_opponent(loaded.model)
    live = PolicyActor(result.model, 4, serve=result.config.env.serve, seed=0)
    fast = PolicyActor(NumpyActor(result.model), 4, serve=result.config.env.serve, seed=0)  # quick_eval's
    for s in s1_demos.states[::7][:200]:
        assert loaded.act(s) == live.act(s) == fast.act(s)
    t = play_match(PolicyPlayer(path), make_player("s1", seed=1), config=MatchConfig(points=1, seed=0))
    assert t.status == "complete"
    side["config"]["env"]["observe_opponent"] = False  # the zip's sha256 still holds: only the sidecar lies
    path.with_suffix(".json").write_text(json.dumps(side))
    with pytest.raises(ModelFileError, match="observe_opponent disagrees with its 13 input features"):
        PolicyPlayer(path)
    plain = train(dataclasses.replace(_tiny(), steps=128), s1_demos)
    assert not observes_opponent(plain.model) and plain.model.observation_space.shape == (OBS_DIM,)
    side["config"]["env"]["observe_opponent"] = True
    path.with_suffix(".json").write_text(json.dumps(side))
    with pytest.raises(ValueError, match="was trained with --observe-opponent; train this run so too"):
        train(dataclasses.replace(_tiny(), init=str(path)), s1_demos)
