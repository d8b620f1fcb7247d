"""``WorkerVecEnv``: envs split over worker processes step exactly as in one process."""

from __future__ import annotations

import numpy as np
import pytest

from study.learning.env import EnvConfig, make_vec_env
from study.learning.vec import split

CONFIG = EnvConfig(opponents=("s1", "s2"), points=1, max_frames=400)


def _episodes(**kwargs):
    venv = make_vec_env(CONFIG, n_envs=3, seed=3, **kwargs)
    try:
        venv.seed(11)
        obs, rng, ends = [np.column_stack([venv.reset(), np.zeros((3, 2))])], np.random.default_rng(0), []
        for _ in range(220):
            o, r, d, infos = venv.step(rng.integers(0, 4, 3))
            obs.append(np.column_stack([o, r, d]))
            ends += [
                (k, x["terminal_observation"].tolist(), x["episode"]["r"])
                for k, x in enumerate(infos)
                if d[k]
            ]
        assert venv.get_attr("config", indices=[2]) == [CONFIG]
        return np.concatenate(obs), ends
    finally:
        venv.close()


def test_workers_step_as_one_process_does():
    one_obs, one_ends = _episodes(subproc=False)
    two_obs, two_ends = _episodes(subproc=True, workers=2)
    assert len(one_ends) >= 3  # episodes ended, so auto-resets and terminal observations are compared
    np.testing.assert_array_equal(one_obs, two_obs)
    assert one_ends == two_ends


def test_split_shares_envs_evenly_and_refuses_more_workers_than_envs():
    assert [list(r) for r in split(5, 2)] == [[0, 1, 2], [3, 4]]
    assert [len(r) for r in split(8, 3)] == [3, 3, 2]
    with pytest.raises(ValueError, match="workers=3 must be 1..n_envs"):
        split(2, 3)
