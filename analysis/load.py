"""Tidy data for the analysis, from the study database or from exported CSV files.

Every reader checks the columns and values it needs and raises ``ValueError`` with one
line that says what was wrong and how to fix it. Two rules keep a within-subjects test
honest and are applied here, once, with their effect written down:

* replicate rows (the same participant, condition and item more than once) are averaged
  explicitly, and how many were averaged is returned;
* an incomplete pair (a participant with a score in one condition only) is dropped for
  that measure as a whole participant, and the participant is listed; missing values are
  never dropped per condition, which would silently turn a paired test into an unpaired one.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from analysis.design import StudyDesign
from study.definition.ids import is_simulated_id
from study.store import protocol_rows, round_rows, session_rows
from study.store.db import is_url, open_db
from study.tables import METHODS, read_csv, require_columns, truthy
from study.tables import read_curves as read_curves_csv
from study.tables import read_scores as read_scores_csv

__all__ = [
    "METHODS",
    "Cleaned",
    "read_responses_csv",
    "read_sessions_csv",
    "read_scores_csv",
    "read_curves_csv",
    "read_db",
    "read_protocols_csv",
    "check_responses",
    "check_design",
    "check_sessions",
    "aggregate_replicates",
    "paired_wide",
    "is_simulated",
    "simulated_participants",
    "session_status",
    "keep_complete_sessions",
    "INCOMPLETE_STATUSES",
]

# Sessions that are still going (their participant may yet finish); ``abandoned`` is never kept.
INCOMPLETE_STATUSES = ("registered", "running", "paused")
NO_SESSION = "no session record"

RESPONSE_COLUMNS = ("participant", "condition", "item", "score")
SESSION_COLUMNS = ("participant", "order", "status", "simulated")
PROTOCOL_COLUMNS = ("protocol_id", "name", "yaml_text")
EXPORT = "haru export"  # the writer of responses.csv, sessions.csv and protocols.csv


@dataclass(frozen=True)
class Cleaned:
    """A tidy frame and what cleaning did to it (for the report's design summary)."""

    data: pd.DataFrame
    replicates: int = 0
    notes: tuple[str, ...] = field(default_factory=tuple)


def check_responses(df: pd.DataFrame, where: str = "responses") -> pd.DataFrame:
    """Validate a responses frame and return a clean copy.

    Returns
    -------
    pandas.DataFrame
        Columns ``participant`` (str), ``condition`` (str), ``item`` (str), ``score`` (float,
        NaN where missing).
    """
    require_columns(df, RESPONSE_COLUMNS, where, EXPORT)
    out = df.loc[:, list(RESPONSE_COLUMNS)].copy()
    for col in ("participant", "condition", "item"):
        if out[col].isna().any():
            raise ValueError(
                f"{where}: {int(out[col].isna().sum())} row(s) have no {col}; fill or remove them"
            )
        out[col] = out[col].astype(str).str.strip()
    score = pd.to_numeric(out["score"], errors="coerce")
    bad = out.loc[score.isna() & out["score"].notna(), "score"]
    if len(bad):
        raise ValueError(
            f"{where}: score {bad.iloc[0]!r} is not a number; scores are whole answers (empty for missing)"
        )
    out["score"] = score.astype(float)
    return out


def check_design(df: pd.DataFrame, design: StudyDesign, where: str = "responses") -> pd.DataFrame:
    """``df`` (``check_responses``'s frame) checked against the study: its conditions and answer scale.

    Returns ``df`` itself; ``ValueError`` names the first unknown condition or out-of-scale score.
    """
    unknown = sorted(set(df["condition"]) - set(design.conditions))
    if unknown:
        raise ValueError(
            f"{where}: unknown condition(s) {', '.join(unknown)}; protocol {design.name}'s conditions "
            f"are {', '.join(design.conditions)}"
        )
    low, high = 1, design.points
    outside = df["score"][(df["score"] < low) | (df["score"] > high)]
    if len(outside):
        raise ValueError(
            f"{where}: score {outside.iloc[0]:g} is outside the {high}-point scale {low}..{high}; correct it"
        )
    return df


def check_sessions(df: pd.DataFrame, where: str = "sessions") -> pd.DataFrame:
    """Validate a sessions frame.

    Returns
    -------
    pandas.DataFrame
        Columns ``participant`` (str), ``order`` (str), ``status`` (str), ``simulated`` (bool),
        plus any further columns given.
    """
    require_columns(df, SESSION_COLUMNS, where, EXPORT)
    out = df.copy()
    out["participant"] = out["participant"].astype(str).str.strip()
    out["order"] = out["order"].fillna("").astype(str)
    out["status"] = out["status"].fillna("").astype(str)
    out["simulated"] = out["simulated"].map(truthy)
    return out


def read_responses_csv(path: str | Path) -> pd.DataFrame:
    """Read an exported ``responses.csv`` (``participant,condition,item,score``); see ``check_responses``."""
    hint = "give --responses the responses.csv written by haru export"
    return check_responses(read_csv(path, "responses", RESPONSE_COLUMNS, hint, EXPORT), str(path))


def read_sessions_csv(path: str | Path) -> pd.DataFrame:
    """Read an exported ``sessions.csv`` (``participant,order,status,simulated``); see ``check_sessions``."""
    hint = "put the sessions.csv written by haru export beside responses.csv"
    return check_sessions(read_csv(path, "sessions", SESSION_COLUMNS, hint, EXPORT), str(path))


def read_protocols_csv(path: str | Path) -> pd.DataFrame:
    """Read an exported ``protocols.csv`` (``protocol_id, name, yaml_text``, one row per protocol)."""
    hint = "put the protocols.csv written by haru export beside responses.csv, or give --protocol"
    return read_csv(path, "protocols", PROTOCOL_COLUMNS, hint, EXPORT)


def read_db(path: str | Path) -> tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame, pd.DataFrame]:
    """Read responses, sessions, rounds and protocols from the study database at ``path`` (read-only).

    Returns
    -------
    tuple of pandas.DataFrame
        ``(responses, sessions, rounds, protocols)`` with the columns of ``check_responses``,
        ``check_sessions`` and the store's ``rounds`` and ``protocols`` readers.
    """
    if not is_url(path) and not Path(path).is_file():
        raise ValueError(f"no database at {path}; give --db the study's .db file")
    conn = open_db(path, create=False, readonly=True)
    try:
        responses = check_responses(session_rows.responses(conn), f"{path} (responses)")
        sessions = check_sessions(session_rows.sessions(conn), f"{path} (sessions)")
        rounds = round_rows.rounds(conn)
        protocols = protocol_rows.protocols(conn)
    finally:
        conn.close()
    return responses, sessions, rounds, protocols


