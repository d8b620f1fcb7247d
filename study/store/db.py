"""The study database's API: opening, migrating and writing, whichever engine holds the study.

``--db`` is a SQLite file (``study.db``, the embedded default: ``study.store.sqlite``) or a
PostgreSQL URL (``postgresql://user@host:port/dbname``, several stations on one study:
``study.store.postgres``). The callers see one API; what differs between the engines
(placeholders, pragmas, locks, timeouts, error classes) lives in those two modules.

``open_db`` connects (the backend: ``study.store.backend.Backend``), checks (a damaged file,
a server database that is not a study) and migrates: it creates a database or brings an older
one up to ``SCHEMA_VERSION``. Every migration applied is recorded in the database itself
(table ``schema_migrations``, and SQLite's ``PRAGMA user_version``), inside the same
transaction as its changes. The callers never see a backend.

Writes go through ``write(conn)``, one transaction that turns the engine's failures
(locked, read-only, disk full, connection lost) into one-line ``StoreError`` messages.
It takes the study's write lock (SQLite ``BEGIN IMMEDIATE``; PostgreSQL an advisory
lock): a read-then-write such as taking a counterbalancing slot is never won twice.
"""

from __future__ import annotations

import contextlib
import sqlite3 as _sqlite3
from collections.abc import Iterator
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from study.store import postgres, sqlite
from study.store.backend import Backend
from study.store.errors import StoreError
from study.store.pg_url import check_conninfo, is_conninfo, is_url

__all__ = [
    "StoreError",
    "Connection",
    "SCHEMA_VERSION",
    "DEFAULT_DB",
    "open_db",
    "open_existing",
    "migrate",
    "schema_version",
    "check_version",
    "db_path",
    "backend_name",
    "integrity",
    "after_copy",
    "is_url",
    "write",
    "busy_timeout",
    "snapshot",
    "reopen",
    "table_names",
    "database_errors",
    "now",
    "explain",
    "damaged",
    "check_choice",
    "found",
]

SCHEMA_VERSION = len(sqlite.MIGRATIONS)
assert len(postgres.MIGRATIONS) == SCHEMA_VERSION, "each backend has every migration"
DEFAULT_DB = sqlite.DEFAULT_DB
BUSY_TIMEOUT_S = 30.0
damaged = sqlite.damaged
Connection = _sqlite3.Connection | postgres.Connection  # what open_db returns


def now() -> str:
    """The current UTC time as ISO 8601 text, the form every stored time has."""
    return datetime.now(UTC).isoformat(timespec="milliseconds")


def _backend(conn: Any) -> Backend:
    return postgres if isinstance(conn, postgres.Connection) else sqlite


def backend_name(conn: Any) -> str:
    """``sqlite`` or ``postgresql``."""
    return _backend(conn).NAME


def db_path(conn: Any) -> str:
    """Where ``conn`` points: the SQLite file (``:memory:``) or the PostgreSQL URL without a password."""
    return _backend(conn).location(conn)


def integrity(conn: Any) -> tuple[list[str], int, str]:
    """(integrity check lines, ``["ok"]`` when healthy; foreign-key violations; journal mode or server)."""
    return _backend(conn).integrity(conn)


def after_copy(conn: Any, tables: list[str]) -> None:
    """After rows were copied in with their ids: the next row of each of ``tables`` gets a new id."""
    _backend(conn).after_copy(conn, tables)


def database_errors() -> tuple[type[BaseException], ...]:
    """The engines' own exception classes (what ``explain`` turns into one line)."""
    return (*sqlite.errors(), *postgres.errors())


def explain(exc: BaseException, path: str, doing: str, timeout: float = BUSY_TIMEOUT_S) -> StoreError:
    """A ``StoreError`` that says what went wrong with ``path`` and how to fix it."""
    backend: Backend = postgres if isinstance(exc, postgres.errors()) else sqlite
    return backend.explain(exc, path, doing, timeout)


def _explain(exc: BaseException, conn: Any, doing: str) -> StoreError:
    backend = _backend(conn)
    return backend.explain(exc, backend.location(conn), doing, backend.timeout(conn))


@contextlib.contextmanager
def write(conn: Any, doing: str = "cannot write to", *, exclusive: bool = True) -> Iterator[Any]:
    """One write transaction, committed at the end, rolled back on any error.

    Inside another ``write`` it is a savepoint, so ``with write(conn): add_a(...); add_b(...)``
    commits both or neither. ``exclusive=False`` (appending rows that one session owns, such as
    frames and answers) lets PostgreSQL commit it beside other stations' writes; SQLite has one
    writer at a time whatever it says.
    """
    backend = _backend(conn)
    nested = conn.in_transaction
    try:
        backend.begin(conn, nested=nested, exclusive=exclusive)
    except backend.errors() as exc:
        raise _explain(exc, conn, doing) from exc
    try:
        yield conn
        backend.commit(conn, nested=nested)
    except BaseException as exc:
        backend.rollback(conn, nested=nested)
        if isinstance(exc, backend.errors()):
            raise _explain(exc, conn, doing) from exc
        raise


@contextlib.contextmanager
def busy_timeout(conn: Any, seconds: float) -> Iterator[None]:
    """Wait at most ``seconds`` for a lock inside the block, then the connection's own timeout again."""
    backend = _backend(conn)
    saved = backend.timeout(conn)
    backend.set_timeout(conn, seconds)
    try:
        yield
    finally:
        with contextlib.suppress(StoreError, *backend.errors()):
            backend.set_timeout(conn, saved)


