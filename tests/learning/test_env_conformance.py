"""The training env keeps Gymnasium's contract: Gymnasium's and SB3's own checkers, warnings as errors.

``PongEnv`` at frame skip 1 and 4, against scripted opponents and a model opponent, made through
``gymnasium.make`` (so the checker also makes and closes copies from the spec), and wrapped in
SB3's ``Monitor`` as ``make_vec_env`` hands it over. The vec envs the project hands to SB3
(``LeanDummyVecEnv``, ``WorkerVecEnv``, ``LearnedRewardVecEnv`` on top) step as SB3's
``DummyVecEnv`` does on the same actions and, like it, give away observations and infos that no
later step touches.
"""

from __future__ import annotations

import copy
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gymnasium_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv

from study.learning.env import ENV_ID, EnvConfig, PongEnv, _env_fn, make_vec_env

MODEL = str(Path(__file__).resolve().parents[2] / "models" / "haru_ppo.zip")
OPPONENTS = {"scripted": ("s1", "s2"), "model": (MODEL,)}


def _mutable(data, seen: set[int] | None = None) -> set[int]:
    """The ids of every array, dict and list in ``data``, however deep."""
    seen = set() if seen is None else seen
    if isinstance(data, np.ndarray | dict | list):
        seen.add(id(data))
    for part in data.values() if isinstance(data, dict) else data if isinstance(data, list | tuple) else ():
        _mutable(part, seen)
    return seen


def shares(a, b) -> bool:
    """Whether two returns hold one mutable object anywhere (Gymnasium's own check only compares
    like keys: this also sees one step's ``next_state`` given again as the next one's ``state``)."""
    return bool(_mutable(a) & _mutable(b))


@pytest.mark.parametrize("frame_skip", [1, 4])
@pytest.mark.parametrize("opponents", sorted(OPPONENTS))
def test_gymnasium_and_sb3_checkers_pass_with_warnings_as_errors(frame_skip, opponents):
    config = EnvConfig(opponents=OPPONENTS[opponents], frame_skip=frame_skip, points=1)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        made = gym.make(ENV_ID, config=config, seed=3)
        gymnasium_check_env(made.unwrapped)
        made.close()
        sb3_check_env(PongEnv(config, seed=3))
        sb3_check_env(Monitor(PongEnv(config, seed=3)))  # the wrapper make_vec_env hands to SB3


def test_returns_share_nothing_with_earlier_returns_or_the_env():
    """What ``reset`` and ``step`` give stays as given, whatever the env does next."""
    env = PongEnv(EnvConfig(opponents=("s1",), frame_skip=1, points=1), seed=0)
    given = [env.reset(seed=1)]
    kept = [copy.deepcopy(given[0])]
    for action in np.random.default_rng(0).integers(0, 4, 400):
        out = env.step(action)
        given.append((out[0], out[4]))
        kept.append(copy.deepcopy(given[-1]))
        if out[2] or out[3]:
            given.append(env.reset())
            kept.append(copy.deepcopy(given[-1]))
    for a, b in zip(given, given[1:], strict=False):
        assert not shares(a, b)
    for now, then in zip(given, kept, strict=True):  # nothing given was changed afterwards
        np.testing.assert_array_equal(now[0], then[0])
        assert now[1].keys() == then[1].keys()
        for key, value in now[1].items():
            np.testing.assert_array_equal(value, then[1][key])


def _steps(venv, n: int = 150) -> list:
    """``n`` steps of the same random actions: every return, and whether consecutive ones share data."""
    venv.seed(5)
    out = [venv.reset()]
    shared = []
    for actions in np.random.default_rng(1).integers(0, 4, (n, venv.num_envs)):
        step = venv.step(actions)
        for info in step[3]:
            info.get("episode", {}).pop("t", None)  # wall time
        shared.append(shares(out[-1], step))
        out.append(step)
    venv.close()
    return out, shared


VEC_CONFIG = EnvConfig(opponents=("s1", "s2"), frame_skip=4, points=1, max_frames=300)


@pytest.mark.parametrize("layout", ["in-process", "workers"])
def test_vec_envs_step_as_sb3s_dummy_vec_env_and_share_nothing(layout):
    sb3, _ = _steps(DummyVecEnv([_env_fn(VEC_CONFIG, 3 + 7919 * i) for i in range(3)]))
    ours, shared = _steps(make_vec_env(VEC_CONFIG, n_envs=3, seed=3, subproc=layout == "workers", workers=2))
    assert not any(shared)
    assert sum(bool(d.any()) for _, _, d, _ in ours[1:]) >= 2  # episodes ended: auto-resets compared
    np.testing.assert_array_equal(sb3[0], ours[0])
    for (o1, r1, d1, i1), (o2, r2, d2, i2) in zip(sb3[1:], ours[1:], strict=True):
        np.testing.assert_array_equal(o1, o2)
        np.testing.assert_array_equal(r1, r2)
        np.testing.assert_array_equal(d1, d2)
        for a, b in zip(i1, i2, strict=True):
            assert a.keys() == b.keys()
            for key in a:
                np.testing.assert_array_equal(a[key], b[key])


def test_learned_reward_wrapper_keeps_the_game_reward_and_shares_nothing(s1_demos):
    """``LearnedRewardVecEnv``: D's reward in place of the game's, which stays in ``info``."""
    from study.learning.adversarial import LearnedRewardVecEnv
    from study.learning.data import decision_observations
    from study.learning.discriminator import DiscriminatorTrainer

    disc = DiscriminatorTrainer(*decision_observations(s1_demos, VEC_CONFIG.frame_skip))
    plain, _ = _steps(make_vec_env(VEC_CONFIG, n_envs=2, seed=3, subproc=False), n=80)
    venv = make_vec_env(VEC_CONFIG, n_envs=2, seed=3, subproc=False)
    wrapped, shared = _steps(LearnedRewardVecEnv(venv, discriminator=disc), n=80)
    assert not any(shared)
    for (o1, r1, _, _), (o2, r2, _, i2) in zip(plain[1:], wrapped[1:], strict=True):
        np.testing.assert_array_equal(o1, o2)
        np.testing.assert_array_equal(r1, [info["game_reward"] for info in i2])
        assert np.isnan(r2).all()  # D's reward comes per rollout (``rollout_rewards``), never per step
