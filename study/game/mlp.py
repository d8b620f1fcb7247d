"""The one numpy forward of the project's tanh MLPs (SB3's ``MlpPolicy`` nets), for every caller.

A net is given as ``layers``: ``(weight.T, bias)`` numpy pairs, first layer first; every layer
but the last is followed by ``tanh``, the last is the head (an actor's action logits; for the
learner's stacked actor and critic, the logits and the value side by side). ``forward`` is the
arithmetic; ``actor_layers`` reads an actor out of an SB3 state dict; ``actor_decision`` is the
deterministic action of one observation. The callers are the game's loaded policy
(``policy_file.LoadedPolicy``) and the learner (``study.learning.rollout``: ``NumpyActor`` and
the opt-in numpy rollout forward). numpy only: no torch, no SB3.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

__all__ = ["Layers", "TIE", "actor_decision", "actor_layers", "forward"]

Layers = list[tuple[np.ndarray, np.ndarray]]  # (weight.T, bias) per layer, the head last
TIE = 1e-4  # logits closer than this: SB3 decides (float32 sums in another order could swap them)


def forward(layers: Layers, x: np.ndarray) -> np.ndarray:
    """The head's output for ``x`` (one row or a batch): ``tanh(x @ w + b)`` per hidden layer, then
    ``x @ w + b`` of the last."""
    for w, b in layers[:-1]:
        x = np.tanh(x @ w + b)
    w, b = layers[-1]
    return x @ w + b


def actor_layers(state: Mapping[str, np.ndarray]) -> Layers:
    """The actor of an SB3 ``MlpPolicy`` state dict (numpy values): ``mlp_extractor.policy_net``'s
    Linear layers (at even indices, Tanh between) and ``action_net``, copied."""
    n = sum(1 for k in state if k.startswith("mlp_extractor.policy_net.") and k.endswith(".weight"))
    names = [f"mlp_extractor.policy_net.{2 * i}" for i in range(n)] + ["action_net"]
    return [(np.array(state[f"{m}.weight"]).T.copy(), np.array(state[f"{m}.bias"])) for m in names]


def actor_decision(layers: Layers, obs: np.ndarray) -> np.int64 | None:
    """The deterministic action of an actor's ``layers`` for one observation; None where the two
    best logits lie within ``TIE`` (the caller asks SB3)."""
    logits = forward(layers, obs)
    top2 = np.partition(logits, -2)[-2:]
    return None if top2[1] - top2[0] < TIE else np.int64(logits.argmax())
