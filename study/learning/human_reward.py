"""The human reward: a buffer of feedback samples [s', r_h] and the network H(s') fitted to it.

H is fitted by mean-squared error on random mini-batches (the paper's eq. 1),
``L = 1/n sum (r_h - H(s'))^2``, where ``s'`` is Haru's ego state at the labelled frame
(``pong.observation`` features). While the buffer holds fewer than ``threshold``
samples (200 in the paper) the raw feedback given at a step is the human reward of
that step; from then on H's prediction is, at every step. ``weight`` scales the human
reward against D's (``r = r_D + weight * r_h``; 1 in the paper, where r_h is simply added).

Live teaching's labels judge states of the rounds in the window, not the training envs'
steps, so before the switch they are applied as raw feedback to the steps they judged by
``match_radius``: a step whose features lie within that distance of a labelled s' gets
that label's value (the nearest one's), every other step 0.

``heldout`` measures H on labels it was not fitted on: contiguous folds of the buffer
(labels close in time are alike), a fresh H fitted on the rest with the same schedule.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import scipy.stats
import torch
from torch import nn

from study.game.pong import OBS_DIM, STATE_DIM, observation
from study.learning.lean_policy import lean_forward

__all__ = ["HumanRewardConfig", "HumanRewardNet", "HumanReward"]


@dataclass(frozen=True, slots=True)
class HumanRewardConfig:
    """Size, schedule and switch point of the human reward."""

    threshold: int = 200  # samples needed before H's prediction replaces raw feedback
    hidden: int = 32
    lr: float = 1e-3
    batch_size: int = 64
    steps_per_fit: int = 50  # mini-batch updates each time H is fitted
    weight: float = 1.0  # the human reward's weight relative to D's reward (r = r_D + weight * r_h)
    match_radius: float | None = None  # before the switch: a step this close to a labelled s' gets its value
    seed: int = 0

    def __post_init__(self) -> None:
        if self.threshold < 1:
            raise ValueError(f"threshold={self.threshold} must be at least 1 sample")
        if not self.weight >= 0:
            raise ValueError(f"human reward weight={self.weight} must be >= 0 (1: the paper's plain sum)")
        if self.match_radius is not None and not self.match_radius > 0:
            raise ValueError(f"match_radius={self.match_radius} must be a positive feature distance")


class HumanRewardNet(nn.Module):
    """H(s'): predicted human reward of an observation (``inputs`` features wide)."""

    def __init__(self, hidden: int = 32, inputs: int = OBS_DIM) -> None:
        super().__init__()
        self.net = nn.Sequential(
            nn.Linear(inputs, hidden), nn.Tanh(), nn.Linear(hidden, hidden), nn.Tanh(), nn.Linear(hidden, 1)
        )

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.net(obs).squeeze(-1)


class HumanReward:
    """Feedback buffer plus H, with the raw-then-predicted switch."""

    def __init__(self, config: HumanRewardConfig | None = None) -> None:
        self.config = config or HumanRewardConfig()
        torch.manual_seed(self.config.seed)
        self.rng = np.random.default_rng(self.config.seed)
        self.net = HumanRewardNet(self.config.hidden)
        # foreach: one kernel per step for all parameters, the same numbers as the per-tensor loop
        self.opt = torch.optim.Adam(self.net.parameters(), lr=self.config.lr, foreach=True)
        self.states = np.zeros((0, STATE_DIM), np.float32)
        self.values = np.zeros(0, np.float32)
        self.fits = 0
        self.fit_steps = 0  # mini-batch updates taken in all
        self.fitted_at = 0  # buffer size at the last fit
        self._label_obs: np.ndarray | None = None  # the labelled states' features (``matched``)

    def __len__(self) -> int:
        return len(self.values)

    @property
    def predicting(self) -> bool:
        """True once the buffer has reached the threshold and H has been fitted on it."""
        return self.fitted_at >= self.config.threshold

    def add(self, states: np.ndarray, values: np.ndarray) -> None:
        """Append feedback samples (ego states and their +0.1/-0.1 values)."""
        s = np.asarray(states, np.float32).reshape(-1, STATE_DIM)
        v = np.asarray(values, np.float32).reshape(-1)
        if len(s) != len(v):
            raise ValueError(f"{len(s)} feedback states but {len(v)} values")
        self.states = np.concatenate([self.states, s])
        self.values = np.concatenate([self.values, v])
        self._label_obs = None

    def fit(self, steps: int | None = None) -> float:
        """Mini-batch MSE updates of H on the buffer (eq. 1); the mean loss (nan if empty)."""
        if len(self) == 0:
            return float("nan")
        if self._label_obs is None:
            self._label_obs = observation(self.states)
        obs = torch.as_tensor(self._label_obs)
        vals = torch.as_tensor(self.values)
        net = self.net.net if type(self.net) is HumanRewardNet else None  # its layers, called as functions
        losses = []
        for _ in range(self.config.steps_per_fit if steps is None else steps):
            idx = torch.as_tensor(self.rng.integers(0, len(self), min(self.config.batch_size, len(self))))
            pred = self.net(obs[idx]) if net is None else lean_forward(net, obs[idx]).squeeze(-1)
            loss = ((vals[idx] - pred) ** 2).mean()
            self.opt.zero_grad()
            loss.backward()
            self.opt.step()
            losses.append(loss.detach())
        losses = [float(x) for x in losses]  # one conversion at the end, not a sync per step
        self.fits += 1
        self.fit_steps += len(losses)
        self.fitted_at = len(self)
        return float(np.mean(losses))

    @torch.no_grad()
    def predict(self, states: np.ndarray) -> np.ndarray:
        """H(s') for ego states."""
        obs = torch.as_tensor(observation(np.asarray(states, np.float32).reshape(-1, STATE_DIM)))
        return self.net(obs).numpy().astype(np.float32)

    def heldout(self, *, folds: int = 5, max_steps: int = 1000) -> dict:
        """H's accuracy on held-out labels by ``folds``-fold cross-validation ({} under 2 labels a fold).

        Each fold is a contiguous block of the buffer; a fresh H (this config, seed + fold) is
        fitted on the rest for as many mini-batch steps as this H took (at least one fit's,
        at most ``max_steps``). ``accuracy``: the share of held-out labels whose sign H
        predicts; ``majority``: the share of the commoner label (what a constant guess gets);
        ``beats_majority``: accuracy above it; ``rank_correlation``: Spearman's between the
        held-out predictions and the labels (None when either is constant).
        """
        n = len(self)
        if n < 2 * folds:
            return {}
        steps = int(min(max(self.fit_steps, self.config.steps_per_fit), max_steps))
        bounds = np.linspace(0, n, folds + 1).astype(int)
        right, sq = 0, 0.0
        predictions = np.zeros(n, np.float32)
        torch_state = torch.get_rng_state()  # a fold's seeding must not move the caller's torch stream
        for k in range(folds):
            test = np.zeros(n, bool)
            test[bounds[k] : bounds[k + 1]] = True
            fold = HumanReward(dataclasses.replace(self.config, seed=self.config.seed + 1 + k))
            fold.add(self.states[~test], self.values[~test])
            fold.fit(steps)
            pred = predictions[test] = fold.predict(self.states[test])
            right += int((np.sign(pred) == np.sign(self.values[test])).sum())
            sq += float(((pred - self.values[test]) ** 2).sum())
        torch.set_rng_state(torch_state)
        positive = float((self.values > 0).mean())
        majority = max(positive, 1.0 - positive)
        constant = np.ptp(predictions) == 0 or np.ptp(self.values) == 0
        rank = None if constant else float(scipy.stats.spearmanr(predictions, self.values).statistic)
        return {
            "labels": n,
            "folds": folds,
            "fit_steps": steps,
            "accuracy": right / n,
            "mse": sq / n,
            "majority": majority,
            "beats_majority": right / n > majority,  # False: H learned no more than the commoner label
            "rank_correlation": rank,  # Spearman's, held-out predictions vs labels (None: one is constant)
        }

    def matched(self, states: np.ndarray, labels: int | None = None) -> np.ndarray:
        """The value of the nearest labelled s' within ``match_radius`` of each state's features,
        else 0; among the first ``labels`` samples only, when given."""
        out = np.zeros(len(np.asarray(states).reshape(-1, STATE_DIM)), np.float32)
        n = len(self) if labels is None else min(labels, len(self))
        if self.config.match_radius is None or n == 0:
            return out
        if self._label_obs is None:
            self._label_obs = observation(self.states)
        obs = observation(np.asarray(states, np.float32).reshape(-1, STATE_DIM))
        dist = np.linalg.norm(obs[:, None, :] - self._label_obs[None, :n, :], axis=-1)
        nearest = dist.argmin(axis=1)
        close = dist[np.arange(len(obs)), nearest] <= self.config.match_radius
        out[close] = self.values[nearest[close]]
        return out

    def reward(self, states: np.ndarray, raw: np.ndarray, labels: int | None = None) -> np.ndarray:
        """The human reward per step: the raw feedback (0 where none) before the switch, H(s') after.

        With ``match_radius``, a step with no feedback of its own takes a matching label's
        (``matched``, among the first ``labels`` samples when given).
        """
        raw = np.asarray(raw, np.float32).reshape(-1)
        if self.predicting:
            return self.predict(states)
        if self.config.match_radius is not None:
            return np.where(raw != 0, raw, self.matched(states, labels)).astype(np.float32)
        return raw
