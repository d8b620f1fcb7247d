"""The learner's fast rollout path: SB3 2.9.2's PPO rollout, the same numbers with less Python.

**Contract.** For this project's case (``Discrete`` actions, ``Box`` observations, SB3's
``MlpPolicy`` net, a plain ``RolloutBuffer``, no gSDE) a ``LeanPPO`` with a ``LeanPolicy`` over
``LeanDummyVecEnv`` (or ``vec.WorkerVecEnv``, which is made of them) gives SB3's ``PPO`` with
``MlpPolicy`` over ``DummyVecEnv`` bit for bit: the same rollout buffer (observations, actions,
rewards, episode starts, values, log-probabilities, returns, advantages), the same draws from
torch's default generator in the same order, the same infos to callbacks, and so the same
parameters after every update (``tests/learning/test_lean_ppo.py``,
``test_training_reproducible.py``, ``test_vec.py``, ``test_env_conformance.py``). What it does
is SB3's, in the same order; it only skips work that cannot change a number (argument checks on
valid inputs, module-call overhead, deep copies of arrays nobody else holds, per-step conversions
of spaces checked once).

**Which SB3.** It is written against stable-baselines3 ``SB3_VERSION`` (2.9.2): it reads and
writes SB3's internals (``RolloutBuffer``'s arrays, ``pos`` and ``full``; ``DummyVecEnv``'s
``buf_*``, ``_save_obs``, ``reset_infos``, ``_seeds``; ``ActorCriticPolicy``'s submodules).
Every entry (``LeanPPO``, ``LeanPolicy``, ``LeanDummyVecEnv``, ``NumpyActor``, and
``vec.WorkerVecEnv``) calls ``check_sb3`` first and refuses another version in one line.

**What falls back to SB3.** Anything outside the case above runs SB3's own code: another action
or observation space, gSDE or another buffer (``PPO.collect_rollouts``), a deterministic forward
or another features extractor (``ActorCriticPolicy.forward``), a training model that is no SB3
``MlpPolicy`` (``NumpyActor`` asks ``model.predict``).

**Opt-in, not bit for bit.** ``LeanPolicy.numpy_rollouts`` (``TrainConfig.numpy_rollouts``)
runs the rollout's forward in numpy (``study.game.mlp.forward``, the one numpy forward of the
project's MLPs) and draws the actions from a numpy stream of its own: the same policy, values
and log-probabilities to float32 rounding, other draws. It changes what is learned; it is off
by default.

The parts:
- ``LeanPPO``: PPO whose ``collect_rollouts`` fills the buffer row by row as
  ``RolloutBuffer.add`` does, and takes rewards set once per rollout (``RolloutRewards``);
- ``LeanPolicy``: ``MlpPolicy`` whose rollout forward runs the same torch operations without
  module calls (``lean_forward``) and ``Categorical``'s arithmetic written out (``_draw``);
- ``LeanDummyVecEnv``: ``DummyVecEnv`` without the per-step deep copies;
- ``NumpyActor``: a training model's deterministic ``predict`` of one observation in numpy
  (``train.quick_eval``), SB3's action every time (``study.game.mlp.TIE``).
The envs in worker processes (shared memory, no new numbers) are ``study.learning.vec``'s.
"""

from __future__ import annotations

import math
from typing import Protocol

import gymnasium as gym
import numpy as np
import stable_baselines3
import torch
from gymnasium import spaces
from stable_baselines3 import PPO
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.distributions import CategoricalDistribution
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.torch_layers import FlattenExtractor
from stable_baselines3.common.vec_env import DummyVecEnv
from torch import nn
from torch.distributions import Categorical

from study.game import mlp

__all__ = [
    "LeanDummyVecEnv",
    "LeanPPO",
    "LeanPolicy",
    "NumpyActor",
    "RolloutRewards",
    "SB3_VERSION",
    "check_sb3",
    "lean_forward",
    "numpy_act",
    "numpy_values",
]

SB3_VERSION = "2.9.2"  # the stable-baselines3 whose internals this module follows (module docstring)


def check_sb3(found: str | None = None) -> None:
    """Refuse, in one line, a stable-baselines3 other than the one this module was written for."""
    found = stable_baselines3.__version__ if found is None else found
    if found != SB3_VERSION:
        raise RuntimeError(
            f"stable-baselines3 {found} is installed, but haru-study's fast rollout path follows "
            f"{SB3_VERSION}'s internals (study/learning/rollout.py); pip install "
            f"stable-baselines3=={SB3_VERSION}"
        )


