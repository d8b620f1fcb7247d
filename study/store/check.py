"""``haru db check``'s work: integrity, counts, rounds that did not finish, unfinished sessions.

A file too damaged to read (``open_db`` refuses most on open, after ``PRAGMA quick_check``)
raises ``StoreError`` saying how to get the data back, never a raw SQLite error. On a
PostgreSQL server the server checks its own pages and enforces every foreign key, so the
integrity line reports the server instead of a journal.

The files around the store are checked too: every model file the ``models`` table records
is hashed against its sha256 (a relative path is looked for from the working folder, the
database's folder and the project's), every watch or test round that a random stand-in
played for want of a taught version is a problem, and so (with ``strict``) is every
failure the live learner stored.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

from study.game.model_file import file_sha256
from study.store import model_rows, round_rows, session_rows
from study.store.db import (
    Connection,
    backend_name,
    database_errors,
    db_path,
    explain,
    schema_version,
)
from study.store.db import integrity as integrity_of
from study.store.round_rows import recover_interrupted, stale_rounds
from study.store.session_rows import learner_errors
from study.store.shared import table_counts

__all__ = ["CheckReport", "check_db"]


@dataclass(frozen=True)
class CheckReport:
    """What a check found; ``problems`` empty means healthy."""

    path: str
    version: int
    journal: str
    integrity: list[str]
    foreign_key_violations: int
    counts: dict[str, int]
    rounds_by_status: dict[str, int]
    interrupted: list[int]
    recovered: list[int]
    running_elsewhere: list[tuple[int, str]]
    running_alive: list[int]
    unfinished_sessions: list[tuple[int, str, str]]
    problems: list[str] = field(default_factory=list)
    stalled: list[int] = field(default_factory=list)  # ended for lack of progress
    capped: list[int] = field(default_factory=list)  # stopped at their frame limit
    stand_ins: list[int] = field(default_factory=list)  # watch/test rounds without a taught version
    learner_failures: list[tuple[int, str]] = field(default_factory=list)  # (session id, message)
    watched: list[int] = field(default_factory=list)  # watch rounds: Haru vs a scripted opponent, timed

    def lines(self) -> list[str]:
        """The report as printable lines."""
        ok = self.integrity == ["ok"]
        engine = "server" if self.journal.startswith("PostgreSQL") else "journal"
        out = [
            f"{self.path}: schema version {self.version}, {engine} {self.journal}, "
            f"integrity {'ok' if ok else 'FAILED'}, "
            f"foreign keys {'ok' if not self.foreign_key_violations else 'FAILED'}",
            "tables: " + ", ".join(f"{k} {v}" for k, v in self.counts.items()),
            "rounds: " + (", ".join(f"{v} {k}" for k, v in sorted(self.rounds_by_status.items())) or "none"),
        ]
        for status, ids in (
            ("interrupted", self.interrupted),
            ("stalled", self.stalled),
            ("capped", self.capped),
        ):
            if ids:
                out.append(f"{status} rounds: {len(ids)} (round{'s' if len(ids) > 1 else ''} {_ids(ids)})")
        sessions = ", ".join(f"{p} #{i} {st}" for i, p, st in self.unfinished_sessions)
        stand_ins = _ids(self.stand_ins)
        notes = [  # (whether it is shown, the line)
            (stand_ins, f"rounds played by a random stand-in (no taught version): {stand_ins}"),
            *((True, f"learner failed in session #{sid}: {text}") for sid, text in self.learner_failures),
            (
                self.watched,
                f"watch rounds: {len(self.watched)} (Haru against a scripted opponent; capped at their set "
                "time is how they end, not a problem)",
            ),
            (
                self.recovered,
                f"recovered: rounds {_ids(self.recovered)} were left running by a process that is gone; "
                "now marked interrupted",
            ),
            (self.running_alive, f"running now (writer alive): rounds {_ids(self.running_alive)}"),
            *(
                (True, f"round {rid} is running on host {host}; run 'haru db check' there to recover it")
                for rid, host in self.running_elsewhere
            ),
            (sessions, f"unfinished sessions: {len(self.unfinished_sessions)} ({sessions})"),
        ]
        out += [line for shown, line in notes if shown]
        out.append("problems: " + ("; ".join(self.problems) if self.problems else "none"))
        return out


def _ids(ids: list[int]) -> str:
    return ", ".join(str(i) for i in ids)


def check_db(
    conn: Connection, *, recover: bool = True, strict: bool = False, other_hosts: bool = False
) -> CheckReport:
    """Check the database; ``recover`` marks dead writers' rounds interrupted first.

    Problems are a failed integrity or foreign-key check and rounds found left
    running by a dead process; with ``strict`` also any interrupted, stalled or capped
    round and any unfinished session. ``other_hosts`` counts rounds running on other hosts as dead.
    """
    try:
        return _check(conn, recover=recover, strict=strict, other_hosts=other_hosts)
    except database_errors() as exc:
        raise explain(exc, db_path(conn), "cannot check") from exc


def _check(conn: Connection, *, recover: bool, strict: bool, other_hosts: bool) -> CheckReport:
    integrity, fk, journal = integrity_of(conn)
    dead, elsewhere = stale_rounds(conn)
    if other_hosts:
        dead, elsewhere = sorted(dead + [rid for rid, _ in elsewhere]), []
    recovered = recover_interrupted(conn, other_hosts=other_hosts) if recover and dead else []
    by_status = round_rows.status_counts(conn)
    ended = {status: round_rows.ended_ids(conn, status) for status in ("interrupted", "stalled", "capped")}
    watched = round_rows.watch_round_ids(conn)
    interrupted = ended["interrupted"]
    away = {rid for rid, _ in elsewhere}
    alive = [rid for rid in round_rows.running_ids(conn) if rid not in away and rid not in dead]
    unfinished = session_rows.unfinished_sessions(conn)
    problems = _model_problems(conn)
    stand_ins = round_rows.stand_in_ids(conn)
    if stand_ins:
        problems.append(
            f"rounds {_ids(stand_ins)} were watch or test rounds played by a random stand-in, no taught "
            "version; leave them out of the analysis or run those participants' sessions again"
        )
    failures = [(sid, message) for _, sid, message, _ in learner_errors(conn)]
    if strict and failures:
        problems.append(f"{len(failures)} learner failures (--strict); the lines above say what failed")
    if integrity != ["ok"]:
        problems.append(
            "integrity check failed: " + "; ".join(integrity[:5]) + "; restore the file from a backup"
        )
    if fk:
        problems.append(f"{fk} rows refer to missing rows (PRAGMA foreign_key_check)")
    if dead:
        verb = "were marked interrupted" if recover else "need 'haru db check' without --no-recover"
        problems.append(f"rounds {_ids(dead)} were left running by a process that died and {verb}")
    for status, ids in ended.items():
        if strict and ids:
            problems.append(f"{len(ids)} {status} rounds (--strict)")
    if strict and unfinished:
        problems.append(f"{len(unfinished)} unfinished sessions (--strict)")
    return CheckReport(
        path=db_path(conn),
        version=schema_version(conn),
        journal=journal,
        integrity=integrity,
        foreign_key_violations=fk,
        counts=table_counts(conn),
        rounds_by_status=by_status,
        interrupted=interrupted,
        recovered=recovered,
        running_elsewhere=elsewhere,
        running_alive=alive,
        stalled=ended["stalled"],
        capped=ended["capped"],
        watched=watched,
        stand_ins=stand_ins,
        unfinished_sessions=unfinished,
        learner_failures=failures,
        problems=problems,
    )


def _model_problems(conn: Connection) -> list[str]:
    """A problem for every model file the store records that is missing or not its recorded sha256."""
    here = db_path(conn)
    roots = [Path.cwd(), Path(__file__).resolve().parents[2]]
    if backend_name(conn) == "sqlite" and here != ":memory:":
        roots.insert(1, Path(here).resolve().parent)
    problems = []
    for model_id, kind, path, sha256 in model_rows.model_files(conn):
        if kind == "scripted" or not sha256:
            continue
        candidates = [Path(path)] if os.path.isabs(path) else [root / path for root in roots]
        found = next((p for p in candidates if p.is_file()), None)
        if found is None:
            problems.append(
                f"model {model_id} file {path} is missing; restore it from a backup (sha256 {sha256[:12]})"
            )
        elif (actual := file_sha256(found)) != sha256:
            problems.append(
                f"model {model_id} file {found} changed since it was stored (sha256 {actual[:12]} != "
                f"{sha256[:12]}); restore it from a backup"
            )
    return problems
