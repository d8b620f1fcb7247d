"""What a benchmark ran on: the one header line the bench scripts print first."""

from __future__ import annotations

import os
import platform
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def machine_line(*, load: bool = False) -> str:
    """``machine: CPU, N cpus; commit HASH`` (and the load average with ``load``)."""
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=ROOT)
    cpu = platform.processor() or platform.machine()
    line = f"machine: {cpu}, {os.cpu_count()} cpus; commit {commit.stdout.strip()}"
    return line + (f"; load {os.getloadavg()}" if load else "")
