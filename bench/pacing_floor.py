"""The machine's own pacing floor: a bare 60 Hz sleep loop with no game, for comparison.

If this loop also misses frames, the game loop's late frames come from the machine
(scheduler, VM steal time), not from the platform. Usage: ``python bench/pacing_floor.py [seconds]``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("seconds", nargs="?", type=float, default=60.0, help="how long to run the loop (60)")
    seconds = parser.parse_args().seconds
    period, frames = 1 / 60, int(seconds * 60)
    stamps = np.zeros(frames)
    deadline = time.perf_counter()
    late = 0
    for i in range(frames):
        now = time.perf_counter()
        if now > deadline + period:
            late += 1
            deadline = now
        elif now < deadline:
            time.sleep(deadline - now)
        deadline += period
        stamps[i] = time.perf_counter()
    gaps = np.diff(stamps) * 1e3
    print(
        f"bare 60 Hz loop, {frames} frames: late {late}, period p50 {np.percentile(gaps, 50):.2f} ms, "
        f"p99 {np.percentile(gaps, 99):.2f} ms, max {gaps.max():.2f} ms, "
        f"frames over 33 ms: {(gaps > 33.3).sum()}"
    )


if __name__ == "__main__":
    main()
