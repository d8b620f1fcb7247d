"""The report's sections: the design summary, the user study and the learning study as ``Block`` lists.

Each section takes the prepared data (``analysis.prepare``), runs its tests, writes its
tables (CSV, TeX) and figures into the output folder, and returns the blocks that
``analysis.render`` lays out.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from analysis import figures, tables
from analysis.conditions import comparisons, omnibus
from analysis.formats import NOT_SIGNIFICANT, star_legend
from analysis.load import simulated_participants
from analysis.prepare import LearningData, StudyData, who
from analysis.render import Block
from analysis.stats import exclusions, reliability, within_subjects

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
    items, scales = _count(int(kinds.get("item", 0)), "item"), _count(int(kinds.get("scale", 0)), "scale")
    family = f"within the {items} and within the {scales}"
    if holm:
        return (
            f"p (Holm) is Holm-corrected for the {_count(len(results), 'test')}, {family}, and the "
            "figures' marks use it; the p column is uncorrected."
        )
    return (
        f"The {_count(len(results), 'test')} ({items}, {scales}) are not corrected for multiple "
        f"comparisons: p and the marks are uncorrected. For Holm-corrected p values ({family}), run "
        "haru analyze with --holm."
    )


def user_study_blocks(study: StudyData, out: Path, *, test: str, holm: bool) -> list[Block]:
    """The user study's blocks from its prepared data; writes Table II, Fig 7 and Fig 8 into ``out``.

    Two conditions get the paper's paired tests (``stats.within_subjects``); more get the
    omnibus tests and Holm-corrected pairs (``analysis.conditions``).
    """
    design, data, simulated = study.design, study.data, study.simulated
    many = len(design.conditions) > 2
    if many and test != "paired":
        raise ValueError(
            f"--test {test} compares two conditions and protocol {design.name} has "
            f"{len(design.conditions)}; leave --test out (paired comparisons after the omnibus tests)"
        )
    if many:
        results, omni = comparisons(data, design), omnibus(data, design)
        tables.write_table2_conditions(results, omni, out, design, simulated=simulated)
        holm = True  # the pairs are always Holm-corrected within each measure
    else:
        results = within_subjects(data, design, test=test, holm=holm)
        tables.write_table2(results, out, design, simulated=simulated)
    excluded = exclusions(data, design)
    alpha = reliability(data, design)
    p_column = "p_holm" if holm else "p"
    names = [design.label(c) for c in design.conditions]
    blocks = [Block("h2", f"User study ({design.name}): {' vs '.join(names)}")]
    summary = design_summary(
        data,
        study.sessions,
        excluded,
        test,
        study.replicates,
        not_complete=study.not_complete,
        kept_incomplete=study.kept_incomplete,
    )
    blocks.append(Block("table", df=summary))
    blocks += [Block("p", note) for note in study.notes]
    if many:
        pairs = len(design.conditions) * (len(design.conditions) - 1) // 2
        blocks += [
            Block(
                "p",
                f"Table II: {len(design.conditions)} conditions. Per measure, a one-way repeated-measures "
                "ANOVA (Mauchly's test of sphericity; Greenhouse-Geisser corrected p) and the Friedman "
                "test beside it:",
            ),
            Block("table", df=tables.omnibus_display(omni, design)),
            Block(
                "p",
                f"Then the {pairs} pairs of conditions per measure: differences are a - b; t, dof and p "
                "from the paired t-test; p (Holm) Holm-corrected within the measure's pairs "
                f"(pingouin.pairwise_tests), and the figures' marks use it.",
            ),
            Block("table", df=tables.comparisons_display(results, design)),
        ]
    else:
        blocks.append(
            Block(
                "p",
                f"Table II: differences are {names[0]} - {names[1]}; t, dof and p from the "
                + tables.TEST_NAMES[test]
                + ", Wilcoxon W and p from the Wilcoxon signed-rank test. "
                + correction_note(results, holm=holm),
            )
        )
        blocks.append(Block("table", df=tables.table2_display(results, design)))
    if len(alpha):
        blocks += [
            Block("p", "Cronbach's alpha of the scales, per condition (95% CI):"),
            Block("table", df=tables.alpha_display(alpha, design)),
        ]
    p_name = "p (Holm)" if holm else "p"
    marks = f"Marks: {star_legend(p_name)}; {p_name} of the {tables.TEST_NAMES[test]}."
    drawn: list[str] = []
    for stem, make, caption in (
        (
            "fig7",
            figures.fig7,
            "Fig 7: the single items' scores per condition (boxes, every participant, paired lines).",
        ),
        (
            "fig8",
            figures.fig8,
            "Fig 8: "
            + " and ".join(f"({chr(97 + k)}) {design.label(s).lower()}" for k, s in enumerate(design.scales))
            + f" items, means with 95% CI, on the {design.points}-point scale (1-{design.points}).",
        ),
    ):
        try:
            fig = make(data, results, design, p_column=p_column, simulated=simulated)
        except ValueError as exc:
            blocks.append(Block("p", f"{stem} not drawn: {exc}"))
            continue
        figures.save_figure(fig, out, stem)
        drawn += [t.get_text() for ax in fig.axes for t in ax.get_xticklabels()]
        blocks += [Block("img", stem), Block("p", f"{caption} {marks}")]
    if study.rounds is not None:
        text = "Game scores per condition (completed rounds; points of Haru and of the participant):"
        blocks += [Block("p", text), Block("table", df=tables.game_scores_display(study.rounds, design))]
    known = tables.abbreviations(design)
    used = [a for a in drawn if a in known]
    used += [design.short(m) for m in results["measure"] if design.short(m) in known]
    used += ["n", "M", "SD", "Diff", "95% CI", "t", "dof", "p"]
    used += ["p (Holm)"] if holm else []
    if many:
        used += ["F", "ε (GG)", "p (GG)", "Mauchly p", "Friedman Q", "Friedman p", "d_z", "Wilcoxon W"]
        used += ["Wilcoxon p (Holm)", *(design.short(c) for c in design.conditions)]
    else:
        used += ["d_z", "d_av", "Wilcoxon W", "Wilcoxon p"]
    used += ["α"] if len(alpha) else []
    used += ["*, **, ***", NOT_SIGNIFICANT] if drawn else []
    blocks += [Block("h3", "Key to the abbreviations"), Block("table", df=tables.key_display(used, design))]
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
