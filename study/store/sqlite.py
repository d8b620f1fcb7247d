"""The SQLite backend, the embedded default: one file per study, its pragmas, locks and damage checks.

Connections use foreign keys, a busy timeout and full sync on commit, so a commit that
returned survives a kill of the process (and a power cut). The journal is WAL for a new
database: readers never block the writer, and processes on one machine (a session beside
a trainer) write concurrently. WAL needs shared memory, so for stations on *different*
machines sharing a network folder, create or convert the database with
``open_db(path, journal="delete")`` (rollback journal, file locks); the mode is kept in the
file and later opens leave it as it is. Writes begin ``BEGIN IMMEDIATE``: one writer at a
time, waiting up to the busy timeout for the lock.

A new database file is created ``0600`` (``files.create_private``; SQLite gives its -wal,
-shm and -journal the same mode). An existing file is checked with ``PRAGMA quick_check``
on a read-only connection before it is used (0.3-0.5 s for 40 MB), so a damaged file is
refused in one line and never written into; a file this process already holds open (a
round's writer beside its session) is not checked again.

``study.store.db`` is the API; this module is its SQLite ``Backend`` (``study.store.backend``).
"""

from __future__ import annotations

import os
import shlex
import sqlite3
import threading
import weakref
from pathlib import Path

from study.store import schema
from study.store.backend import MEMBERS
from study.store.errors import StoreError
from study.store.files import create_private

__all__ = [*MEMBERS, "DEFAULT_DB", "damaged"]  # a Backend (backend.MEMBERS) and its own

MIGRATIONS, REBUILDS = schema.MIGRATIONS, schema.REBUILDS

NAME = "sqlite"
DEFAULT_DB = "study.db"
BUSY_TIMEOUT_S = 30.0


def errors() -> tuple[type[BaseException], ...]:
    """The driver's exceptions that ``explain`` turns into one line."""
    return (sqlite3.Error,)


def location(conn: sqlite3.Connection) -> str:
    """The file behind ``conn`` (``:memory:`` for an in-memory database)."""
    for row in conn.execute("PRAGMA database_list"):
        if row[1] == "main":
            return row[2] or ":memory:"
    return "?"


def explain(exc: sqlite3.Error, path: str, doing: str, timeout: float = BUSY_TIMEOUT_S) -> StoreError:
    """A ``StoreError`` that says what went wrong with ``path`` and how to fix it."""
    text = str(exc).lower()
    if "locked" in text or "busy" in text:
        return StoreError(
            f"{doing} {path}: the database stayed locked by another process for over "
            f"{timeout:g} s; finish or close the other haru process and try again"
        )
    if "readonly" in text or "read-only" in text:
        return StoreError(
            f"{doing} {path}: the file or its folder is read-only; make both writable "
            "(chmod u+w) or give --db a writable path (data already saved is kept)"
        )
    if "full" in text:
        return StoreError(
            f"{doing} {path}: the disk (or the database's size limit) is full; free some space "
            "and try again (data already saved is kept)"
        )
    if "disk i/o error" in text:
        return StoreError(
            f"{doing} {path}: a write to the disk failed (disk I/O error): the disk may be full, "
            "removed or failing; free space or check the drive and try again (data already saved is kept)"
        )
    if "unable to open" in text or "cannot open" in text:
        return StoreError(
            f"{doing} {path}: cannot open the file; check that its folder exists and is writable"
        )
    if _is_damage(exc):
        return damaged(path, str(exc))
    if "not a database" in text:
        return StoreError(
            f"{doing} {path}: this is not a healthy SQLite database ({exc}); restore it from a backup "
            "or give --db the study's .db file"
        )
    if isinstance(exc, sqlite3.IntegrityError):
        return StoreError(f"{doing} {path}: {exc}; check the ids given")
    return StoreError(f"{doing} {path}: {exc}")


def damaged(path: str, detail: str) -> StoreError:
    """The one-line refusal of a damaged database file: what is wrong and how to get the data back."""
    detail = " ".join(detail.replace("*** in database main ***", "").split()) or "integrity check failed"
    file = Path(path)
    rescue = shlex.quote(str(file.with_name(f"{file.stem}-recovered{file.suffix or '.db'}")))
    return StoreError(
        f"{path} is damaged ({detail}); restore it from a backup, or copy "
        f"what is readable with: sqlite3 {shlex.quote(path)} .recover | sqlite3 {rescue}"
    )


def timeout(conn: sqlite3.Connection) -> float:
    """The connection's busy timeout in seconds (how long a write waits for the lock)."""
    try:
        return conn.execute("PRAGMA busy_timeout").fetchone()[0] / 1000
    except sqlite3.Error:
        return BUSY_TIMEOUT_S


def set_timeout(conn: sqlite3.Connection, seconds: float) -> None:
    """Wait at most ``seconds`` for a lock from now on."""
    conn.execute(f"PRAGMA busy_timeout = {int(seconds * 1000)}")


