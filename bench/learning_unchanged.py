"""Does a change alter what is learned? The fixed-seed runs at two commits, on this machine.

The tests never compare trained floats with a value recorded on another machine (torch's kernels
differ by CPU). Whether a refactor leaves learning unchanged is a question about two commits, so
this asks it on one machine, in one run: each of ``tests/learning/reference_runs.py``'s runs is
trained with the working tree's ``study`` and with the baseline commit's (a temporary detached
``git worktree``), each in its own process, and their parameters are compared.

Prints, per run: ``bit for bit``, or the largest difference and whether it is within the
cross-kernel tolerance (``KERNEL_ATOL``). Exits 1 when a run is not the same bit for bit: on one
machine a change that learns the same gives the same bits.

Usage: ``python bench/learning_unchanged.py --baseline REV [--run NAME ...]``
(runs: ppo-512, ppo-1024-workers, gailhf-1536; all by default, about a minute on 2 cores).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
RUNNER = ROOT / "tests" / "learning" / "reference_runs.py"
sys.path.insert(0, str(RUNNER.parent))

from reference_runs import KERNEL_ATOL, RUNS, max_difference  # noqa: E402


def git(*args: str, cwd: Path = ROOT) -> str:
    done = subprocess.run(["git", *args], cwd=cwd, capture_output=True, text=True)
    if done.returncode:
        raise SystemExit(f"error: git {' '.join(args)}: {done.stderr.strip()}")
    return done.stdout.strip()


def trained(name: str, tree: Path, out: Path) -> list[np.ndarray]:
    """``name`` trained in a child process that imports ``study`` from ``tree``."""
    env = dict(os.environ, PYTHONPATH=str(tree))
    command = [sys.executable, str(RUNNER), name, str(out)]
    done = subprocess.run(command, env=env, capture_output=True, text=True)
    if done.returncode:
        tail = done.stderr.strip().splitlines()[-1:] or ["(no output)"]
        raise SystemExit(f"error: {name} at {tree} failed: {tail[0]}")
    with np.load(out) as saved:
        return [saved[f"arr_{i}"] for i in range(len(saved.files))]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--baseline", required=True, help="the commit to compare with (e.g. HEAD~1, a hash)")
    parser.add_argument(
        "--run", action="append", choices=sorted(RUNS), help="a run to compare (default: all)"
    )
    args = parser.parse_args()
    base = git("rev-parse", "--short", args.baseline)
    dirty = " + uncommitted changes" if git("status", "--porcelain", "--untracked-files=no") else ""
    print(f"working tree {git('rev-parse', '--short', 'HEAD')}{dirty} against {base}")
    differs = False
    with tempfile.TemporaryDirectory() as tmp:
        tree = Path(tmp) / "baseline"
        git("worktree", "add", "--detach", str(tree), base)
        try:
            for name in args.run or sorted(RUNS):
                print(f"{name}: training at both commits ...", flush=True)
                now = trained(name, ROOT, Path(tmp) / "now.npz")
                then = trained(name, tree, Path(tmp) / "then.npz")
                if len(now) != len(then) or any(a.shape != b.shape for a, b in zip(now, then, strict=True)):
                    differs = True
                    print(f"{name}: DIFFERENT parameter shapes")
                    continue
                if all(np.array_equal(a, b) for a, b in zip(now, then, strict=True)):
                    print(f"{name}: bit for bit")
                    continue
                differs = True
                gap = max_difference(now, then)
                within = "within" if gap <= KERNEL_ATOL else "beyond"
                print(f"{name}: DIFFERENT, largest difference {gap:.3g}, {within} {KERNEL_ATOL}")
        finally:
            git("worktree", "remove", "--force", str(tree))
    return 1 if differs else 0


if __name__ == "__main__":
    sys.exit(main())
