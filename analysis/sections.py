"""The report's sections: the design summary, the user study and the learning study as ``Block`` lists.

Each section takes the prepared data (``analysis.prepare``), has its tests run (the user
study's: ``analysis.user_study``), writes its tables (CSV, TeX) and figures into the output
folder, and returns the blocks that ``analysis.render`` lays out. The user study's
paragraphs are ``templates/user_study.txt``'s (``render.prose``).
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from analysis import figures, tables
from analysis.formats import star_legend
from analysis.load import simulated_participants
from analysis.prepare import LearningData, StudyData, who
from analysis.render import Block, prose
from analysis.user_study import (
    UserStudyResults,
    abbreviations_used,
    user_study_results,
    write_figures,
    write_table2,
)

__all__ = ["design_summary", "correction_note", "user_study_blocks", "learning_study_blocks"]


def design_summary(
    responses: pd.DataFrame,
    sessions: pd.DataFrame | None,
    excluded: pd.DataFrame,
    test: str,
    replicates: int,
    *,
    not_complete: pd.DataFrame | None = None,
    kept_incomplete: pd.DataFrame | None = None,
) -> pd.DataFrame:
    """The design in a few lines.

    ``not_complete`` and ``kept_incomplete`` (``participant, status``, from
    ``load.keep_complete_sessions``) are the participants left out because their session is
    not complete, and those kept all the same (``include_incomplete``).

    Returns
    -------
    pandas.DataFrame
        Columns ``what, value``: participants, simulated participants, those with complete
        pairs on every measure, participants per order, session status, exclusions, replicate
        rows averaged and the test used.
    """
    ids = sorted(set(responses["participant"]))
    rows = [("participants with responses", str(len(ids)))]
    rows.append(("of them simulated", str(len(simulated_participants(ids, sessions)))))
    rows.append(("complete pairs on every measure", str(len(set(ids) - set(excluded["participant"])))))
    if sessions is not None and len(sessions):
        mine = sessions[sessions["participant"].isin(ids)]
        for order, count in mine["order"].replace("", "(none)").value_counts().sort_index().items():
            rows.append((f"order {order}", str(count)))
        unknown = sorted(set(ids) - set(mine["participant"]))
        if unknown:
            rows.append(("without a session record (order unknown)", ", ".join(unknown)))
        for status, count in mine["status"].replace("", "(none)").value_counts().sort_index().items():
            rows.append((f"status {status}", str(count)))
    else:
        rows.append(("orders", "unknown (no sessions.csv beside the responses, or no sessions stored)"))
    if sessions is None:
        rows.append(("excluded (session not complete)", "unknown: no session status to check"))
    else:
        rows.append(("excluded (session not complete)", who(not_complete)))
        if kept_incomplete is not None and len(kept_incomplete):
            rows.append(
                ("kept although the session is not complete (include_incomplete)", who(kept_incomplete))
            )
    if len(excluded):
        per = excluded.groupby("participant")["measure"].apply(lambda m: ", ".join(m))
        rows.append(
            ("excluded from a measure (incomplete pair)", "; ".join(f"{p}: {m}" for p, m in per.items()))
        )
    else:
        rows.append(("excluded from a measure (incomplete pair)", "none"))
    rows.append(("replicate rows averaged", str(replicates)))
    rows.append(("test", f"{tables.TEST_NAMES[test]}; Wilcoxon signed-rank test beside it"))
    return pd.DataFrame(rows, columns=["what", "value"])


def _count(n: int, noun: str) -> str:
    return f"{n} {noun}{'' if n == 1 else 's'}"


def correction_note(results: pd.DataFrame, *, holm: bool) -> str:
    """What the p values of ``results`` (``within_subjects``'s table) are corrected for.

    Without ``holm`` the note says the tests are uncorrected and how to get Holm-corrected p
    values (``haru analyze --holm``); with it, that ``p (Holm)`` and the marks are corrected.
    """
    kinds = results["kind"].value_counts()
    return prose(
        "correction",
        holm=holm,
        tests=_count(len(results), "test"),
        items=_count(int(kinds.get("item", 0)), "item"),
        scales=_count(int(kinds.get("scale", 0)), "scale"),
    )


def user_study_blocks(study: StudyData, out: Path, *, test: str, holm: bool) -> list[Block]:
    """The user study's blocks from its prepared data; writes Table II, Fig 7 and Fig 8 into ``out``.

    Two conditions get the paper's paired tests (``stats.within_subjects``); more get the
    omnibus tests and Holm-corrected pairs (``analysis.conditions``): ``user_study_results``.
    """
    tests = user_study_results(study, test=test, holm=holm)
    write_table2(tests, study, out)
    design = study.design
    names = [design.label(c) for c in design.conditions]
    summary = design_summary(
        study.data,
        study.sessions,
        tests.excluded,
        test,
        study.replicates,
        not_complete=study.not_complete,
        kept_incomplete=study.kept_incomplete,
    )
    blocks = [Block("h2", prose("heading", name=design.name, names=names)), Block("table", df=summary)]
    blocks += [Block("p", note) for note in study.notes]
    blocks += _table2_blocks(tests, study)
    if len(tests.alpha):
        alpha = tables.alpha_display(tests.alpha, design)
        blocks += [Block("p", prose("alpha_intro")), Block("table", df=alpha)]
    drawn = write_figures(tests, study, out)
    blocks += _figure_blocks(drawn, tests, study)
    if study.rounds is not None:
        blocks += [
            Block("p", prose("game_scores")),
            Block("table", df=tables.game_scores_display(study.rounds, design)),
        ]
    labels = [label for shown in drawn.values() if not isinstance(shown, ValueError) for label in shown]
    used = abbreviations_used(tests, study, labels)
    blocks += [Block("h3", "Key to the abbreviations"), Block("table", df=tables.key_display(used, design))]
    return blocks


def _table2_blocks(tests: UserStudyResults, study: StudyData) -> list[Block]:
    """Table II as the report shows it, with the paragraphs that say how it was tested."""
    design, results = study.design, tests.results
    k = len(design.conditions)
    if tests.omnibus is not None:
        return [
            Block("p", prose("omnibus_intro", conditions=k)),
            Block("table", df=tables.omnibus_display(tests.omnibus, design)),
            Block("p", prose("pairs_intro", pairs=k * (k - 1) // 2)),
            Block("table", df=tables.comparisons_display(results, design)),
        ]
    first, second = (design.label(c) for c in design.conditions)
    text = prose(
        "table2_intro",
        first=first,
        second=second,
        test_name=tables.TEST_NAMES[tests.test],
        correction=correction_note(results, holm=tests.holm),
    )
    return [Block("p", text), Block("table", df=tables.table2_display(results, design))]


def _figure_blocks(
    drawn: dict[str, list[str] | ValueError], tests: UserStudyResults, study: StudyData
) -> list[Block]:
    """The figures ``write_figures`` drew, with their captions; a line for one not drawn."""
    design = study.design
    marks = prose(
        "marks",
        legend=star_legend(tests.p_name),
        p_name=tests.p_name,
        test_name=tables.TEST_NAMES[tests.test],
    )
    scales = [design.label(s) for s in design.scales]
    captions = {
        "fig7": prose("fig7", marks=marks),
        "fig8": prose("fig8", scales=scales, points=design.points, marks=marks),
    }
    blocks: list[Block] = []
    for stem, labels in drawn.items():
        if isinstance(labels, ValueError):
            blocks.append(Block("p", prose("not_drawn", stem=stem, why=labels)))
        else:
            blocks += [Block("img", stem), Block("p", captions[stem])]
    return blocks


def learning_study_blocks(learning: LearningData, out: Path) -> list[Block]:
    """The learning study's blocks from its prepared data; writes Table I and Fig 6 into ``out``."""
    blocks = [Block("h2", "Learning study: GAIL and GAILHF vs demonstrations")]
    simulated = learning.simulated
    if learning.table is not None and learning.tests is not None:
        table, tests = learning.table, learning.tests
        tables.write_table1(table, tests, out, simulated=simulated)
        blocks += [Block("p", note) for note in learning.score_notes]
        blocks.append(Block("p", "Table I: players' scores, mean ± sd over rounds."))
        blocks.append(Block("table", df=tables.table1_display(table)))
        blocks.append(Block("p", "Comparisons across players, on the players' mean scores:"))
        blocks.append(Block("table", df=tables.table1_tests_display(tests)))
        dropped = {d for d in tests["dropped"] if d}
        if dropped:
            blocks.append(
                Block("p", f"Players left out of a comparison (a method missing): {'; '.join(dropped)}")
            )
    if learning.curves is not None:
        summary = learning.curves
        blocks += [Block("p", note) for note in learning.curve_notes]
        figures.save_figure(figures.fig6(summary, simulated=simulated), out, "fig6")
        seeds = int(summary["n_seeds"].max())
        blocks += [
            Block("img", "fig6"),
            Block("p", f"Fig 6: mean episode reward over {seeds} seed(s), 95% CI band."),
        ]
    used = ["GAIL", "GAILHF", "S1, S2"]
    used += ["sd", "t", "dof", "p"] if learning.table is not None else ["95% CI"]
    blocks += [Block("h3", "Key to the abbreviations"), Block("table", df=tables.key_display(used))]
    return blocks
