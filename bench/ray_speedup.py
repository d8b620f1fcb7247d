"""Ray's speed-up on the preliminary study: ``--workers 2`` against ``--workers 1``, and its start-up cost.

Prints, in one run on this machine:
  - Ray's start-up overhead per command: a local ``ray.init`` (2 CPUs), one trivial task per
    worker (the workers' start), and ``ray.shutdown``, each timed, over ``--starts`` starts;
  - the wall time of a small preliminary study (``--players``, ``--seeds``, ``--steps`` per run,
    2 test rounds, ``--quick``'s other settings) run as Ray tasks with 1 and then 2 workers,
    the speed-up (issue 15's goal: at least 1.7x on 2 cores) and whether both wrote the same
    ``scores.csv`` and ``curves.csv``;
  - each run's own seconds (a run that takes longer with 2 workers than with 1 shared its core);
  - the machine (CPUs, load average before and after) and the commit.

Each command starts its own local Ray, so its start-up is inside both wall times. On a
machine shared with other jobs, the load average says how much of the 2 cores was ours.

Usage: ``python bench/ray_speedup.py [--players S1,S2] [--seeds 1] [--steps 2048] [--starts 2]``
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import os
import subprocess
import tempfile
import time
from pathlib import Path

from study.learning.distributed import Engine, ray_available
from study.learning.experiment import ExperimentConfig, run_preliminary


def _commit() -> str:
    try:
        return subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True
        ).stdout.strip()
    except OSError:
        return "?"


def _noop() -> int:
    return os.getpid()


def startup(starts: int) -> list[dict]:
    """Seconds of ``ray.init``, the first task on each of 2 workers, and ``ray.shutdown``, per start."""
    import ray

    rows = []
    for _ in range(starts):
        t0 = time.perf_counter()
        ray.init(
            address="local",
            num_cpus=2,
            include_dashboard=False,
            log_to_driver=False,
            logging_level=logging.ERROR,
        )
        t1 = time.perf_counter()
        task = ray.remote(num_cpus=1)(_noop)
        ray.get([task.remote() for _ in range(2)])
        t2 = time.perf_counter()
        ray.shutdown()
        t3 = time.perf_counter()
        rows.append({"init": t1 - t0, "first_tasks": t2 - t1, "shutdown": t3 - t2, "total": t3 - t0})
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--players", default="S1,S2")
    parser.add_argument("--seeds", type=int, default=1)
    parser.add_argument("--steps", type=int, default=2048)
    parser.add_argument("--starts", type=int, default=2)
    args = parser.parse_args()
    if not ray_available():
        raise SystemExit("Ray is not installed: pip install -e '.[cluster]'")
    load0 = os.getloadavg()
    print(f"machine: {os.cpu_count()} CPUs, load average {load0[0]:.2f} {load0[1]:.2f} {load0[2]:.2f}")
    print(f"commit: {_commit()}")
    rows = startup(args.starts)
    for key in ("init", "first_tasks", "shutdown", "total"):
        values = ", ".join(f"{r[key]:.1f}" for r in rows)
        print(f"ray start-up {key:11s}: {values} s")
    config = dataclasses.replace(
        ExperimentConfig.quick(),
        players=tuple(args.players.split(",")),
        seeds=args.seeds,
        steps=args.steps,
        teacher="random",
    )
    runs = len(config.players) * 2 * config.seeds
    print(
        f"study: {runs} runs ({args.players}, {args.seeds} seeds, gail and gailhf), {args.steps} steps each"
    )
    walls, tables = {}, {}
    with tempfile.TemporaryDirectory() as tmp:
        for workers in (1, 2):
            out = Path(tmp) / f"w{workers}"
            t0 = time.perf_counter()
            summary = run_preliminary(config, out, engine=Engine(workers=workers), log=lambda line: None)
            walls[workers] = time.perf_counter() - t0
            tables[workers] = [(out / n).read_text() for n in ("scores.csv", "curves.csv")]
            per_run = [r["seconds"] for r in summary["runs"].values()]
            print(
                f"--workers {workers}: {walls[workers]:.1f} s; a run took "
                f"{min(per_run):.1f}-{max(per_run):.1f} s (longer with 2 workers: cores shared)",
                flush=True,
            )
    load1 = os.getloadavg()
    print(f"speed-up --workers 2 vs 1: {walls[1] / walls[2]:.2f}x (goal 1.7x)")
    print(f"same scores.csv and curves.csv: {tables[1] == tables[2]}")
    print(f"load average after: {load1[0]:.2f} {load1[1]:.2f} {load1[2]:.2f}")


if __name__ == "__main__":
    main()