def aggregate_replicates(df: pd.DataFrame, keys: list[str], value: str) -> Cleaned:
    """Average rows that repeat the same ``keys``, and say how many there were.

    Returns
    -------
    Cleaned
        ``data`` with one row per key (columns ``keys + [value]``), ``replicates`` the number
        of surplus rows averaged away, and a note naming them when there were any.
    """
    counts = df.groupby(keys, sort=False, dropna=False)[value].transform("size")
    surplus = int(len(df) - len(df.drop_duplicates(keys)))
    if surplus == 0:
        return Cleaned(df.loc[:, keys + [value]].reset_index(drop=True))
    grouped = df.groupby(keys, sort=False, dropna=False)[value].mean().reset_index()
    dup = df[counts > 1].drop_duplicates(keys)
    example = ", ".join(str(dup.iloc[0][k]) for k in keys)
    note = (
        f"{surplus} replicate row(s) averaged: {len(dup)} {'/'.join(keys)} combination(s) "
        f"occurred more than once (first: {example}); each was replaced by the mean of its non-missing scores"
    )
    return Cleaned(grouped, replicates=surplus, notes=(note,))


def paired_wide(
    df: pd.DataFrame, measure: str, conditions: tuple[str, ...]
) -> tuple[pd.DataFrame, list[str]]:
    """One row per participant with a score in every one of ``conditions`` for ``measure``.

    ``df`` is a tidy frame without replicates (``participant, condition, item, score``).
    A participant with a missing score in any condition is dropped as a whole.

    Returns
    -------
    tuple
        A frame indexed by participant with one column per condition, in the order given
        (rows sorted by participant), and the sorted list of dropped participants.
    """
    sub = df[df["item"] == measure]
    if sub.duplicated(["participant", "condition"]).any():
        raise ValueError(f"{measure}: replicate rows remain; call aggregate_replicates first")
    wide = sub.pivot(index="participant", columns="condition", values="score")
    wide = wide.reindex(columns=list(conditions))
    complete = wide.notna().all(axis=1)
    dropped = sorted(str(p) for p in wide.index[~complete])
    return wide[complete].sort_index(), dropped


def simulated_participants(ids: set[str] | list[str], sessions: pd.DataFrame | None = None) -> set[str]:
    """Those of ``ids`` that are simulated: a simulated id (SIM...) or flagged simulated in ``sessions``."""
    ids = {str(p) for p in ids}
    out = {p for p in ids if is_simulated_id(p)}
    if sessions is not None and len(sessions):
        flagged = sessions.loc[sessions["simulated"].map(truthy), "participant"].astype(str)
        out |= set(flagged) & ids
    return out


def is_simulated(responses: pd.DataFrame, sessions: pd.DataFrame | None = None) -> bool:
    """True if any participant in ``responses`` is simulated (flag in ``sessions`` or id ``SIM...``)."""
    ids = set(responses["participant"].astype(str))
    if simulated_participants(ids, sessions):
        return True
    if sessions is not None and len(sessions) and not ids:
        return bool(sessions["simulated"].map(truthy).any())
    return False


def session_status(sessions: pd.DataFrame) -> dict[str, str]:
    """Each participant's session status: ``complete`` if any of their sessions is, else the latest's."""
    df = sessions.sort_values("session_id", kind="stable") if "session_id" in sessions.columns else sessions
    out: dict[str, str] = {}
    for participant, status in zip(df["participant"].astype(str), df["status"].astype(str), strict=True):
        if out.get(participant) != "complete":
            out[participant] = status.strip() or "(none)"
    return out


def keep_complete_sessions(
    responses: pd.DataFrame, sessions: pd.DataFrame, *, include_incomplete: bool = False
) -> tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame]:
    """Only the responses of participants whose session is ``complete``.

    With ``include_incomplete`` those whose session is still registered, running or paused
    are kept too; an abandoned session (the participant withdrew), an unknown status and a
    participant without a session record are always left out.

    Returns
    -------
    tuple
        The responses kept; the participants left out and the participants kept although
        their session is not complete, each as a frame with columns ``participant, status``.
    """
    status = session_status(sessions)
    ids = sorted(set(responses["participant"].astype(str)))
    keep = {"complete", *(INCOMPLETE_STATUSES if include_incomplete else ())}
    per = {p: status.get(p, NO_SESSION) for p in ids}
    out = sorted(p for p, s in per.items() if s not in keep)
    kept_incomplete = sorted(p for p, s in per.items() if s in keep and s != "complete")
    kept = responses[~responses["participant"].astype(str).isin(out)].reset_index(drop=True)

    def frame(people: list[str]) -> pd.DataFrame:
        return pd.DataFrame({"participant": people, "status": [per[p] for p in people]})

    return kept, frame(out), frame(kept_incomplete)
