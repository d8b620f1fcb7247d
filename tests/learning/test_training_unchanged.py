"""Faster training learns the same (issue 14): fixed-seed runs end in the same parameters.

Each expected digest was recorded from the code at commit 40f4c22, before the learner's
per-step path was made lean (the local env share, the lean policy forward, D's reward and
updates, the BC anchor): a sha256 (first 16 hex digits) over the bytes of every tensor of
the policy's ``state_dict`` after a short run, and over its learning curve. PPO runs with the
default worker layout; GAILHF in-process with a simulated evaluator pressing at every poll,
so its 200 labels are given and H(s') takes over within the run (raw feedback, D's updates
with gradient penalty, H's fits, the BC anchor and VecNormalize are all in it).
"""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from study.learning.config import IMITATION_PPO, BCConfig, PPOConfig, TrainConfig
from study.learning.env import EnvConfig
from study.learning.train import train


def digest(*arrays) -> str:
    h = hashlib.sha256()
    for a in arrays:
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()[:16]


def params(model) -> list[np.ndarray]:
    return [v.detach().cpu().numpy() for v in model.policy.state_dict().values()]


@pytest.mark.slow
def test_ppo_with_env_workers_is_unchanged():
    """1,024 PPO steps (two rollouts and updates) on 2 envs in the default worker layout."""
    config = TrainConfig(
        method="ppo",
        steps=1024,
        seed=0,
        n_envs=2,
        env=EnvConfig(opponents=("s1",), frame_skip=4),
        ppo=PPOConfig(),
        eval_every=0,
    )
    result = train(config, None)
    assert digest(*params(result.model)) == "b6426cb5bf8d1f0f"
    assert digest(np.array(result.curve, float)) == "4e22e25794111e48"


@pytest.mark.slow
def test_gailhf_is_unchanged(s1_demos):
    """1,536 GAILHF steps (three rollouts) at frame skip 1 against s1/s2, 2 envs in-process."""
    config = TrainConfig(
        method="gailhf",
        steps=1536,
        seed=0,
        n_envs=2,
        subproc=False,
        env=EnvConfig(opponents=("s1", "s2"), frame_skip=1),
        ppo=IMITATION_PPO,
        bc=BCConfig(epochs=2),
        feedback_strategy="s1",
        feedback_rate=1.0,
        eval_every=0,
    )
    result = train(config, s1_demos)
    assert result.feedback_labels == 200 and result.diagnostics["human_reward"]["predicting"]
    assert digest(*params(result.model)) == "722124afc4a816ba"


def _model(policy, n_envs: int = 2):
    from stable_baselines3 import PPO

    from study.learning.env import make_vec_env

    venv = make_vec_env(EnvConfig(points=1), n_envs=n_envs, seed=0, subproc=False)
    return PPO(policy, venv, seed=0, device="cpu", n_steps=64, policy_kwargs={"net_arch": [64, 64]})


def test_lean_policy_forward_is_sb3s_bit_for_bit():
    """Actions, values and log-probabilities, and the torch random stream after them."""
    import torch

    from study.learning.lean_policy import LeanPolicy

    lean, sb3 = _model(LeanPolicy), _model("MlpPolicy")
    lean.policy.load_state_dict(sb3.policy.state_dict())
    obs = torch.as_tensor(np.random.default_rng(0).uniform(-4, 4, (500, 12)), dtype=torch.float32)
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
    from study.learning.lean_policy import NumpyActor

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

    from study.learning.lean_policy import LeanPolicy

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
