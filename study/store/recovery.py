"""Rounds left ``running`` by a process that died: who wrote them, and marking them interrupted.

A round records its writer's pid, hostname and process start (boot id and start
tick from ``/proc`` on Linux), so a pid reused by another program after a crash or
a reboot is not mistaken for the writer still playing.
"""

from __future__ import annotations

import os
import socket

from study.store.db import Connection, write
from study.store.db import now as _now
from study.store.schema import winner_case

__all__ = ["process_identity", "process_alive", "recover_interrupted", "stale_rounds"]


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


def stale_rounds(conn: Connection) -> tuple[list[int], list[tuple[int, str]]]:
    """Running rounds whose writer is gone (ids) and those written on other hosts (id, host)."""
    host = socket.gethostname()
    dead: list[int] = []
    elsewhere: list[tuple[int, str]] = []
    rows = conn.execute(
        "SELECT id, writer_pid, writer_host, writer_start FROM rounds WHERE status = 'running' ORDER BY id"
    ).fetchall()
    for row in rows:
        if row["writer_host"] not in (None, host):
            elsewhere.append((int(row["id"]), str(row["writer_host"])))
        elif row["writer_pid"] is None or not process_alive(int(row["writer_pid"]), row["writer_start"]):
            dead.append(int(row["id"]))
    return dead, elsewhere


def recover_interrupted(conn: Connection, *, other_hosts: bool = False) -> list[int]:
    """Mark ``interrupted`` the running rounds whose writing process on this host is gone; their ids.

    The score kept is the last one committed with the round's frames. Rounds written
    on another host are left alone (run this there) unless ``other_hosts``: use that
    only when no other station is playing. A live writer's round here is untouched.
    """
    dead, elsewhere = stale_rounds(conn)
    if other_hosts:
        dead = sorted(dead + [rid for rid, _ in elsewhere])
    if not dead:
        return []
    with write(conn, "cannot mark interrupted rounds in"):
        stamp = _now()
        marked = []
        for round_id in dead:
            cur = conn.execute(
                f"UPDATE rounds SET status = 'interrupted', finished_at = ?, winner = {winner_case()} "
                "WHERE id = ? AND status = 'running'",
                (stamp, round_id),
            )
            if cur.rowcount:
                marked.append(round_id)
    return marked
