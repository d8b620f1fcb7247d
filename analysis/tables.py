"""Tables ready for a paper: Table II (the user study's tests) and Table I (the learning study).

Each table is written as CSV (full precision, machine-readable), Markdown and, for Table II,
LaTeX (booktabs). Tables of data with a simulated participant or player say so: a
``simulated`` column in the CSV and a SIMULATED DATA line in the Markdown and LaTeX.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

import pandas as pd

from analysis.design import StudyDesign
from analysis.formats import (
    NOT_SIGNIFICANT,
    format_ci,
    format_count,
    format_dof,
    format_m_sd,
    format_p,
    format_stat,
    star_legend,
)
from analysis.writers import latex_table, markdown_table

__all__ = [
    "BANNER",
    "ABBREVIATIONS",
    "abbreviations",
    "measure_label",
    "format_p",
    "table2_display",
    "write_table2",
    "comparisons_display",
    "omnibus_display",
    "write_table2_conditions",
    "alpha_display",
    "game_scores_display",
    "key_display",
    "table1_display",
    "table1_tests_display",
    "write_table1",
]

BANNER = "SIMULATED DATA: these results come from simulated participants, not from people."
TEST_NAMES = {"paired": "paired t-test", "student": "Student's t-test (independent, equal variances)"}
# Every abbreviation that a table header, a figure's axis or a mark uses, spelled out for the key.
# The study's own abbreviations (its items' short names, the difference's direction) come from
# the protocol: ``abbreviations(design)``.
ABBREVIATIONS = {
    "n": "participants with a score in both conditions (complete pairs)",
    "M": "mean",
    "SD": "standard deviation",
    "95% CI": "95% confidence interval (t-based)",
    "t": "t statistic of the test named in the note",
    "dof": "degrees of freedom",
    "p": "two-sided p value, uncorrected",
    "p (Holm)": "p value Holm-corrected (two conditions: within the items and within the scales; "
    "more: within each measure's pairs of conditions)",
    "Wilcoxon p (Holm)": "Wilcoxon signed-rank p, Holm-corrected within each measure's pairs",
    "F": "F statistic of the one-way repeated-measures ANOVA",
    "ε (GG)": "Greenhouse-Geisser epsilon (1: sphericity holds)",
    "p (GG)": "the ANOVA's p value, Greenhouse-Geisser corrected for non-sphericity",
    "Mauchly p": "p value of Mauchly's test of sphericity",
    "Friedman Q": "Friedman test statistic (rank-based, beside the ANOVA)",
    "Friedman p": "p value of the Friedman test",
    "d_z": "Cohen's d_z: mean difference / SD of the differences",
    "d_av": "Cohen's d_av: mean difference / sqrt((SD1² + SD2²) / 2)",
    "Wilcoxon W": "Wilcoxon signed-rank statistic",
    "Wilcoxon p": "two-sided p value of the Wilcoxon signed-rank test",
    "α": "Cronbach's alpha (internal consistency of a scale)",
    "*, **, ***": star_legend(),
    NOT_SIGNIFICANT: "not significant",
    "GAIL": "generative adversarial imitation learning",
    "GAILHF": "GAIL with human feedback",
    "S1, S2": "demonstrated strategy 1 and strategy 2",
    "sd": "standard deviation over rounds",
}


def measure_label(design: StudyDesign, measure: str) -> str:
    """A measure's name in Table II: the item's label, or the scale's with ``(scale)``."""
    label = design.label(measure)
    return f"{label} (scale)" if measure in design.scales else label


def abbreviations(design: StudyDesign) -> dict[str, str]:
    """``ABBREVIATIONS`` plus the study's: each item's short name (where it differs) and ``Diff``."""
    out = {design.short(i): design.label(i) for i in design.items if design.short(i) != design.label(i)}
    if len(design.conditions) == 2:
        a, b = design.conditions
        out["Diff"] = f"mean difference, {design.label(a)} minus {design.label(b)}"
    else:
        out["Diff"] = "mean difference, a minus b (the comparison's first and second condition)"
        out.update({design.short(c): design.label(c) for c in design.conditions})
    return {**ABBREVIATIONS, **out}


