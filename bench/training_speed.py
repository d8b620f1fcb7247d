"""Training speed against the emulator's: raw pong_v3, PongEnv and ``train``, ratios in one run.

Prints, in one run on this machine (everything real: the ROM, the scripted players, PPO):
  - the raw emulator, ``pong_v3.parallel_env(...).unwrapped`` with random actions: frames/s,
    and decisions/s at frame skip 4 (each action held 4 frames) and 1; and the emulator alone
    (ALE's C calls on buffers made once, PettingZoo's Python step left out), the ceiling;
  - ``PongEnv`` (single process, random actions) against Strategy 1/2 at frame skip 4 and 1, and
    its ratio to the raw emulator's decision rate at that frame skip (issue 14's target: at least
    0.8);
  - ``train`` steps/s for ``ppo`` and ``gailhf`` configured as ``haru train METHOD --simulate s1``
    configures them (ppo: opponent s1, frame skip 4; gailhf: s1/s2, frame skip 1, the simulated
    S1 evaluator, 4 simulated S1 rounds as demonstrations), with ``--n-envs`` envs laid out as
    ``--workers`` and ``--no-local`` say (``env.make_vec_env``), each beside the single-process
    ``PongEnv`` rate of the same env settings and the ratio (issue 28's targets, ``TARGETS``: ppo 1.0,
    gailhf 0.5), per second and per CPU
    second (the learner's and its env workers' CPU together: on a machine shared with other jobs
    this is what the run cost, however many cores it got);
  - the machine (CPUs, model, load average before and after) and the commit.

The single-process ratios are given per second and per CPU second of this process too: on
a machine shared with other jobs the second is the steadier comparison.

Each of ``--rounds`` rounds times everything once (raw, ALE, the envs, then each train), so
that a neighbour's load, or this virtual machine's speed, which drifted by up to a third between
minutes here, hits all alike; each number is the mean over the rounds, and each train line also
gives its ratio round by round (its rate over PongEnv's in the same round). A train run is
cut after ``--seconds`` and its rate counts whole rollout-and-update cycles after the first
(which warms up), so
PPO's gradient steps, D's updates and the BC anchor are in it; periodic evaluation is off.

With ``--breakdown``, one more run per method is split into its parts (the env's step, the wait
for the env workers, the rollout forward, the reward wrapper, the rewards per rollout, the BC
anchor, D's update and H's fit with their mini-batch steps per rollout, PPO's update and the
rest): milliseconds per step and the share of the run's time. With ``--lean-parts``, each part
of the fast rollout path (``study.learning.rollout``) is timed against SB3's own in the same run,
which says what each part saves.

Usage: ``python bench/training_speed.py [--seconds 10] [--rounds 2] [--n-envs 2] [--workers N]
[--no-local] [--numpy-rollouts] [--methods ppo,gailhf] [--rollouts sync,pipelined] [--n-steps N]
[--breakdown] [--lean-parts]``. ``--rollouts`` times each method with each ``TrainConfig.rollout``
in the same rounds (``pipelined``: rollouts collected in workers while the learner learns).
(``--seconds 3 --rounds 1`` is the short run; beside the timed parts it records the
demonstrations and runs each train's BC warm start, a few minutes on a busy 2-core machine).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import subprocess
import time
import warnings

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv

from study.game.pong import rom_folder
from study.learning.config import ROLLOUTS, TrainConfig
from study.learning.data import from_trajectories, serve_timing
from study.learning.env import EnvConfig, PongEnv
from study.learning.rollout import LeanDummyVecEnv, LeanPolicy, LeanPPO
from study.learning.simulated import record_demonstrations
from study.learning.train import train

TARGETS = {"ppo": 1.0, "gailhf": 0.5}  # issue 28: train steps/s over one PongEnv stepping alone


def machine() -> str:
    model = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            model = next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    usable = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return f"{model}, {os.cpu_count()} CPUs ({usable} usable), Python {platform.python_version()}"


def commit() -> str:
    def git(*args: str) -> str:
        return subprocess.run(["git", *args], capture_output=True, text=True).stdout.strip()

    dirty = " + uncommitted changes" if git("status", "--porcelain", "--untracked-files=no") else ""
    return (git("rev-parse", "--short", "HEAD") or "unknown") + dirty


def load() -> str:
    return "load average " + " ".join(f"{x:.2f}" for x in os.getloadavg())


def raw_frames_per_s(seconds: float, frame_skip: int = 4) -> tuple[float, float]:
    """The unwrapped ParallelAtariEnv with random actions, each held ``frame_skip`` frames.

    A game is reset on the frame it ends: PettingZoo says so only on that frame (its agents
    are gone after it), and ALE does not emulate an ended game (a step then costs ~1/60 of a
    live one). Until issue 14's lean path this bench checked once per held action, missed
    most ends and timed mostly ended frames (10,446 "frames/s" on an idle 2-core machine).
    """
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        from pettingzoo.atari import pong_v3

        env = pong_v3.parallel_env(obs_type="ram", auto_rom_install_path=rom_folder(), max_cycles=10**9)
    env = env.unwrapped
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    frames, start, cpu = 0, time.perf_counter(), time.process_time()
    while time.perf_counter() - start < seconds:
        for a, b in rng.integers(0, 4, (64, 2)):
            action = {"first_0": int(a), "second_0": int(b)}
            for _ in range(frame_skip):
                _, _, terms, _, _ = env.step(action)
                frames += 1
                if any(terms.values()):  # only the game's last frame says so: reset at once
                    env.reset()  # no seed: no ROM reload
                    break
        elapsed, used = time.perf_counter() - start, time.process_time() - cpu
    env.close()
    return frames / elapsed, frames / used


def ale_frames_per_s(seconds: float) -> float:
    """The emulator alone: ALE's ``actMulti`` and ``getRAM`` on buffers made once, random actions."""
    import ctypes

    from multi_agent_ale_py.ale_python_interface import ale_lib

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        from pettingzoo.atari import pong_v3

        env = pong_v3.parallel_env(obs_type="ram", auto_rom_install_path=rom_folder(), max_cycles=10**9)
    env = env.unwrapped
    env.reset(seed=0)
    ale, codes = env.ale.obj, [int(c) for c in env.action_mapping[:4]]
    actions, rewards, ram = (ctypes.c_int * 2)(), (ctypes.c_int * 2)(), (ctypes.c_ubyte * 128)()
    rng = np.random.default_rng(0)
    frames, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        for a, b in rng.integers(0, 4, (64, 2)):
            actions[0], actions[1] = codes[a], codes[b]
            for _ in range(4):
                ale_lib.actMulti(ale, actions, rewards)
                ale_lib.getRAM(ale, ram)
                frames += 1
                if ale_lib.game_over(ale):
                    ale_lib.reset_game(ale)
                    break
        elapsed = time.perf_counter() - start
    env.close()
    return frames / elapsed


