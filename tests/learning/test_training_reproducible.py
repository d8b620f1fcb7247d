"""Training is reproducible on any machine, and its tolerance across CPUs still sees a real change.

Nothing here compares with a value recorded elsewhere (a pinned digest of trained floats held only
on the CPU it was recorded on). Each test compares runs made in the test itself
(``reference_runs``): the same seed twice (the same bits), two env layouts (the same bits: the
workers only step the emulator), and the same run under another of torch's kernel sets
(``ATEN_CPU_CAPABILITY``), which must agree to ``KERNEL_ATOL`` while a 10% higher learning rate or
another seed must not. To check that a refactor changes nothing that is learned, compare two
commits on one machine: ``python bench/learning_unchanged.py --baseline REV``.
"""

from __future__ import annotations

import numpy as np
import pytest
from reference_runs import _gailhf, _ppo, assert_same_within_kernels, in_other_kernels, max_difference, run

from study.game.pong import OBS_DIM
from study.learning.config import PPOConfig, TrainConfig
from study.learning.env import EnvConfig


def test_ppo_same_seed_same_bits_and_a_changed_learning_rate_is_caught():
    """512 PPO steps (one rollout, one update) twice: the same parameters, bit for bit; with the
    learning rate 10% higher they fall outside the cross-kernel tolerance."""
    first, again = run("ppo-512"), run("ppo-512")
    assert all(np.array_equal(a, b) for a, b in zip(first, again, strict=True))
    faster = _ppo(512, subproc=False, learning_rate=PPOConfig().learning_rate * 1.1)
    with pytest.raises(AssertionError):
        assert_same_within_kernels(first, faster)


@pytest.mark.slow
def test_ppo_env_workers_learn_what_in_process_envs_learn():
    """1,024 steps (two rollouts) in the default worker layout and in-process: the same bits."""
    workers, local = _ppo(1024, subproc=True), _ppo(1024, subproc=False)
    assert all(np.array_equal(a, b) for a, b in zip(workers, local, strict=True))


@pytest.mark.slow
def test_ppo_under_other_kernels_agrees_and_another_seed_does_not():
    here = run("ppo-1024-workers")
    there, _capability = in_other_kernels("ppo-1024-workers")
    assert_same_within_kernels(here, there)  # under ``capability``'s kernels
    with pytest.raises(AssertionError):
        assert_same_within_kernels(here, _ppo(1024, subproc=True, seed=1))


@pytest.mark.slow
def test_gailhf_is_reproducible_and_agrees_under_other_kernels():
    """1,536 GAILHF steps with 200 labels and H(s') predicting: twice the same bits; under other
    kernels within ``KERNEL_ATOL``; with the learning rate 10% higher, outside it."""
    from study.learning.config import IMITATION_PPO

    here, again = run("gailhf-1536"), run("gailhf-1536")
    assert all(np.array_equal(a, b) for a, b in zip(here, again, strict=True))
    there, capability = in_other_kernels("gailhf-1536")
    assert_same_within_kernels(here, there)
    faster = _gailhf(learning_rate=IMITATION_PPO.learning_rate * 1.1)
    assert max_difference(here, faster) > 5 * max_difference(here, there), capability
    with pytest.raises(AssertionError):
        assert_same_within_kernels(here, faster)


def _model(policy, n_envs: int = 2):
    from stable_baselines3 import PPO

    from study.learning.env import make_vec_env

    venv = make_vec_env(EnvConfig(points=1), n_envs=n_envs, seed=0, subproc=False)
    return PPO(policy, venv, seed=0, device="cpu", n_steps=64, policy_kwargs={"net_arch": [64, 64]})


def test_lean_policy_forward_is_sb3s_bit_for_bit():
    """Actions, values and log-probabilities, and the torch random stream after them."""
    import torch

    from study.learning.rollout import LeanPolicy

    lean, sb3 = _model(LeanPolicy), _model("MlpPolicy")
    lean.policy.load_state_dict(sb3.policy.state_dict())
    obs = torch.as_tensor(np.random.default_rng(0).uniform(-4, 4, (500, OBS_DIM)), dtype=torch.float32)
    out = []
    for model in (lean, sb3):
        torch.manual_seed(5)
        with torch.no_grad():
            rows = [model.policy(obs[i : i + 2]) for i in range(0, len(obs), 2)]
        out.append([torch.cat(parts) for parts in zip(*rows, strict=True)] + [torch.rand(3)])
    for a, b in zip(*out, strict=True):
        assert torch.equal(a, b)
    for model in (lean, sb3):
        model.env.close()


@pytest.mark.slow
def test_quick_eval_plays_sb3s_actions(monkeypatch):
    """``quick_eval``'s numpy actor picks SB3's action for random features and plays the same rounds."""
    import study.learning.train as train_module
    from study.learning.rollout import NumpyActor

    model = _model("MlpPolicy", n_envs=1)
    actor = NumpyActor(model)
    for o in np.random.default_rng(1).uniform(-4, 4, (3000, 12)).astype(np.float32):
        assert actor.predict(o, deterministic=True)[0] == model.predict(o, deterministic=True)[0]
    config = TrainConfig(method="ppo", env=EnvConfig(points=2), eval_rounds=2)
    fast = train_module.quick_eval(model, config)
    monkeypatch.setattr(train_module, "NumpyActor", lambda m: m)
    assert fast == train_module.quick_eval(model, config) and fast["rounds"] >= 1
    model.env.close()


@pytest.mark.slow
def test_numpy_rollouts_draw_from_the_policy_with_its_values():
    """The opt-in numpy forward: SB3's values and log-probabilities to float32 rounding, actions
    drawn with the policy's probabilities, the same draws from the same seed, new weights seen."""
    import torch

    from study.learning.rollout import LeanPolicy

    model = _model(LeanPolicy)
    obs = torch.as_tensor(np.random.default_rng(0).uniform(-4, 4, (2, 12)), dtype=torch.float32)
    with torch.no_grad():
        values, log_prob_of, _ = model.policy.evaluate_actions(
            obs.repeat(4, 1), torch.arange(4).repeat_interleave(2)
        )
    probs = log_prob_of.exp().reshape(4, 2).T  # (row, action)
    model.policy.numpy_rollouts(3)
    draws = []
    for _ in range(4000):
        actions, v, log_prob = model.policy(obs)
        np.testing.assert_allclose(v.numpy(), values[:2].numpy(), atol=1e-5)
        np.testing.assert_allclose(
            log_prob.numpy(), log_prob_of.reshape(4, 2).T[[0, 1], actions].numpy(), atol=1e-5
        )
        draws.append(actions.numpy())
    share = np.stack([(np.array(draws) == a).mean(axis=0) for a in range(4)], axis=1)
    np.testing.assert_allclose(share, probs.numpy(), atol=0.03)
    model.policy.numpy_rollouts(3)
    again = [model.policy(obs)[0].numpy() for _ in range(50)]
    np.testing.assert_array_equal(np.array(again), np.array(draws[:50]))
    with torch.no_grad():
        model.policy.value_net.bias += 1.0  # an in-place update, as the optimizer's
    np.testing.assert_allclose(model.policy(obs)[1].numpy(), values[:2].numpy() + 1.0, atol=1e-5)
    model.env.close()
