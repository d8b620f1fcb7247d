"""The CSV files one room writes and another reads: each file's columns, writer and reader here.

The preliminary study (``study.learning.experiment``) writes ``scores.csv`` and ``curves.csv``
with ``write_scores`` and ``write_curves``; the analysis reads them with ``read_scores`` and
``read_curves``. Kept below every room (like ``study.state``), so neither side imports the other.

- ``scores.csv``: ``SCORE_COLUMNS``, then one column per behaviour measure (empty where the
  measure gave NaN, and on demonstration rounds). ``method`` is one of ``METHODS``: the
  demonstrators' own rounds, then each trained method's complete test rounds, numbered across seeds.
- ``curves.csv``: ``CURVE_COLUMNS``, one row per finished training episode; ``strategy`` is the player.

Every reader (``read_csv`` and those built on it) raises ``ValueError`` with one line that
names the file, what was wrong and how to fix it.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np
import pandas as pd

__all__ = [
    "TRAINED",
    "METHODS",
    "SCORE_COLUMNS",
    "CURVE_COLUMNS",
    "write_scores",
    "write_curves",
    "read_scores",
    "read_curves",
    "read_csv",
    "require_columns",
    "numeric",
    "truthy",
]

TRAINED: tuple[str, ...] = ("gail", "gailhf")  # the methods a player's demonstrations train
METHODS: tuple[str, ...] = ("demonstrations", *TRAINED)  # scores.csv's methods
SCORE_COLUMNS: tuple[str, ...] = ("player", "method", "round", "score")
CURVE_COLUMNS: tuple[str, ...] = ("method", "strategy", "seed", "step", "episode_reward")
WRITER = "haru experiment preliminary"


def write_scores(path: Path, measures: Sequence[str], rows: Iterable[tuple]) -> None:
    """``scores.csv``: ``rows`` of ``(player, method, round, score, *values)``, a value per measure
    (None for none)."""
    lines = [",".join([*SCORE_COLUMNS, *measures])]
    for player, method, n, score, *values in rows:
        cells = ["" if v is None else f"{v:g}" for v in values]
        lines.append(",".join([player, method, str(n), str(score), *cells]))
    path.write_text("\n".join(lines) + "\n")


def write_curves(path: Path, rows: Iterable[tuple]) -> None:
    """``curves.csv``: ``rows`` of ``(method, strategy, seed, step, episode_reward)``."""
    lines = [",".join(CURVE_COLUMNS)]
    lines += [f"{method},{strategy},{seed},{step},{r:g}" for method, strategy, seed, step, r in rows]
    path.write_text("\n".join(lines) + "\n")


def read_csv(path: str | Path, what: str, columns: tuple[str, ...], hint: str, writer: str) -> pd.DataFrame:
    """The CSV file at ``path`` with at least ``columns``; ``what`` names it and ``hint`` says where
    the right one comes from, ``writer`` which command writes it."""
    file = Path(path)
    if not file.is_file():
        raise ValueError(f"no {what} file at {file}; {hint}")
    try:
        df = pd.read_csv(file)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise ValueError(f"cannot read {file} as CSV ({exc}); {hint}") from exc
    require_columns(df, columns, str(file), writer)
    return df


def require_columns(df: pd.DataFrame, columns: tuple[str, ...], where: str, writer: str) -> None:
    """A one-line ``ValueError`` naming the columns of ``columns`` that ``df`` lacks."""
    missing = [c for c in columns if c not in df.columns]
    if missing:
        raise ValueError(
            f"{where} lacks column(s) {', '.join(missing)}; it has "
            f"{', '.join(map(str, df.columns)) or 'none'} and needs {','.join(columns)} "
            f"(as written by {writer})"
        )


def numeric(col: pd.Series, where: str) -> pd.Series:
    """``col`` as floats; a one-line ``ValueError`` at its first value that is not a number."""
    num = pd.to_numeric(col, errors="coerce")
    if num.isna().any():
        first = col[num.isna()].iloc[0]
        raise ValueError(f"{where} has {first!r}, which is not a number; every row needs one")
    return num.astype(float)


def truthy(value: object) -> bool:
    """A CSV cell as a flag: ``1``, ``true``, ``yes``, ``y``, ``t`` (any case) or a true value."""
    if isinstance(value, str):
        return value.strip().lower() in {"1", "true", "yes", "y", "t"}
    if value is None or (isinstance(value, float) and np.isnan(value)):
        return False
    return bool(value)


def read_scores(path: str | Path) -> pd.DataFrame:
    """Read ``scores.csv``.

    Returns
    -------
    pandas.DataFrame
        Columns ``player`` (str), ``method`` (one of ``METHODS``), ``round`` (int), ``score``
        (float), ``simulated`` (bool: the file's own column if it has one, else True, since the
        platform's learning-study players are simulated), and the measures' columns as read.
    """
    hint = f"give --scores the scores.csv written by {WRITER}"
    out = read_csv(path, "scores", SCORE_COLUMNS, hint, WRITER).copy()
    out["player"] = out["player"].astype(str).str.strip()
    out["method"] = out["method"].astype(str).str.strip().str.lower()
    unknown = sorted(set(out["method"]) - set(METHODS))
    if unknown:
        raise ValueError(f"{path}: unknown method(s) {', '.join(unknown)}; methods are {', '.join(METHODS)}")
    out["score"] = numeric(out["score"], f"{path}: column score")
    out["round"] = numeric(out["round"], f"{path}: column round").astype(int)
    out["simulated"] = out["simulated"].map(truthy) if "simulated" in out.columns else True
    return out


def read_curves(path: str | Path) -> pd.DataFrame:
    """Read ``curves.csv``.

    Returns
    -------
    pandas.DataFrame
        Columns ``method``, ``strategy`` (str), ``seed`` (int), ``step`` (int),
        ``episode_reward`` (float).
    """
    hint = f"give --curves the curves.csv written by {WRITER}"
    df = read_csv(path, "curves", CURVE_COLUMNS, hint, WRITER)
    out = df.loc[:, list(CURVE_COLUMNS)].copy()
    out["method"] = out["method"].astype(str).str.strip().str.lower()
    out["strategy"] = out["strategy"].astype(str).str.strip()
    for col in ("seed", "step"):
        out[col] = numeric(out[col], f"{path}: column {col}").astype(int)
    out["episode_reward"] = numeric(out["episode_reward"], f"{path}: column episode_reward")
    return out