def table2_display(results: pd.DataFrame, design: StudyDesign) -> pd.DataFrame:
    """Table II for reading: one row per measure, numbers rounded, labels spelled out.

    Returns
    -------
    pandas.DataFrame
        Columns ``Measure, n, <a> M (SD), <b> M (SD), Diff [95% CI], t, dof, p, d_z, d_av,
        Wilcoxon W, Wilcoxon p`` (``<a>``, ``<b>``: the conditions' short names; and
        ``p (Holm)`` when ``results`` has ``p_holm``).
    """
    a, b = design.conditions
    rows = []
    for r in results.itertuples(index=False):
        row = {
            "Measure": measure_label(design, r.measure),
            "n": int(r.n),
            f"{design.short(a)} M (SD)": format_m_sd(getattr(r, f"mean_{a}"), getattr(r, f"sd_{a}")),
            f"{design.short(b)} M (SD)": format_m_sd(getattr(r, f"mean_{b}"), getattr(r, f"sd_{b}")),
            "Diff [95% CI]": f"{format_stat(r.mean_diff)} {format_ci(r.ci_low, r.ci_high)}",
            "t": format_stat(r.t),
            "dof": format_dof(r.dof),
            "p": format_p(r.p),
        }
        if "p_holm" in results.columns:
            row["p (Holm)"] = format_p(r.p_holm)
        row.update(
            {
                "d_z": format_stat(r.cohen_dz),
                "d_av": format_stat(r.cohen_dav),
                "Wilcoxon W": format_stat(r.wilcoxon_W),
                "Wilcoxon p": format_p(r.wilcoxon_p),
            }
        )
        rows.append(row)
    return pd.DataFrame(rows)


def write_table2(
    results: pd.DataFrame, out_dir: str | Path, design: StudyDesign, *, simulated: bool
) -> list[Path]:
    """Write ``table2.csv``, ``table2.md`` and ``table2.tex`` into ``out_dir``; the paths written."""
    out = Path(out_dir)
    test = str(results["test"].iloc[0]) if len(results) else "paired"
    csv = out / "table2.csv"
    results.assign(simulated=simulated).to_csv(csv, index=False)
    shown = table2_display(results, design)
    a, b = (design.label(c) for c in design.conditions)
    caption = (
        f"{a} vs {b}: {TEST_NAMES.get(test, test)} per item and scale "
        f"(difference {a} - {b}), with the Wilcoxon signed-rank test beside it."
    )
    if simulated:
        caption = f"{BANNER} {caption}"
    md = out / "table2.md"
    head = f"**{BANNER}**\n\n" if simulated else ""
    md.write_text(f"{head}Table II. {caption}\n\n{markdown_table(shown)}", encoding="utf-8")
    tex = out / "table2.tex"
    tex.write_text(latex_table(shown, caption=caption, label="tab:table2"), encoding="utf-8")
    return [csv, md, tex]


def comparisons_display(results: pd.DataFrame, design: StudyDesign) -> pd.DataFrame:
    """Table II with k > 2 conditions, for reading: one row per measure and pair of conditions.

    Returns
    -------
    pandas.DataFrame
        Columns ``Measure, Comparison, n, M (SD) a, M (SD) b, Diff [95% CI], t, dof, p, p (Holm),
        d_z, Wilcoxon W, Wilcoxon p (Holm)`` (``analysis.conditions.comparisons``' table).
    """
    rows = []
    for r in results.itertuples(index=False):
        rows.append(
            {
                "Measure": measure_label(design, r.measure),
                "Comparison": f"{design.short(r.a)} - {design.short(r.b)}",
                "n": int(r.n),
                "M (SD) a": format_m_sd(r.mean_a, r.sd_a),
                "M (SD) b": format_m_sd(r.mean_b, r.sd_b),
                "Diff [95% CI]": f"{format_stat(r.mean_diff)} {format_ci(r.ci_low, r.ci_high)}",
                "t": format_stat(r.t),
                "dof": format_dof(r.dof),
                "p": format_p(r.p),
                "p (Holm)": format_p(r.p_holm),
                "d_z": format_stat(r.cohen_dz),
                "Wilcoxon W": format_stat(r.wilcoxon_W),
                "Wilcoxon p (Holm)": format_p(r.wilcoxon_p_holm),
            }
        )
    return pd.DataFrame(rows)


