"""The learner's lean policy path: the same numbers as SB3's, with fewer calls around them.

``LeanPolicy`` is SB3's ``MlpPolicy`` with the per-step forward of ``collect_rollouts`` made
lean, and ``lean_forward`` runs a small ``Sequential`` without module calls: the same numbers
bit for bit and the same random draws, in a fraction of the time. ``NumpyActor`` answers a
training model's deterministic ``predict`` (``train.quick_eval``) in numpy with SB3's actions.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.distributions import CategoricalDistribution
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.torch_layers import FlattenExtractor
from torch import nn
from torch.distributions import Categorical

from study.game.policy_file import actor_decision

__all__ = ["LeanPolicy", "NumpyActor", "lean_forward"]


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


class LeanPolicy(ActorCriticPolicy):
    """SB3's ``MlpPolicy`` (``ActorCriticPolicy``) with a lean forward for discrete actions.

    ``collect_rollouts`` calls ``forward`` once per env step on all envs' observations; SB3's
    goes through some 15 module calls and a ``Categorical`` that validates its arguments, about
    1 ms on this project's 2-core machine for a 64x64 net. Here the same torch operations run in
    the same order (``obs.float()``, the flatten, each ``Linear`` as ``F.linear`` and ``Tanh`` as
    ``torch.tanh``, then ``Categorical(logits)``'s own arithmetic written out: its normalisation,
    its ``sample``'s one ``multinomial`` draw per row from the softmax, its ``log_prob``'s
    gather), so actions, values and log-probabilities are SB3's bit for bit and the torch random
    stream moves as it did. Other ``Categorical``s (``evaluate_actions``, ``predict``) are
    built without argument validation (its checks only raise on bad input, which these logits
    never are). Anything else (a deterministic forward, another action space or extractor) is
    SB3's own.

    Opt-in (``numpy_rollouts``, ``TrainConfig.numpy_rollouts``): the rollout forward in numpy on
    views of the same weights, the action drawn from a numpy stream of its own. Some 15 torch
    calls of tens of microseconds each become a few numpy calls of a few: learning goes the same
    way (the same policy, values and log-probabilities to float32 rounding, PPO's update in
    torch as before) but not bit for bit, since numpy sums in its own order and the draws come
    from another stream.
    """

    _rng: np.random.Generator | None = None
    _numpy: tuple[int, list[tuple[np.ndarray, np.ndarray]]] | None = None  # (weights' version, layers)
    _tensors: list[torch.Tensor] | None = None

    def numpy_rollouts(self, seed: int) -> None:
        """Run the rollout forward in numpy from now on, its draws from a stream seeded by ``seed``."""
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
        self._rng = np.random.default_rng([int(seed), 0x4E50])

    def _linear(self, split: bool = False):
        pi = [m for m in self.mlp_extractor.policy_net if type(m) is nn.Linear] + [self.action_net]
        vf = [m for m in self.mlp_extractor.value_net if type(m) is nn.Linear] + [self.value_net]
        return (pi, vf) if split else pi + vf

    def _numpy_layers(self) -> list[tuple[np.ndarray, np.ndarray]]:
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
        layers = self._numpy_layers()
        h = obs.detach().numpy().reshape(len(obs), -1)
        for w, b in layers[:-1]:
            h = np.tanh(h @ w + b)
        w, b = layers[-1]
        out = (h @ w + b).tolist()  # per row: the action logits, then the value
        draws = self._rng.random(len(out)).tolist()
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
        return (
            torch.from_numpy(np.array(actions, np.int64)).reshape((-1, *self.action_space.shape)),
            torch.from_numpy(values),
            torch.from_numpy(np.array(log_probs, np.float32)),
        )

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


class NumpyActor:
    """``model``'s deterministic ``predict`` of one observation by its actor in numpy (tens of
    microseconds, against about a millisecond through SB3), SB3's own where the two best logits lie
    within ``policy_file.TIE``: every action is the one SB3 would choose, as for a loaded model
    (``policy_file.LoadedPolicy``). The weights are copied when it is made. A ``model`` that is no
    SB3 model (a loaded policy, a test's stand-in) answers through its own ``predict``."""

    def __init__(self, model) -> None:
        self.model, policy = model, getattr(model, "policy", None)  # else anything with ``predict``
        self.layers = None
        if not isinstance(policy, ActorCriticPolicy):
            return
        layers = list(policy.mlp_extractor.policy_net)
        if isinstance(policy.action_space, gym.spaces.Discrete) and all(
            type(m) is (nn.Linear if i % 2 == 0 else nn.Tanh) for i, m in enumerate(layers)
        ):
            linear = [m for m in layers if type(m) is nn.Linear] + [policy.action_net]
            self.layers = [
                (m.weight.detach().numpy().T.copy(), m.bias.detach().numpy().copy()) for m in linear
            ]

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = False):
        obs = np.asarray(observation, np.float32)
        if not deterministic or self.layers is None or obs.ndim != 1:
            return self.model.predict(observation, state, episode_start, deterministic)
        action = actor_decision(self.layers, obs)
        if action is None:
            return self.model.predict(observation, state, episode_start, deterministic)
        return action, None