def begin(conn: sqlite3.Connection, *, nested: bool, exclusive: bool = True) -> None:
    """Open a write transaction (``BEGIN IMMEDIATE``: the write lock now) or, nested, a savepoint.

    ``exclusive`` is PostgreSQL's choice; SQLite has one writer at a time whatever it says.
    """
    conn.execute("SAVEPOINT haru_write" if nested else "BEGIN IMMEDIATE")


def commit(conn: sqlite3.Connection, *, nested: bool) -> None:
    """Commit what ``begin`` opened."""
    conn.execute("RELEASE haru_write" if nested else "COMMIT")


def rollback(conn: sqlite3.Connection, *, nested: bool) -> None:
    """Undo what ``begin`` opened; quiet when there is nothing left to undo."""
    try:
        if nested:
            conn.execute("ROLLBACK TO haru_write")
            conn.execute("RELEASE haru_write")
        else:
            conn.execute("ROLLBACK")
    except sqlite3.Error:
        pass


def begin_snapshot(conn: sqlite3.Connection) -> None:
    """A read transaction: every read until ``commit`` sees one state of the file."""
    conn.execute("BEGIN")


def schema_version(conn: sqlite3.Connection) -> int:
    """The schema version the file says it has (``PRAGMA user_version``; 0 for a new file)."""
    return int(conn.execute("PRAGMA user_version").fetchone()[0])


def set_version(conn: sqlite3.Connection, version: int) -> None:
    """Record ``version`` in the file, inside the migration's transaction."""
    conn.execute(f"PRAGMA user_version = {int(version)}")


def foreign_keys_off(conn: sqlite3.Connection, path: str) -> None:
    """Switch foreign keys off for a table rebuild (only possible outside a transaction)."""
    conn.execute("PRAGMA foreign_keys = OFF")
    if conn.execute("PRAGMA foreign_keys").fetchone()[0]:  # a no-op inside a transaction
        raise StoreError(f"cannot migrate {path} inside an open transaction; commit it first")


def foreign_keys_on(conn: sqlite3.Connection) -> None:
    """Switch foreign keys back on after a rebuild."""
    conn.execute("PRAGMA foreign_keys = ON")


def foreign_key_violations(conn: sqlite3.Connection) -> int:
    """Rows that refer to missing rows (``PRAGMA foreign_key_check``)."""
    return len(conn.execute("PRAGMA foreign_key_check").fetchall())


def integrity(conn: sqlite3.Connection) -> tuple[list[str], int, str]:
    """(``PRAGMA integrity_check`` lines, foreign-key violations, journal mode)."""
    lines = [str(r[0]) for r in conn.execute("PRAGMA integrity_check")]
    journal = str(conn.execute("PRAGMA journal_mode").fetchone()[0])
    return lines, foreign_key_violations(conn), journal


def table_names(conn: sqlite3.Connection) -> list[str]:
    """The schema's tables, sorted by name."""
    rows = conn.execute(
        "SELECT name FROM sqlite_master WHERE type = 'table' AND name NOT LIKE 'sqlite_%' ORDER BY name"
    )
    return [str(r[0]) for r in rows]


def _connect(path: str, *, readonly: bool, busy_timeout: float, journal: str | None) -> sqlite3.Connection:
    if path == ":memory:":
        uri = "file::memory:"
    else:
        uri = Path(path).resolve().as_uri() + ("?mode=ro" if readonly else "?mode=rwc")
    conn = sqlite3.connect(
        uri,
        uri=True,
        timeout=busy_timeout,
        isolation_level=None,
        check_same_thread=False,
        factory=_Connection,
    )
    conn.row_factory = sqlite3.Row
    conn.execute(f"PRAGMA busy_timeout = {int(busy_timeout * 1000)}")
    conn.execute("PRAGMA foreign_keys = ON")
    if not readonly and path != ":memory:":
        new = conn.execute("PRAGMA page_count").fetchone()[0] == 0
        want = journal or ("wal" if new else None)
        if want is not None:
            mode = conn.execute(f"PRAGMA journal_mode = {want}").fetchone()[0]
            if str(mode).lower() != want:
                raise sqlite3.OperationalError(f"cannot switch the journal to {want} (got {mode})")
    conn.execute("PRAGMA synchronous = FULL")
    return conn


class _Connection(sqlite3.Connection):
    """A connection that remembers which file it holds open (``connect`` checks a file once while held)."""

    file_id: tuple[int, int] | None = None
    checked = True  # False until ``check`` looked at a file no read-only look could check

    def close(self) -> None:
        with _HELD_LOCK:
            _HELD.discard(self)
        super().close()


_HELD: weakref.WeakSet[_Connection] = weakref.WeakSet()
_HELD_LOCK = threading.Lock()


def _file_id(file: Path) -> tuple[int, int]:
    stat = file.stat()
    return stat.st_dev, stat.st_ino


