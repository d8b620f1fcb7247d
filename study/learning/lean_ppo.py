"""``LeanPPO``: SB3's PPO whose rollout loop does the same work with less Python around it.

SB3's ``collect_rollouts`` is written for every policy and space: per env step it converts the
observation, copies every array into the buffer through ``RolloutBuffer.add`` (a ``np.array``
copy each, a tensor clone each), hands all its local variables to every callback, and checks
spaces it could check once. For the discrete actions and flat observations of this project the
loop here makes the same calls in the same order (the policy's forward, the env's step, the
callbacks, the time-limit bootstrap, the buffer's rows), so the buffer, the random draws and so
what is learned are SB3's bit for bit; anything else (gSDE, other spaces or buffers) is SB3's own
loop. Callbacks get the locals that SB3's callbacks read (``infos``, ``dones``, ``rewards``,
``new_obs``, ``actions``, ``values``, ``log_probs``, ``n_steps`` and the rest named below).
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
import stable_baselines3
import torch
from gymnasium import spaces
from stable_baselines3 import PPO
from stable_baselines3.common.buffers import RolloutBuffer

__all__ = ["LeanPPO", "RolloutRewards", "SB3_VERSION", "check_sb3"]

SB3_VERSION = "2.9.2"  # the stable-baselines3 whose rollout internals LeanPPO and LeanPolicy follow


def check_sb3(found: str | None = None) -> None:
    """Refuse, in one line, a stable-baselines3 other than the one this loop was written for."""
    found = stable_baselines3.__version__ if found is None else found
    if found != SB3_VERSION:
        raise RuntimeError(
            f"stable-baselines3 {found} is installed, but haru-study's lean rollout loop follows "
            f"{SB3_VERSION}'s internals (study/learning/lean_ppo.py); pip install "
            f"stable-baselines3=={SB3_VERSION}"
        )


class RolloutRewards(Protocol):
    """Rewards set once per rollout (``adversarial.LearnedRewardVecEnv``)."""

    def start_rollout(self) -> None:
        """A rollout begins: forget the steps of one that was cut short."""

    def rollout_rewards(self) -> np.ndarray:
        """The rewards of the steps since ``start_rollout``, ``(steps, n_envs)`` float32."""


class LeanPPO(PPO):
    """PPO with a lean rollout loop (see the module docstring); trains exactly as ``PPO``.

    ``rollout_rewards`` (a ``RolloutRewards``, None: the env's rewards) sets the rollout's rewards
    after it is collected and before its advantages: the rewards the env returned are replaced,
    and the time-limit bootstrap is added to the new ones as SB3 adds it to the env's.
    """

    rollout_rewards: RolloutRewards | None = None

    def __init__(self, *args, **kwargs) -> None:
        check_sb3()
        super().__init__(*args, **kwargs)

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "rollout_rewards"]  # the env's part, not the model's

    def _add_row(
        self,
        buf: RolloutBuffer,
        actions: np.ndarray,
        rewards: np.ndarray,
        values: torch.Tensor,
        log_probs: torch.Tensor,
    ) -> None:
        """``RolloutBuffer.add``, row for row: the step taken from ``_last_obs``."""
        pos = buf.pos
        buf.observations[pos] = self._last_obs
        buf.actions[pos] = actions
        buf.rewards[pos] = rewards
        buf.episode_starts[pos] = self._last_episode_starts
        buf.values[pos] = values.numpy().ravel()
        buf.log_probs[pos] = log_probs.numpy()
        buf.pos = pos + 1
        buf.full = buf.pos == buf.buffer_size

    def collect_rollouts(self, env, callback, rollout_buffer, n_rollout_steps: int) -> bool:
        if (
            self.use_sde
            or type(rollout_buffer) is not RolloutBuffer
            or not isinstance(self.action_space, spaces.Discrete)
            or not isinstance(self.observation_space, spaces.Box)
        ):
            if self.rollout_rewards is not None:
                raise ValueError(
                    "rewards set per rollout need LeanPPO's loop: Discrete actions, Box observations"
                )
            return super().collect_rollouts(env, callback, rollout_buffer, n_rollout_steps)
        assert self._last_obs is not None, "No previous observation was provided"
        policy, buf, n_envs = self.policy, rollout_buffer, env.num_envs
        later = self.rollout_rewards
        bootstraps: list[tuple[int, int, torch.Tensor]] = []  # (row, env, value) of time-limit ends
        policy.set_training_mode(False)
        buf.reset()
        if later is not None:
            later.start_rollout()
        callback.on_rollout_start()
        n_steps = 0
        new_obs = dones = None
        while n_steps < n_rollout_steps:
            with torch.no_grad():
                actions, values, log_probs = policy(torch.as_tensor(self._last_obs))
            actions = actions.numpy()
            new_obs, rewards, dones, infos = env.step(actions)
            self.num_timesteps += n_envs
            callback.update_locals(
                {
                    "self": self,
                    "env": env,
                    "callback": callback,
                    "rollout_buffer": buf,
                    "n_rollout_steps": n_rollout_steps,
                    "n_steps": n_steps,
                    "actions": actions,
                    "clipped_actions": actions,
                    "values": values,
                    "log_probs": log_probs,
                    "new_obs": new_obs,
                    "rewards": rewards,
                    "dones": dones,
                    "infos": infos,
                }
            )
            if not callback.on_step():
                return False
            self._update_info_buffer(infos, dones)
            n_steps += 1
            for idx in np.flatnonzero(dones):  # a time limit: bootstrap with the value, as SB3 does
                info = infos[idx]
                if info.get("terminal_observation") is not None and info.get("TimeLimit.truncated", False):
                    terminal_obs = policy.obs_to_tensor(info["terminal_observation"])[0]
                    with torch.no_grad():
                        terminal_value = policy.predict_values(terminal_obs)[0]
                    if later is not None:
                        bootstraps.append((buf.pos, int(idx), terminal_value))
                    else:
                        rewards[idx] += self.gamma * terminal_value
            self._add_row(buf, actions.reshape(n_envs, buf.action_dim), rewards, values, log_probs)
            self._last_obs = new_obs
            self._last_episode_starts = dones
        if later is not None:
            rewards = later.rollout_rewards()
            for row, idx, terminal_value in bootstraps:
                rewards[row][idx] += self.gamma * terminal_value  # SB3's own step, on the new reward
            buf.rewards[:] = rewards
        with torch.no_grad():
            values = policy.predict_values(torch.as_tensor(new_obs))
        buf.compute_returns_and_advantage(last_values=values, dones=dones)
        callback.update_locals({"values": values, "dones": dones, "new_obs": new_obs, "n_steps": n_steps})
        callback.on_rollout_end()
        return True
