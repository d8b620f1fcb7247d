"""Rollouts collected in worker processes while the learner learns (issue 28's overlap).

In the synchronous rollout (``rollout.LeanPPO`` over ``vec.WorkerVecEnv``) the learner and the
envs take turns: each step waits for one policy forward in the learner, and no env steps while
PPO, D, H and the anchor learn. Here each worker holds its share of the envs and a copy of the
policy in numpy (``rollout.numpy_act``, the forward of ``LeanPolicy.numpy_rollouts``), and
collects a whole rollout of ``n_steps`` on its own: no round trip per step.

``PipelinedPPO`` (a ``LeanPPO``) takes rollout k from the workers and, with ``lag=1``, at once
sends them the weights it has, so rollout k+1 is collected while it learns from rollout k;
with ``lag=0`` it sends the weights after learning (the workers collect, nobody overlaps).
It then replays rollout k in the learner step by step as ``LeanPPO.collect_rollouts`` takes
steps: the reward wrapper's record and feedback polls (``LearnedRewardVecEnv.record_step``),
the callbacks, the episode-info buffer, the time-limit bootstrap and the buffer's rows. So D, H,
the simulated evaluator, the curves and the evaluations see what they see in a synchronous run.

What this changes in what is learned (opt-in, ``TrainConfig.rollout``):
- the actions are drawn in the workers, from numpy streams seeded by (seed, worker), not from
  torch's generator: the same seed gives the same run, but not the synchronous run's draws;
- with ``lag=1`` a rollout is collected by the policy one update behind the learner (PPO's
  ratio and clipping are against the stored log-probabilities of the policy that collected);
- values and log-probabilities come from the numpy forward (float32 rounding, as
  ``numpy_rollouts``).
Given the same actions, the transitions are those of a synchronous rollout
(``tests/learning/test_pipeline.py``). A worker that ends mid-rollout gives one clear error.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from multiprocessing.connection import wait
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper
from stable_baselines3.common.vec_env.base_vec_env import CloudpickleWrapper
from threadpoolctl import threadpool_limits

from study.game import mlp
from study.learning.rollout import LeanDummyVecEnv, LeanPPO, check_sb3, numpy_act, numpy_values
from study.learning.vec import split

__all__ = ["PolicyCopy", "Rollout", "RolloutWorkers", "PipelinedPPO"]


@dataclass(frozen=True)
class PolicyCopy:
    """A policy as a worker acts with it: actor and critic in numpy (``LeanPolicy.numpy_layers``)."""

    layers: mlp.Layers

    def act(self, obs: np.ndarray, rng: np.random.Generator):
        """Actions, values ``(n, 1)`` and log-probabilities for a batch (``rollout.numpy_act``)."""
        return numpy_act(self.layers, obs, rng)

    def values(self, obs: np.ndarray) -> np.ndarray:
        return numpy_values(self.layers, obs)


@dataclass
class Rollout:
    """A rollout of ``steps`` steps on all envs, as the workers collected it.

    Per step ``t``: ``obs[t]`` the observations acted on, ``starts[t]`` whether each began an
    episode, ``actions``, ``values``, ``log_probs``, the game's ``rewards``, ``dones``,
    ``next_obs[t]`` (after an episode's end: the next episode's first), ``infos[t]`` (one dict per
    env) and ``bootstrap[t]``: the collecting policy's value of a time-limited episode's last
    observation (NaN elsewhere). ``last_values``: its values of the observations after the last step.
    """

    obs: np.ndarray
    starts: np.ndarray
    actions: np.ndarray
    values: np.ndarray
    log_probs: np.ndarray
    rewards: np.ndarray
    dones: np.ndarray
    next_obs: np.ndarray
    infos: list[list[dict]]
    bootstrap: np.ndarray
    last_values: np.ndarray

    @property
    def steps(self) -> int:
        return len(self.obs)

    @classmethod
    def join(cls, parts: Sequence[Rollout]) -> Rollout:
        """The workers' rollouts side by side, in the order of their env shares."""
        fields = {}
        for name in (
            "obs",
            "starts",
            "actions",
            "values",
            "log_probs",
            "rewards",
            "dones",
            "next_obs",
            "bootstrap",
        ):
            fields[name] = np.concatenate([getattr(p, name) for p in parts], axis=1)
        fields["last_values"] = np.concatenate([p.last_values for p in parts])
        fields["infos"] = [[i for p in parts for i in p.infos[t]] for t in range(parts[0].steps)]
        return cls(**fields)


