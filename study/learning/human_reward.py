"""The human reward: a buffer of weighted feedback samples [s', r_h] and the network H(s') fitted to it.

A press credits the steps of its delay window (``study.game.feedback.CreditWindow``), so one
label is several samples: each credited step's H input with the press's value and the step's
credit as its weight. H is fitted by weighted mean-squared error on random mini-batches of
samples (the paper's eq. 1 with Deep TAMER's weights), ``L = sum w (r_h - H(x))^2 / sum w``.

H's input ``x`` (``HumanRewardConfig.inputs``):
- ``"next_state"`` (the paper's H(s')): the policy's full observation of the state the step
  led to, with the own paddle's motion over the frames before (``pong.observation(s', s, ..)``,
  what the env returns after the step), so a judgement of moving can be represented;
- ``"state_action"`` (opt-in, a departure from the paper, as Deep TAMER's H(s, a)): the
  observation the action was chosen on and the action, one-hot.

While fewer than ``threshold`` labels (200 in the paper; labels, not samples) have been fitted
on, the raw feedback is the human reward of the steps it credits; from then on H's prediction
is, at every step. ``weight`` scales the human reward against D's (``r = r_D + weight * r_h``;
1 in the paper, where r_h is simply added).

``heldout`` measures H on labels it was not fitted on: contiguous folds of labels (labels close
in time are alike), a fresh H fitted on the rest with the same schedule.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Literal

import numpy as np
import scipy.stats
import torch
from torch import nn

from study.game.pong import ACTIONS, OBS_DIM, observation
from study.learning.rollout import lean_forward

__all__ = ["HumanRewardConfig", "HumanRewardNet", "HumanReward", "H_INPUTS"]

H_INPUTS = ("next_state", "state_action")


@dataclass(frozen=True, slots=True)
class HumanRewardConfig:
    """Size, input, schedule and switch point of the human reward."""

    threshold: int = 200  # labels fitted on before H's prediction replaces raw feedback
    hidden: int = 32
    lr: float = 1e-3
    batch_size: int = 64
    steps_per_fit: int = 50  # mini-batch updates each time H is fitted
    weight: float = 1.0  # the human reward's weight relative to D's reward (r = r_D + weight * r_h)
    inputs: Literal["next_state", "state_action"] = "next_state"  # H(s'), or opt-in H(s, a)
    seed: int = 0

    def __post_init__(self) -> None:
        if self.threshold < 1:
            raise ValueError(f"threshold={self.threshold} must be at least 1 label")
        if not self.weight >= 0:
            raise ValueError(f"human reward weight={self.weight} must be >= 0 (1: the paper's plain sum)")
        if self.inputs not in H_INPUTS:
            raise ValueError(f"H inputs {self.inputs!r} unknown; use {' or '.join(H_INPUTS)}")

    def width(self, obs_dim: int = OBS_DIM) -> int:
        """H's input width on observations of ``obs_dim`` features (``pong.obs_dim``)."""
        return obs_dim + (len(ACTIONS) if self.inputs == "state_action" else 0)


class HumanRewardNet(nn.Module):
    """H(x): the predicted human reward of an input row (``inputs`` features wide)."""

    def __init__(self, hidden: int = 32, inputs: int = OBS_DIM) -> None:
        super().__init__()
        self.net = nn.Sequential(
            nn.Linear(inputs, hidden), nn.Tanh(), nn.Linear(hidden, hidden), nn.Tanh(), nn.Linear(hidden, 1)
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x).squeeze(-1)