class RolloutRewards(Protocol):
    """Rewards set once per rollout (``adversarial.LearnedRewardVecEnv``)."""

    def start_rollout(self) -> None:
        """A rollout begins: forget the steps of one that was cut short."""

    def rollout_rewards(self) -> np.ndarray:
        """The rewards of the steps since ``start_rollout``, ``(steps, n_envs)`` float32."""


def lean_forward(sequence: nn.Sequential, x: torch.Tensor) -> torch.Tensor:
    """``sequence(x)`` bit for bit, with Linear and Tanh run as the functions their ``forward``
    calls (``F.linear``, ``torch.tanh``): on a handful of rows the module calls cost more than
    the arithmetic."""
    for m in sequence:
        if type(m) is nn.Linear:
            x = nn.functional.linear(x, m.weight, m.bias)
        elif type(m) is nn.Tanh:
            x = torch.tanh(x)
        else:
            x = m(x)
    return x


def _draw(probs: torch.Tensor) -> torch.Tensor:
    """``torch.multinomial(probs, 1, True)`` bit for bit, without its argument checks.

    For one sample per row torch draws ``q ~ Exp(1)`` for every entry from the default generator
    and takes ``argmax(probs / q)`` (its Gumbel fast path); here the same three operations run
    without the checks that only raise on invalid probabilities (these come from a softmax), and
    their ``.item()`` calls, which cost more than the draw on a few rows.
    """
    q = torch.empty_like(probs).exponential_(1)
    return torch.argmax(torch.div(probs, q), dim=-1, keepdim=True)


def numpy_act(layers: mlp.Layers, obs: np.ndarray, rng: np.random.Generator):
    """One rollout step of an actor-critic in numpy (``LeanPolicy.numpy_layers``) on a batch of
    observations: the actions drawn from the softmax by one uniform of ``rng`` per row, the values
    ``(n, 1)`` and the actions' log-probabilities, as int64, float32 and float32 arrays."""
    out = mlp.forward(layers, np.asarray(obs).reshape(len(obs), -1)).tolist()  # logits, then the value
    draws = rng.random(len(out)).tolist()
    actions, log_probs = [], []
    for row, u in zip(out, draws, strict=True):
        logits = row[:-1]
        top = max(logits)
        weights = [math.exp(x - top) for x in logits]
        total, cum, a = sum(weights), 0.0, len(weights) - 1
        for i, x in enumerate(weights):
            cum += x
            if u * total < cum:
                a = i
                break
        actions.append(a)
        log_probs.append(logits[a] - top - math.log(total))
    values = np.array([row[-1:] for row in out], np.float32)
    return np.array(actions, np.int64), values, np.array(log_probs, np.float32)


def numpy_values(layers: mlp.Layers, obs: np.ndarray) -> np.ndarray:
    """The critic's values of a batch of observations, float32 ``(n,)`` (``numpy_act``'s layers)."""
    return mlp.forward(layers, np.asarray(obs).reshape(len(obs), -1))[:, -1].astype(np.float32)


