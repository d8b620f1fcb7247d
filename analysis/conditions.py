"""More than two conditions: an omnibus test per measure, then Holm-corrected paired comparisons.

For k > 2 conditions every measure (item or scale) gets

* a one-way repeated-measures ANOVA (``pingouin.rm_anova`` with ``correction=True``:
  Mauchly's test of sphericity and the Greenhouse-Geisser corrected p beside the
  uncorrected one) and the Friedman test beside it (``pingouin.friedman``), for the
  ordinal answers;
* one paired comparison per pair of conditions (``pingouin.pairwise_tests`` with
  ``padjust="holm"``, the Holm correction within the measure's k(k-1)/2 pairs), with the
  mean difference's CI, d_z and the Wilcoxon signed-rank test of ``analysis.stats.paired_test``
  (its p values Holm-corrected within the measure too).

Participants with a score in every condition are used (``analysis.load.paired_wide``).
With two conditions the paper's paired tests stand as they are (``analysis.stats.within_subjects``).
"""

from __future__ import annotations

import itertools
import warnings

import pandas as pd
import pingouin as pg

from analysis.design import StudyDesign
from analysis.load import aggregate_replicates, paired_wide
from analysis.stats import measure_order, paired_test, scale_scores

__all__ = ["OMNIBUS_COLUMNS", "COMPARISON_COLUMNS", "measures", "omnibus", "comparisons"]

OMNIBUS_COLUMNS = [
    "measure", "kind", "n", "k", "F", "ddof1", "ddof2", "p", "p_gg", "eps_gg", "sphericity",
    "W_spher", "p_spher", "ng2", "friedman_Q", "friedman_dof", "friedman_p", "kendall_W",
]  # fmt: skip
COMPARISON_COLUMNS = [
    "measure", "kind", "a", "b", "pos_a", "pos_b", "n", "mean_a", "sd_a", "mean_b", "sd_b",
    "mean_diff", "ci_low", "ci_high", "test", "t", "dof", "p", "p_holm", "cohen_dz",
    "wilcoxon_W", "wilcoxon_p", "wilcoxon_p_holm",
]  # fmt: skip


def measures(responses: pd.DataFrame, design: StudyDesign) -> list[tuple[str, str, pd.DataFrame]]:
    """``(measure, kind, wide)`` for every item then scale: ``wide`` has one column per condition."""
    clean = aggregate_replicates(responses, ["participant", "condition", "item"], "score").data
    scored = scale_scores(clean, design)
    out = []
    for kind, frame, names in (
        ("item", clean, measure_order(set(clean["item"]), design)),
        ("scale", scored, [s for s in design.scales if s in set(scored["item"])]),
    ):
        for name in names:
            wide, _ = paired_wide(frame, name, design.conditions)
            out.append((name, kind, wide))
    if not out:
        raise ValueError("no scores to analyse; the responses hold no measure with every condition")
    return out


def _long(wide: pd.DataFrame) -> pd.DataFrame:
    return (
        wide.rename_axis("participant")
        .reset_index()
        .melt(id_vars="participant", var_name="condition", value_name="score")
    )