def _held(file_id: tuple[int, int]) -> bool:
    with _HELD_LOCK:
        return any(c.file_id == file_id for c in _HELD)


def _hold(conn: sqlite3.Connection) -> None:
    if isinstance(conn, _Connection) and conn.file_id is not None:
        with _HELD_LOCK:
            _HELD.add(conn)


def _quick_check(conn: sqlite3.Connection) -> str | None:
    """The first problem ``PRAGMA quick_check`` finds (b-tree pages, records), or None when healthy."""
    rows = [str(r[0]) for r in conn.execute("PRAGMA quick_check(1)")]
    return None if rows == ["ok"] else "PRAGMA quick_check: " + "; ".join(rows)


def _is_damage(exc: sqlite3.Error) -> bool:
    text = str(exc).lower()
    return "malformed" in text or "corrupt" in text


def _refuse_damaged(path: str, busy_timeout: float) -> bool:
    """Raise ``StoreError`` when the file is damaged, looking through a read-only connection.

    A read-only look writes nothing, not even the WAL checkpoint a writer's close can make.
    False when no read-only look was possible (a hot journal to roll back): check on the writer.
    """
    try:
        probe = _connect(path, readonly=True, busy_timeout=busy_timeout, journal=None)
        try:
            problem = _quick_check(probe)
        finally:
            probe.close()
    except sqlite3.Error as exc:
        if _is_damage(exc):
            raise damaged(path, str(exc)) from exc
        return False
    if problem is not None:
        raise damaged(path, problem)
    return True


def _check_writable(file: Path) -> None:
    """Refuse at once a file SQLite could only open read-only.

    ``os.access``, never ``open``/``close``: closing any descriptor of the file drops all of
    this process's POSIX locks on it, those of its open connections included; a reader in
    another process then took itself for the last user and deleted the WAL under us.
    """
    if not os.access(file, os.W_OK):
        raise StoreError(
            f"cannot open {file} for writing: the file is read-only; make it and its folder "
            "writable (chmod u+w) or give --db a writable path (data already saved is kept)"
        )


def _check_file(
    text: str, *, create: bool, readonly: bool, busy_timeout: float
) -> tuple[bool, tuple[int, int] | None]:
    """Refuse a path that is no database file (or cannot become one); (already checked, file id)."""
    file = Path(text)
    if file.is_dir():
        raise StoreError(f"{text} is a folder; give --db the study's .db file (e.g. {file / DEFAULT_DB})")
    if (not create or readonly) and not file.exists():
        raise StoreError(f"no database at {text}; give --db the study's .db file (default {DEFAULT_DB})")
    if not file.parent.exists():
        raise StoreError(f"cannot create {text}: the folder {file.parent} does not exist; create it first")
    if file.exists() and not readonly:
        _check_writable(file)
    checked = create_private(file) if not file.exists() and not readonly else False
    file_id = _file_id(file)
    return checked or _held(file_id) or _refuse_damaged(text, busy_timeout), file_id


def connect(
    target: str,
    *,
    create: bool = True,
    readonly: bool = False,
    busy_timeout: float = BUSY_TIMEOUT_S,
    journal: str | None = None,
) -> sqlite3.Connection:
    """A connection to the file ``target`` (``:memory:``: a new in-memory database).

    ``create=False`` or ``readonly`` refuse a missing file; a new file is created ``0600``. A
    file not held open by this process is checked through a read-only connection first
    (``PRAGMA quick_check``), so a damaged one is refused before anything is written into it.
    """
    if journal not in (None, "wal", "delete"):
        raise StoreError(f"journal={journal!r}: use 'wal' (one machine) or 'delete' (a network folder)")
    checked, file_id = True, None
    if target != ":memory:":
        checked, file_id = _check_file(target, create=create, readonly=readonly, busy_timeout=busy_timeout)
    try:
        conn = _connect(target, readonly=readonly, busy_timeout=busy_timeout, journal=journal)
    except sqlite3.Error as exc:
        raise explain(exc, target, "cannot open") from exc
    conn.checked, conn.file_id = checked, file_id
    return conn


def check(conn: sqlite3.Connection, where: str, *, create: bool = True, readonly: bool = False) -> None:
    """Refuse a damaged file not checked before it was connected; then it counts as held open."""
    if not getattr(conn, "checked", True):
        problem = _quick_check(conn)
        if problem is not None:
            raise damaged(where, problem)
    _hold(conn)


def shown(target: str) -> str:
    """The file as given."""
    return target


def reopen(conn: sqlite3.Connection, busy_timeout: float) -> sqlite3.Connection:
    """A second connection to the same file (a round's background writer); the file is held, so checked."""
    where = location(conn)
    again = connect(where, busy_timeout=busy_timeout)
    try:
        check(again, where)
    except BaseException:
        again.close()
        raise
    return again


def after_copy(conn: sqlite3.Connection, tables: list[str]) -> None:
    """Nothing to do: a new row's id follows the highest one (``INTEGER PRIMARY KEY``)."""
