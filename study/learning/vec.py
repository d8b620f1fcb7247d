"""Training envs over a few processes, stepped at once for one batched policy forward.

SB3's ``SubprocVecEnv`` runs one env per process; on 2 cores, 8 envs would be 8 processes
contending for 2 cores. ``WorkerVecEnv`` splits ``n_envs`` envs over ``workers`` shares, each a
``rollout.LeanDummyVecEnv`` (SB3's ``DummyVecEnv``: its auto-reset, infos, ``terminal_observation``
and seeding, without its deep copies), so training sees exactly what ``DummyVecEnv`` over the same
env functions gives, while the envs step on every core and the learner makes one policy forward
for all of them (on a small MLP, the forward of 8 observations costs what one costs).

With ``local`` (the default) the first share steps in the learner's own process, the others in
forked processes: the learner sends the others their actions, steps its own envs while they
step theirs, then collects. With 2 shares on 2 cores there are 2 busy processes, not 3 of which
one mostly waits, and half the envs pay no pipe round trip (a woken worker on a loaded machine
can wait a time slice for a core). Without ``local`` every share has its own process.

Steps through shared memory: a pipe's round trip between two processes costs far more than a
flag in shared memory on a virtual machine with slow system calls (``bench/README.md`` has the
figures), and with a sleeping side's wake-up it can add half a step to every step. So a step's
actions and results go through a shared ``_Mailbox`` (pickled, as on a pipe), with semaphores to
say whose turn it is; with ``local`` and no more processes than cores, each side polls its
semaphore for up to ``SPIN_S`` before it sleeps. Other commands still take the pipe. What is
sent and received is the same, so training is too.

This module is the fast rollout path's process and shared-memory half; the half that follows
SB3's internals (the lean PPO loop, policy forward and ``DummyVecEnv``) is ``rollout``, whose
contract and SB3 version check (``rollout.check_sb3``) ``WorkerVecEnv`` shares: it sets
``DummyVecEnv``'s ``_seeds`` and ``_options`` in its shares as SB3's ``SubprocVecEnv`` workers do.
"""

from __future__ import annotations

import contextlib
import ctypes
import multiprocessing as mp
import os
import pickle
import time
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import VecEnv
from stable_baselines3.common.vec_env.base_vec_env import CloudpickleWrapper

from study.learning.rollout import LeanDummyVecEnv, check_sb3

__all__ = ["WorkerVecEnv", "split", "SPIN_S"]

SPIN_S = 0.002  # how long a waiting side polls before it sleeps (see ``spin``)
_BOX = 1 << 20  # bytes of each shared mailbox; a larger message goes through the pipe


class _Mailbox:
    """One worker's step exchange in shared memory: pickled actions in, pickled results out.

    A semaphore says "your turn" each way (``go`` to the worker, ``done`` back); ``head`` holds
    the lengths of the message in (-1: a command waits on the pipe) and out (-1: the reply is on
    the pipe, too large for the box). Semaphores are atomic, so what was written before a
    ``release`` is seen after the matching ``acquire``.
    """

    def __init__(self, ctx) -> None:
        self.go, self.done = ctx.Semaphore(0), ctx.Semaphore(0)
        self.head = ctx.RawArray(ctypes.c_int64, 2)
        self.inbox, self.outbox = ctx.RawArray(ctypes.c_char, _BOX), ctx.RawArray(ctypes.c_char, _BOX)

    @staticmethod
    def put(box, data: bytes) -> int:
        if len(data) > _BOX:
            return -1
        ctypes.memmove(ctypes.addressof(box), data, len(data))
        return len(data)

    @staticmethod
    def get(box, n: int):
        return pickle.loads(ctypes.string_at(ctypes.addressof(box), n))


def _wait(sem, spin: float, alive: Callable[[], bool]) -> bool:
    """Acquire ``sem``: polled for up to ``spin`` seconds, then asleep; False once ``alive()`` is not."""
    if spin > 0:
        end = time.perf_counter() + spin
        while time.perf_counter() < end:
            if sem.acquire(False):
                return True
    while not sem.acquire(timeout=0.5):
        if not alive():
            return False
    return True