class HumanReward:
    """Weighted feedback samples plus H, with the raw-then-predicted switch (module docstring)."""

    def __init__(self, config: HumanRewardConfig | None = None, *, obs_dim: int = OBS_DIM) -> None:
        self.config = config or HumanRewardConfig()
        self.obs_dim, self.width = obs_dim, self.config.width(obs_dim)
        self.rng = np.random.default_rng(self.config.seed)
        outer = torch.get_rng_state()  # H's own seed: the caller's torch stream does not move
        torch.manual_seed(self.config.seed)
        self.net = HumanRewardNet(self.config.hidden, self.width)
        torch.set_rng_state(outer)
        # foreach: one kernel per step for all parameters, the same numbers as the per-tensor loop
        self.opt = torch.optim.Adam(self.net.parameters(), lr=self.config.lr, foreach=True)
        width = self.width
        self.inputs = np.zeros((0, width), np.float32)  # one row per sample
        self.values = np.zeros(0, np.float32)
        self.weights = np.zeros(0, np.float32)
        self.label_of = np.zeros(0, np.int64)  # each sample's label, 0..labels-1
        self.labels = 0
        self.fits = 0
        self.fit_steps = 0  # mini-batch updates taken in all
        self.fitted_at = 0  # labels at the last fit

    def __len__(self) -> int:
        """The labels (presses) in the buffer."""
        return self.labels

    @property
    def predicting(self) -> bool:
        """True once H has been fitted on at least ``threshold`` labels."""
        return self.fitted_at >= self.config.threshold

    def features(self, obs: np.ndarray, actions: np.ndarray, next_obs: np.ndarray) -> np.ndarray:
        """H's input rows for steps: ``next_obs`` (H(s')), or ``obs`` and the one-hot action (H(s, a))."""
        if self.config.inputs == "next_state":
            return np.asarray(next_obs, np.float32).reshape(-1, self.obs_dim)
        hot = np.eye(len(ACTIONS), dtype=np.float32)[np.asarray(actions, np.int64).reshape(-1)]
        return np.concatenate([np.asarray(obs, np.float32).reshape(-1, self.obs_dim), hot], axis=1)

    def add_label(self, inputs: np.ndarray, value: float, weights: np.ndarray) -> None:
        """One press: its credited steps' H inputs, its value, their credits (``CreditWindow.weights``)."""
        x = np.asarray(inputs, np.float32).reshape(-1, self.width)
        w = np.asarray(weights, np.float32).reshape(-1)
        if len(x) != len(w) or not len(x):
            raise ValueError(f"a label needs one weight per credited step: {len(x)} inputs, {len(w)} weights")
        self._extend(x, np.full(len(x), value, np.float32), w, np.zeros(len(x), np.int64))

    def add(self, inputs: np.ndarray, values: np.ndarray) -> None:
        """Labels of one sample each at weight 1 (labels stored without their window)."""
        x = np.asarray(inputs, np.float32).reshape(-1, self.width)
        v = np.asarray(values, np.float32).reshape(-1)
        if len(x) != len(v):
            raise ValueError(f"{len(x)} feedback inputs but {len(v)} values")
        self._extend(x, v, np.ones(len(v), np.float32), np.arange(len(v)))

    def add_states(self, states: np.ndarray, values: np.ndarray) -> None:
        """Labels given as one ego state each (no motion known: ``observation(state)``), weight 1."""
        if self.config.inputs != "next_state":
            raise ValueError("labels stored as states have no action: H(s, a) needs them from their rounds")
        self.add(observation(np.asarray(states, np.float32), opponent=self.obs_dim > OBS_DIM), values)

    def _extend(self, x: np.ndarray, v: np.ndarray, w: np.ndarray, label: np.ndarray) -> None:
        self.inputs = np.concatenate([self.inputs, x])
        self.values = np.concatenate([self.values, v])
        self.weights = np.concatenate([self.weights, w])
        self.label_of = np.concatenate([self.label_of, self.labels + label])
        self.labels += int(label.max()) + 1 if len(label) else 0

    def fit(self, steps: int | None = None) -> float:
        """Weighted mini-batch MSE updates of H on the buffer (eq. 1); the mean loss (nan if empty)."""
        if len(self.values) == 0:
            return float("nan")
        x, v, w = (torch.as_tensor(a) for a in (self.inputs, self.values, self.weights))
        net = self.net.net if type(self.net) is HumanRewardNet else None  # its layers, called as functions
        losses = []
        rows = len(self.values)
        for _ in range(self.config.steps_per_fit if steps is None else steps):
            idx = torch.as_tensor(self.rng.integers(0, rows, min(self.config.batch_size, rows)))
            pred = self.net(x[idx]) if net is None else lean_forward(net, x[idx]).squeeze(-1)
            wi = w[idx]
            loss = (wi * (v[idx] - pred) ** 2).sum() / wi.sum().clamp_min(1e-8)
            self.opt.zero_grad()
            loss.backward()
            self.opt.step()
            losses.append(loss.detach())
        losses = [float(x) for x in losses]  # one conversion at the end, not a sync per step
        self.fits += 1
        self.fit_steps += len(losses)
        self.fitted_at = self.labels
        return float(np.mean(losses))

    @torch.no_grad()
    def predict(self, inputs: np.ndarray) -> np.ndarray:
        """H(x) for input rows (``features``)."""
        x = torch.as_tensor(np.asarray(inputs, np.float32).reshape(-1, self.width))
        if type(self.net) is HumanRewardNet:
            return lean_forward(self.net.net, x).squeeze(-1).numpy().astype(np.float32)
        return self.net(x).numpy().astype(np.float32)

    def reward(self, inputs: np.ndarray, raw: np.ndarray) -> np.ndarray:
        """The human reward per step: the raw credited feedback before the switch, H(x) after."""
        return self.predict(inputs) if self.predicting else np.asarray(raw, np.float32).reshape(-1)

    def label_predictions(self, inputs: np.ndarray | None = None) -> np.ndarray:
        """Each label's prediction: H's weighted mean over the label's samples."""
        pred = self.predict(self.inputs if inputs is None else inputs)
        num = np.bincount(self.label_of, self.weights * pred, minlength=self.labels)
        den = np.bincount(self.label_of, self.weights, minlength=self.labels)
        return (num / np.maximum(den, 1e-12)).astype(np.float32)

    def label_values(self) -> np.ndarray:
        """Each label's value (+0.1 or -0.1)."""
        out = np.zeros(self.labels, np.float32)
        out[self.label_of] = self.values
        return out

    def heldout(self, *, folds: int = 5, max_steps: int = 1000) -> dict:
        """H's accuracy on held-out labels by ``folds``-fold cross-validation ({} under 2 labels a fold).

        Each fold is a contiguous block of labels; a fresh H (this config, seed + fold) is fitted on
        the rest for as many mini-batch steps as this H took (at least one fit's, at most
        ``max_steps``). ``accuracy``: the share of held-out labels whose sign H predicts (a label's
        prediction is the weighted mean over its samples); ``majority``: the share of the commoner
        label (what a constant guess gets); ``beats_majority``: accuracy above it;
        ``rank_correlation``: Spearman's between the held-out predictions and the labels (None
        when either is constant).
        """
        n = self.labels
        if n < 2 * folds:
            return {}
        steps = int(min(max(self.fit_steps, self.config.steps_per_fit), max_steps))
        bounds = np.linspace(0, n, folds + 1).astype(int)
        values = self.label_values()
        predictions = np.zeros(n, np.float32)
        for k in range(folds):
            test = (self.label_of >= bounds[k]) & (self.label_of < bounds[k + 1])
            fold = HumanReward(
                dataclasses.replace(self.config, seed=self.config.seed + 1 + k), obs_dim=self.obs_dim
            )
            train_labels = self.label_of[~test]
            fold._extend(
                self.inputs[~test],
                self.values[~test],
                self.weights[~test],
                np.unique(train_labels, return_inverse=True)[1],
            )
            fold.fit(steps)
            pred = fold.predict(self.inputs[test])
            ids = self.label_of[test] - bounds[k]
            num = np.bincount(ids, self.weights[test] * pred, minlength=bounds[k + 1] - bounds[k])
            den = np.bincount(ids, self.weights[test], minlength=bounds[k + 1] - bounds[k])
            predictions[bounds[k] : bounds[k + 1]] = num / np.maximum(den, 1e-12)
        right = int((np.sign(predictions) == np.sign(values)).sum())
        positive = float((values > 0).mean())
        majority = max(positive, 1.0 - positive)
        constant = np.ptp(predictions) == 0 or np.ptp(values) == 0
        rank = None if constant else float(scipy.stats.spearmanr(predictions, values).statistic)
        return {
            "labels": n,
            "samples": len(self.values),
            "folds": folds,
            "fit_steps": steps,
            "accuracy": right / n,
            "mse": float(((predictions - values) ** 2).mean()),
            "majority": majority,
            "beats_majority": right / n > majority,  # False: H learned no more than the commoner label
            "rank_correlation": rank,  # Spearman's, held-out predictions vs labels (None: one is constant)
        }
