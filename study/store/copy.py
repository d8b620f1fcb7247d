"""``haru db copy``: move a study between backends (a SQLite file and a PostgreSQL database), checked.

Every row of every table is copied, ids included, in one write transaction on the target:
it commits only once each table's row count and content checksum (SHA-256 over its rows in
key order) match the source's, else nothing is kept. The source is read in one snapshot,
so a study still being written elsewhere is copied as it was at one moment. A target that
already holds any row of a study is refused: a copy never mixes two studies.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from typing import Any

from study.store import protocol_rows
from study.store.db import Connection, StoreError, after_copy, db_path, snapshot, table_names, write

__all__ = ["TABLES", "CopyReport", "copy_study", "table_digest"]

# Parents before children (foreign keys), each with the columns that order its rows.
TABLES: dict[str, tuple[str, ...]] = {
    "protocols": ("id",),
    "participants": ("participant",),
    "sessions": ("id",),
    "learner_errors": ("id",),
    "session_steps": ("session_id", "step"),
    "agents": ("session_id", "condition"),
    "models": ("id",),
    "rounds": ("id",),
    "frames": ("round_id", "idx"),
    "feedback": ("id",),
    "serves": ("round_id", "frame"),
    "answers": ("session_id", "condition", "instrument", "item"),
    "training_runs": ("id",),
    "curve_points": ("run_id", "step"),
}
BATCH = 5000


@dataclass(frozen=True)
class CopyReport:
    """What was copied: rows per table (equal in both) and whether the checksums matched."""

    source: str
    target: str
    counts: dict[str, int]

    def lines(self) -> list[str]:
        """The report as printable lines."""
        total = sum(self.counts.values())
        return [
            f"copied {total} rows of {len(self.counts)} tables from {self.source} to {self.target}",
            "tables: " + ", ".join(f"{k} {v}" for k, v in self.counts.items()),
            "checks: row counts and content checksums of every table match the source's",
        ]


def _columns(conn: Connection, table: str) -> list[str]:
    cur = conn.execute(f'SELECT * FROM "{table}" WHERE 1 = 0')
    return [d[0] for d in cur.description]


def _value(v: Any) -> str:
    if v is None:
        return "\x00"
    if isinstance(v, bytes | bytearray | memoryview):
        return "b" + bytes(v).hex()
    if isinstance(v, float):
        return "f" + repr(v)
    if isinstance(v, int):
        return "i" + str(int(v))
    return "s" + str(v)


def table_digest(conn: Connection, table: str) -> tuple[int, str]:
    """(rows, SHA-256 of the rows in key order, column by column) of one table."""
    columns = ", ".join(f'"{c}"' for c in sorted(_columns(conn, table)))
    order = ", ".join(TABLES[table])
    digest = hashlib.sha256()
    rows = 0
    for row in conn.execute(f'SELECT {columns} FROM "{table}" ORDER BY {order}'):
        digest.update("\x1f".join(_value(v) for v in row).encode("utf-8") + b"\x1e")
        rows += 1
    return rows, digest.hexdigest()


def _check_tables(conn: Connection) -> None:
    unknown = sorted(set(table_names(conn)) - set(TABLES) - {"schema_migrations", "study"})
    if unknown:
        raise StoreError(
            f"{db_path(conn)} has tables this haru does not copy ({', '.join(unknown)}); "
            "update haru-study on this machine first"
        )


def copy_study(source: Connection, target: Connection) -> CopyReport:
    """Copy every row of ``source`` into the empty study ``target`` (both at this schema version).

    Raises ``StoreError`` (and keeps nothing in the target) when the target already holds
    data, or when a count or checksum differs after the copy.
    """
    src, dst = db_path(source), db_path(target)
    if src == dst:
        raise StoreError(f"--from and --to are the same database ({src}); give a new file or database")
    _check_tables(source)
    _check_tables(target)
    counts: dict[str, int] = {}
    with snapshot(source), write(target, "cannot copy the study into"):
        held = {t: n for t in TABLES if (n := _count(target, t))}
        if held:
            raise StoreError(
                f"{dst} already holds data ({', '.join(f'{t} {n}' for t, n in held.items())}); copy into "
                "an empty database (createdb, or a new .db file); nothing was copied"
            )
        for table, key in TABLES.items():
            columns = _columns(source, table)
            names = ", ".join(f'"{c}"' for c in columns)
            insert = f'INSERT INTO "{table}" ({names}) VALUES ({", ".join("?" * len(columns))})'
            cur = source.execute(f'SELECT {names} FROM "{table}" ORDER BY {", ".join(key)}')
            while batch := cur.fetchmany(BATCH):
                target.executemany(insert, [tuple(r) for r in batch])
        # the copy is the same study: its taught models' folder goes with it
        protocol_rows.set_study_identity(target, *protocol_rows.study_identity(source))
        after_copy(target, [t for t, key in TABLES.items() if key == ("id",)])
        for table in TABLES:
            want, got = table_digest(source, table), table_digest(target, table)
            if want != got:
                raise StoreError(
                    f"copying {table} into {dst} gave {got[0]} rows (checksum {got[1][:12]}) where {src} "
                    f"has {want[0]} (checksum {want[1][:12]}); nothing was copied, report this"
                )
            counts[table] = want[0]
    return CopyReport(src, dst, counts)


def _count(conn: Connection, table: str) -> int:
    return int(conn.execute(f'SELECT COUNT(*) FROM "{table}"').fetchone()[0])