@contextlib.contextmanager
def snapshot(conn: Any) -> Iterator[Any]:
    """Every read inside sees one state of the study (a read transaction), even while stations write."""
    if conn.in_transaction:
        yield conn
        return
    backend = _backend(conn)
    backend.begin_snapshot(conn)
    try:
        yield conn
    finally:
        backend.rollback(conn, nested=False)


def reopen(conn: Any, busy_timeout: float | None = None) -> Any:
    """A second connection to the same database (a round's background writer)."""
    backend = _backend(conn)
    return backend.reopen(conn, backend.timeout(conn) if busy_timeout is None else busy_timeout)


def table_names(conn: Any) -> list[str]:
    """The schema's tables, sorted by name."""
    return _backend(conn).table_names(conn)


def schema_version(conn: Any) -> int:
    """The schema version the database says it has (0 for a new one)."""
    return _backend(conn).schema_version(conn)


def check_version(conn: Any, where: str) -> None:
    """Refuse, for reading, a database whose schema is not this code's ``SCHEMA_VERSION``."""
    version = schema_version(conn)
    if version > SCHEMA_VERSION:
        raise _newer(where, version)
    if version != SCHEMA_VERSION:
        raise StoreError(
            f"{where} has schema version {version}, this haru uses {SCHEMA_VERSION}; "
            f"open it once for writing (haru db check --db {where}) to migrate it"
        )


def migrate(conn: Any, target: int = SCHEMA_VERSION) -> list[int]:
    """Apply the migrations up to ``target``, each in its own transaction; the versions applied."""
    if not 0 <= target <= SCHEMA_VERSION:
        raise StoreError(f"schema version {target} does not exist; this code knows 1..{SCHEMA_VERSION}")
    backend = _backend(conn)
    path = db_path(conn)
    applied: list[int] = []
    if schema_version(conn) == target:  # the usual case: no write lock needed
        return applied
    while True:
        # A table rebuild (SQLite's ``schema.REBUILDS``) runs with foreign keys off, which SQLite only
        # switches outside a transaction: peek at the version now, look again under the lock.
        rebuild = schema_version(conn) + 1 in backend.REBUILDS
        if rebuild:
            backend.foreign_keys_off(conn, path)
        try:
            with write(conn, "cannot migrate"):
                version = schema_version(conn)
                if version > SCHEMA_VERSION:
                    raise _newer(path, version)
                if version >= target:
                    return applied
                if (version + 1 in backend.REBUILDS) != rebuild:  # another process migrated meanwhile
                    continue
                before = backend.foreign_key_violations(conn) if rebuild else 0
                name, statements = backend.MIGRATIONS[version]
                for statement in statements:
                    if callable(statement):  # a step SQL alone cannot do (it still writes with SQL)
                        statement(conn)
                    else:
                        conn.execute(statement)
                if rebuild and backend.foreign_key_violations(conn) > before:
                    raise StoreError(
                        f"cannot migrate {path} to version {version + 1}: rebuilding a table left rows "
                        "referring to missing rows; nothing was changed, report this to the haru-study team"
                    )
                conn.execute(
                    "INSERT INTO schema_migrations (version, name, applied_at) VALUES (?, ?, ?)",
                    (version + 1, name, now()),
                )
                backend.set_version(conn, version + 1)
        finally:
            if rebuild:
                backend.foreign_keys_on(conn)
        applied.append(version + 1)


def _newer(path: str, version: int) -> StoreError:
    return StoreError(
        f"{path} was made by a newer haru (schema version {version} > {SCHEMA_VERSION}); update "
        "haru-study (pip install -U haru-study) to use it; an older haru cannot migrate it"
    )


def open_db(
    path: str | Path = DEFAULT_DB,
    *,
    create: bool = True,
    readonly: bool = False,
    busy_timeout: float = BUSY_TIMEOUT_S,
    journal: str | None = None,
) -> Any:
    """Open (creating or migrating) the study database at ``path``: a SQLite file or a PostgreSQL URL.

    ``create=False`` refuses a missing file (or a PostgreSQL database without a study);
    ``readonly=True`` opens without writing and refuses a database whose schema is not this
    code's ``SCHEMA_VERSION``. ``journal`` (``wal`` or ``delete``, SQLite only) sets the journal
    mode; None keeps the file's (WAL when new). A new file is created ``0600``; a damaged one
    (``PRAGMA quick_check``) is refused with ``StoreError`` before anything is written into it.
    """
    if is_conninfo(path):
        check_conninfo(str(path))
    backend: Backend = postgres if is_url(path) else sqlite
    target = str(path)
    conn = backend.connect(
        target, create=create, readonly=readonly, busy_timeout=busy_timeout, journal=journal
    )
    where = backend.shown(target)
    try:
        backend.check(conn, where, create=create, readonly=readonly)
        if readonly:
            check_version(conn, where)
        else:
            migrate(conn)
    except backend.errors() as exc:
        conn.close()
        if isinstance(exc, StoreError):
            raise
        raise backend.explain(exc, where, "cannot open", busy_timeout) from exc
    except BaseException:
        conn.close()
        raise
    return conn


def open_existing(path: str | Path, *, busy_timeout: float = BUSY_TIMEOUT_S) -> tuple[Any, bool]:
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


def found(cur: Any, what: str, ident: int) -> None:
    """Refuse an UPDATE that touched no row: the id does not exist."""
    if cur.rowcount == 0:
        raise StoreError(f"no {what} {ident} in the database")
