"""Who writes a round: a process's identity, and whether it is still alive.

``round_rows.stale_rounds`` and ``round_rows.recover_interrupted`` find and mark the rounds
left ``running`` by a process that died.

A round records its writer's pid, hostname and process start (boot id and start
tick from ``/proc`` on Linux), so a pid reused by another program after a crash or
a reboot is not mistaken for the writer still playing.
"""

from __future__ import annotations

import os
import socket

__all__ = ["process_identity", "process_alive"]


def _boot_id() -> str:
    try:
        with open("/proc/sys/kernel/random/boot_id") as fh:
            return fh.read().strip()
    except OSError:
        return ""


def _proc_stat(pid: int) -> tuple[str, str] | None:
    """(state, start tick) of ``pid`` from /proc, or None when there is no such process."""
    try:
        with open(f"/proc/{pid}/stat") as fh:
            text = fh.read()
    except FileNotFoundError:
        return None
    fields = text[text.rindex(")") + 2 :].split()
    return fields[0], fields[19]


def _start_token(pid: int) -> str | None:
    if not os.path.exists("/proc/self/stat"):
        return None
    stat = _proc_stat(pid)
    return None if stat is None else f"{_boot_id()}:{stat[1]}"


def process_identity() -> tuple[int, str, str | None]:
    """(pid, hostname, start token) of this process."""
    return os.getpid(), socket.gethostname(), _start_token(os.getpid())


def process_alive(pid: int, start: str | None) -> bool:
    """Whether the process ``pid`` on this host is still the one that started at ``start``."""
    if os.path.exists("/proc/self/stat"):
        stat = _proc_stat(pid)
        if stat is None or stat[0] in ("Z", "X"):
            return False
        return start is None or start == f"{_boot_id()}:{stat[1]}"
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True
