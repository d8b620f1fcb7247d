"""Benchmark the game loop: raw pong_v3 stepping vs our headless match, per-frame timings.

Prints, in one run on this machine:
  - raw ``pong_v3.parallel_env`` stepping (frames/s), and its unwrapped parallel env;
  - the headless match (adapter + two scripted players + recording), frames/s and ratio;
  - p50/p99 time per frame of the real-time loop's work (env step, both players,
    recording) without rendering, and the rendering (frame to window) separately;
  - optionally (``--paced-seconds 180``) a real 60 Hz paced round: late frames and
    the distribution of frame periods.

Usage: ``python bench/game_loop.py [--frames 20000] [--paced-seconds 180]``
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import time
import warnings

import numpy as np

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")

from study.game.match import Listener, MatchConfig, play_match  # noqa: E402
from study.game.players import make_player  # noqa: E402
from study.game.pong import PongGame, rom_folder  # noqa: E402


def raw_fps(frames: int, unwrapped: bool) -> float:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        from pettingzoo.atari import pong_v3

        env = pong_v3.parallel_env(obs_type="ram", auto_rom_install_path=rom_folder(), max_cycles=10**9)
    env = env.unwrapped if unwrapped else env
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    acts = rng.integers(0, 4, (frames, 2))
    start = time.perf_counter()
    for a, b in acts:
        _, _, terms, _, _ = env.step({"first_0": int(a), "second_0": int(b)})
        if any(terms.values()):  # said on the last frame only; ALE does not emulate an ended game
            env.reset()
    return frames / (time.perf_counter() - start)


def per_frame_times(frames: int, render: bool) -> np.ndarray:
    """Seconds per frame of the loop's work: state, both players, step, record (and draw)."""
    times: list[float] = []
    last = [time.perf_counter()]

    class Timer(Listener):
        def on_frame(self, frame):
            now = time.perf_counter()
            times.append(now - last[0])
            last[0] = now

    listeners: tuple = (Timer(),)
    game = PongGame(seed=0, render=render)
    if render:
        from study.game.window import GameWindow

        window = GameWindow(game)
        listeners = (window, Timer())
    play_match(
        make_player("s1", seed=1),
        make_player("s2", seed=2),
        game=game,
        config=MatchConfig(points=21, max_frames=frames, seed=0),
        listeners=listeners,
    )
    return np.array(times[10:])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=20000)
    parser.add_argument("--paced-seconds", type=float, default=0.0)
    args = parser.parse_args()
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores; commit {commit.strip()}")

    wrapped = raw_fps(args.frames, unwrapped=False)
    unwrapped = raw_fps(args.frames, unwrapped=True)
    start = time.perf_counter()
    t = play_match(
        make_player("s1", seed=1),
        make_player("s2", seed=2),
        config=MatchConfig(points=21, max_frames=args.frames, seed=0),
    )
    match_fps = len(t) / (time.perf_counter() - start)
    print(f"raw pong_v3.parallel_env stepping : {wrapped:8.0f} frames/s")
    print(f"raw ParallelAtariEnv (unwrapped)  : {unwrapped:8.0f} frames/s")
    print(
        f"headless match (2 scripted, rec.) : {match_fps:8.0f} frames/s "
        f"= {match_fps / wrapped:.2f}x raw pong_v3, {match_fps / 60:.0f}x real time"
    )

    work = per_frame_times(min(args.frames, 10000), render=False) * 1e3
    drawn = per_frame_times(3000, render=True) * 1e3
    print(
        f"loop work per frame, no rendering : p50 {np.percentile(work, 50):.3f} ms, "
        f"p99 {np.percentile(work, 99):.3f} ms, max {work.max():.3f} ms (target p99 < 2 ms)"
    )
    print(
        f"with rendering to the window      : p50 {np.percentile(drawn, 50):.3f} ms, "
        f"p99 {np.percentile(drawn, 99):.3f} ms (rendering alone ~ "
        f"{np.percentile(drawn, 50) - np.percentile(work, 50):.3f} ms at p50)"
    )

    if args.paced_seconds:
        frames = int(args.paced_seconds * 60)
        game = PongGame(seed=0, render=True)
        from study.game.window import GameWindow

        window = GameWindow(game)
        t = play_match(
            make_player("s1", seed=1),
            make_player("s2", seed=2),
            game=game,
            config=MatchConfig(points=21, paced=True, max_frames=frames, seed=0),
            listeners=(window,),
        )
        periods = np.diff(t.time) * 1e3
        print(
            f"paced round with window, {len(t)} frames ({t.time[-1]:.1f} s): late frames "
            f"{t.late_frames}, frame period p50 {np.percentile(periods, 50):.2f} ms, "
            f"p99 {np.percentile(periods, 99):.2f} ms, max {periods.max():.2f} ms"
        )


if __name__ == "__main__":
    main()
