"""What the table modules share, and no table's SQL: a query as a DataFrame, JSON columns,
ego states as blobs, row counts.

The table modules (``session_rows``, ``round_rows``, ``model_rows``, ``protocol_rows``) each hold
every statement on their tables, as sqlite-utils keeps one object per table. Their readers return
DataFrames or plain tuples and dicts, never cursors, and never an identifying field (the store
holds no names; writer pids and hosts are never returned). Each writer commits its call. The
analysis package may import them and ``study.store.db.open_db``.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from typing import Any

import numpy as np
import pandas as pd

from study.state import STATE_DIM
from study.store.db import Connection, StoreError, table_names

__all__ = [
    "query_frame",
    "states_from_blobs",
    "nullable_ints",
    "listing",
    "table_counts",
    "json_text",
    "state_blob",
]


def query_frame(conn: Connection, sql: str, params: tuple = (), columns: list[str] | None = None):
    cur = conn.execute(sql, params)
    names = columns or [d[0] for d in cur.description]
    return pd.DataFrame([tuple(r) for r in cur.fetchall()], columns=names)


def states_from_blobs(blobs: list[bytes]) -> np.ndarray:
    """(n, STATE_DIM) float32 ego states from their stored 28-byte blobs."""
    if not blobs:
        return np.zeros((0, STATE_DIM), dtype=np.float32)
    return np.frombuffer(b"".join(blobs), dtype="<f4").reshape(-1, STATE_DIM).astype(np.float32)


def nullable_ints(values: list[int | None]):
    return pd.array(values, dtype="Int64")


def listing(name: str, doc: str, sql: str) -> Callable[[Connection], pd.DataFrame]:
    """A reader named ``name`` of one table's rows as ``sql`` selects them, documented by ``doc``."""

    def read(conn: Connection) -> pd.DataFrame:
        return query_frame(conn, sql)

    read.__name__ = read.__qualname__ = name
    read.__doc__ = doc
    return read


def table_counts(conn: Connection) -> dict[str, int]:
    """Rows per table of the schema."""
    names = table_names(conn)
    return {n: int(conn.execute(f'SELECT COUNT(*) FROM "{n}"').fetchone()[0]) for n in names}


def json_text(value: dict, what: str) -> str:
    if not isinstance(value, dict):
        raise StoreError(f"{what} must be a dict, got {type(value).__name__}")
    try:
        return json.dumps(value, sort_keys=True, default=_plain)
    except (TypeError, ValueError) as exc:
        raise StoreError(f"{what} cannot be stored as JSON: {exc}") from exc


def _plain(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"{type(value).__name__} is not JSON serialisable")


def state_blob(state: np.ndarray) -> bytes:
    """An ego state as 7 little-endian float32 values."""
    return np.asarray(state, dtype="<f4").tobytes()