def split(n_envs: int, workers: int) -> list[range]:
    """Env indices per worker: contiguous shares as even as can be (``split(5, 2)``: 0-2, 3-4)."""
    if not 1 <= workers <= n_envs:
        raise ValueError(f"workers={workers} must be 1..n_envs ({n_envs})")
    base, extra = divmod(n_envs, workers)
    edges = np.cumsum([0] + [base + (w < extra) for w in range(workers)])
    return [range(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:], strict=True)]


def _serve(remote, parent_remote, fns: CloudpickleWrapper, box: _Mailbox, spin: float) -> None:
    """A worker: its envs as one ``DummyVecEnv``; steps through ``box``, other commands on the pipe."""
    parent_remote.close()
    parent = os.getppid()
    venv = LeanDummyVecEnv(fns.var)
    try:
        while True:
            try:
                if not _wait(box.go, spin, lambda: os.getppid() == parent):
                    break  # the learner is gone
                if box.head[0] >= 0:
                    dtype, shape, raw = box.get(box.inbox, int(box.head[0]))  # the actions, as bytes
                    obs, rewards, dones, infos = venv.step(np.frombuffer(raw, dtype).reshape(shape))
                    reply = pickle.dumps((obs, rewards, dones, infos, venv.reset_infos), -1)
                    box.head[1] = box.put(box.outbox, reply)
                    if box.head[1] < 0:
                        remote.send_bytes(reply)
                    box.done.release()
                    continue
                cmd, data = remote.recv()
            except (EOFError, KeyboardInterrupt):
                break
            if cmd == "reset":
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
    """``len(env_fns)`` envs in ``workers`` shares (``local``: the first in this process, the
    others in forked processes); the VecEnv API of SB3. Steps go through shared memory
    (``_Mailbox``), other commands through a pipe. ``spin``: seconds each side polls before it
    sleeps (default ``SPIN_S`` with ``local`` and no more processes than cores, else 0)."""

    def __init__(
        self,
        env_fns: Sequence[Callable[[], gym.Env]],
        *,
        workers: int = 2,
        local: bool = True,
        spin: float | None = None,
    ) -> None:
        check_sb3()
        self.shares = split(len(env_fns), workers)
        if spin is None:
            spin = SPIN_S if local and workers <= (os.cpu_count() or 1) else 0.0
        self.spin = spin
        ctx = mp.get_context("fork")
        self.remotes, self.processes, self.boxes = [], [], []
        self.local: LeanDummyVecEnv | None = None
        self._local_actions: np.ndarray | None = None
        for share in self.shares[1:] if local else self.shares:
            remote, work_remote = ctx.Pipe()
            fns = CloudpickleWrapper([env_fns[i] for i in share])
            box = _Mailbox(ctx)
            proc = ctx.Process(target=_serve, args=(work_remote, remote, fns, box, spin), daemon=True)
            proc.start()
            work_remote.close()
            self.remotes.append(remote)
            self.processes.append(proc)
            self.boxes.append(box)
        self.waiting = self.closed = False
        if local:  # after the fork: the workers hold no copy of this process's envs
            try:
                self.local = LeanDummyVecEnv([env_fns[i] for i in self.shares[0]])
            except BaseException:
                self.close()
                raise
            observation_space, action_space = self.local.observation_space, self.local.action_space
        else:
            self._send(0, ("get_attr", ("observation_space", [0])))
            observation_space = self.remotes[0].recv()[0]
            self._send(0, ("get_attr", ("action_space", [0])))
            action_space = self.remotes[0].recv()[0]
        super().__init__(len(env_fns), observation_space, action_space)

    def _send(self, w: int, message) -> None:
        """A command other than a step to worker ``w``: on the pipe, with its doorbell rung."""
        self.boxes[w].head[0] = -1
        self.remotes[w].send(message)
        self.boxes[w].go.release()

    def _stepped(self, w: int):
        """Worker ``w``'s step results, once it has them."""
        box, proc = self.boxes[w], self.processes[w]
        if not _wait(box.done, self.spin, proc.is_alive):
            raise RuntimeError(
                f"env worker {proc.pid} ended (exit code {proc.exitcode}) in the middle of a step; "
                "its envs are lost: start training again"
            )
        n = int(box.head[1])
        return box.get(box.outbox, n) if n >= 0 else pickle.loads(self.remotes[w].recv_bytes())

    @property
    def _remote_shares(self) -> list[range]:
        return self.shares[1:] if self.local is not None else self.shares

    def _local(self, indices) -> list[tuple[int, list[int]]]:
        """(share, its own env indices) for global ``indices`` (None: all)."""
        wanted = set(self._get_indices(indices))
        out = []
        for w, share in enumerate(self.shares):
            local = [i - share.start for i in share if i in wanted]
            if local:
                out.append((w, local))
        return out

    def step_async(self, actions: np.ndarray) -> None:
        for box, share in zip(self.boxes, self._remote_shares, strict=True):
            part = np.ascontiguousarray(actions[share.start : share.stop])
            n = box.put(box.inbox, pickle.dumps((part.dtype.str, part.shape, part.tobytes()), -1))
            if n < 0:
                raise ValueError(f"actions of {len(share)} envs are over {_BOX} bytes pickled")
            box.head[0] = n
            box.go.release()
        if self.local is not None:
            self._local_actions = actions[: self.shares[0].stop]
        self.waiting = True

    def step_wait(self):
        results = []
        if self.local is not None:  # this share steps while the workers step theirs
            obs, rewards, dones, infos = self.local.step(self._local_actions)
            results.append((obs, rewards, dones, infos, self.local.reset_infos))
        results += [self._stepped(w) for w in range(len(self.remotes))]
        self.waiting = False
        obs, rewards, dones, infos, resets = zip(*results, strict=True)
        self.reset_infos = [i for part in resets for i in part]
        flat = [i for part in infos for i in part]
        return np.concatenate(obs), np.concatenate(rewards), np.concatenate(dones), flat

    def reset(self):
        for w, share in enumerate(self._remote_shares):
            self._send(w, ("reset", ([self._seeds[i] for i in share], [self._options[i] for i in share])))
        results = []
        if self.local is not None:
            share = self.shares[0]
            self.local._seeds = [self._seeds[i] for i in share]
            self.local._options = [self._options[i] for i in share]
            results.append((self.local.reset(), self.local.reset_infos))
        results += [remote.recv() for remote in self.remotes]
        self._reset_seeds()
        self._reset_options()
        self.reset_infos = [i for _, part in results for i in part]
        return np.concatenate([obs for obs, _ in results])

    def _ask(self, cmd: str, make: Callable[[list[int]], Any], here: Callable, indices) -> list:
        """``cmd`` to each share holding some of ``indices``; ``here(own indices)`` for the local one."""
        parts = self._local(indices)
        offset = 1 if self.local is not None else 0
        for s, own in parts:
            if s >= offset:
                self._send(s - offset, (cmd, make(own)))
        out = []
        for s, own in parts:
            out += (here(own) if s < offset else self.remotes[s - offset].recv()) or []  # set_attr: None
        return out

    def get_attr(self, attr_name: str, indices=None) -> list:
        return self._ask(
            "get_attr", lambda own: (attr_name, own), lambda own: self.local.get_attr(attr_name, own), indices
        )

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        self._ask(
            "set_attr",
            lambda own: (attr_name, value, own),
            lambda own: self.local.set_attr(attr_name, value, own),
            indices,
        )

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list:
        return self._ask(
            "env_method",
            lambda own: (method_name, method_args, method_kwargs, own),
            lambda own: self.local.env_method(method_name, *method_args, indices=own, **method_kwargs),
            indices,
        )

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices=None) -> list[bool]:
        return self._ask(
            "is_wrapped",
            lambda own: (wrapper_class, own),
            lambda own: self.local.env_is_wrapped(wrapper_class, own),
            indices,
        )

    def close(self) -> None:
        if self.closed:
            return
        if self.waiting:
            for w in range(len(self.remotes)):
                with contextlib.suppress(RuntimeError, EOFError, OSError):
                    self._stepped(w)
        for w in range(len(self.remotes)):
            with contextlib.suppress(BrokenPipeError, OSError):
                self._send(w, ("close", None))
        for proc in self.processes:
            proc.join(timeout=5)
            if proc.is_alive():
                proc.kill()
        if self.local is not None:
            self.local.close()
        self.closed = True
