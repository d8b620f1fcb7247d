"""The lean per-frame path (issue 14) plays exactly as the code before it did.

Each expected digest was recorded from the code at commit c8f5074, before the per-frame
path of ``pong``, ``players`` and ``env`` was made lean: a sha256 (first 16 hex digits)
over the bytes of every state, action, reward and score of a fixed-seed match or env
rollout. The same seed must give the same bytes.

These digests may stay pinned because they hold on any CPU: the game data are the
emulator's integers and numpy's elementary arithmetic on them (``+ - * /``, clip, where),
which IEEE 754 rounds the same in every SIMD width; no BLAS, no transcendental function,
no torch. Checked here with numpy's and OpenBLAS's vector kernels switched off
(``NPY_DISABLE_CPU_FEATURES="X86_V4 AVX512_ICL X86_V3" OPENBLAS_CORETYPE=Nehalem``).
Trained parameters are not pinned: ``tests/learning/test_training_reproducible.py``.
"""

from __future__ import annotations

import hashlib
from dataclasses import replace

import numpy as np
import pytest

from study.game.match import MatchConfig, play_match
from study.game.players import (
    HUMANLIKE,
    PolicyActor,
    RandomPlayer,
    ScriptedConfig,
    Strategy1,
    Strategy2,
    make_player,
)
from study.game.pong import observation
from study.learning.env import EnvConfig, PongEnv


def digest(*arrays) -> str:
    h = hashlib.sha256()
    for a in arrays:
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()[:16]


def match_digest(left, right, **config) -> tuple[str, int]:
    t = play_match(left, right, config=MatchConfig(**config))
    columns = (t.state_left, t.state_right, t.action_left, t.action_right)
    return digest(*columns, t.reward_left, t.reward_right, t.score_left, t.score_right), len(t.time)


class Linear:
    """A fixed linear policy on ``pong.observation`` (SB3's ``predict``), to steer a ``PolicyActor``."""

    weights = np.arange(48, dtype=np.float32).reshape(12, 4) % 7 - 3

    def predict(self, obs, deterministic=True):
        return int(np.argmax(obs @ self.weights)), None


def rollout_digest(config: EnvConfig, steps: int, seed: int = 3) -> str:
    """Random actions from ``seed`` through ``PongEnv``, auto-reset: observations, rewards, ends, infos."""
    env = PongEnv(config, seed=seed)
    obs, info = env.reset(seed=seed)
    rows = [obs]
    for a in np.random.default_rng(seed).integers(0, 4, steps):
        obs, r, term, trunc, info = env.step(a)
        ends = np.float32([r, term, trunc, info["state_frame"], info["frame"]])
        rows += [obs, ends, info["state"], info["next_state"]]
        if term or trunc:
            obs, info = env.reset()
            rows += [obs, info["state"]]
    env.close()
    return digest(*rows)


def test_scripted_match_is_unchanged():
    played = match_digest(make_player("s1", seed=1), make_player("s2", seed=2), points=5, seed=0)
    assert played == ("19e5b3df44f42e70", 5992)


def test_humanlike_match_with_patience_is_unchanged():
    left = Strategy1(replace(HUMANLIKE, seed=5, patience=2))  # slips, aim and edge hits: every draw
    right = Strategy2(ScriptedConfig(seed=6, patience=3))
    assert match_digest(left, right, points=5, seed=0, max_frames=6000) == ("00b492cd6ba7d16e", 2249)


def test_policy_match_is_unchanged():
    left = PolicyActor(Linear(), 4, seed=2)
    assert match_digest(left, RandomPlayer(7), points=5, seed=0, max_frames=6000) == ("70589d9daceefa1b", 698)


@pytest.mark.slow
@pytest.mark.parametrize(
    "frame_skip, points, steps, expected",
    [(4, 2, 3000, "1f97c6e54d813029"), (1, 1, 6000, "e76b6ce4b778d193")],
)
def test_env_rollout_is_unchanged(frame_skip, points, steps, expected):
    config = EnvConfig(opponents=("s1", "s2"), frame_skip=frame_skip, points=points)
    assert rollout_digest(config, steps) == expected


def test_observation_of_one_state_is_the_batch_row():
    """The env's and ``PolicyActor``'s per-frame observation equals ``observation`` of a batch."""
    t = play_match(make_player("s1", seed=1), make_player("s2", seed=2), config=MatchConfig(points=2, seed=0))
    states = np.concatenate([t.state_left, t.state_right])
    rng = np.random.default_rng(0)
    states = np.concatenate([states, (states + rng.normal(0, 3, states.shape)).astype(np.float32)])
    states[::13, 6] = 0.0  # no ball in play
    batch = observation(states[2:], states[1:-1], states[:-2])
    alone, after_one = observation(states), observation(states[1:], states[:-1])
    for i in range(0, len(batch), 7):
        one = observation(states[i + 2], states[i + 1], states[i])
        assert one.dtype == np.float32 and one.tobytes() == batch[i].tobytes(), i
        assert observation(states[i]).tobytes() == alone[i].tobytes(), i
        assert observation(states[i + 1], states[i]).tobytes() == after_one[i].tobytes(), i
