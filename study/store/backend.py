"""What a store backend provides: a connection, and the few things its SQL dialect does its own way.

``study.store.sqlite`` and ``study.store.postgres`` are the two backends; each module is a
``Backend`` (a module satisfies a Protocol by its functions). A backend connects and checks
the database it connects to; ``study.store.db`` is the API the callers use, and it never
lets them see a backend: ``db.open_db`` does ``connect`` -> ``check`` -> migrate, and the
migrations, transactions and timeouts go through these functions. A backend imports nothing
of ``db``.

Every statement a caller runs is the store's own SQL, written with ``?`` placeholders; the
connection a backend returns takes it as it is.
"""

from __future__ import annotations

from typing import Any, Protocol

from study.store.errors import StoreError

__all__ = ["Backend", "MEMBERS"]


class Backend(Protocol):
    """One database engine, as ``study.store.db`` uses it (``conn`` is a connection it made)."""

    NAME: str  # ``sqlite`` or ``postgresql`` (``db.backend_name``)
    MIGRATIONS: list[tuple[str, list]]  # version ``i + 1`` is ``MIGRATIONS[i]``: (name, steps)
    REBUILDS: frozenset[int]  # versions that rebuild a table (applied with foreign keys off)

    def connect(
        self, target: str, *, create: bool, readonly: bool, busy_timeout: float, journal: str | None
    ) -> Any:
        """A connection to the database ``target`` names; ``StoreError`` (one line) if there is none."""

    def check(self, conn: Any, where: str, *, create: bool, readonly: bool) -> None:
        """Refuse (``StoreError``) a database that is damaged or not a study, before it is migrated."""

    def shown(self, target: str) -> str:
        """``target`` as messages name it (never with a secret)."""

    def reopen(self, conn: Any, busy_timeout: float) -> Any:
        """A second, checked connection to the same database (a round's background writer)."""

    def errors(self) -> tuple[type[BaseException], ...]:
        """The exception classes that ``explain`` turns into one line."""

    def explain(self, exc: BaseException, where: str, doing: str, timeout: float) -> StoreError:
        """A ``StoreError`` saying what went wrong ``doing`` something to ``where``, and how to fix it."""

    def location(self, conn: Any) -> str:
        """Where ``conn`` points (``db.db_path``)."""

    def timeout(self, conn: Any) -> float:
        """How long a write waits for a lock, in seconds."""

    def set_timeout(self, conn: Any, seconds: float) -> None:
        """Wait at most ``seconds`` for a lock from now on."""

    def begin(self, conn: Any, *, nested: bool, exclusive: bool = True) -> None:
        """Open a write transaction holding the study's write lock (``exclusive``), or a savepoint."""

    def commit(self, conn: Any, *, nested: bool) -> None:
        """Commit what ``begin`` opened."""

    def rollback(self, conn: Any, *, nested: bool) -> None:
        """Undo what ``begin`` (or ``begin_snapshot``) opened; quiet when there is nothing to undo."""

    def begin_snapshot(self, conn: Any) -> None:
        """A read transaction: every read until ``rollback`` sees one state of the study."""

    def schema_version(self, conn: Any) -> int:
        """The schema version the database says it has (0 for a new one)."""

    def set_version(self, conn: Any, version: int) -> None:
        """Record ``version`` inside the migration's transaction (if ``schema_migrations`` is not enough)."""

    def foreign_keys_off(self, conn: Any, path: str) -> None:
        """Switch foreign keys off for a table rebuild (outside a transaction)."""

    def foreign_keys_on(self, conn: Any) -> None:
        """Switch foreign keys back on after a rebuild."""

    def foreign_key_violations(self, conn: Any) -> int:
        """How many rows refer to missing rows."""

    def integrity(self, conn: Any) -> tuple[list[str], int, str]:
        """(integrity check lines, ``["ok"]`` when healthy; foreign-key violations; journal or server)."""

    def table_names(self, conn: Any) -> list[str]:
        """The study's tables, sorted by name."""

    def after_copy(self, conn: Any, tables: list[str]) -> None:
        """Make the next row of each of ``tables`` (copied in with their ids) get a new id."""


# What a backend module exports: every member of ``Backend`` (each backend's ``__all__`` starts with it).
MEMBERS: tuple[str, ...] = tuple(
    dict.fromkeys([*Backend.__annotations__, *(n for n in vars(Backend) if not n.startswith("_"))])
)
