"""The PostgreSQL backend: several lab stations write one study on one server.

``--db postgresql://user@host:port/dbname`` names the study's database; the parts left out
come from libpq's environment (``PGHOST``, ``PGPORT``, ``PGUSER``, ``PGDATABASE``: plain
``--db postgresql://`` takes them all). The password never goes into it (nor into a protocol
or a log): libpq takes it from ``~/.pgpass`` (or ``PGPASSFILE``) or ``PGPASSWORD``, and a URL
that holds one is refused (``study.store.pg_url``). The database must exist (``createdb``);
``db.open_db`` creates the schema in an empty one, or migrates it.

This module is the store's PostgreSQL ``Backend`` (``study.store.backend``); what differs from
SQLite is here and in ``schema.PG_MIGRATIONS`` (SQLite's types in PostgreSQL's: ``INTEGER
PRIMARY KEY`` an identity column, ``BLOB`` ``BYTEA``, ``REAL`` ``DOUBLE PRECISION``, ``TEXT``
collated ``"C"`` so that text sorts byte by byte as in SQLite, and exports come out
identical), never in the callers. The store's SQL is written with ``?`` placeholders, which
become psycopg's ``%s``. ``write`` takes a transaction-level advisory lock, the study's
one write lock (as SQLite's ``BEGIN IMMEDIATE``): a read-then-write such as taking a
counterbalancing slot or a participant id is never won by two stations. Appending a
session's own frames and answers (``exclusive=False``) needs no lock. A lock is waited for
``busy_timeout`` seconds (``lock_timeout``), commits are synchronous, and the server's
errors (login refused, server gone, locked, read-only) become one-line ``StoreError``s.

A connection that the server dropped is opened again by the next statement outside a
transaction, so a station whose session paused for a lost server goes on once it is back.
"""

from __future__ import annotations

import logging
import sys
import threading
from functools import lru_cache
from typing import Any
from urllib.parse import parse_qs, urlsplit

from study.store import schema
from study.store.backend import MEMBERS
from study.store.errors import StoreError
from study.store.pg_url import URL_FORM, check_url, mask

# psycopg logs what it cannot clean up after a lost connection ("error ignored terminating
# <psycopg.Pipeline [BAD]>") through Python's last-resort handler, a second stderr line beside
# the store's own one-line report of the loss; the report is the store's, so those stay quiet.
logging.getLogger("psycopg").addHandler(logging.NullHandler())

# psycopg is imported where a connection uses it, never at the top: it is optional
# (haru-study[postgres]), and a SQLite study never loads it.

__all__ = [*MEMBERS, "Connection", "ServerError", "Row", "sql"]  # a Backend (backend.MEMBERS) and its own

MIGRATIONS = schema.PG_MIGRATIONS

NAME = "postgresql"
BUSY_TIMEOUT_S = 30.0
CONNECT_TIMEOUT_S = 10
LOCK_KEY = 0x4A525553  # the study's write lock: pg_advisory_xact_lock(LOCK_KEY), per database
INSTALL = "the PostgreSQL backend needs psycopg 3: pip install 'haru-study[postgres]' (psycopg[binary])"
REBUILDS: frozenset[int] = frozenset()  # no PostgreSQL migration rebuilds a table


class ServerError(StoreError):
    """A statement the server (or the connection to it) refused; ``cause`` is psycopg's error."""

    def __init__(self, message: str, cause: BaseException) -> None:
        super().__init__(message)
        self.cause = cause


def errors() -> tuple[type[BaseException], ...]:
    """What ``explain`` turns into one line: ``ServerError`` and, once loaded, psycopg's errors."""
    psycopg = sys.modules.get("psycopg")
    return (ServerError,) if psycopg is None else (ServerError, psycopg.Error)


@lru_cache(maxsize=512)
def sql(statement: str) -> str:
    """The store's SQL for psycopg: ``?`` placeholders become ``%s``, a literal ``%`` ``%%``."""
    out, quote = [], None
    for ch in statement:
        if ch == "%":
            out.append("%%")
        elif quote is None and ch == "?":
            out.append("%s")
        else:
            if ch in "'\"":
                quote = None if quote == ch else (ch if quote is None else quote)
            out.append(ch)
    return "".join(out)