def _collect(venv: LeanDummyVecEnv, actor, rng, obs: np.ndarray, starts: np.ndarray, n_steps: int) -> Rollout:
    """``n_steps`` steps of ``venv`` from ``obs``, acting with ``actor`` (``PolicyCopy.act``'s signature)."""
    n = venv.num_envs
    shape = obs.shape[1:]
    out = Rollout(
        obs=np.empty((n_steps, n, *shape), np.float32),
        starts=np.empty((n_steps, n), np.float32),
        actions=np.empty((n_steps, n), np.int64),
        values=np.empty((n_steps, n), np.float32),
        log_probs=np.empty((n_steps, n), np.float32),
        rewards=np.empty((n_steps, n), np.float32),
        dones=np.empty((n_steps, n), bool),
        next_obs=np.empty((n_steps, n, *shape), np.float32),
        infos=[],
        bootstrap=np.full((n_steps, n), np.nan, np.float32),
        last_values=np.zeros(n, np.float32),
    )
    for t in range(n_steps):
        actions, values, log_probs = actor.act(obs, rng)
        out.obs[t], out.starts[t], out.actions[t] = obs, starts, actions
        out.values[t], out.log_probs[t] = values.reshape(-1), log_probs
        obs, rewards, dones, infos = venv.step(actions)
        out.rewards[t], out.dones[t], out.next_obs[t] = rewards, dones, obs
        for i in np.flatnonzero(dones):
            info = infos[i]
            if info.get("terminal_observation") is not None and info.get("TimeLimit.truncated", False):
                out.bootstrap[t, i] = actor.values(np.asarray(info["terminal_observation"])[None])[0]
        out.infos.append(infos)
        starts = dones
    out.last_values = actor.values(obs)
    return out


def _work(remote, parent_remote, fns: CloudpickleWrapper, seed: int) -> None:
    """A worker: its envs as one ``LeanDummyVecEnv``, whole rollouts on request (``RolloutWorkers``)."""
    parent_remote.close()
    torch.set_num_threads(1)
    threadpool_limits(1)  # numpy's BLAS too: a second thread per worker only contends for the cores
    venv = LeanDummyVecEnv(fns.var)
    rng = np.random.default_rng([int(seed), 0x5049])
    try:
        _serve(remote, venv, rng)
    except KeyboardInterrupt:  # Ctrl-C reaches the workers too: the learner reports it, once
        pass
    finally:
        venv.close()
        remote.close()


def _serve(remote, venv: LeanDummyVecEnv, rng: np.random.Generator) -> None:
    """The worker's loop: one command at a time until ``close`` or the learner is gone."""
    obs: np.ndarray | None = None
    starts = np.ones(venv.num_envs, np.float32)
    while True:
        try:
            cmd, data = remote.recv()
        except (EOFError, KeyboardInterrupt):
            break
        try:
            if cmd == "collect":
                actor, n_steps = data
                if obs is None:
                    raise RuntimeError("a rollout was asked for before the envs were reset")
                rollout = _collect(venv, actor, rng, obs, starts, n_steps)
                obs, starts = rollout.next_obs[-1], rollout.dones[-1].astype(np.float32)
                remote.send(("ok", rollout))
            elif cmd == "reset":
                seeds, options = data
                venv._seeds, venv._options = list(seeds), list(options)
                obs = venv.reset()
                starts = np.ones(venv.num_envs, np.float32)
                remote.send(("ok", (obs, venv.reset_infos)))
            elif cmd == "step":
                obs, rewards, dones, infos = venv.step(data)
                starts = dones.astype(np.float32)
                remote.send(("ok", (obs, rewards, dones, infos, venv.reset_infos)))
            elif cmd == "call":
                name, args, kwargs = data
                remote.send(("ok", getattr(venv, name)(*args, **kwargs)))
            elif cmd == "close":
                break
        except Exception as e:  # noqa: BLE001 - the learner raises it, with the worker's traceback
            remote.send(("error", f"{type(e).__name__}: {e}\n{traceback.format_exc()}"))


