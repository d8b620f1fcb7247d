"""The one reader of model zips: the policy's weights, and nothing else, from a ``haru train`` file.

A stable-baselines3 zip pickles code (spaces, classes, schedules) into its ``data``
member; ``PPO.load`` runs it. ``load_policy`` never reads ``data``, the optimizer or
``pytorch_variables.pth``: it takes the tensors of ``policy.pth`` through
``torch.load(weights_only=True)`` and rebuilds the network from the JSON sidecar.
The file's sha256 against the sidecar is its caller's check (``PolicyPlayer``, through
``model_file.verified_sidecar``); the errors are ``model_file``'s.

The policy it returns answers a single deterministic ``predict`` with a numpy forward of
its actor (tens of microseconds, against about a millisecond through SB3), so the 60 Hz
loop keeps its frame; where the two best actions' logits lie within ``TIE`` of each other
it asks SB3 instead, so every action is the one SB3 would choose. The forward is ``mlp``'s.
"""

from __future__ import annotations

import io
import re
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import torch
from stable_baselines3.common.policies import ActorCriticPolicy

from study.game.mlp import Layers, actor_decision, actor_layers
from study.game.model_file import FIX, PolicyFileError, net_arch
from study.game.pong import ACTION_SPACE, OBS_DIM, obs_dim, observation_space

__all__ = ["load_policy", "LoadedPolicy", "WEIGHTS_MEMBER"]

WEIGHTS_MEMBER = "policy.pth"


class LoadedPolicy(ActorCriticPolicy):
    """A loaded, frozen policy whose single deterministic ``predict`` runs its actor in numpy."""

    _layers: Layers | None = None

    def freeze(self) -> None:
        """Copy the actor's weights to numpy (after the weights are loaded; they never change after)."""
        self._layers = actor_layers({k: v.detach().numpy() for k, v in self.state_dict().items()})

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = False):
        obs = np.asarray(observation, np.float32)
        if not deterministic or self._layers is None or obs.ndim != 1:
            return super().predict(observation, state, episode_start, deterministic)
        action = actor_decision(self._layers, obs)
        if action is None:
            return super().predict(observation, state, episode_start, deterministic)
        return action, None


def _one_line(exc: BaseException, limit: int = 200) -> str:
    """``exc`` in one short line; of torch's long weights-only refusal, only what it refused."""
    refused = re.search(r"WeightsUnpickler error:\s*(.+?)(?:\.\s|\n|$)", str(exc))
    text = refused.group(1) if refused else " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text[:limit]}{'...' if len(text) > limit else ''}"


def load_policy(path: str | Path, meta: dict[str, Any]) -> ActorCriticPolicy:
    """The policy in model zip ``path`` (eval mode, CPU), its architecture from sidecar ``meta``."""
    path = Path(path)
    arch = net_arch(path, meta)
    try:
        with zipfile.ZipFile(path) as zf:
            raw = zf.read(WEIGHTS_MEMBER)
    except KeyError:
        raise PolicyFileError(path, f"it has no {WEIGHTS_MEMBER} (the policy's weights); {FIX}") from None
    except (OSError, zipfile.BadZipFile, ValueError) as exc:
        raise PolicyFileError(path, f"it is not a readable zip ({_one_line(exc)}); {FIX}") from None
    try:
        state = torch.load(io.BytesIO(raw), weights_only=True, map_location="cpu")
    except Exception as exc:  # weights_only refuses any pickled object but tensors and plain containers
        raise PolicyFileError(
            path, f"its {WEIGHTS_MEMBER} is not plain weights, refused unrun ({_one_line(exc)}); {FIX}"
        ) from None
    first = state.get("mlp_extractor.policy_net.0.weight") if isinstance(state, dict) else None
    width = first.shape[1] if isinstance(first, torch.Tensor) and first.ndim == 2 else OBS_DIM
    if width not in (obs_dim(False), obs_dim(True)):
        raise PolicyFileError(
            path,
            f"it was trained on an observation of {width} features and this version observes "
            f"{obs_dim(False)} or {obs_dim(True)} features (study.game.pong.observation); retrain it with "
            "'haru train'",
        )
    opponent = width == obs_dim(True)  # the opt-in 13th feature (EnvConfig.observe_opponent)
    if bool(meta.get("config", {}).get("env", {}).get("observe_opponent", False)) != opponent:
        raise PolicyFileError(
            path, f"its sidecar's observe_opponent disagrees with its {width} input features; {FIX}"
        )
    policy = LoadedPolicy(observation_space(opponent), ACTION_SPACE, lambda _: 0.0, net_arch=list(arch))
    try:
        policy.load_state_dict(state, strict=True)
    except Exception as exc:
        raise PolicyFileError(
            path, f"its weights do not fit net_arch {arch} from the sidecar ({_one_line(exc)}); {FIX}"
        ) from None
    policy.set_training_mode(False)
    policy.freeze()
    return policy