class Row(tuple):
    """A result row read by position or by column name, as ``sqlite3.Row``."""

    def __new__(cls, values: Any, index: dict[str, int]) -> Row:
        row = super().__new__(cls, values)
        row._index = index
        return row

    def __getitem__(self, key: Any) -> Any:
        if isinstance(key, str):
            return tuple.__getitem__(self, self._index[key])
        return tuple.__getitem__(self, key)

    def keys(self) -> list[str]:
        """The column names, in order."""
        return list(self._index)


def _rows(cursor: Any) -> Any:
    index = {c.name: i for i, c in enumerate(cursor.description or ())}
    return lambda values: Row(values, index)


class Connection:
    """A study's connection to the server, with the small API the store uses of ``sqlite3.Connection``.

    ``execute``/``executemany`` take the store's ``?`` SQL; rows read by index or name. A
    dropped connection is opened again by the next statement outside a transaction.
    """

    def __init__(self, target: str, shown: str, *, busy_timeout: float, readonly: bool) -> None:
        self.target, self.shown, self.readonly = target, shown, readonly
        self.busy_timeout = float(busy_timeout)
        self._conn: Any = None
        self._depth = 0  # 1 inside a transaction this wrapper began
        self._mutex = threading.RLock()
        self._connect()

    def _connect(self) -> None:
        try:
            import psycopg
        except ImportError as exc:
            raise StoreError(INSTALL) from exc
        try:
            conn = psycopg.connect(
                self.target,
                autocommit=True,
                row_factory=_rows,
                **{
                    k: v
                    for k, v in {
                        "connect_timeout": CONNECT_TIMEOUT_S,
                        "keepalives": 1,
                        "keepalives_idle": 10,
                        "keepalives_interval": 5,
                        "keepalives_count": 3,
                        "application_name": "haru-study",
                    }.items()
                    if k not in parse_qs(urlsplit(self.target).query)
                },
            )
        except psycopg.Error as exc:
            raise ServerError(explain(exc, self.shown, "cannot connect to").args[0], exc) from exc
        try:
            conn.execute(f"SET lock_timeout = {int(self.busy_timeout * 1000)}")
            conn.execute("SET synchronous_commit = on")  # a commit that returned is on the server's disk
            if self.readonly:
                conn.execute("SET default_transaction_read_only = on")
        except psycopg.Error as exc:
            conn.close()
            raise ServerError(explain(exc, self.shown, "cannot set up").args[0], exc) from exc
        self._conn = conn

    @property
    def broken(self) -> bool:
        """Whether the server dropped the connection (or it was closed)."""
        return self._conn is None or self._conn.closed or self._conn.broken

    @property
    def in_transaction(self) -> bool:
        """Whether a transaction is open (False once the connection is lost)."""
        if self.broken:
            return False
        from psycopg.pq import TransactionStatus

        return self._conn.info.transaction_status != TransactionStatus.IDLE

    def _ready(self) -> Any:
        if self.broken:
            if self._depth:
                import psycopg

                cause = psycopg.OperationalError("the connection to the server was lost mid-transaction")
                raise ServerError(explain(cause, self.shown, "cannot use").args[0], cause)
            self._connect()
        return self._conn

    def execute(self, statement: str, params: Any = ()) -> Any:
        """Run one statement; its cursor (``fetchone``, ``fetchall``, iteration, ``rowcount``)."""
        import psycopg

        with self._mutex:
            conn = self._ready()
            try:
                return conn.execute(sql(statement), tuple(params))
            except psycopg.Error as exc:
                if not (self.broken and not self._depth and _changes_nothing(statement)):
                    raise ServerError(explain(exc, self.shown, "cannot use").args[0], exc) from exc
            # The server dropped this idle connection (a restart, a terminated backend): a statement
            # that changes nothing by itself is sent once more on a new connection.
            conn = self._ready()
            try:
                return conn.execute(sql(statement), tuple(params))
            except psycopg.Error as exc:
                raise ServerError(explain(exc, self.shown, "cannot use").args[0], exc) from exc

    def executemany(self, statement: str, rows: Any) -> Any:
        """Run one statement for each row of parameters."""
        import psycopg

        with self._mutex:
            conn = self._ready()
            try:
                cur = conn.cursor()
                cur.executemany(sql(statement), [tuple(r) for r in rows])
                return cur
            except psycopg.Error as exc:
                raise ServerError(explain(exc, self.shown, "cannot use").args[0], exc) from exc

    def close(self) -> None:
        """Close the connection to the server."""
        if self._conn is not None:
            self._conn.close()

    def __enter__(self) -> Connection:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


_SAFE_AGAIN = ("BEGIN", "SELECT", "SHOW", "SET")


