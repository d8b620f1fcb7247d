"""The timing helpers of ``training_speed.py``: a train run's rollout-and-update cycles
(``Cycles``), where a step's time goes (``breakdown``) and the fast rollout path's parts against
SB3's own (``lean_parts``). Not a benchmark of its own: ``training_speed.py --breakdown
--lean-parts`` runs them."""

from __future__ import annotations

import importlib
import os
import time

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv

from study.game.pong import OBS_DIM
from study.learning.config import TrainConfig
from study.learning.env import EnvConfig, PongEnv
from study.learning.rollout import LeanDummyVecEnv, LeanPolicy, LeanPPO
from study.learning.train import train


def _cpu_seconds(pids: list[int]) -> float:
    """CPU seconds (user + system) of this process and the live processes ``pids``."""
    tick = os.sysconf("SC_CLK_TCK")
    total = sum(os.times()[:2])
    for pid in pids:
        try:
            with open(f"/proc/{pid}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
            total += (int(fields[11]) + int(fields[12])) / tick
        except (OSError, IndexError, ValueError):
            pass
    return total


class Cycles(BaseCallback):
    """Timestamps and CPU seconds (learner and env workers) of rollout starts; stops training
    once ``seconds`` have passed."""

    def __init__(self, seconds: float) -> None:
        super().__init__()
        self.seconds = seconds
        self.marks: list[tuple[float, float, int]] = []

    def _workers(self) -> list[int]:
        env = self.training_env
        while not hasattr(env, "processes") and hasattr(env, "venv"):
            env = env.venv
        return [p.pid for p in getattr(env, "processes", [])]

    def _on_rollout_start(self) -> None:
        self.marks.append((time.perf_counter(), _cpu_seconds(self._workers()), self.num_timesteps))

    def _on_step(self) -> bool:
        return time.perf_counter() - self.marks[0][0] < self.seconds

    def rate(self, fallback: float) -> tuple[float, float | None]:
        """Steps per second and per CPU second, over whole cycles after the first."""
        if len(self.marks) < 3:  # fewer than one whole cycle after the first
            return fallback, None
        (t1, c1, s1), (t2, c2, s2) = self.marks[1], self.marks[-1]
        return (s2 - s1) / (t2 - t1), (s2 - s1) / max(c2 - c1, 1e-9)


# The parts of a train step, each a method timed where it runs (inclusive): (label, class path, method).
# ``breakdown`` makes the env workers' and the wrapper's lines net of what they wait for.
ENV, WORKERS, WRAPPER = "env", "workers", "wrapper"
PARTS = (
    (ENV, "study.learning.rollout:LeanDummyVecEnv", "step_wait"),
    (WORKERS, "study.learning.vec:WorkerVecEnv", "step_wait"),
    ("policy forward in the rollout", "study.learning.rollout:LeanPolicy", "forward"),
    (WRAPPER, "study.learning.adversarial:LearnedRewardVecEnv", "record_step"),
    ("waiting for the rollout workers", "study.learning.pipeline:RolloutWorkers", "collected"),
    (
        "rewards per rollout (D's and H's forward, scaling)",
        "study.learning.adversarial:LearnedRewardVecEnv",
        "rollout_rewards",
    ),
    ("anchor", "study.learning.gailhf:Anchor", "step"),
    ("disc", "study.learning.discriminator:DiscriminatorTrainer", "update"),
    ("human", "study.learning.human_reward:HumanReward", "fit"),
    ("critic warm-up (the first rounds' value fit)", "study.learning.gailhf:GAILHF", "_fit_critic"),
    ("PPO update", "study.learning.rollout:LeanPPO", "train"),
)


def part_labels(config: TrainConfig) -> dict[str, str]:
    """The printed name of each part; the per-rollout ones with their mini-batch steps (the config's)."""
    anchor = config.bc.anchor_steps if config.bc is not None else 0
    return {
        ENV: "env step in this process (emulator, scripted opponents)",
        WORKERS: "waiting for the env workers' share",
        WRAPPER: "reward wrapper per step (feedback polls, record; replayed if pipelined)",
        "anchor": f"BC anchor, {anchor} steps/rollout (BCConfig.anchor_steps)",
        "disc": f"D's update, {config.disc.steps_per_round} steps/rollout (DiscConfig.steps_per_round)",
        "human": f"H's fit, {config.human.steps_per_fit} steps/rollout (HumanRewardConfig.steps_per_fit)",
    }


class Snapshots(Cycles):
    """``Cycles`` that also keeps a copy of ``spent`` at every rollout start."""

    def __init__(self, seconds: float, spent: dict[str, float]) -> None:
        super().__init__(seconds)
        self.spent, self.copies = spent, []

    def _on_rollout_start(self) -> None:
        super()._on_rollout_start()
        self.copies.append(dict(self.spent))


def breakdown(config: TrainConfig, demos, seconds: float) -> list[tuple[str, float, float]]:
    """Where a train step's time goes: (part, ms per step, share of the wall time), over whole
    rollout-and-update cycles after the first, as the rates are. Each part's method is timed
    inclusively where it runs in the learner's process: with --vec subproc the env workers' own
    stepping is the learner's wait for them, net of its own share's step (run with --vec dummy for
    the whole env split in one process); the reward wrapper's line is net of the env step it waits
    for. The BC anchor's, D's and H's lines name their mini-batch steps per rollout, the config's
    (``BCConfig.anchor_steps``, ``DiscConfig.steps_per_round``, ``HumanRewardConfig.steps_per_fit``).
    A step is one env's step."""
    spent = {label: 0.0 for label, _, _ in PARTS}
    originals = []

    def timed(label, fn):
        def run(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                spent[label] += time.perf_counter() - t0

        return run

    for label, path, name in PARTS:
        module, cls = path.split(":")
        owner = getattr(importlib.import_module(module), cls)
        originals.append((owner, name, owner.__dict__.get(name)))
        setattr(owner, name, timed(label, getattr(owner, name)))
    cycles = Snapshots(seconds, spent)
    try:
        train(config, demos if config.method != "ppo" else None, callbacks=[cycles])
    finally:
        for owner, name, original in originals:
            if original is None:
                delattr(owner, name)
            else:
                setattr(owner, name, original)
    if len(cycles.marks) < 3:
        raise SystemExit(f"error: {config.method} ran under two whole cycles; give more --seconds")
    (t1, _, s1), (t2, _, s2) = cycles.marks[1], cycles.marks[-1]
    wall, steps = t2 - t1, max(s2 - s1, 1)
    part = {k: cycles.copies[-1][k] - cycles.copies[1][k] for k in spent}
    if part[WORKERS]:  # the learner's own share steps inside the workers' step_wait
        part[WORKERS] -= part[ENV]
    names = part_labels(config)
    rows = [(names.get(label, label), 1e3 * t / steps, t / wall) for label, t in part.items() if t > 0]
    rest = wall - sum(part.values())
    return rows + [("the rest (SB3's loop, callbacks, buffers)", 1e3 * rest / steps, rest / wall)]


def _per_call_us(fn, seconds: float) -> float:
    """Microseconds per ``fn()``, called for about ``seconds`` after one warm-up call."""
    fn()
    n, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        fn()
        n += 1
    return 1e6 * (time.perf_counter() - start) / max(n, 1)


def lean_parts(seconds: float) -> list[tuple[str, float, float]]:
    """Each part of the fast rollout path (``study.learning.rollout``) against SB3's own, timed in
    one run: (part, SB3's microseconds, the lean one's). The env step is 2 PongEnv envs at frame
    skip 4 and 1 (DummyVecEnv against LeanDummyVecEnv); the forward one rollout forward of 2 observations
    (MlpPolicy, LeanPolicy, LeanPolicy with numpy rollouts); the loop ``collect_rollouts`` per
    step of 2 envs that cost nothing (PPO with MlpPolicy over DummyVecEnv against LeanPPO with
    LeanPolicy over LeanDummyVecEnv), so that it is the loop's own cost."""
    torch.set_num_threads(1)
    each = seconds / 7
    rows = []
    actions = np.array([2, 3])
    for skip in (4, 1):
        env = EnvConfig(opponents=("s1",), frame_skip=skip)
        fns = [lambda i=i, env=env: Monitor(PongEnv(env, seed=7919 * i)) for i in range(2)]
        times = []
        for venv in (DummyVecEnv(fns), LeanDummyVecEnv(fns)):
            venv.reset()
            times.append(_per_call_us(lambda v=venv: v.step(actions), each / 2))
            venv.close()
        rows.append((f"env step, 2 envs at frame skip {skip} (DummyVecEnv / LeanDummyVecEnv)", *times))

    class Idle(gym.Env):
        observation_space = gym.spaces.Box(-1.0, 1.0, (OBS_DIM,), np.float32)
        action_space = gym.spaces.Discrete(4)

        def reset(self, *, seed=None, options=None):
            return np.zeros(12, np.float32), {}

        def step(self, action):
            return np.zeros(12, np.float32), 0.0, False, False, {}

    obs = torch.as_tensor(np.random.default_rng(0).uniform(-4, 4, (2, OBS_DIM)), dtype=torch.float32)
    models = [
        PPO(p, DummyVecEnv([Idle]), n_steps=64, device="cpu", seed=0)
        for p in ("MlpPolicy", LeanPolicy, LeanPolicy)
    ]
    models[2].policy.numpy_rollouts(0)
    forward = []
    for model in models:

        def run(policy=model.policy):
            with torch.no_grad():
                policy(obs)

        forward.append(_per_call_us(run, each))
    rows.append(("rollout forward, 2 obs (MlpPolicy / LeanPolicy)", forward[0], forward[1]))
    rows.append(("rollout forward, 2 obs (LeanPolicy / its numpy_rollouts)", forward[1], forward[2]))
    loop = []
    for cls, policy, vec in ((PPO, "MlpPolicy", DummyVecEnv), (LeanPPO, LeanPolicy, LeanDummyVecEnv)):
        model = cls(policy, vec([Idle, Idle]), n_steps=256, device="cpu", seed=0)
        model._setup_learn(10**9, None)
        callback = model._init_callback(None)

        def collect(model=model, callback=callback):
            model.collect_rollouts(model.env, callback, model.rollout_buffer, 256)

        loop.append(_per_call_us(collect, 2 * each) / 256)
        model.env.close()
    rows.append(("collect_rollouts per step, 2 idle envs (PPO / LeanPPO)", *loop))
    return rows