class LeanPolicy(ActorCriticPolicy):
    """SB3's ``MlpPolicy`` (``ActorCriticPolicy``) with a lean forward for discrete actions.

    ``collect_rollouts`` calls ``forward`` once per env step on all envs' observations; SB3's
    goes through some 15 module calls and a ``Categorical`` that validates its arguments. Here
    the same torch operations run in
    the same order (``obs.float()``, the flatten, each ``Linear`` as ``F.linear`` and ``Tanh`` as
    ``torch.tanh``, then ``Categorical(logits)``'s own arithmetic written out: its normalisation,
    its ``sample``'s one ``multinomial`` draw per row from the softmax, its ``log_prob``'s
    gather), so actions, values and log-probabilities are SB3's bit for bit and the torch random
    stream moves as it did. Other ``Categorical``s (``evaluate_actions``, ``predict``) are
    built without argument validation (its checks only raise on bad input, which these logits
    never are). Anything else (a deterministic forward, another action space or extractor) is
    SB3's own.

    Opt-in (``numpy_rollouts``, ``TrainConfig.numpy_rollouts``): the rollout forward in numpy on
    views of the same weights (``study.game.mlp.forward``), the action drawn from a numpy stream
    of its own: learning goes the same way (the same policy, values and log-probabilities to
    float32 rounding, PPO's update in torch as before) but not bit for bit, since numpy sums in
    its own order and the draws come from another stream.
    """

    _rng: np.random.Generator | None = None
    _numpy: tuple[int, mlp.Layers] | None = None  # (weights' version, layers)
    _tensors: list[torch.Tensor] | None = None

    def __init__(self, *args, **kwargs) -> None:
        check_sb3()
        super().__init__(*args, **kwargs)

    def numpy_rollouts(self, seed: int) -> None:
        """Run the rollout forward in numpy from now on, its draws from a stream seeded by ``seed``."""
        self._check_numpy()
        self._rng = np.random.default_rng([int(seed), 0x4E50])

    def _check_numpy(self) -> None:
        pi, vf = list(self.mlp_extractor.policy_net), list(self.mlp_extractor.value_net)
        if (
            not isinstance(self.action_dist, CategoricalDistribution)
            or [type(m) for m in pi] != [type(m) for m in vf]
            or any(type(m) is not (nn.Linear if i % 2 == 0 else nn.Tanh) for i, m in enumerate(pi))
        ):
            raise ValueError(
                "numpy rollouts need discrete actions and SB3's MlpPolicy (Linear/Tanh, the same depth "
                "for actor and critic); leave TrainConfig.numpy_rollouts off for this policy"
            )

    def _linear(self, split: bool = False):
        pi = [m for m in self.mlp_extractor.policy_net if type(m) is nn.Linear] + [self.action_net]
        vf = [m for m in self.mlp_extractor.value_net if type(m) is nn.Linear] + [self.value_net]
        return (pi, vf) if split else pi + vf

    def _numpy_layers(self) -> mlp.Layers:
        """Actor and critic as one MLP: the first layers stacked, the others and the heads block-
        diagonal, so each layer is one matmul; rebuilt when any weight has changed (its version)."""
        if self._tensors is None:
            self._tensors = [t for m in self._linear() for t in (m.weight, m.bias)]
        version = sum(t._version for t in self._tensors)
        if self._numpy is None or self._numpy[0] != version:
            pi, vf = self._linear(split=True)
            layers = []
            for k, (a, c) in enumerate(zip(pi, vf, strict=True)):
                wa, wc = a.weight.detach().numpy(), c.weight.detach().numpy()
                if k == 0:
                    w = np.concatenate([wa, wc]).T
                else:
                    w = np.zeros((wa.shape[1] + wc.shape[1], wa.shape[0] + wc.shape[0]), np.float32)
                    w[: wa.shape[1], : wa.shape[0]], w[wa.shape[1] :, wa.shape[0] :] = wa.T, wc.T
                b = np.concatenate([a.bias.detach().numpy(), c.bias.detach().numpy()])
                layers.append((np.ascontiguousarray(w), b))
            self._numpy = (version, layers)
        return self._numpy[1]

    def _numpy_forward(self, obs: torch.Tensor):
        """The rollout forward in numpy (see the class docstring): actions, values, log-probabilities."""
        actions, values, log_probs = numpy_act(self._numpy_layers(), obs.detach().numpy(), self._rng)
        return (
            torch.from_numpy(actions).reshape((-1, *self.action_space.shape)),
            torch.from_numpy(values),
            torch.from_numpy(log_probs),
        )

    def numpy_layers(self) -> mlp.Layers:
        """Actor and critic as one numpy MLP (``numpy_act``'s layers), copied: what a worker that
        collects rollouts with this policy holds (``study.learning.pipeline``)."""
        self._check_numpy()
        return [(w.copy(), b.copy()) for w, b in self._numpy_layers()]

    def _get_action_dist_from_latent(self, latent_pi: torch.Tensor):
        if isinstance(self.action_dist, CategoricalDistribution):
            logits = self.action_net(latent_pi)
            self.action_dist.distribution = Categorical(logits=logits, validate_args=False)
            return self.action_dist
        return super()._get_action_dist_from_latent(latent_pi)

    def forward(self, obs: torch.Tensor, deterministic: bool = False):
        lean = (
            not deterministic
            and isinstance(self.action_dist, CategoricalDistribution)
            and self.share_features_extractor
            and type(self.features_extractor) is FlattenExtractor
            and isinstance(self.observation_space, gym.spaces.Box)
        )
        if not lean:
            return super().forward(obs, deterministic)
        if self._rng is not None:
            return self._numpy_forward(obs)
        features = obs.float().flatten(1)  # preprocess_obs of a Box, then FlattenExtractor
        latent_pi = lean_forward(self.mlp_extractor.policy_net, features)
        latent_vf = lean_forward(self.mlp_extractor.value_net, features)
        values = nn.functional.linear(latent_vf, self.value_net.weight, self.value_net.bias)
        logits = nn.functional.linear(latent_pi, self.action_net.weight, self.action_net.bias)
        # Categorical(logits): normalised logits, probs = softmax of them, one multinomial draw per
        # row (its ``sample``), log_prob = the drawn action's normalised logit (its ``log_prob``)
        logits = logits - logits.logsumexp(dim=-1, keepdim=True)
        drawn = _draw(nn.functional.softmax(logits, dim=-1))
        log_prob = logits.gather(-1, drawn).squeeze(-1)
        return drawn.reshape((-1, *self.action_space.shape)), values, log_prob