def _changes_nothing(statement: str) -> bool:
    """Whether sending ``statement`` twice is harmless: it opens a transaction or only reads."""
    return statement.lstrip().split(None, 1)[0].upper() in _SAFE_AGAIN if statement.strip() else False


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return text.removeprefix("connection failed: ").removeprefix("connection is bad: ") or type(exc).__name__


_LOST = (
    "server closed the connection",
    "terminating connection",
    "connection refused",
    "could not connect",
    "connection to server",
    "the connection is lost",
    "the connection is closed",
    "connection is closed",
    "lost mid-transaction",
    "consuming input failed",
    "could not translate host name",
    "timeout expired",
    "no route to host",
    "network is unreachable",
    "server conn crashed",
    "could not receive data",
    "could not send data",
    "ssl syscall error",
    "the database system is starting up",
    "the database system is shutting down",
)


def explain(exc: BaseException, where: str, doing: str, timeout: float = BUSY_TIMEOUT_S) -> StoreError:
    """A ``StoreError`` that says what the server (or the way to it) refused, and how to fix it."""
    cause = getattr(exc, "cause", exc)
    state = str(getattr(cause, "sqlstate", None) or "")
    text = _one_line(cause)
    low = text.lower()
    if "password authentication failed" in low or "no password supplied" in low:
        return StoreError(
            f"{doing} {where}: the server refused the login ({text.split('failed: ')[-1]}); put the "
            "user's password in ~/.pgpass (host:port:dbname:user:password, chmod 600) or PGPASSWORD, "
            "never in --db"
        )
    if "database" in low and "does not exist" in low:
        return StoreError(
            f"{doing} {where}: {text.split('FATAL: ')[-1].strip()}; create it first, as the server's "
            "administrator: createdb -O USER DBNAME"
        )
    if "role" in low and "does not exist" in low:
        return StoreError(
            f"{doing} {where}: {text.split('FATAL: ')[-1].strip()}; create the user first "
            "(createuser --pwprompt USER; the README's PostgreSQL section lists the roles)"
        )
    if "invalid" in low and ("connection option" in low or "uri" in low or "integer value" in low):
        return StoreError(f"{doing} {where}: {text}; {URL_FORM}")
    if state == "55P03" or "lock timeout" in low:
        return StoreError(
            f"{doing} {where}: the database stayed locked by another station for over {timeout:g} s; "
            "finish or close the other haru process and try again"
        )
    if state == "25006":
        return StoreError(
            f"{doing} {where}: this connection is read-only; open the study for writing "
            "(a user allowed to write, see the README's PostgreSQL roles)"
        )
    if state == "42501":
        return StoreError(
            f"{doing} {where}: the server's user may not do this ({text}); ask the study's administrator "
            "for the right role (the README's PostgreSQL section)"
        )
    if state in ("53100", "53200") or "no space left" in low:
        return StoreError(
            f"{doing} {where}: the server's disk is full ({text}); free space on the server and try again "
            "(data already saved is kept)"
        )
    if state.startswith("23"):
        return StoreError(f"{doing} {where}: {text}; check the ids given")
    if state.startswith(("08", "57P")) or any(word in low for word in _LOST):
        detail = text.split(" failed: ")[-1]
        return StoreError(
            f"{doing} {where}: the PostgreSQL server cannot be reached ({detail}); check that it is "
            "running and that host and port are right, then try again (data already saved is kept)"
        )
    return StoreError(f"{doing} {where}: {text}")


def location(conn: Connection) -> str:
    """The study's URL, as given (it never holds a password)."""
    return conn.shown


def timeout(conn: Connection) -> float:
    """How long a write waits for a lock, in seconds."""
    return conn.busy_timeout


def set_timeout(conn: Connection, seconds: float) -> None:
    """Wait at most ``seconds`` for a lock from now on (applied again after a reconnect)."""
    conn.busy_timeout = float(seconds)
    if not conn.broken:
        conn.execute(f"SET lock_timeout = {int(seconds * 1000)}")


def begin(conn: Connection, *, nested: bool, exclusive: bool = True) -> None:
    """Open a transaction (with the study's write lock when ``exclusive``) or, nested, a savepoint."""
    if nested:
        conn.execute("SAVEPOINT haru_write")
        return
    conn.execute("BEGIN")
    conn._depth = 1
    if exclusive:
        conn.execute("SELECT pg_advisory_xact_lock(?)", (LOCK_KEY,))