def env_decisions_per_s(config: EnvConfig, seconds: float) -> tuple[float, float]:
    """``PongEnv`` in this process, random actions, resets included: per second and per CPU second."""
    env = PongEnv(config, seed=0)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    steps, start, cpu = 0, time.perf_counter(), time.process_time()
    while time.perf_counter() - start < seconds:
        for a in rng.integers(0, 4, 64):
            _, _, terminated, truncated, _ = env.step(a)
            steps += 1
            if terminated or truncated:
                env.reset()
        elapsed, used = time.perf_counter() - start, time.process_time() - cpu
    env.close()
    return steps / elapsed, steps / used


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


class _Cycles(BaseCallback):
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


def train_config(
    method: str,
    n_envs: int,
    subproc: bool,
    workers: int | None = None,
    local: bool = True,
    rollout: str = "sync",
) -> TrainConfig:
    """The config ``haru train METHOD --simulate s1`` builds (30,000 steps, seed 0), evaluation off;
    ``workers`` and ``local`` lay out the env processes (``env.make_vec_env``); ``rollout``:
    ``TrainConfig.rollout``."""
    return TrainConfig.for_method(  # haru train's per-method defaults
        method,
        steps=30_000,
        seed=0,
        n_envs=n_envs,
        subproc=subproc,
        workers=workers,
        local_envs=local,
        rollout=rollout,
        feedback_strategy=None if method == "ppo" else "s1",
        eval_every=0,
    )


def train_steps_per_s(config: TrainConfig, demos, seconds: float) -> tuple[float, float | None]:
    """``train``'s steps per second and per CPU second (learner and env workers together)."""
    cycles = _Cycles(seconds)
    result = train(config, demos if config.method != "ppo" else None, callbacks=[cycles])
    return cycles.rate(result.steps_per_s)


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