class LeanDummyVecEnv(DummyVecEnv):
    """SB3's ``DummyVecEnv`` whose ``step_wait`` returns the same values without deep copies.

    SB3 deep-copies the observation buffer and every info dict each step. The observation here
    is a plain copy of the
    buffer; the info dicts are the envs' own, which are new every step (``PongEnv`` and
    ``Monitor`` build a fresh dict, with fresh state arrays) and never touched again here, so a
    caller may keep or change them as it could SB3's copies.
    """

    def __init__(self, env_fns) -> None:
        check_sb3()
        super().__init__(env_fns)

    def step_wait(self):
        for i in range(self.num_envs):
            obs, self.buf_rews[i], terminated, truncated, info = self.envs[i].step(self.actions[i])
            self.buf_dones[i] = terminated or truncated
            info["TimeLimit.truncated"] = truncated and not terminated
            if self.buf_dones[i]:
                info["terminal_observation"] = obs
                obs, self.reset_infos[i] = self.envs[i].reset()
            self.buf_infos[i] = info
            self._save_obs(i, obs)
        obs = self.buf_obs[None].copy() if self.keys == [None] else self._obs_from_buf()
        return obs, np.copy(self.buf_rews), np.copy(self.buf_dones), list(self.buf_infos)


class NumpyActor:
    """``model``'s deterministic ``predict`` of one observation by its actor in numpy, SB3's own
    where the two best logits lie within ``mlp.TIE``: every action is the one SB3 would choose,
    as for a loaded model (``policy_file.LoadedPolicy``, the same ``mlp`` forward). The weights
    are copied when it is made. A ``model`` that is no SB3 model (a loaded policy, a test's
    stand-in) answers through its own ``predict``."""

    def __init__(self, model) -> None:
        check_sb3()
        self.model, policy = model, getattr(model, "policy", None)  # else anything with ``predict``
        self.layers: mlp.Layers | None = None
        if not isinstance(policy, ActorCriticPolicy):
            return
        layers = list(policy.mlp_extractor.policy_net)
        if isinstance(policy.action_space, gym.spaces.Discrete) and all(
            type(m) is (nn.Linear if i % 2 == 0 else nn.Tanh) for i, m in enumerate(layers)
        ):
            self.layers = mlp.actor_layers({k: v.detach().numpy() for k, v in policy.state_dict().items()})

    @property
    def observation_space(self):
        """The model's (``players.observes_opponent`` reads it)."""
        return getattr(self.model, "observation_space", None)

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = False):
        obs = np.asarray(observation, np.float32)
        if not deterministic or self.layers is None or obs.ndim != 1:
            return self.model.predict(observation, state, episode_start, deterministic)
        action = mlp.actor_decision(self.layers, obs)
        if action is None:
            return self.model.predict(observation, state, episode_start, deterministic)
        return action, None


class LeanPPO(PPO):
    """SB3's PPO with a lean ``collect_rollouts``: the same calls in the same order (the policy's
    forward, the env's step, the callbacks, the time-limit bootstrap, the buffer's rows), so
    it trains exactly as ``PPO`` (module docstring). Callbacks get the locals SB3's callbacks
    read (``infos``, ``dones``, ``rewards``, ``new_obs``, ``actions``, ``values``,
    ``log_probs``, ``n_steps`` and the rest named in the loop).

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

    def _on_step(
        self,
        env,
        callback,
        buf,
        n_rollout_steps,
        n_steps,
        actions,
        values,
        log_probs,
        new_obs,
        rewards,
        dones,
        infos,
    ) -> bool:
        """One step's callbacks with the locals SB3's loop gives them, then the episode-info buffer;
        False when a callback stops training."""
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
        return True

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
            step = (actions, values, log_probs, new_obs, rewards, dones, infos)
            if not self._on_step(env, callback, buf, n_rollout_steps, n_steps, *step):
                return False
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
