"""The one preparation step: the study's data checked and cleaned once, for every test, table and figure.

``prepare_user_study`` checks the responses against the study's design, keeps the
participants whose session is complete, turns reverse-scored items round and averages
replicate rows; ``prepare_learning_study`` summarises the learning study's scores and
curves. Each returns the cleaned data with the notes of what cleaning did and the
``simulated`` flag that the report's banner and the CLI read.
"""

from __future__ import annotations

from dataclasses import dataclass

import pandas as pd

from analysis.design import StudyDesign, reverse_scored
from analysis.learning_study import curve_summary, table1, table1_tests
from analysis.load import (
    aggregate_replicates,
    check_design,
    check_responses,
    check_sessions,
    is_simulated,
    keep_complete_sessions,
)

__all__ = ["StudyData", "LearningData", "prepare_user_study", "prepare_learning_study", "who"]

ROUND_COLUMNS = {"condition", "score_haru", "score_human"}


@dataclass(frozen=True)
class StudyData:
    """The user study's cleaned data.

    ``data`` has columns ``participant, condition, item, score`` (checked, complete sessions
    only, reverse-scored items turned round, replicates averaged); ``sessions`` the checked
    sessions (None without any); ``rounds`` the completed rounds of the participants kept
    (None without usable rounds); ``not_complete`` and ``kept_incomplete`` (``participant,
    status``) who was left out and who was kept although not complete; ``notes`` what the
    cleaning did; ``replicates`` the replicate rows averaged away.
    """

    data: pd.DataFrame
    design: StudyDesign
    sessions: pd.DataFrame | None
    rounds: pd.DataFrame | None
    not_complete: pd.DataFrame | None
    kept_incomplete: pd.DataFrame | None
    notes: tuple[str, ...]
    replicates: int
    simulated: bool


@dataclass(frozen=True)
class LearningData:
    """The learning study's Table I (``table``, ``tests``) and Fig 6 (``curves``, the curve summary),
    each None when not given, with the notes of what cleaning did to each."""

    table: pd.DataFrame | None
    tests: pd.DataFrame | None
    curves: pd.DataFrame | None
    score_notes: tuple[str, ...]
    curve_notes: tuple[str, ...]
    simulated: bool


def who(people: pd.DataFrame | None) -> str:
    """``participant: status; ...`` of a ``participant, status`` frame, or ``none``."""
    if people is None or not len(people):
        return "none"
    return "; ".join(f"{p}: {s}" for p, s in zip(people["participant"], people["status"], strict=True))


def prepare_user_study(
    responses_df: pd.DataFrame,
    sessions_df: pd.DataFrame | None,
    design: StudyDesign,
    *,
    rounds_df: pd.DataFrame | None = None,
    include_incomplete: bool = False,
) -> StudyData:
    """Check and clean the user study's responses (and sessions and rounds) once; see ``StudyData``.

    Only participants whose session is ``complete`` are kept when ``sessions_df`` is given
    (with ``include_incomplete`` also registered, running and paused ones). Raises
    ``ValueError`` in one line when no participant is left or a condition has no responses.
    """
    responses = check_design(check_responses(responses_df), design)
    sessions = check_sessions(sessions_df) if sessions_df is not None else None
    not_complete = kept_incomplete = None
    if sessions is not None:
        everyone = sorted(set(responses["participant"]))
        responses, not_complete, kept_incomplete = keep_complete_sessions(
            responses, sessions, include_incomplete=include_incomplete
        )
        if responses.empty:
            raise ValueError(
                f"none of the {len(everyone)} participant(s) with responses has a complete session "
                f"({who(not_complete)}); finish the sessions, or keep paused ones "
                "with include_incomplete"
            )
        if rounds_df is not None and "participant" in rounds_df.columns:
            out_ids = set(not_complete["participant"])
            rounds_df = rounds_df[~rounds_df["participant"].astype(str).isin(out_ids)]
    if not set(design.conditions) <= set(responses["condition"]):
        raise ValueError(
            f"the responses hold only condition(s) {', '.join(sorted(set(responses['condition'])))}; "
            f"a within-subjects comparison needs every one of {', '.join(design.conditions)}"
        )
    simulated = is_simulated(responses, sessions)
    turned, reverse_notes = reverse_scored(responses, design)
    cleaned = aggregate_replicates(turned, ["participant", "condition", "item"], "score")
    return StudyData(
        data=cleaned.data,
        design=design,
        sessions=sessions,
        rounds=_complete_rounds(rounds_df),
        not_complete=not_complete,
        kept_incomplete=kept_incomplete,
        notes=(*reverse_notes, *cleaned.notes),
        replicates=cleaned.replicates,
        simulated=simulated,
    )


def _complete_rounds(rounds: pd.DataFrame | None) -> pd.DataFrame | None:
    """The rounds with a finished score (status ``complete`` when a status is given), or None."""
    if rounds is None or not len(rounds) or not set(rounds.columns) >= ROUND_COLUMNS:
        return None
    if "status" in rounds.columns:
        rounds = rounds[rounds["status"].astype(str) == "complete"]
    return rounds if len(rounds) else None


def prepare_learning_study(scores: pd.DataFrame | None, curves: pd.DataFrame | None) -> LearningData:
    """Table I and its tests from ``scores``, the Fig 6 summary from ``curves``; see ``LearningData``.

    Scores without a ``simulated`` column, and curves alone, count as simulated.
    """
    table = tests = summary = None
    score_notes: tuple[str, ...] = ()
    curve_notes: tuple[str, ...] = ()
    simulated = True
    if scores is not None:
        simulated = bool(scores["simulated"].any()) if "simulated" in scores.columns else True
        table, cleaned = table1(scores)
        tests = table1_tests(table)
        score_notes = cleaned.notes
    if curves is not None:
        summary, cleaned = curve_summary(curves)
        curve_notes = cleaned.notes
    return LearningData(table, tests, summary, score_notes, curve_notes, simulated)
