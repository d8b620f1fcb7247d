"""Training envs in a few worker processes, several per process, for one batched policy forward.

SB3's ``SubprocVecEnv`` runs one env per process; on 2 cores, 8 envs would be 8 processes
contending for 2 cores. ``WorkerVecEnv`` splits ``n_envs`` envs over ``workers`` forked
processes; each runs its share as a ``DummyVecEnv`` (SB3's own auto-reset, infos,
``terminal_observation`` and seeding), so training sees exactly what ``DummyVecEnv`` over the
same env functions gives, while the envs step on every core and the learner makes one policy
forward for all of them (on a small MLP, the forward of 8 observations costs what one costs).
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv
from stable_baselines3.common.vec_env.base_vec_env import CloudpickleWrapper

__all__ = ["WorkerVecEnv", "split"]


def split(n_envs: int, workers: int) -> list[range]:
    """Env indices per worker: contiguous shares as even as can be (``split(5, 2)``: 0-2, 3-4)."""
    if not 1 <= workers <= n_envs:
        raise ValueError(f"workers={workers} must be 1..n_envs ({n_envs})")
    base, extra = divmod(n_envs, workers)
    edges = np.cumsum([0] + [base + (w < extra) for w in range(workers)])
    return [range(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:], strict=True)]


def _serve(remote, parent_remote, fns: CloudpickleWrapper) -> None:
    """A worker: its envs as one ``DummyVecEnv``, driven by (command, data) messages."""
    parent_remote.close()
    venv = DummyVecEnv(fns.var)
    try:
        while True:
            try:
                cmd, data = remote.recv()
            except (EOFError, KeyboardInterrupt):
                break
            if cmd == "step":
                obs, rewards, dones, infos = venv.step(data)
                remote.send((obs, rewards, dones, infos, venv.reset_infos))
            elif cmd == "reset":
                seeds, options = data
                venv._seeds, venv._options = list(seeds), list(options)
                obs = venv.reset()
                remote.send((obs, venv.reset_infos))
            elif cmd == "get_attr":
                remote.send(venv.get_attr(data[0], data[1]))
            elif cmd == "set_attr":
                remote.send(venv.set_attr(data[0], data[1], data[2]))
            elif cmd == "env_method":
                name, args, kwargs, indices = data
                remote.send(venv.env_method(name, *args, indices=indices, **kwargs))
            elif cmd == "is_wrapped":
                remote.send(venv.env_is_wrapped(data[0], data[1]))
            elif cmd == "close":
                break
    finally:
        venv.close()
        remote.close()


class WorkerVecEnv(VecEnv):
    """``len(env_fns)`` envs in ``workers`` processes (``fork``); the VecEnv API of SB3."""

    def __init__(self, env_fns: Sequence[Callable[[], gym.Env]], *, workers: int = 2) -> None:
        self.shares = split(len(env_fns), workers)
        ctx = mp.get_context("fork")
        self.remotes, self.processes = [], []
        for share in self.shares:
            remote, work_remote = ctx.Pipe()
            fns = CloudpickleWrapper([env_fns[i] for i in share])
            proc = ctx.Process(target=_serve, args=(work_remote, remote, fns), daemon=True)
            proc.start()
            work_remote.close()
            self.remotes.append(remote)
            self.processes.append(proc)
        self.waiting = self.closed = False
        self.remotes[0].send(("get_attr", ("observation_space", [0])))
        observation_space = self.remotes[0].recv()[0]
        self.remotes[0].send(("get_attr", ("action_space", [0])))
        action_space = self.remotes[0].recv()[0]
        super().__init__(len(env_fns), observation_space, action_space)

    def _local(self, indices) -> list[tuple[int, list[int]]]:
        """(worker, its local env indices) for global ``indices`` (None: all)."""
        wanted = set(self._get_indices(indices))
        out = []
        for w, share in enumerate(self.shares):
            local = [i - share.start for i in share if i in wanted]
            if local:
                out.append((w, local))
        return out

    def step_async(self, actions: np.ndarray) -> None:
        for remote, share in zip(self.remotes, self.shares, strict=True):
            remote.send(("step", actions[share.start : share.stop]))
        self.waiting = True

    def step_wait(self):
        results = [remote.recv() for remote in self.remotes]
        self.waiting = False
        obs, rewards, dones, infos, resets = zip(*results, strict=True)
        self.reset_infos = [i for part in resets for i in part]
        flat = [i for part in infos for i in part]
        return np.concatenate(obs), np.concatenate(rewards), np.concatenate(dones), flat

    def reset(self):
        for remote, share in zip(self.remotes, self.shares, strict=True):
            remote.send(("reset", ([self._seeds[i] for i in share], [self._options[i] for i in share])))
        results = [remote.recv() for remote in self.remotes]
        self._reset_seeds()
        self._reset_options()
        self.reset_infos = [i for _, part in results for i in part]
        return np.concatenate([obs for obs, _ in results])

    def _ask(self, cmd: str, make: Callable[[list[int]], Any], indices) -> list:
        parts = self._local(indices)
        for w, local in parts:
            self.remotes[w].send((cmd, make(local)))
        return [x for w, _ in parts for x in self.remotes[w].recv()]

    def get_attr(self, attr_name: str, indices=None) -> list:
        return self._ask("get_attr", lambda local: (attr_name, local), indices)

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        self._ask("set_attr", lambda local: (attr_name, value, local), indices)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list:
        return self._ask(
            "env_method", lambda local: (method_name, method_args, method_kwargs, local), indices
        )

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices=None) -> list[bool]:
        return self._ask("is_wrapped", lambda local: (wrapper_class, local), indices)

    def close(self) -> None:
        if self.closed:
            return
        if self.waiting:
            for remote in self.remotes:
                remote.recv()
        for remote in self.remotes:
            with contextlib.suppress(BrokenPipeError, OSError):
                remote.send(("close", None))
        for proc in self.processes:
            proc.join(timeout=5)
            if proc.is_alive():
                proc.kill()
        self.closed = True
