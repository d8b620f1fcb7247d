"""The training env under a seed: the same episodes twice, other seeds other episodes, scores kept."""

from __future__ import annotations

import dataclasses

import numpy as np

from study.learning.env import EnvConfig, PongEnv

CONFIG = EnvConfig(opponents=("s1", "s2", "random"), points=1, max_frames=1500)


def _episodes(seed: int, n: int = 3) -> list[tuple]:
    """Every step's observation, reward, flags, score and states over ``n`` episodes."""
    env = PongEnv(CONFIG, seed=seed)
    actions = np.random.default_rng(0).integers(0, 4, 100_000)
    rows, k = [], 0
    for episode in range(n):
        obs, info = env.reset(seed=seed if episode == 0 else None)
        rows.append((obs.tobytes(), info["state"].tobytes()))
        done = False
        while not done:
            obs, reward, terminated, truncated, info = env.step(actions[k])
            k += 1
            done = terminated or truncated
            rows.append(
                (obs.tobytes(), reward, terminated, truncated, info["score"], info["state"].tobytes())
                + (info["next_state"].tobytes(),)
            )
    env.close()
    return rows


def test_the_same_seed_gives_the_same_episodes_and_another_seed_others():
    a, b = _episodes(3), _episodes(3)
    assert a == b
    assert sum(len(r) == 2 for r in a) == 3  # three episodes, each from a reset
    c = _episodes(4)
    assert c != a  # the opponents' noise, their draw and Haru's serve delays follow the seed


def test_frame_skip_four_is_frame_skip_one_with_each_action_held_four_frames():
    """Same frames, rewards summed over the four, the observation's earlier frames carried over."""
    coarse = PongEnv(dataclasses.replace(CONFIG, frame_skip=4, max_frames=6000), seed=1)
    fine = PongEnv(dataclasses.replace(CONFIG, frame_skip=1, max_frames=6000), seed=1)
    coarse.reset(seed=1)
    fine.reset(seed=1)
    rng = np.random.default_rng(2)
    total = 0.0
    for step in range(2000):
        action = int(rng.integers(4))
        obs, reward, terminated, truncated, info = coarse.step(action)
        fine_reward = 0.0
        for _ in range(4):
            fine_obs, r, fine_terminated, fine_truncated, fine_info = fine.step(action)
            fine_reward += r
            if fine_terminated:
                break
        assert obs.tobytes() == fine_obs.tobytes(), step
        assert (reward, terminated, info["score"]) == (fine_reward, fine_terminated, fine_info["score"])
        assert info["next_state"].tobytes() == fine_info["next_state"].tobytes()
        total += reward
        if terminated or truncated:
            break
    assert terminated and max(info["score"]) == CONFIG.points
    assert total == info["score"][0] - info["score"][1] and coarse.game.scores == info["score"]
    coarse.close()
    fine.close()
