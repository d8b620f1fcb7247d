"""Work the rollout path does once: D's forward of a rollout's pairs (its rewards, then its held-out
check), and the fast path's entries each check the SB3 they were written for."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch

from study.game.pong import OBS_DIM
from study.learning.discriminator import DiscConfig, DiscriminatorTrainer


def _trainer() -> DiscriminatorTrainer:
    rng = np.random.default_rng(0)
    return DiscriminatorTrainer(
        rng.normal(size=(200, OBS_DIM)).astype(np.float32), rng.integers(0, 4, 200), DiscConfig()
    )


def _rollout(seed: int = 1):
    rng = np.random.default_rng(seed)
    return rng.normal(size=(64, OBS_DIM)).astype(np.float32), rng.integers(0, 4, 64)


def test_a_rollouts_d_forward_runs_once_and_gives_the_same_numbers(monkeypatch):
    obs, actions = _rollout()
    fresh = _trainer().heldout(obs, actions)  # a trainer that never saw the rewards' call
    d = _trainer()
    reward = d.reward(obs, actions)
    forwards = []
    lean = d.net.lean
    monkeypatch.setattr(d.net, "lean", lambda *a: forwards.append(len(a[0])) or lean(*a))
    buffer = obs.reshape(16, 4, OBS_DIM).copy()  # the rollout buffer's own copy, as gailhf passes it
    assert d.heldout(buffer.reshape(-1, OBS_DIM), actions.astype(np.float32)) == fresh
    assert forwards == [len(d.held_obs)]  # only the held-out demonstrations' forward ran
    np.testing.assert_array_equal(d.reward(obs, actions), reward)


def test_the_memo_misses_after_d_learns_or_for_other_pairs(monkeypatch):
    obs, actions = _rollout()
    d = _trainer()
    d.reward(obs, actions)
    obs[0, 0] += 1.0  # the caller's array changed after the call: not what was remembered
    forwards = []
    lean = d.net.lean
    monkeypatch.setattr(d.net, "lean", lambda *a: forwards.append(len(a[0])) or lean(*a))
    d.probability(obs, actions)
    assert forwards == [64]
    obs[0, 0] -= 1.0
    d.update(obs, actions, steps=1)  # new weights
    forwards.clear()
    after = d.reward(obs, actions)
    assert forwards == [64]  # computed again, not remembered
    with torch.no_grad():
        logits = lean(torch.as_tensor(obs), torch.eye(4)[torch.as_tensor(actions)])
    np.testing.assert_array_equal(after, torch.nn.functional.softplus(logits).numpy())


def _walk():
    class Walk(gym.Env):
        observation_space = gym.spaces.Box(-1.0, 1.0, (3,), np.float32)
        action_space = gym.spaces.Discrete(2)

        def reset(self, *, seed=None, options=None):
            return np.zeros(3, np.float32), {}

        def step(self, action):
            return np.zeros(3, np.float32), 0.0, False, False, {}

    return Walk()


@pytest.mark.parametrize("entry", ["LeanPPO", "LeanPolicy", "LeanDummyVecEnv", "NumpyActor", "WorkerVecEnv"])
def test_every_entry_of_the_fast_path_checks_the_sb3_version(monkeypatch, entry):
    import stable_baselines3

    from study.learning import rollout, vec

    make = {
        "LeanPPO": lambda: rollout.LeanPPO("MlpPolicy", "CartPole-v1"),
        "LeanPolicy": lambda: rollout.LeanPolicy(
            gym.spaces.Box(-1.0, 1.0, (3,), np.float32), gym.spaces.Discrete(2), lambda _: 0.0
        ),
        "LeanDummyVecEnv": lambda: rollout.LeanDummyVecEnv([_walk]),
        "NumpyActor": lambda: rollout.NumpyActor(object()),
        "WorkerVecEnv": lambda: vec.WorkerVecEnv([_walk, _walk], workers=2),
    }[entry]
    monkeypatch.setattr(stable_baselines3, "__version__", "2.10.0")
    with pytest.raises(RuntimeError, match=r"stable-baselines3 2\.10\.0 is installed.*rollout\.py") as err:
        make()
    assert "\n" not in str(err.value)