def omnibus(responses: pd.DataFrame, design: StudyDesign) -> pd.DataFrame:
    """The repeated-measures ANOVA and the Friedman test of every measure across the k conditions.

    Returns
    -------
    pandas.DataFrame
        One row per measure with columns ``measure, kind, n, k, F, ddof1, ddof2, p`` (uncorrected),
        ``p_gg, eps_gg`` (Greenhouse-Geisser), ``sphericity, W_spher, p_spher`` (Mauchly), ``ng2``
        (generalised eta squared), ``friedman_Q, friedman_dof, friedman_p, kendall_W``. NaN where
        fewer than two participants have every condition or the scores do not vary.
    """
    rows = []
    for name, kind, wide in measures(responses, design):
        row = dict.fromkeys(OMNIBUS_COLUMNS, float("nan"))
        row.update(measure=name, kind=kind, n=len(wide), k=len(design.conditions))
        if len(wide) >= 2:
            long = _long(wide)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                aov = pg.rm_anova(
                    long, dv="score", within="condition", subject="participant", correction=True
                )
                fr = pg.friedman(long, dv="score", within="condition", subject="participant")
            a = aov.iloc[0]
            row.update(
                F=float(a["F"]),
                ddof1=float(a["ddof1"]),
                ddof2=float(a["ddof2"]),
                p=float(a["p_unc"]),
                p_gg=float(a.get("p_GG_corr", float("nan"))),
                eps_gg=float(a.get("eps", float("nan"))),
                sphericity=a.get("sphericity", float("nan")),
                W_spher=float(a.get("W_spher", float("nan"))),
                p_spher=float(a.get("p_spher", float("nan"))),
                ng2=float(a["ng2"]),
                friedman_Q=float(fr["Q"].iloc[0]),
                friedman_dof=float(fr["ddof1"].iloc[0]),
                friedman_p=float(fr["p_unc"].iloc[0]),
                kendall_W=float(fr["W"].iloc[0]),
            )
        rows.append(row)
    return pd.DataFrame(rows, columns=OMNIBUS_COLUMNS)


def _holm(wide: pd.DataFrame) -> dict[frozenset, float]:
    """Holm-corrected p of each pair's paired t-test (pingouin.pairwise_tests), keyed by its conditions."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = pg.pairwise_tests(
            _long(wide),
            dv="score",
            within="condition",
            subject="participant",
            padjust="holm",
            parametric=True,
        )
    return {frozenset((r.A, r.B)): float(r.p_corr) for r in res.itertuples()}


def comparisons(responses: pd.DataFrame, design: StudyDesign) -> pd.DataFrame:
    """Every pair of conditions compared on every measure, Holm-corrected within the measure.

    Returns
    -------
    pandas.DataFrame
        One row per measure and pair (``a`` before ``b`` in the protocol; ``pos_a, pos_b`` their
        positions) with columns ``measure, kind, a, b, pos_a, pos_b, n, mean_a, sd_a, mean_b,
        sd_b, mean_diff`` (a - b), ``ci_low, ci_high, test, t, dof, p`` (paired t-test,
        uncorrected), ``p_holm`` (pingouin.pairwise_tests, Holm within the measure),
        ``cohen_dz, wilcoxon_W, wilcoxon_p, wilcoxon_p_holm``.
    """
    rows = []
    pairs = list(itertools.combinations(range(len(design.conditions)), 2))
    for name, kind, wide in measures(responses, design):
        enough = len(wide) >= 2 and wide.to_numpy().std() > 0
        holm_t = _holm(wide) if enough else {}
        mine = []
        for i, j in pairs:
            a, b = design.conditions[i], design.conditions[j]
            r = paired_test(wide[a], wide[b], measure=name, test="paired", conditions=("a", "b")).iloc[0]
            key = frozenset((a, b))
            mine.append(
                {
                    **{c: r[c] for c in COMPARISON_COLUMNS if c in r.index},
                    "kind": kind,
                    "a": a,
                    "b": b,
                    "pos_a": i,
                    "pos_b": j,
                    "p_holm": holm_t.get(key, float("nan")),
                }
            )
        # the Wilcoxon p values (R's choice of exact or normal, analysis.stats) Holm-corrected alike
        wp = pd.Series([m["wilcoxon_p"] for m in mine], dtype=float)
        adjusted = wp.copy()
        if wp.notna().any():
            _, adjusted[wp.notna()] = pg.multicomp(wp[wp.notna()].to_numpy(), method="holm")
        for m, value in zip(mine, adjusted, strict=True):
            m["wilcoxon_p_holm"] = float(value)
        rows += mine
    return pd.DataFrame(rows, columns=COMPARISON_COLUMNS)