class _Snapshots(_Cycles):
    """``_Cycles`` that also keeps a copy of ``spent`` at every rollout start."""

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
    import importlib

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
    cycles = _Snapshots(seconds, spent)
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
        observation_space = gym.spaces.Box(-1.0, 1.0, (12,), np.float32)
        action_space = gym.spaces.Discrete(4)

        def reset(self, *, seed=None, options=None):
            return np.zeros(12, np.float32), {}

        def step(self, action):
            return np.zeros(12, np.float32), 0.0, False, False, {}

    obs = torch.as_tensor(np.random.default_rng(0).uniform(-4, 4, (2, 12)), dtype=torch.float32)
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


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--seconds", type=float, default=10.0, help="seconds per measurement (default 10)")
    parser.add_argument("--rounds", type=int, default=2, help="alternating rounds of each rate (default 2)")
    parser.add_argument("--n-envs", type=int, default=2, help="training envs (default 2, as haru train)")
    parser.add_argument(
        "--vec", choices=("subproc", "dummy"), default="subproc", help="envs in processes or in this one"
    )
    parser.add_argument(
        "--workers", type=int, default=None, help="env shares with --vec subproc (default: one per core)"
    )
    parser.add_argument(
        "--numpy-rollouts",
        action="store_true",
        help="the rollout forward in numpy (TrainConfig.numpy_rollouts: faster, not bit for bit)",
    )
    parser.add_argument(
        "--no-local",
        action="store_true",
        help="every env share in its own process (default: the first steps in the learner's)",
    )
    parser.add_argument(
        "--methods", default="ppo,gailhf", help="methods to time, comma-separated (default ppo,gailhf)"
    )
    parser.add_argument(
        "--rollouts",
        default="sync,pipelined",
        help="TrainConfig.rollout values to time each method with, comma-separated "
        "(default sync,pipelined; also workers)",
    )
    parser.add_argument(
        "--n-steps",
        type=int,
        default=None,
        help="PPO's rollout length per env (default: the method's, 256); the anchor's, D's and H's "
        "mini-batch steps stay per rollout, so a longer one spends fewer on each env step (this "
        "changes what is learned: a diagnostic of their cost, not a setting the study uses)",
    )
    parser.add_argument("--no-train", action="store_true", help="time the emulator and PongEnv only")
    parser.add_argument(
        "--lean-parts",
        action="store_true",
        help="also each part of the fast rollout path (study.learning.rollout) against SB3's own",
    )
    parser.add_argument(
        "--breakdown",
        action="store_true",
        help="also one timed run per method split into its parts (ms per step, share); best with --vec dummy",
    )
    args = parser.parse_args()
    if args.seconds <= 0 or args.rounds < 1 or args.n_envs < 1:
        parser.error("--seconds must be positive, --rounds and --n-envs at least 1")
    methods = [] if args.no_train else [m.strip() for m in args.methods.split(",") if m.strip()]
    for m in methods:
        if m not in ("ppo", "gail", "gailhf"):
            parser.error(f"--methods: {m!r} is not ppo, gail or gailhf")
    rollouts = [r.strip() for r in args.rollouts.split(",") if r.strip()]
    for r in rollouts:
        if r not in ROLLOUTS:
            parser.error(f"--rollouts: {r!r} is not one of {', '.join(ROLLOUTS)}")

    print(f"machine: {machine()}")
    print(f"commit {commit()}; {load()} at start")
    demos = from_trajectories(record_demonstrations("s1", rounds=4, seed=0)) if methods else None
    subproc, local = args.vec == "subproc", not args.no_local
    configs = {  # (method, rollout): its config
        (m, r): train_config(m, args.n_envs, subproc, args.workers, local, r)
        for m in methods
        for r in rollouts
    }
    if args.numpy_rollouts:
        configs = {k: dataclasses.replace(c, numpy_rollouts=True) for k, c in configs.items()}
    if args.n_steps is not None:
        configs = {
            k: dataclasses.replace(c, ppo=dataclasses.replace(c.ppo, n_steps=args.n_steps))
            for k, c in configs.items()
        }
    envs = {f"s1/s2, frame skip {k}": EnvConfig(opponents=("s1", "s2"), frame_skip=k) for k in (4, 1)}
    for (m, _), cfg in configs.items():
        env = cfg.env if m == "ppo" else dataclasses.replace(cfg.env, serve=serve_timing(demos))
        envs.setdefault(f"as {m} trains ({','.join(env.opponents)}, frame skip {env.frame_skip})", env)

    raw, alone, env_rates = [], [], {name: [] for name in envs}
    train_rates: dict[tuple[str, str], list] = {k: [] for k in configs}
    for r in range(args.rounds):  # each round times everything once, so a neighbour's load hits all alike
        raw.append(raw_frames_per_s(args.seconds))
        alone.append(ale_frames_per_s(args.seconds))
        for name, cfg in envs.items():
            env_rates[name].append(env_decisions_per_s(cfg, args.seconds))
        for m, cfg in configs.items():
            train_rates[m].append(train_steps_per_s(cfg, demos, args.seconds))  # m: (method, rollout)
        print(f"round {r + 1} of {args.rounds} timed; {load()}", flush=True)
    frames, frames_cpu = np.mean(raw, axis=0)
    print(
        f"raw emulator (unwrapped pong_v3, random)       : {frames:8.0f} frames/s = "
        f"{frames / 4:6.0f} decisions/s at frame skip 4, {frames:6.0f} at 1 "
        f"({frames_cpu:.0f} frames per CPU second)"
    )
    print(
        f"emulator alone (ALE calls, no Python wrapper)  : {np.mean(alone):8.0f} frames/s "
        f"= {np.mean(alone) / frames:.2f}x raw: the ceiling of any Python env"
    )
    env_rate, env_rate_cpu = {}, {}
    for name, cfg in envs.items():
        rate, rate_cpu = np.mean(env_rates[name], axis=0)
        env_rate[name], env_rate_cpu[name] = rate, rate_cpu
        ratio, ratio_cpu = rate * cfg.frame_skip / frames, rate_cpu * cfg.frame_skip / frames_cpu
        target = " (target >= 0.8)" if name.startswith("s1/s2") else ""
        print(
            f"PongEnv {name:40s}: {rate:8.0f} decisions/s = {ratio:.2f}x raw{target}; "
            f"per CPU second {ratio_cpu:.2f}x; {rate * cfg.frame_skip / np.mean(alone):.2f}x ALE alone"
        )

    shares = min(args.n_envs, args.workers or os.cpu_count() or 1)
    longer = f", rollouts of {args.n_steps}" if args.n_steps else ""
    layouts = {
        "workers": f"{shares} rollout workers, lag 0{longer}",
        "pipelined": f"{shares} rollout workers, lag 1{longer}",
    }
    layout = args.vec
    if args.vec == "subproc":
        layout = f"{shares} shares{'' if args.no_local else ', 1 local'}"
    layout += ", numpy rollouts" if args.numpy_rollouts else ""
    layout += f", rollouts of {args.n_steps}" if args.n_steps else ""
    layouts["sync"] = layout
    for m, ro in configs:
        rates, layout = train_rates[m, ro], layouts[ro]
        rate = float(np.mean([r for r, _ in rates]))
        per_cpu = [c for _, c in rates if c is not None]
        name = next(k for k in env_rate if k.startswith(f"as {m} "))
        rounds = [r / e for (r, _), (e, _) in zip(rates, env_rates[name], strict=True)]
        cpu = (
            f"; per CPU second {np.mean(per_cpu):.0f} = {np.mean(per_cpu) / env_rate_cpu[name]:.2f}x"
            if per_cpu
            else ""
        )
        target = TARGETS.get(m, "-")
        print(
            f"train {m:6s} ({args.n_envs} envs, {layout}){' ' * max(0, 26 - len(layout))}: {rate:8.0f} "
            f"steps/s = {rate / env_rate[name]:.2f}x PongEnv single-process (target >= {target}){cpu}; "
            f"by round {', '.join(f'{x:.2f}x' for x in rounds)}"
        )
    if args.breakdown:
        for (m, ro), cfg in configs.items():
            print(f"where a {m} step's time goes ({args.n_envs} envs, {layouts[ro]}):")
            for label, ms, share in breakdown(cfg, demos, args.seconds):
                print(f"  {label:66s}: {ms:6.3f} ms per step, {100 * share:5.1f}%")
    if args.lean_parts:
        print("the fast rollout path against SB3's own (microseconds per call, one run):")
        for label, sb3, lean in lean_parts(args.seconds):
            print(f"  {label:66s}: {sb3:7.1f} vs {lean:7.1f} us = {sb3 / lean:.2f}x faster")
    print(f"{load()} at the end")


if __name__ == "__main__":
    main()
