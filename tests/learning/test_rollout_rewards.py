"""Rewards per rollout: one batched call after collection gives the rewards that per-step calls gave.

The learner asks ``LearnedRewardVecEnv.rollout_rewards`` once a rollout is collected; before, D
and H were called at every step, with VecNormalize scaling each step's reward. Both paths run
here side by side on the same envs, actions and feedback: the raw-feedback phase with
``match_radius`` (labels given mid-rollout), then H(s') predicting. A batched matmul sums in
another order than a 2-row one, so a reward may differ in its last float32 bit: the rewards agree
to 1e-6 relative, and the scaling itself (``ReturnNormalizer`` against VecNormalize) bit for bit.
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
from study.learning.simulated import EvaluatorConfig, SimulatedEvaluator

CONFIG = EnvConfig(opponents=("s1", "s2"), frame_skip=2, points=1, max_frames=600)
GAMMA = 0.99


def _reward_env(demos, *, per_step: bool) -> LearnedRewardVecEnv:
    states, actions = decision_pairs(demos, CONFIG.frame_skip)
    disc = DiscriminatorTrainer(observation(states), actions, DiscConfig(seed=0))
    human = HumanReward(HumanRewardConfig(threshold=60, match_radius=0.5, seed=0))
    sources = [
        SimulatedEvaluator(EvaluatorConfig(strategy="s1", rate=0.3, seed=i, delay_frames=(4, 8)))
        for i in range(2)
    ]
    venv = make_vec_env(CONFIG, n_envs=2, seed=3, subproc=False)
    normalizer = None if per_step else ReturnNormalizer(2, gamma=GAMMA)
    return LearnedRewardVecEnv(
        venv,
        discriminator=disc,
        human=human,
        sources=sources,
        credit=CreditWindow(8, 4),
        per_step=per_step,
        normalizer=normalizer,
    )


@pytest.mark.slow
def test_batched_rewards_equal_per_step_rewards_in_both_phases(s1_demos):
    per_step = _reward_env(s1_demos, per_step=True)
    stepped = VecNormalize(per_step, norm_obs=False, norm_reward=True, gamma=GAMMA)
    batched = _reward_env(s1_demos, per_step=False)
    stepped.reset()
    batched.reset()
    rng = np.random.default_rng(0)
    phases = []
    for rollout in range(4):
        batched.start_rollout()
        expected = []
        for actions in rng.integers(0, 4, (128, 2)):
            expected.append(stepped.step(actions)[1])
            _, placeholder, _, _ = batched.step(actions)
            assert np.isnan(placeholder).all()  # a learner that never asks fails loudly
        got = batched.rollout_rewards()
        np.testing.assert_allclose(got, np.stack(expected), rtol=1e-6, atol=1e-7, err_msg=str(rollout))
        assert per_step.labels_given == batched.labels_given
        phases.append(batched.human.predicting)
        for env in (per_step, batched):  # between rollouts, as AdversarialCallback does
            if len(env.human) >= env.human.config.threshold:
                env.human.fit()
    assert phases[0] is False and phases[-1] is True, phases  # both phases were compared
    assert len(batched.human) > 60 and np.count_nonzero(batched.last_rollout["human"])
    np.testing.assert_allclose(per_step.totals, batched.totals, rtol=1e-6)
    stepped.close()
    batched.close()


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