def commit(conn: Connection, *, nested: bool) -> None:
    """Commit what ``begin`` opened."""
    if nested:
        conn.execute("RELEASE haru_write")
        return
    try:
        conn.execute("COMMIT")
    finally:
        conn._depth = 0


def rollback(conn: Connection, *, nested: bool) -> None:
    """Undo what ``begin`` opened; nothing to do when the server dropped the connection."""
    try:
        if conn.broken:
            return
        if nested:
            conn.execute("ROLLBACK TO haru_write")
            conn.execute("RELEASE haru_write")
        else:
            conn.execute("ROLLBACK")
    except StoreError:
        pass
    finally:
        if not nested:
            conn._depth = 0


def begin_snapshot(conn: Connection) -> None:
    """A read-only transaction that sees one state of the study until ``rollback``."""
    conn.execute("BEGIN ISOLATION LEVEL REPEATABLE READ READ ONLY")
    conn._depth = 1


def schema_version(conn: Connection) -> int:
    """The highest migration recorded (0 for a database without the study's tables)."""
    if conn.execute("SELECT to_regclass('schema_migrations')").fetchone()[0] is None:
        return 0
    return int(conn.execute("SELECT COALESCE(MAX(version), 0) FROM schema_migrations").fetchone()[0])


def set_version(conn: Connection, version: int) -> None:
    """Nothing more to record: ``schema_migrations`` holds the version."""


def foreign_keys_off(conn: Connection, path: str) -> None:
    """Never needed: no PostgreSQL migration rebuilds a table."""


def foreign_keys_on(conn: Connection) -> None:
    """Never needed: foreign keys are always on."""


def foreign_key_violations(conn: Connection) -> int:
    """Always 0: the server enforces every foreign key on each statement."""
    return 0


def integrity(conn: Connection) -> tuple[list[str], int, str]:
    """(``["ok"]``: the server checks its own pages, 0 foreign-key violations, the server's version)."""
    version = str(conn.execute("SHOW server_version").fetchone()[0]).split()[0]
    return ["ok"], 0, f"PostgreSQL {version}"


def table_names(conn: Connection) -> list[str]:
    """The study's tables (in the connection's schema), sorted by name."""
    rows = conn.execute(
        "SELECT tablename FROM pg_tables WHERE schemaname = current_schema() ORDER BY tablename"
    )
    return [str(r[0]) for r in rows]


def reopen(conn: Connection, busy_timeout: float) -> Connection:
    """A second connection to the same study (a round's background writer)."""
    return Connection(conn.target, conn.shown, busy_timeout=busy_timeout, readonly=conn.readonly)


def connect(
    url: str,
    *,
    create: bool = True,
    readonly: bool = False,
    busy_timeout: float = BUSY_TIMEOUT_S,
    journal: str | None = None,
) -> Connection:
    """A connection to ``url`` without touching the schema (``check`` looks at it, ``db.open_db`` migrates).

    ``create`` is ``check``'s; ``journal`` is for SQLite files and refused here.
    """
    if journal is not None:
        raise StoreError(f"journal={journal!r} is for SQLite files; a PostgreSQL server keeps its own")
    shown = check_url(url)
    return Connection(url, shown, busy_timeout=busy_timeout, readonly=readonly)


def check(conn: Connection, where: str, *, create: bool = True, readonly: bool = False) -> None:
    """Refuse a database that holds other tables but no study, or, unless ``create``, no study at all.

    An empty database gets the schema from ``db.open_db``'s migration; the server checks its own pages.
    """
    if schema_version(conn) != 0:
        return
    others = table_names(conn)
    if others:
        raise StoreError(
            f"{conn.shown} holds other tables ({', '.join(others[:5])}) but no haru study; "
            "give --db an empty database of its own (createdb -O USER DBNAME)"
        )
    if not create or readonly:
        raise StoreError(
            f"{conn.shown} holds no haru study yet; start one there (haru session run or haru "
            f"simulate --db {conn.shown}) or move one in (haru db copy --to {conn.shown})"
        )


def shown(target: str) -> str:
    """The URL with its secrets masked (``pg_url.mask``; a URL that holds one is refused anyway)."""
    return mask(target)


def after_copy(conn: Connection, tables: list[str]) -> None:
    """Move each id column's sequence past the ids copied in, so the next row gets a new one."""
    for table in tables:
        conn.execute(
            f"SELECT setval(pg_get_serial_sequence('{table}', 'id'), COALESCE(MAX(id), 0) + 1, false) "
            f'FROM "{table}"'
        )
