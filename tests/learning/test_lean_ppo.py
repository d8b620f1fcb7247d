"""``LeanPPO`` trains exactly as SB3's ``PPO``: the same parameters after the same rollouts, and
SB3's own loop wherever its lean one does not apply."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import DummyVecEnv

from study.learning.rollout import LeanPolicy, LeanPPO


class _Walk(gym.Env):
    """A 1-d walk with a time limit: rewards, episode ends and truncations (the bootstrap) all occur."""

    def __init__(self, box_actions: bool = False, seed: int = 0) -> None:
        self.observation_space = gym.spaces.Box(-10.0, 10.0, (3,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (1,)) if box_actions else gym.spaces.Discrete(3)
        self.rng = np.random.default_rng(seed)
        self.x, self.t = 0.0, 0

    def _obs(self):
        return np.array([self.x, self.t / 20.0, self.rng.normal()], np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.x, self.t = 0.0, 0
        return self._obs(), {}

    def step(self, action):
        move = (
            float(np.asarray(action).reshape(-1)[0])
            if isinstance(self.action_space, gym.spaces.Box)
            else action - 1
        )
        self.x += move
        self.t += 1
        terminated = abs(self.x) >= 4
        return self._obs(), float(self.x > 0) - 0.1, terminated, self.t >= 15 and not terminated, {}


class _Infos(BaseCallback):
    """Counts the infos callbacks see (what ``train._CurveCallback`` reads)."""

    def __init__(self) -> None:
        super().__init__()
        self.seen = 0

    def _on_step(self) -> bool:
        self.seen += len(self.locals["infos"])
        return True


def _trained(cls, box_actions: bool = False):
    env = DummyVecEnv([lambda i=i: _Walk(box_actions, seed=i) for i in range(2)])
    policy = "MlpPolicy" if box_actions else LeanPolicy
    model = cls(policy, env, n_steps=32, batch_size=32, n_epochs=2, seed=3, device="cpu")
    infos = _Infos()
    model.learn(total_timesteps=192, callback=infos)
    params = [p.detach().clone() for p in model.policy.state_dict().values()]
    return params, model.rollout_buffer, infos.seen


def test_lean_ppo_learns_exactly_what_ppo_learns():
    torch.set_num_threads(1)
    ours, our_buffer, our_infos = _trained(LeanPPO)
    sb3, sb3_buffer, sb3_infos = _trained(PPO)
    assert all(torch.equal(a, b) for a, b in zip(ours, sb3, strict=True))
    for name in ("observations", "actions", "rewards", "episode_starts", "values", "log_probs", "returns"):
        assert np.array_equal(getattr(our_buffer, name), getattr(sb3_buffer, name)), name
    assert our_infos == sb3_infos == 192


def test_other_action_spaces_take_sb3s_own_loop():
    ours, _, _ = _trained(LeanPPO, box_actions=True)
    sb3, _, _ = _trained(PPO, box_actions=True)
    assert all(torch.equal(a, b) for a, b in zip(ours, sb3, strict=True))


def test_another_stable_baselines3_is_refused_in_one_line(monkeypatch):
    import stable_baselines3

    from study.learning import rollout

    rollout.check_sb3()  # the pinned one passes
    with pytest.raises(RuntimeError, match=r"stable-baselines3 2\.10\.0 is installed.*==2\.9\.2") as err:
        rollout.check_sb3("2.10.0")
    assert "\n" not in str(err.value)
    monkeypatch.setattr(stable_baselines3, "__version__", "2.10.0")
    with pytest.raises(RuntimeError, match="2.10.0"):
        rollout.LeanPPO("MlpPolicy", "CartPole-v1")
