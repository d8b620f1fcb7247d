"""Issue 26's rules for feedback: windowed credit, H's samples [s', r_h] with motion, GAIL as GAILHF
without labels, the anchor's fade and the critic's warm start."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from stable_baselines3.common.vec_env import DummyVecEnv

from study.game.feedback import CreditWindow
from study.game.pong import OBS_DIM, Action
from study.learning.adversarial import LearnedRewardVecEnv
from study.learning.discriminator import DiscriminatorTrainer
from study.learning.env import EnvConfig, PongEnv
from study.learning.human_reward import HumanReward, HumanRewardConfig


class PressAt:
    """A feedback source that presses +0.1 at the given frames."""

    simulated = True

    def __init__(self, frames: set[int]) -> None:
        self.frames = frames

    def poll(self, frame: int, haru_state: np.ndarray, haru_action: int) -> float | None:
        return 0.1 if frame in self.frames else None


def _run(frame_skip: int, press: int, steps: int, *, inputs: str = "next_state", action=Action.UP):
    venv = DummyVecEnv([lambda: PongEnv(EnvConfig(points=1, frame_skip=frame_skip, max_frames=4000), seed=3)])
    disc = DiscriminatorTrainer(np.zeros((4, OBS_DIM), np.float32), np.zeros(4, np.int64))
    human = HumanReward(HumanRewardConfig(threshold=10_000, inputs=inputs))
    env = LearnedRewardVecEnv(venv, discriminator=disc, human=human, sources=[PressAt({press})])
    obs = env.reset()
    env.start_rollout()
    seen = []  # (state_frame, frame, obs before, obs after)
    for k in range(steps):
        a = np.array([int(action) if k % 6 < 3 else int(Action.DOWN)])
        new, _, _, infos = env.step(a)
        seen.append((infos[0]["state_frame"], infos[0]["frame"], obs[0], new[0], int(a[0])))
        obs = new
    env.rollout_rewards()  # sets env.last_rollout
    venv.close()
    return human, env, seen


@pytest.mark.parametrize("frame_skip", [1, 4])
def test_a_press_credits_its_whole_window_by_the_density_the_same_in_both_phases(frame_skip):
    window = CreditWindow()  # 60 to 18 frames before the press
    human, env, seen = _run(frame_skip, press=100, steps=120 // frame_skip)
    starts = np.array([s[0] for s in seen])
    ends = np.array([s[1] for s in seen])
    expected = window.weights(100, starts, ends)
    credited = np.flatnonzero(expected)
    assert starts[credited[0]] <= 100 - 60 < ends[credited[0]] and starts[credited[-1]] <= 100 - 18
    assert len(credited) == (43 if frame_skip == 1 else 11)  # every step of the window, not one
    if frame_skip == 1:
        assert (expected[credited] == 1).all()  # uniform density: each frame's step at full weight
    else:
        assert 0 < expected[credited].min() < 1 == expected[credited].max()  # edge steps part-covered
    # raw phase: the press's value on those steps, by those weights
    np.testing.assert_allclose(env.last_rollout["human"][:, 0], 0.1 * expected, rtol=1e-6)
    # H's samples: the same steps, with the same weights, as one label
    assert len(human) == 1 and len(human.values) == len(credited)
    np.testing.assert_allclose(human.weights, expected[credited])
    np.testing.assert_allclose(human.values, 0.1)


def test_a_stored_sample_is_the_next_state_with_its_motion():
    human, _, seen = _run(1, press=100, steps=120)
    credited = [s for s in seen if 40 <= s[0] <= 82]
    # [s', r_h]: each sample is the observation the step led to (the env's next observation) ...
    np.testing.assert_array_equal(human.inputs, np.stack([s[3] for s in credited]))
    # ... and it carries the paddle's motion: a judgement of moving can be represented
    motion = human.inputs[:, 4]  # own_dy, the own paddle's move over the last frame
    assert (motion != 0).any() and (motion > 0).any() and (motion < 0).any()


def test_h_of_state_and_action_is_an_opt_in_departure():
    human, _, seen = _run(1, press=100, steps=120, inputs="state_action")
    credited = [s for s in seen if 40 <= s[0] <= 82]
    assert human.inputs.shape == (len(credited), OBS_DIM + 4)
    np.testing.assert_array_equal(human.inputs[:, :OBS_DIM], np.stack([s[2] for s in credited]))
    np.testing.assert_array_equal(human.inputs[:, OBS_DIM:].argmax(1), [s[4] for s in credited])
    with pytest.raises(ValueError, match="next_state or state_action"):
        HumanRewardConfig(inputs="state")


def test_held_out_accuracy_is_per_label_over_its_window():
    rng = np.random.default_rng(0)
    human = HumanReward(HumanRewardConfig(seed=0, steps_per_fit=200, lr=1e-2))
    for _ in range(60):
        x = rng.normal(size=(10, OBS_DIM)).astype(np.float32)
        value = 0.1 if rng.random() < 0.5 else -0.1
        x[:, 0] = np.sign(value) + 0.1 * rng.normal(size=10)  # the label shows in feature 0
        human.add_label(x, value, np.full(10, 0.5, np.float32))
    human.fit()
    held = human.heldout(folds=3)
    assert held["labels"] == 60 and held["samples"] == 600
    assert held["beats_majority"] and held["rank_correlation"] > 0.5


def _trainer(method: str, **changes):
    from study.learning.config import TrainConfig, defaults_for
    from study.learning.data import decision_observations, from_trajectories
    from study.learning.env import make_vec_env
    from study.learning.simulated import record_demonstrations
    from study.learning.train import build_trainer

    demos = from_trajectories(record_demonstrations("s1", rounds=1, seed=0), source="simulated")
    d = defaults_for(method)
    config = TrainConfig(
        method=method,
        steps=1024,
        seed=0,
        n_envs=2,
        subproc=False,
        env=EnvConfig(opponents=d.opponents, frame_skip=d.frame_skip, points=1, max_frames=600),
        ppo=dataclasses.replace(d.ppo, n_steps=128, batch_size=128),
        eval_every=0,
        **changes,
    )
    venv = make_vec_env(config.env, n_envs=2, seed=0, subproc=False)
    return build_trainer(venv, config, decision_observations(demos, 1), None), venv


@pytest.mark.slow
def test_gail_is_gailhf_with_no_labels_bit_for_bit():
    params = {}
    for name, method, changes in (
        ("gail", "gail", {}),
        ("silent", "gailhf", {"feedback_strategy": "s1", "feedback_budget": 0}),
    ):
        trainer, venv = _trainer(method, **changes)
        trainer.learn(1024)
        params[name] = [p.detach().clone() for p in trainer.model.policy.parameters()]
        if method == "gailhf":
            assert trainer.learner.human is not None and len(trainer.learner.human) == 0
        venv.close()
    for a, b in zip(params["gail"], params["silent"], strict=True):
        assert torch.equal(a, b)


@pytest.mark.slow
def test_the_critic_warm_start_fits_the_value_head_alone():
    from study.learning.config import BCConfig

    trainer, venv = _trainer("gail", bc=BCConfig(epochs=1, anchor_steps=0), critic_warmup=2)
    policy = trainer.model.policy

    def snapshot():
        return {n: p.detach().clone() for n, p in policy.named_parameters()}

    start = snapshot()
    trainer.learn(2 * 256)  # two rounds of 2 envs x 128 steps: the warm-up
    warm = snapshot()
    actor = [n for n in start if "value" not in n and "vf" not in n]
    critic = [n for n in start if n not in actor]
    assert actor and critic
    assert all(torch.equal(start[n], warm[n]) for n in actor)  # the policy did not move
    assert any(not torch.equal(start[n], warm[n]) for n in critic)  # the value head learned
    assert [r.critic_only for r in trainer.learner.history] == [True, True]
    trainer.learn(256)
    assert any(not torch.equal(warm[n], p) for n, p in policy.named_parameters() if n in actor)
    assert trainer.learner.history[-1].critic_only is False
    venv.close()


def test_the_opt_in_anchor_release_lets_go_where_h_has_an_opinion():
    from study.learning.gailhf import Anchor

    class FakeH:  # H's two states: not yet predicting, then an opinion on the first half of the pairs
        predicting = False

        def predict(self, x):
            return np.where(np.arange(len(x)) < len(x) // 2, -0.1, 0.0).astype(np.float32)

    pairs = (np.zeros((8, OBS_DIM), np.float32), np.zeros(8, np.int64))
    anchor = Anchor(pairs, steps=1, lr=1e-3, until=float("inf"), total=0, batch_size=8, seed=0)
    assert anchor._weights() is None  # no release opted in: every pair held alike
    h = FakeH()
    anchor.release_where_judged(h, pairs[0])
    assert anchor._weights() is None  # opted in, but H does not predict yet
    h.predicting = True
    np.testing.assert_allclose(anchor._weights().numpy(), [0, 0, 0, 0, 1, 1, 1, 1])


def test_the_opt_in_anchor_on_returns_or_between_holds_the_pairs_with_the_ball_coming_or_not():
    from study.game.pong import observation
    from study.learning.config import BCConfig
    from study.learning.gailhf import Anchor

    # ego states [ball_x, ball_y, ball_dx, ball_dy, own_y, opp_y, in_play]: coming, going away, no ball
    states = np.array(
        [[80, 50, -2, 1, 90, 90, 1], [80, 50, 2, 1, 90, 90, 1], [80, 50, -2, 1, 90, 90, 0]] * 3, np.float32
    )
    obs = observation(states)
    actions = np.arange(len(obs)) % 4
    held = Anchor(
        (obs, actions), steps=1, lr=1e-3, until=float("inf"), total=0, batch_size=4, seed=0, on="returns"
    )
    np.testing.assert_array_equal(held.obs.numpy(), obs[0::3])
    np.testing.assert_array_equal(held.actions.numpy(), actions[0::3])
    between = Anchor(
        (obs, actions), steps=1, lr=1e-3, until=float("inf"), total=0, batch_size=4, seed=0, on="between"
    )
    others = np.arange(len(obs)) % 3 != 0
    np.testing.assert_array_equal(between.obs.numpy(), obs[others])
    np.testing.assert_array_equal(between.actions.numpy(), actions[others])
    every = Anchor((obs, actions), steps=1, lr=1e-3, until=float("inf"), total=0, batch_size=4, seed=0)
    assert len(every.obs) == len(obs)
    with pytest.raises(ValueError, match="holds none"):
        Anchor(
            (obs[1:2], actions[1:2]),
            steps=1,
            lr=1e-3,
            until=1.0,
            total=10,
            batch_size=4,
            seed=0,
            on="returns",
        )
    with pytest.raises(ValueError, match="anchor_on='sometimes' unknown"):
        BCConfig(anchor_on="sometimes")