class RolloutWorkers(VecEnv):
    """``len(env_fns)`` envs in ``workers`` forked processes that collect whole rollouts.

    ``collect(actor, n_steps)`` starts one on every worker (``actor``: a ``PolicyCopy``, or any
    picklable object with its ``act`` and ``values``) and ``collected()`` waits for it; the
    draws are each worker's own, from a stream seeded by ``seed`` and the worker's index. The
    VecEnv API (reset, step, attributes, methods) also works, one pipe message per call."""

    def __init__(self, env_fns: Sequence[Callable[[], gym.Env]], *, workers: int = 2, seed: int = 0) -> None:
        check_sb3()
        self.shares = split(len(env_fns), workers)
        ctx = mp.get_context("fork")
        self.remotes, self.processes = [], []
        for w, share in enumerate(self.shares):
            remote, work_remote = ctx.Pipe()
            fns = CloudpickleWrapper([env_fns[i] for i in share])
            proc = ctx.Process(target=_work, args=(work_remote, remote, fns, seed * 1009 + w), daemon=True)
            proc.start()
            work_remote.close()
            self.remotes.append(remote)
            self.processes.append(proc)
        self.in_flight = False
        self._ready: Rollout | None = None
        self._broken = False  # a worker died or failed: the others may be mid-rollout, not waited for
        self.closed = False
        self._actions: np.ndarray | None = None
        try:
            space = self._ask(0, "call", ("get_attr", ("observation_space", [0]), {}))[0]
            action_space = self._ask(0, "call", ("get_attr", ("action_space", [0]), {}))[0]
        except BaseException:
            self.close()
            raise
        super().__init__(len(env_fns), space, action_space)

    def _reply(self, w: int) -> Any:
        """Worker ``w``'s answer; one clear error if it died or failed."""
        remote, proc = self.remotes[w], self.processes[w]
        while not remote.poll(0.5):
            if not proc.is_alive():
                break
        try:
            status, value = remote.recv()
        except (EOFError, OSError, ConnectionError):
            self.in_flight, self._broken = False, True
            proc.join(timeout=2)  # its pipe closed as it died: reap it for the exit code
            raise RuntimeError(
                f"env worker {proc.pid} ended (exit code {proc.exitcode}) in the middle of a rollout; "
                "its envs are lost: start training again"
            ) from None
        if status == "error":
            self.in_flight, self._broken = False, True
            raise RuntimeError(f"env worker {proc.pid} failed: {value}")
        return value

    def _ask(self, w: int, cmd: str, data) -> Any:
        self.remotes[w].send((cmd, data))
        return self._reply(w)

    def collect(self, actor, n_steps: int) -> None:
        """Start a rollout of ``n_steps`` on every worker, acting with ``actor``."""
        if self.in_flight or self._ready is not None:
            raise RuntimeError("a rollout is already being collected; take it with collected()")
        for remote in self.remotes:
            remote.send(("collect", (actor, n_steps)))
        self.in_flight = True

    def collected(self) -> Rollout:
        """The rollout ``collect`` started, once every worker has it."""
        self._settle()
        if self._ready is None:
            raise RuntimeError("no rollout is being collected; start one with collect()")
        rollout, self._ready = self._ready, None
        return rollout

    @property
    def pending(self) -> bool:
        """A rollout is being collected, or collected and not yet taken."""
        return self.in_flight or self._ready is not None

    def _settle(self) -> None:
        """Wait for a rollout being collected and keep it for ``collected`` (the workers are free)."""
        if self.in_flight:
            parts, left = {}, dict(enumerate(self.remotes))
            while left:  # in the order they finish, so that a dead worker is seen at once
                ready = wait(list(left.values()), timeout=0.5)
                for w in [w for w, r in left.items() if r in ready or not self.processes[w].is_alive()]:
                    parts[w] = self._reply(w)
                    del left[w]
            self.in_flight = False
            self._ready = Rollout.join([parts[w] for w in range(len(self.remotes))])

    def _drop(self) -> None:
        """A rollout being collected or kept is dropped: the envs are reset or stepped by hand."""
        self._settle()
        self._ready = None

    def reset(self):
        self._drop()
        results = []
        for w, share in enumerate(self.shares):
            seeds = [self._seeds[i] for i in share]
            results.append(self._ask(w, "reset", (seeds, [self._options[i] for i in share])))
        self._reset_seeds()
        self._reset_options()
        self.reset_infos = [i for _, part in results for i in part]
        return np.concatenate([obs for obs, _ in results])

    def step_async(self, actions: np.ndarray) -> None:
        self._drop()
        self._actions = np.asarray(actions)

    def step_wait(self):
        for remote, share in zip(self.remotes, self.shares, strict=True):
            remote.send(("step", self._actions[share.start : share.stop]))
        obs, rewards, dones, infos, resets = zip(
            *[self._reply(w) for w in range(len(self.remotes))], strict=True
        )
        self.reset_infos = [i for part in resets for i in part]
        return (
            np.concatenate(obs),
            np.concatenate(rewards),
            np.concatenate(dones),
            [i for p in infos for i in p],
        )

    def _per_share(self, name: str, indices, *args, **kwargs) -> list:
        """``LeanDummyVecEnv.name(*args, indices=own, **kwargs)`` on each share with some of ``indices``."""
        wanted, out = set(self._get_indices(indices)), []
        for w, share in enumerate(self.shares):
            own = [i - share.start for i in share if i in wanted]
            if own:
                self._settle()
                out += self._ask(w, "call", (name, args, {**kwargs, "indices": own})) or []
        return out

    def get_attr(self, attr_name: str, indices=None) -> list:
        return self._per_share("get_attr", indices, attr_name)

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        self._per_share("set_attr", indices, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list:
        return self._per_share("env_method", indices, method_name, *method_args, **method_kwargs)

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices=None) -> list[bool]:
        return self._per_share("env_is_wrapped", indices, wrapper_class)

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        for remote in self.remotes:
            with contextlib.suppress(BrokenPipeError, OSError):
                remote.send(("close", None))
        for proc in self.processes:
            proc.join(timeout=0 if self._broken or self.in_flight else 5)
            if proc.is_alive():
                proc.kill()
                proc.join(timeout=5)
        for remote in self.remotes:
            remote.close()


