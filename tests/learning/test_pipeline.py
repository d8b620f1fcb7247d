"""Rollouts collected in worker processes (``study.learning.pipeline``): the transitions of a
synchronous rollout, a clear error when a worker dies, and a run that a seed reproduces."""

from __future__ import annotations

import dataclasses
import os
import signal
import time

import numpy as np
import pytest
from reference_runs import parameters

from study.learning.config import TrainConfig
from study.learning.env import EnvConfig, make_vec_env
from study.learning.pipeline import PipelinedPPO, RolloutWorkers
from study.learning.train import train

# Short episodes (1 point) so that rollouts cross episode ends.
ENV = EnvConfig(opponents=("s1", "s2"), frame_skip=4, points=1, max_frames=400)


class Scripted:
    """Actions from the observation alone (no draws), so both rollouts act alike on the same states."""

    def act(self, obs: np.ndarray, rng):
        actions = (np.abs(obs).sum(axis=1) * 1000).astype(np.int64) % 3  # NOOP, UP, DOWN (the env serves)
        return actions, np.zeros((len(obs), 1), np.float32), np.zeros(len(obs), np.float32)

    def values(self, obs: np.ndarray) -> np.ndarray:
        return np.full(len(obs), 0.5, np.float32)


@pytest.mark.parametrize("max_frames", [400, 120])  # episodes end by a point; by the time limit
def test_rollout_workers_give_the_synchronous_transitions_for_scripted_actions(max_frames):
    """Two rollouts of 250 steps on 3 envs in 2 workers against the same envs stepped in this
    process with the same scripted actions: the same observations, rewards, ends, infos and
    episode starts, and a bootstrap value exactly where an episode hit its time limit."""
    env = dataclasses.replace(ENV, max_frames=max_frames)
    sync = make_vec_env(env, n_envs=3, seed=5, subproc=False)
    workers = make_vec_env(env, n_envs=3, seed=5, workers=2, rollout="pipelined")
    assert isinstance(workers, RolloutWorkers) and len(workers.processes) == 2
    try:
        obs = sync.reset()
        np.testing.assert_array_equal(obs, workers.reset())
        starts = np.ones(3, np.float32)
        ends = truncations = 0
        for _ in range(2):
            workers.collect(Scripted(), 250)
            got = workers.collected()
            for t in range(250):
                actions = Scripted().act(obs, None)[0]
                np.testing.assert_array_equal(got.obs[t], obs)
                np.testing.assert_array_equal(got.actions[t], actions)
                np.testing.assert_array_equal(got.starts[t], starts)
                obs, rewards, dones, infos = sync.step(actions)
                np.testing.assert_array_equal(got.next_obs[t], obs)
                np.testing.assert_array_equal(got.rewards[t], rewards)
                np.testing.assert_array_equal(got.dones[t], dones)
                for mine, theirs in zip(got.infos[t], infos, strict=True):
                    assert mine.keys() == theirs.keys()
                    np.testing.assert_array_equal(mine["state"], theirs["state"])
                    mine_ep, theirs_ep = mine.get("episode"), theirs.get("episode")
                    assert (mine_ep is None) == (theirs_ep is None)
                    if mine_ep is not None:  # Monitor's wall-clock "t" differs, the episode does not
                        assert (mine_ep["r"], mine_ep["l"]) == (theirs_ep["r"], theirs_ep["l"])
                cut = dones & np.array([i.get("TimeLimit.truncated", False) for i in infos])
                np.testing.assert_array_equal(~np.isnan(got.bootstrap[t]), cut)
                ends, truncations = ends + int(dones.sum()), truncations + int(cut.sum())
                starts = dones.astype(np.float32)
            np.testing.assert_array_equal(got.last_values, np.full(3, 0.5, np.float32))
        assert ends > 0 and (truncations == ends if max_frames == 120 else truncations == 0)
    finally:
        sync.close()
        workers.close()


def test_a_worker_that_dies_mid_rollout_gives_one_clear_error():
    workers = make_vec_env(ENV, n_envs=2, seed=0, workers=2, rollout="pipelined")
    try:
        workers.reset()
        workers.collect(Scripted(), 100_000)
        time.sleep(0.5)
        os.kill(workers.processes[1].pid, signal.SIGKILL)
        ended = r"env worker \d+ ended \(exit code -9\) in the middle of a rollout"
        with pytest.raises(RuntimeError, match=ended):
            workers.collected()
    finally:
        workers.close()


def test_a_worker_whose_env_fails_says_what_failed():
    workers = make_vec_env(ENV, n_envs=2, seed=0, workers=2, rollout="workers")
    try:
        with pytest.raises(RuntimeError, match="before the envs were reset"):
            workers.collect(Scripted(), 10)
            workers.collected()
    finally:
        workers.close()


def _same(a, b) -> bool:
    """Two runs' policy parameters are the same bits."""
    pairs = zip(parameters(a.model), parameters(b.model), strict=True)
    return all(np.array_equal(x, y) for x, y in pairs)


def _ppo(rollout: str, seed: int = 0):
    config = TrainConfig.for_method(
        "ppo", env={"frame_skip": 4}, steps=1536, seed=seed, n_envs=2, eval_every=0, rollout=rollout
    )
    return train(config, None)


def test_pipelined_ppo_is_reproducible_and_learns_from_its_own_draws():
    """Three rollouts of PPO collected while it learns: the same seed gives the same parameters
    bit for bit; another seed, or the synchronous rollout (torch's draws), others. The curve of
    game scores is recorded from the replayed steps, as in a synchronous run."""
    first, again = _ppo("pipelined"), _ppo("pipelined")
    assert isinstance(first.model, PipelinedPPO) and first.model.num_timesteps == 1536
    assert _same(first, again)
    assert first.curve == again.curve and len(first.curve) > 0
    for other in (_ppo("pipelined", seed=1), _ppo("sync")):
        assert not _same(first, other)


def test_an_unknown_rollout_is_refused_in_one_line():
    with pytest.raises(ValueError, match="rollout 'async' unknown; use one of sync, workers, pipelined"):
        TrainConfig(method="ppo", rollout="async")


@pytest.mark.slow
def test_pipelined_gailhf_replays_the_feedback_and_is_reproducible():
    """GAILHF with the simulated evaluator pressing at every poll, collected while it learns: the
    presses are polled on the replayed steps, so the 200 labels are given and H(s') takes over;
    the same seed gives the same parameters and the same rounds' diagnostics."""
    from study.learning.config import BCConfig
    from study.learning.data import from_trajectories
    from study.learning.simulated import record_demonstrations

    demos = from_trajectories(record_demonstrations("s1", rounds=2, seed=3, points=2, max_frames=2500))

    def run():
        config = TrainConfig.for_method(
            "gailhf",
            steps=1536,
            seed=0,
            n_envs=2,
            bc=BCConfig(epochs=2),
            feedback_strategy="s1",
            feedback_rate=1.0,
            eval_every=0,
            rollout="pipelined",
        )
        return train(config, demos)

    first, again = run(), run()
    assert first.feedback_labels == 200 and first.diagnostics["human_reward"]["predicting"]
    assert _same(first, again)
    assert first.diagnostics == again.diagnostics
