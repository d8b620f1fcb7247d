"""Tables ready for a paper: Table II (the user study's tests) and Table I (the learning study).

Each table is written as CSV (full precision, machine-readable), Markdown and, for Table II,
LaTeX (booktabs). Tables of data with a simulated participant or player say so: a
``simulated`` column in the CSV and a SIMULATED DATA line in the Markdown and LaTeX.
"""

from __future__ import annotations

import math
from pathlib import Path

import pandas as pd

__all__ = [
    "BANNER",
    "MEASURE_LABELS",
    "SHORT_LABELS",
    "format_p",
    "markdown_table",
    "latex_table",
    "table2_display",
    "write_table2",
    "table1_display",
    "table1_tests_display",
    "write_table1",
]

BANNER = "SIMULATED DATA: these results come from simulated participants, not from people."
MEASURE_LABELS = {
    "q1_humanlike": "Q1 Human-like",
    "q2_overall": "Q2 Overall",
    "q3_continue": "Q3 Continue",
    "expression": "Expression",
    "intelligence": "Intelligence",
    "anthropomorphism": "Anthropomorphism",
    "amity": "Amity",
    "wonderfulness": "Wonderfulness",
    "pleasantness": "Pleasantness",
    "like": "Like",
    "satisfaction": "Satisfaction",
    "game_performance": "Game performance (scale)",
    "game_experience": "Game experience (scale)",
}
SHORT_LABELS = {
    "q1_humanlike": "Q1",
    "q2_overall": "Q2",
    "q3_continue": "Q3",
    "expression": "Exp",
    "intelligence": "Int",
    "anthropomorphism": "Ant",
    "amity": "Ami",
    "wonderfulness": "Won",
    "pleasantness": "Ple",
    "like": "Lik",
    "satisfaction": "Sat",
}
TEST_NAMES = {"paired": "paired t-test", "student": "Student's t-test (independent, equal variances)"}


def format_p(p: float) -> str:
    """``p`` with three decimals, or ``<0.001``; ``n/a`` when missing."""
    if p is None or (isinstance(p, float) and math.isnan(p)):
        return "n/a"
    return "<0.001" if p < 0.001 else f"{p:.3f}"


def _num(x: float, digits: int = 2) -> str:
    return "n/a" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{digits}f}"


def markdown_table(df: pd.DataFrame) -> str:
    """A GitHub-flavoured Markdown table of ``df`` (values as they are, as text)."""
    header = "| " + " | ".join(map(str, df.columns)) + " |"
    rule = "|" + "|".join("---" for _ in df.columns) + "|"
    body = ["| " + " | ".join(str(v).replace("|", "\\|") for v in row) + " |" for row in df.to_numpy()]
    return "\n".join([header, rule, *body]) + "\n"


def _tex_escape(text: str) -> str:
    for a, b in (("\\", r"\textbackslash{}"), ("&", r"\&"), ("%", r"\%"), ("#", r"\#"), ("_", r"\_")):
        text = text.replace(a, b)
    return text.replace("<", "$<$").replace("±", r"$\pm$")


def latex_table(df: pd.DataFrame, *, caption: str, label: str) -> str:
    """A booktabs ``table`` environment of ``df`` (cells escaped for LaTeX)."""
    cols = "l" + "r" * (len(df.columns) - 1)
    lines = [
        r"\begin{table}[t]",
        r"\centering",
        rf"\caption{{{_tex_escape(caption)}}}",
        rf"\label{{{label}}}",
        rf"\begin{{tabular}}{{{cols}}}",
        r"\toprule",
        " & ".join(_tex_escape(str(c)) for c in df.columns) + r" \\",
        r"\midrule",
    ]
    lines += [" & ".join(_tex_escape(str(v)) for v in row) + r" \\" for row in df.to_numpy()]
    lines += [r"\bottomrule", r"\end{tabular}", r"\end{table}"]
    return "\n".join(lines) + "\n"


def table2_display(results: pd.DataFrame) -> pd.DataFrame:
    """Table II for reading: one row per measure, numbers rounded, labels spelled out.

    Returns
    -------
    pandas.DataFrame
        Columns ``Measure, n, Imitated M (SD), Self-learned M (SD), Diff [95% CI], t, dof, p,
        d_z, d_av, Wilcoxon W, Wilcoxon p`` (and ``p (Holm)`` when ``results`` has
        ``p_holm``).
    """
    rows = []
    for r in results.itertuples(index=False):
        row = {
            "Measure": MEASURE_LABELS.get(r.measure, r.measure),
            "n": int(r.n),
            "Imitated M (SD)": f"{_num(r.mean_imitated)} ({_num(r.sd_imitated)})",
            "Self-learned M (SD)": f"{_num(r.mean_self_learned)} ({_num(r.sd_self_learned)})",
            "Diff [95% CI]": f"{_num(r.mean_diff)} [{_num(r.ci_low)}, {_num(r.ci_high)}]",
            "t": _num(r.t),
            "dof": _num(r.dof, 0),
            "p": format_p(r.p),
        }
        if "p_holm" in results.columns:
            row["p (Holm)"] = format_p(r.p_holm)
        row.update(
            {
                "d_z": _num(r.cohen_dz),
                "d_av": _num(r.cohen_dav),
                "Wilcoxon W": _num(r.wilcoxon_W, 1),
                "Wilcoxon p": format_p(r.wilcoxon_p),
            }
        )
        rows.append(row)
    return pd.DataFrame(rows)


def write_table2(results: pd.DataFrame, out_dir: str | Path, *, simulated: bool) -> list[Path]:
    """Write ``table2.csv``, ``table2.md`` and ``table2.tex`` into ``out_dir``; the paths written."""
    out = Path(out_dir)
    test = str(results["test"].iloc[0]) if len(results) else "paired"
    csv = out / "table2.csv"
    results.assign(simulated=simulated).to_csv(csv, index=False)
    shown = table2_display(results)
    caption = (
        f"Imitated vs self-learned Haru: {TEST_NAMES.get(test, test)} per item and scale "
        "(difference imitated - self-learned), with the Wilcoxon signed-rank test beside it."
    )
    if simulated:
        caption = f"{BANNER} {caption}"
    md = out / "table2.md"
    head = f"**{BANNER}**\n\n" if simulated else ""
    md.write_text(f"{head}Table II. {caption}\n\n{markdown_table(shown)}", encoding="utf-8")
    tex = out / "table2.tex"
    tex.write_text(latex_table(shown, caption=caption, label="tab:table2"), encoding="utf-8")
    return [csv, md, tex]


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
        cells[name] = [f"{_num(m)}±{_num(s)}" for m, s in pairs]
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
            "Mean diff": [_num(v) for v in tests["mean_diff"]],
            "t": [_num(v) for v in tests["t"]],
            "dof": [_num(v, 0) for v in tests["dof"]],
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