def _chain(env: VecEnv) -> tuple[list[VecEnvWrapper], RolloutWorkers | None]:
    """The wrappers over the ``RolloutWorkers`` under ``env`` (outermost first), and the workers."""
    wrappers = []
    while isinstance(env, VecEnvWrapper):
        wrappers.append(env)
        env = env.venv
    return wrappers, env if isinstance(env, RolloutWorkers) else None


class PipelinedPPO(LeanPPO):
    """``LeanPPO`` whose rollouts the ``RolloutWorkers`` collect, ``lag`` updates behind (module
    docstring). Over any other env it is ``LeanPPO``."""

    lag: int = 1

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "lag"]

    def _copy(self) -> PolicyCopy:
        return PolicyCopy(self.policy.numpy_layers())

    def collect_rollouts(self, env, callback, rollout_buffer, n_rollout_steps: int) -> bool:
        wrappers, workers = _chain(env)
        if workers is None:
            return super().collect_rollouts(env, callback, rollout_buffer, n_rollout_steps)
        for wrapper in wrappers:
            if not hasattr(wrapper, "record_step"):
                raise ValueError(
                    f"{type(wrapper).__name__} cannot replay a rollout collected in workers; "
                    "use TrainConfig.rollout='sync'"
                )
        if not workers.pending:
            workers.collect(self._copy(), n_rollout_steps)
        got = workers.collected()
        if got.steps != n_rollout_steps:  # one of another length was collected ahead: not this one
            workers.collect(self._copy(), n_rollout_steps)
            got = workers.collected()
        if self.lag >= 1:
            workers.collect(self._copy(), n_rollout_steps)  # the next rollout, while this one is learned
        return self._replay(got, env, wrappers, callback, rollout_buffer)

    def _replay(self, got: Rollout, env, wrappers, callback, buf) -> bool:
        """``LeanPPO.collect_rollouts``'s steps on a collected rollout (module docstring)."""
        later = self.rollout_rewards
        policy, n_envs = self.policy, env.num_envs
        policy.set_training_mode(False)
        buf.reset()
        if later is not None:
            later.start_rollout()
        callback.on_rollout_start()
        rewards_all = np.empty((got.steps, n_envs), np.float32)
        for t in range(got.steps):
            actions = got.actions[t]
            new_obs, rewards, dones, infos = (
                got.next_obs[t],
                got.rewards[t].copy(),
                got.dones[t],
                got.infos[t],
            )
            for wrapper in reversed(wrappers):  # innermost first, as a step passes through them
                new_obs, rewards, dones, infos = wrapper.record_step(actions, new_obs, rewards, dones, infos)
            self.num_timesteps += n_envs
            values, log_probs = torch.as_tensor(got.values[t][:, None]), torch.as_tensor(got.log_probs[t])
            step = (actions, values, log_probs, new_obs, rewards, dones, infos)
            if not self._on_step(env, callback, buf, got.steps, t, *step):
                return False
            if later is None:
                cut = ~np.isnan(got.bootstrap[t])
                rewards = np.where(cut, rewards + self.gamma * np.nan_to_num(got.bootstrap[t]), rewards)
            rewards_all[t] = rewards
        if later is not None:
            rewards_all = later.rollout_rewards()
            cut = ~np.isnan(got.bootstrap)
            rewards_all = np.where(cut, rewards_all + self.gamma * np.nan_to_num(got.bootstrap), rewards_all)
        buf.observations[:] = got.obs.reshape(buf.observations.shape)
        buf.actions[:] = got.actions.reshape(buf.actions.shape)
        buf.rewards[:] = rewards_all
        buf.episode_starts[:] = got.starts
        buf.values[:] = got.values
        buf.log_probs[:] = got.log_probs
        buf.pos, buf.full = got.steps, True
        self._last_obs = got.next_obs[-1]
        self._last_episode_starts = got.dones[-1]
        last = torch.as_tensor(got.last_values[:, None])
        buf.compute_returns_and_advantage(last_values=last, dones=got.dones[-1])
        callback.update_locals(
            {"values": last, "dones": got.dones[-1], "new_obs": got.next_obs[-1], "n_steps": got.steps}
        )
        callback.on_rollout_end()
        return True
