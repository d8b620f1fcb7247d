"""The study database: one SQLite file, its connection settings and its migrations.

``open_db`` creates a database or brings an older one up to ``SCHEMA_VERSION``. Every
migration applied is recorded in the database itself (table ``schema_migrations`` and
``PRAGMA user_version``), inside the same transaction as its changes. Connections use
foreign keys, a busy timeout and full sync on commit, so a commit that returned
survives a kill of the process (and a power cut).

The journal is WAL for a new database: readers never block the writer, and processes
on one machine (a session beside a trainer) write concurrently. WAL needs shared
memory, so for stations on *different* machines sharing a network folder, create or
convert the database with ``open_db(path, journal="delete")`` (rollback journal,
file locks); the mode is kept in the file and later opens leave it as it is.

Writes go through ``write(conn)``, a ``BEGIN IMMEDIATE`` transaction that turns
SQLite's failures (locked, read-only, disk full) into one-line ``StoreError`` messages.

A new database file is created ``0600`` (``files.create_private``; SQLite gives its -wal,
-shm and -journal the same mode). An existing file is checked with ``PRAGMA quick_check``
on a read-only connection before it is used (0.3-0.5 s for 40 MB), so a damaged file is
refused in one line and never written into; a file this process already holds open (a
round's writer beside its session) is not checked again.
"""

from __future__ import annotations

import contextlib
import os
import shlex
import sqlite3
import threading
import weakref
from collections.abc import Iterator
from datetime import UTC, datetime
from pathlib import Path

from study.store.files import create_private
from study.store.schema import MIGRATIONS, REBUILDS

__all__ = [
    "StoreError",
    "SCHEMA_VERSION",
    "DEFAULT_DB",
    "open_db",
    "open_existing",
    "migrate",
    "schema_version",
    "db_path",
    "write",
    "busy_timeout",
    "now",
    "explain",
    "damaged",
    "check_choice",
    "found",
]

SCHEMA_VERSION = len(MIGRATIONS)
DEFAULT_DB = "study.db"
BUSY_TIMEOUT_S = 30.0


class StoreError(ValueError):
    """A store problem the user can fix: the message says what and how."""


def now() -> str:
    """The current UTC time as ISO 8601 text, the form every stored time has."""
    return datetime.now(UTC).isoformat(timespec="milliseconds")


def db_path(conn: sqlite3.Connection) -> str:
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


def _explain(exc: sqlite3.Error, conn: sqlite3.Connection, doing: str) -> StoreError:
    try:
        timeout = conn.execute("PRAGMA busy_timeout").fetchone()[0] / 1000
    except sqlite3.Error:
        timeout = BUSY_TIMEOUT_S
    return explain(exc, db_path(conn), doing, timeout)


@contextlib.contextmanager
def write(conn: sqlite3.Connection, doing: str = "cannot write to") -> Iterator[sqlite3.Connection]:
    """One write transaction (``BEGIN IMMEDIATE`` ... ``COMMIT``); rolled back on any error.

    Inside another ``write`` it is a savepoint, so ``with write(conn): add_a(...); add_b(...)``
    commits both or neither.
    """
    nested = conn.in_transaction
    try:
        conn.execute("SAVEPOINT haru_write" if nested else "BEGIN IMMEDIATE")
    except sqlite3.Error as exc:
        raise _explain(exc, conn, doing) from exc
    try:
        yield conn
        conn.execute("RELEASE haru_write" if nested else "COMMIT")
    except BaseException as exc:
        with contextlib.suppress(sqlite3.Error):
            if nested:
                conn.execute("ROLLBACK TO haru_write")
                conn.execute("RELEASE haru_write")
            else:
                conn.execute("ROLLBACK")
        if isinstance(exc, sqlite3.Error):
            raise _explain(exc, conn, doing) from exc
        raise


@contextlib.contextmanager
def busy_timeout(conn: sqlite3.Connection, seconds: float) -> Iterator[None]:
    """Wait at most ``seconds`` for a lock inside the block, then the connection's own timeout again."""
    saved = int(conn.execute("PRAGMA busy_timeout").fetchone()[0])
    conn.execute(f"PRAGMA busy_timeout = {int(seconds * 1000)}")
    try:
        yield
    finally:
        conn.execute(f"PRAGMA busy_timeout = {saved}")


def schema_version(conn: sqlite3.Connection) -> int:
    """The schema version the database says it has (0 for a new file)."""
    return int(conn.execute("PRAGMA user_version").fetchone()[0])


def migrate(conn: sqlite3.Connection, target: int = SCHEMA_VERSION) -> list[int]:
    """Apply the migrations up to ``target``, each in its own transaction; the versions applied."""
    if not 0 <= target <= SCHEMA_VERSION:
        raise StoreError(f"schema version {target} does not exist; this code knows 1..{SCHEMA_VERSION}")
    path = db_path(conn)
    applied: list[int] = []
    if schema_version(conn) == target:  # the usual case: no write lock needed
        return applied
    while True:
        # A table rebuild (``schema.REBUILDS``) runs with foreign keys off, which SQLite only
        # switches outside a transaction: peek at the version now, look again under the lock.
        rebuild = schema_version(conn) + 1 in REBUILDS
        if rebuild:
            _foreign_keys_off(conn, path)
        try:
            with write(conn, "cannot migrate"):
                version = schema_version(conn)
                if version > SCHEMA_VERSION:
                    raise _newer(path, version)
                if version >= target:
                    return applied
                if (version + 1 in REBUILDS) != rebuild:  # another process migrated meanwhile
                    continue
                before = _foreign_key_violations(conn) if rebuild else 0
                name, statements = MIGRATIONS[version]
                for statement in statements:
                    conn.execute(statement)
                if rebuild and _foreign_key_violations(conn) > before:
                    raise StoreError(
                        f"cannot migrate {path} to version {version + 1}: rebuilding a table left rows "
                        "referring to missing rows; nothing was changed, report this to the haru-study team"
                    )
                conn.execute(
                    "INSERT INTO schema_migrations (version, name, applied_at) VALUES (?, ?, ?)",
                    (version + 1, name, now()),
                )
                conn.execute(f"PRAGMA user_version = {version + 1}")
        finally:
            if rebuild:
                conn.execute("PRAGMA foreign_keys = ON")
        applied.append(version + 1)


