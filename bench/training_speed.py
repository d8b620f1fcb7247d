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

import numpy as np
from speed_parts import Cycles, breakdown, lean_parts

from study.game.pong import rom_folder
from study.learning.config import ROLLOUTS, TrainConfig
from study.learning.data import from_trajectories, serve_timing
from study.learning.env import EnvConfig, PongEnv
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
    cycles = Cycles(seconds)
    result = train(config, demos if config.method != "ppo" else None, callbacks=[cycles])
    return cycles.rate(result.steps_per_s)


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
