"""``WorkerVecEnv``: envs split over worker processes (the first share in this one, or not) step
exactly as in one process, and a dead worker or learner leaves nothing waiting."""

from __future__ import annotations

import functools
import os
import signal
import subprocess
import sys
import time

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.vec_env import DummyVecEnv

from study.learning.env import EnvConfig, _env_fn, make_vec_env
from study.learning.vec import split

CONFIG = EnvConfig(opponents=("s1", "s2"), points=1, max_frames=400)


def _plain(info: dict) -> list:
    """An info dict as comparable data (arrays as lists, no wall time), keys sorted."""
    info = {**info, **({"episode": {**info["episode"], "t": 0}} if "episode" in info else {})}
    return [(k, v.tolist() if isinstance(v, np.ndarray) else v) for k, v in sorted(info.items())]


def _episodes(venv=None, **kwargs):
    venv = venv or make_vec_env(CONFIG, n_envs=3, seed=3, **kwargs)
    try:
        venv.seed(11)
        obs, rng, ends = [np.column_stack([venv.reset(), np.zeros((3, 2))])], np.random.default_rng(0), []
        for _ in range(220):
            o, r, d, infos = venv.step(rng.integers(0, 4, 3))
            obs.append(np.column_stack([o, r, d]))
            ends += [(k, _plain(x)) for k, x in enumerate(infos) if d[k] or k == 1]
        assert venv.get_attr("config", indices=[2]) == [CONFIG]
        assert venv.get_attr("base_seed") == [11, 12, 13]  # venv.seed(11), in env order across shares
        venv.set_attr("marker", 5, indices=[0, 2])
        assert venv.env_method("__getattribute__", "marker", indices=[2, 0]) == [5, 5]
        assert venv.env_is_wrapped(gym.Wrapper) == [True] * 3
        return np.concatenate(obs), ends
    finally:
        venv.close()


@functools.cache
def _in_process():
    return _episodes(subproc=False)


@pytest.mark.slow
def test_lean_dummy_vec_env_steps_as_sb3s_does():
    """``LeanDummyVecEnv`` (no deep copies) against SB3's ``DummyVecEnv`` over the same env functions."""
    sb3 = _episodes(DummyVecEnv([_env_fn(CONFIG, 3 + 7919 * i) for i in range(3)]))
    lean_obs, lean_ends = _in_process()
    np.testing.assert_array_equal(sb3[0], lean_obs)
    assert sb3[1] == lean_ends
    assert any("episode" in dict(info) for _, info in lean_ends)  # ends (with their resets) compared


@pytest.mark.slow
@pytest.mark.parametrize("workers, local", [(2, True), (2, False), (3, True)])
def test_workers_step_as_one_process_does(workers, local):
    one_obs, one_ends = _in_process()
    two_obs, two_ends = _episodes(subproc=True, workers=workers, local=local)
    assert len(one_ends) >= 3  # episodes ended, so auto-resets and terminal observations are compared
    np.testing.assert_array_equal(one_obs, two_obs)
    assert one_ends == two_ends


def test_split_shares_envs_evenly_and_refuses_more_workers_than_envs():
    assert [list(r) for r in split(5, 2)] == [[0, 1, 2], [3, 4]]
    assert [len(r) for r in split(8, 3)] == [3, 3, 2]
    with pytest.raises(ValueError, match="workers=3 must be 1..n_envs"):
        split(2, 3)


def test_a_worker_that_dies_mid_step_is_named_in_one_error_not_waited_for():
    """Steps go through shared memory: a dead worker must not leave the learner waiting forever."""

    venv = make_vec_env(CONFIG, n_envs=2, seed=0, workers=2)
    try:
        venv.reset()
        venv.step(np.zeros(2, np.int64))
        pid = venv.processes[0].pid
        os.kill(pid, signal.SIGKILL)
        venv.processes[0].join(5)
        start = time.perf_counter()
        with pytest.raises(RuntimeError, match=rf"env worker {pid} ended .*start training again"):
            venv.step(np.zeros(2, np.int64))
        assert time.perf_counter() - start < 5  # a bound on a hang, not a speed: the poll sees it in ms
    finally:
        venv.close()


@pytest.mark.slow
def test_workers_end_by_themselves_when_the_learner_is_killed(tmp_path):
    """A learner killed with SIGKILL sends no close; its env workers notice and exit."""

    script = (
        "import numpy as np\n"
        "from study.learning.env import EnvConfig, make_vec_env\n"
        "v = make_vec_env(EnvConfig(), n_envs=2, seed=0, workers=2)\n"
        "v.reset(); v.step(np.zeros(2, np.int64))\n"
        "print(*[p.pid for p in v.processes], flush=True)\n"
        "import time; time.sleep(60)\n"
    )
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    try:
        pids = [int(x) for x in proc.stdout.readline().split()]
        assert pids
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
        deadline = time.monotonic() + 10
        alive = pids
        while alive and time.monotonic() < deadline:
            time.sleep(0.2)
            alive = [p for p in pids if _running(p)]
        assert not alive, f"env workers {alive} outlived their learner"
    finally:
        proc.kill()


def _running(pid: int) -> bool:
    """Whether ``pid`` is a live process (a zombie, exited but not reaped, is not)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False