def _newer(path: str, version: int) -> StoreError:
    return StoreError(
        f"{path} was made by a newer haru (schema version {version} > {SCHEMA_VERSION}); update "
        "haru-study (pip install -U haru-study) to use it; an older haru cannot migrate it"
    )


def _foreign_keys_off(conn: sqlite3.Connection, path: str) -> None:
    conn.execute("PRAGMA foreign_keys = OFF")
    if conn.execute("PRAGMA foreign_keys").fetchone()[0]:  # a no-op inside a transaction
        raise StoreError(f"cannot migrate {path} inside an open transaction; commit it first")


def _foreign_key_violations(conn: sqlite3.Connection) -> int:
    return len(conn.execute("PRAGMA foreign_key_check").fetchall())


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
    """A connection that remembers which file it holds open (``open_db`` checks a file once while held)."""

    file_id: tuple[int, int] | None = None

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


def _hold(conn: sqlite3.Connection, file_id: tuple[int, int]) -> None:
    if isinstance(conn, _Connection):
        conn.file_id = file_id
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


def open_db(
    path: str | Path = DEFAULT_DB,
    *,
    create: bool = True,
    readonly: bool = False,
    busy_timeout: float = BUSY_TIMEOUT_S,
    journal: str | None = None,
) -> sqlite3.Connection:
    """Open (creating or migrating) the study database at ``path``.

    ``create=False`` refuses a missing file; ``readonly=True`` opens without writing and
    refuses a database whose schema is not this code's ``SCHEMA_VERSION``. ``journal``
    (``wal`` or ``delete``) sets the journal mode; None keeps the file's (WAL when new).
    A new file is created ``0600``; a damaged one (``PRAGMA quick_check``) is refused with
    ``StoreError`` before anything is written into it.
    """
    if journal not in (None, "wal", "delete"):
        raise StoreError(f"journal={journal!r}: use 'wal' (one machine) or 'delete' (a network folder)")
    text = str(path)
    checked = text == ":memory:"
    file_id = None
    if text != ":memory:":
        file = Path(text)
        if file.is_dir():
            raise StoreError(f"{text} is a folder; give --db the study's .db file (e.g. {file / DEFAULT_DB})")
        if (not create or readonly) and not file.exists():
            raise StoreError(f"no database at {text}; give --db the study's .db file (default {DEFAULT_DB})")
        if not file.parent.exists():
            raise StoreError(
                f"cannot create {text}: the folder {file.parent} does not exist; create it first"
            )
        if file.exists() and not readonly:
            _check_writable(file)
        checked = create_private(file) if not file.exists() and not readonly else False
        file_id = _file_id(file)
        checked = checked or _held(file_id) or _refuse_damaged(text, busy_timeout)
    try:
        conn = _connect(text, readonly=readonly, busy_timeout=busy_timeout, journal=journal)
    except sqlite3.Error as exc:
        raise explain(exc, text, "cannot open") from exc
    try:
        problem = None if checked else _quick_check(conn)
        if problem is not None:
            raise damaged(text, problem)
        if readonly:
            version = schema_version(conn)
            if version > SCHEMA_VERSION:
                raise _newer(text, version)
            if version != SCHEMA_VERSION:
                raise StoreError(
                    f"{text} has schema version {version}, this haru uses {SCHEMA_VERSION}; "
                    f"open it once for writing (haru db check --db {text}) to migrate it"
                )
        else:
            migrate(conn)
    except sqlite3.Error as exc:
        conn.close()
        raise explain(exc, text, "cannot open", busy_timeout) from exc
    except BaseException:
        conn.close()
        raise
    if file_id is not None:
        _hold(conn, file_id)
    return conn


def open_existing(
    path: str | Path, *, busy_timeout: float = BUSY_TIMEOUT_S
) -> tuple[sqlite3.Connection, bool]:
    """Open an existing database for writing, or read-only when it cannot be written; (conn, writable)."""
    try:
        return open_db(path, create=False, busy_timeout=busy_timeout), True
    except StoreError as exc:
        if "read-only" not in str(exc):
            raise
    return open_db(path, readonly=True, busy_timeout=busy_timeout), False


def check_choice(value: str, allowed: tuple[str, ...], what: str) -> None:
    """Refuse ``value`` unless it is one of ``allowed``."""
    if value not in allowed:
        raise StoreError(f"{what} {value!r} is not one of {', '.join(allowed)}")


def found(cur: sqlite3.Cursor, what: str, ident: int) -> None:
    """Refuse an UPDATE that touched no row: the id does not exist."""
    if cur.rowcount == 0:
        raise StoreError(f"no {what} {ident} in the database")