def omnibus_display(omni: pd.DataFrame, design: StudyDesign) -> pd.DataFrame:
    """The omnibus tests for reading (``analysis.conditions.omnibus``' table).

    Returns
    -------
    pandas.DataFrame
        Columns ``Measure, n, F, dof, p, ε (GG), p (GG), Mauchly p, Friedman Q, Friedman p``.
    """
    dof = [f"{format_dof(a)}, {format_dof(b)}" for a, b in zip(omni["ddof1"], omni["ddof2"], strict=True)]
    return pd.DataFrame(
        {
            "Measure": [measure_label(design, m) for m in omni["measure"]],
            "n": [format_count(v) for v in omni["n"]],
            "F": [format_stat(v) for v in omni["F"]],
            "dof": dof,
            "p": [format_p(v) for v in omni["p"]],
            "ε (GG)": [format_stat(v) for v in omni["eps_gg"]],
            "p (GG)": [format_p(v) for v in omni["p_gg"]],
            "Mauchly p": [format_p(v) for v in omni["p_spher"]],
            "Friedman Q": [format_stat(v) for v in omni["friedman_Q"]],
            "Friedman p": [format_p(v) for v in omni["friedman_p"]],
        }
    )


def write_table2_conditions(
    results: pd.DataFrame, omni: pd.DataFrame, out_dir: str | Path, design: StudyDesign, *, simulated: bool
) -> list[Path]:
    """Table II for k > 2 conditions: ``table2.csv`` (a row per comparison), ``table2_omnibus.csv``,
    ``table2.md`` and ``table2.tex`` written into ``out_dir``; the paths written."""
    out = Path(out_dir)
    csv, omni_csv = out / "table2.csv", out / "table2_omnibus.csv"
    results.assign(simulated=simulated).to_csv(csv, index=False)
    omni.assign(simulated=simulated).to_csv(omni_csv, index=False)
    names = ", ".join(design.label(c) for c in design.conditions)
    caption = (
        f"{names}: repeated-measures ANOVA (Greenhouse-Geisser corrected) and Friedman test per item "
        "and scale, then paired t-tests of every pair, Holm-corrected within the measure, with the "
        "Wilcoxon signed-rank test beside them."
    )
    if simulated:
        caption = f"{BANNER} {caption}"
    shown, tested = omnibus_display(omni, design), comparisons_display(results, design)
    head = f"**{BANNER}**\n\n" if simulated else ""
    md = out / "table2.md"
    md.write_text(
        f"{head}Table II. {caption}\n\n{markdown_table(shown)}\n"
        f"Comparisons (a - b):\n\n{markdown_table(tested)}",
        encoding="utf-8",
    )
    tex = out / "table2.tex"
    tex.write_text(
        latex_table(shown, caption=caption, label="tab:table2")
        + latex_table(tested, caption="Paired comparisons (a - b), Holm-corrected.", label="tab:table2b"),
        encoding="utf-8",
    )
    return [csv, omni_csv, md, tex]


def alpha_display(alpha: pd.DataFrame, design: StudyDesign) -> pd.DataFrame:
    """Cronbach's alpha for reading (``analysis.stats.reliability``'s table).

    Returns
    -------
    pandas.DataFrame
        Columns ``Scale, Condition, n, Items, α [95% CI]``.
    """
    return pd.DataFrame(
        {
            "Scale": [design.label(s) for s in alpha["scale"]],
            "Condition": [design.label(c) for c in alpha["condition"]],
            "n": [format_count(v) for v in alpha["n"]],
            "Items": [format_count(v) for v in alpha["n_items"]],
            "α [95% CI]": [
                f"{format_stat(a)} {format_ci(lo, hi)}"
                for a, lo, hi in zip(alpha["alpha"], alpha["ci_low"], alpha["ci_high"], strict=True)
            ],
        }
    )


