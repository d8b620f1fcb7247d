"""Rewards per rollout: one batched call after collection gives the rewards that per-step calls give.

The learner asks ``LearnedRewardVecEnv.rollout_rewards`` once a rollout is collected. Here the
same steps are rewarded one by one beside it: D on each step's pair, and the human reward by the
rule (each press's raw value on the steps of its window by ``CreditWindow.weights`` before H
predicts, H on each step's s' after). A batched matmul sums in another order than a 2-row one,
so a reward may differ in its last float32 bit: the rewards agree to 1e-6 relative, and the
scaling itself (``ReturnNormalizer`` against VecNormalize) bit for bit.
"""

from __future__ import annotations

import numpy as np
import pytest
from stable_baselines3.common.vec_env import VecNormalize

from study.game.feedback import CreditWindow
from study.game.pong import observation
from study.learning.adversarial import LearnedRewardVecEnv, ReturnNormalizer
from study.learning.data import decision_pairs
from study.learning.discriminator import DiscConfig, DiscriminatorTrainer
from study.learning.env import EnvConfig, make_vec_env
from study.learning.human_reward import HumanReward, HumanRewardConfig

CONFIG = EnvConfig(opponents=("s1", "s2"), frame_skip=2, points=1, max_frames=600)
GAMMA = 0.99
WINDOW = CreditWindow(8, 4)


class PressEvery:
    """A feedback source that presses at every ``every``-th poll, +0.1 and -0.1 in turn."""

    simulated = True

    def __init__(self, every: int) -> None:
        self.every, self.polls, self.presses = every, 0, []

    def poll(self, frame: int, haru_state: np.ndarray, haru_action: int) -> float | None:
        self.polls += 1
        if self.polls % self.every:
            return None
        self.presses.append((self.polls - 1, frame, 0.1 if len(self.presses) % 2 == 0 else -0.1))
        return self.presses[-1][2]


@pytest.mark.slow
def test_batched_rewards_equal_per_step_rewards_in_both_phases(s1_demos):
    states, actions = decision_pairs(s1_demos, CONFIG.frame_skip)
    disc = DiscriminatorTrainer(observation(states), actions, DiscConfig(seed=0))
    human = HumanReward(HumanRewardConfig(threshold=30, seed=0))
    sources = [PressEvery(7), PressEvery(11)]
    env = LearnedRewardVecEnv(
        make_vec_env(CONFIG, n_envs=2, seed=3, subproc=False),
        discriminator=disc,
        human=human,
        sources=sources,
        credit=WINDOW,
    )
    obs = env.reset()
    rng = np.random.default_rng(0)
    phases = []
    for rollout in range(4):
        env.start_rollout()
        for source in sources:
            source.presses.clear()
        expected_d, after, frames, ended = [], [], [], []
        for a in rng.integers(0, 4, (128, 2)):
            expected_d.append([disc.reward(obs[i : i + 1], a[i : i + 1])[0] for i in range(2)])
            obs, placeholder, dones, infos = env.step(a)
            assert np.isnan(placeholder).all()  # a learner that never asks fails loudly
            nxt = obs.copy()
            for i in np.flatnonzero(dones):
                nxt[i] = infos[i]["terminal_observation"]
            after.append(nxt)
            frames.append([(info["state_frame"], info["frame"]) for info in infos])
            ended.append(dones.copy())
        got = env.rollout_rewards()
        if human.predicting:
            h = np.stack([human.predict(x) for x in after])
        else:  # each press's value on its window's steps of this episode, by their credit
            h = np.zeros((128, 2), np.float32)
            episode = np.cumsum(np.concatenate([np.zeros((1, 2)), np.stack(ended)[:-1]]), axis=0)
            for i, source in enumerate(sources):
                f = np.array([fr[i] for fr in frames])
                for poll, frame, value in source.presses:
                    k = poll - 128 * rollout  # the step of the press
                    same = episode[:, i] == episode[k, i]
                    w = WINDOW.weights(frame, f[:, 0], f[:, 1]) * same * (np.arange(128) <= k)
                    h[:, i] += value * w
        np.testing.assert_allclose(
            got, np.float32(expected_d) + h, rtol=1e-6, atol=1e-7, err_msg=str(rollout)
        )
        phases.append(human.predicting)
        if len(human) >= human.config.threshold:  # between rollouts, as the GAILHF loop does
            human.fit()
    assert phases[0] is False and phases[-1] is True, phases  # both phases were compared
    assert np.count_nonzero(env.last_rollout["human"])
    env.close()


def test_return_normalizer_scales_as_vec_normalize_does_bit_for_bit():
    rng = np.random.default_rng(1)
    rewards = rng.normal(0.7, 0.3, (300, 3)).astype(np.float32)
    dones = rng.random((300, 3)) < 0.02
    norm = VecNormalize.__new__(VecNormalize)  # its reward path alone, without an env under it
    norm.ret_rms, norm.returns = ReturnNormalizer(3, gamma=GAMMA).ret_rms, np.zeros(3)
    norm.gamma, norm.epsilon, norm.clip_reward, norm.norm_reward = GAMMA, 1e-8, 10.0, True
    expected = []
    for r, d in zip(rewards, dones, strict=True):
        norm._update_reward(r)
        expected.append(norm.normalize_reward(r))
        norm.returns[d] = 0
    got = ReturnNormalizer(3, gamma=GAMMA)(rewards, dones)
    np.testing.assert_array_equal(got, np.stack(expected))
    assert got.dtype == np.float32
