"""Where a report's data come from: the study database, or the files ``haru export`` wrote.

``report_from_db`` and ``report_from_files`` read the responses, sessions and rounds (and
the learning study's scores and curves), find the study's design in the protocols stored
with the sessions unless one is given, and hand them to ``report.write_report``.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from analysis.design import StudyDesign, design_from_stored
from analysis.load import (
    read_curves_csv,
    read_db,
    read_protocols_csv,
    read_responses_csv,
    read_scores_csv,
    read_sessions_csv,
)
from analysis.report import Report, write_report

__all__ = ["report_from_db", "report_from_files"]


def _stored_design(protocols: pd.DataFrame, sessions: pd.DataFrame, responses: pd.DataFrame, where: str):
    """The design of the protocols stored with the sessions of the participants who answered."""
    answered = set(responses["participant"].astype(str))
    mine = sessions[sessions["participant"].astype(str).isin(answered)]
    if "protocol_id" not in mine.columns:
        raise ValueError(
            f"{where} has no protocol_id column, so the study's protocol is unknown; export the "
            "database again with haru export, or give --protocol protocols/....yaml"
        )
    return design_from_stored(protocols, mine["protocol_id"], where)


def report_from_db(
    db_path: str | Path, out_dir: str | Path, *, design: StudyDesign | None = None, **kwargs: object
) -> Report:
    """``write_report`` on the responses, sessions and rounds stored in the study database.

    The study is read from the protocols stored with the sessions, unless ``design`` is given.
    """
    responses, sessions, rounds, protocols = read_db(db_path)
    if responses.empty:
        raise ValueError(
            f"{db_path} holds no questionnaire responses yet; run the study (or haru demo) first"
        )
    if design is None:
        design = _stored_design(protocols, sessions, responses, str(db_path))
    return write_report(
        responses,
        sessions,
        out_dir,
        design=design,
        rounds_df=rounds,
        source=f"database {db_path}; study {design.name} from {design.source}",
        **kwargs,
    )


def report_from_files(
    out_dir: str | Path,
    *,
    responses: str | Path | None = None,
    scores: str | Path | None = None,
    curves: str | Path | None = None,
    design: StudyDesign | None = None,
    **kwargs: object,
) -> Report:
    """``write_report`` on exported CSV files (``sessions.csv``, ``rounds.csv``, ``protocols.csv`` beside).

    The study is read from ``protocols.csv`` (the protocols of the sessions in ``sessions.csv``),
    unless ``design`` is given; without either, the responses are refused in one line.
    """
    responses_df = sessions_df = rounds_df = None
    source = []
    if responses is not None:
        responses_df = read_responses_csv(responses)
        beside = Path(responses).with_name("sessions.csv")
        sessions_df = read_sessions_csv(beside) if beside.is_file() else None
        rounds_file = Path(responses).with_name("rounds.csv")
        rounds_df = pd.read_csv(rounds_file) if rounds_file.is_file() else None
        source.append(
            f"{responses}"
            + (f" with {beside}" if sessions_df is not None else " (no sessions.csv beside it)")
        )
        if design is None:
            stored = Path(responses).with_name("protocols.csv")
            if sessions_df is None or not stored.is_file():
                raise ValueError(
                    f"no protocols.csv and sessions.csv beside {responses}, so the study's protocol is "
                    "unknown; put haru export's files together, or give --protocol protocols/....yaml"
                )
            design = _stored_design(read_protocols_csv(stored), sessions_df, responses_df, str(stored))
        source.append(f"study {design.name} from {design.source}")
    scores_df = read_scores_csv(scores) if scores is not None else None
    curves_df = read_curves_csv(curves) if curves is not None else None
    source += [str(p) for p in (scores, curves) if p is not None]
    return write_report(
        responses_df,
        sessions_df,
        out_dir,
        rounds_df=rounds_df,
        scores_df=scores_df,
        curves_df=curves_df,
        design=design,
        source="; ".join(source),
        **kwargs,
    )