def game_scores_display(rounds: pd.DataFrame, design: StudyDesign) -> pd.DataFrame:
    """The game scores per condition, for reading (``rounds``: ``condition, score_haru, score_human``).

    Returns
    -------
    pandas.DataFrame
        Columns ``Condition, Rounds, Haru's points M (SD), Participant's points M (SD)``, one
        row per condition in the rounds, in the protocol's order.
    """
    rows = []
    order = {c: k for k, c in enumerate(design.conditions)}
    for cond, sub in sorted(rounds.groupby("condition"), key=lambda g: (order.get(g[0], len(order)), g[0])):
        rows.append(
            {
                "Condition": design.label(cond),
                "Rounds": format_count(len(sub)),
                "Haru's points M (SD)": format_m_sd(sub["score_haru"].mean(), sub["score_haru"].std()),
                "Participant's points M (SD)": format_m_sd(
                    sub["score_human"].mean(), sub["score_human"].std()
                ),
            }
        )
    columns = ["Condition", "Rounds", "Haru's points M (SD)", "Participant's points M (SD)"]
    return pd.DataFrame(rows, columns=columns)


def key_display(used: Iterable[str], design: StudyDesign | None = None) -> pd.DataFrame:
    """The key of the given abbreviations (each one of ``abbreviations(design)``), in the order given.

    Returns
    -------
    pandas.DataFrame
        Columns ``Abbreviation, Meaning``.
    """
    known = abbreviations(design) if design is not None else ABBREVIATIONS
    names = list(dict.fromkeys(used))
    unknown = [a for a in names if a not in known]
    assert not unknown, f"abbreviations without a meaning in tables.abbreviations: {unknown}"
    return pd.DataFrame({"Abbreviation": names, "Meaning": [known[a] for a in names]})


def table1_display(table: pd.DataFrame) -> pd.DataFrame:
    """Table I for reading.

    Returns
    -------
    pandas.DataFrame
        Columns ``Player, Demonstrations, GAIL, GAILHF``, each cell ``mean±sd`` over rounds.
    """
    cells = {"Player": table["player"]}
    for key, name in (("demonstrations", "Demonstrations"), ("gail", "GAIL"), ("gailhf", "GAILHF")):
        pairs = zip(table[f"{key}_mean"], table[f"{key}_sd"], strict=True)
        cells[name] = [f"{format_stat(m)}±{format_stat(s)}" for m, s in pairs]
    return pd.DataFrame(cells)


def table1_tests_display(tests: pd.DataFrame) -> pd.DataFrame:
    """Table I's comparisons for reading.

    Returns
    -------
    pandas.DataFrame
        Columns ``Comparison, Test, Players, Mean diff, t, dof, p``.
    """
    return pd.DataFrame(
        {
            "Comparison": [
                c.replace("gailhf", "GAILHF").replace("gail", "GAIL") for c in tests["comparison"]
            ],
            "Test": tests["test"].map({"student": "Student's t (paper)", "paired": "paired t"}),
            "Players": tests["n_players"],
            "Mean diff": [format_stat(v) for v in tests["mean_diff"]],
            "t": [format_stat(v) for v in tests["t"]],
            "dof": [format_dof(v) for v in tests["dof"]],
            "p": [format_p(v) for v in tests["p"]],
        }
    )


def write_table1(
    table: pd.DataFrame, tests: pd.DataFrame, out_dir: str | Path, *, simulated: bool
) -> list[Path]:
    """Write ``table1.csv``, ``table1_tests.csv`` and ``table1.md`` into ``out_dir``; the paths written."""
    out = Path(out_dir)
    csv = out / "table1.csv"
    table.assign(simulated=simulated).to_csv(csv, index=False)
    tests_csv = out / "table1_tests.csv"
    tests.assign(simulated=simulated).to_csv(tests_csv, index=False)
    shown, tested = table1_display(table), table1_tests_display(tests)
    head = f"**{BANNER}**\n\n" if simulated else ""
    md = out / "table1.md"
    md.write_text(
        f"{head}Table I. Haru's score after learning via GAIL and GAILHF and the score of each player's "
        "demonstrations (mean ± sd over rounds).\n\n"
        f"{markdown_table(shown)}\nComparisons across players, on the players' mean scores:\n\n"
        f"{markdown_table(tested)}",
        encoding="utf-8",
    )
    return [csv, tests_csv, md]
