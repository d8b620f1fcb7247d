"""Within-subjects statistics: paired tests per item and scale, effect sizes, corrections, alpha.

The design is within subjects (every participant rates both conditions), so the default
test is the paired t-test, with the Wilcoxon signed-rank test beside it for the ordinal
7-point scores. The paper's Student's (independent, equal-variance) t-test is available as
``test="student"`` to replicate published numbers; it ignores the pairing and is not the
right test for this design.

Effect sizes (Lakens 2013): ``cohen_dz`` = mean difference / sd of the differences (the one
the paired test's power depends on); ``cohen_dav`` = mean difference / mean of the two sds
in the root-mean-square sense, sqrt((sd1^2 + sd2^2) / 2), which is what pingouin reports as
``cohen_d`` for paired data. Differences are always the protocol's first condition minus
its second (``imitated - self_learned`` in the shipped study).

The study (conditions, items, scales, reverse-scored items) is a ``StudyDesign`` read from
the protocol (``analysis.design``); nothing here knows the shipped study's names.
"""

from __future__ import annotations

import warnings

import numpy as np
import pandas as pd
import pingouin as pg
from scipy import stats as st

from analysis.design import StudyDesign
from analysis.load import aggregate_replicates, paired_wide
from study.ttest import t_test

__all__ = [
    "TESTS",
    "paired_test",
    "wilcoxon_test",
    "scale_scores",
    "measure_order",
    "within_subjects",
    "reliability",
    "exclusions",
]

TESTS = ("paired", "student")


def result_columns(conditions: tuple[str, str]) -> list[str]:
    """``paired_test``'s columns for conditions ``(a, b)``: ``mean_a, sd_a, mean_b, sd_b`` among them."""
    a, b = conditions
    return [
        "measure",
        "kind",
        "n",
        f"mean_{a}",
        f"sd_{a}",
        f"mean_{b}",
        f"sd_{b}",
        *RESULT_TAIL,
    ]


RESULT_TAIL = [
    "mean_diff",
    "ci_low",
    "ci_high",
    "test",
    "t",
    "dof",
    "p",
    "cohen_dz",
    "cohen_dav",
    "wilcoxon_W",
    "wilcoxon_p",
]


def wilcoxon_test(x: np.ndarray, y: np.ndarray) -> tuple[float, float, str]:
    """Wilcoxon signed-rank test of ``x - y``, chosen as R's ``wilcox.test(paired = TRUE)`` does.

    Zero differences are dropped (``zero_method="wilcox"``); the exact null distribution is
    used when fewer than 50 non-zero differences remain and none are tied, otherwise the
    normal approximation with tie-corrected variance and continuity correction.

    Returns
    -------
    tuple
        ``(W, p, method)``: W is the sum of the ranks of the positive differences (R's V),
        method is ``"exact"`` or ``"asymptotic"``; NaNs when every difference is zero.
    """
    d = np.asarray(x, float) - np.asarray(y, float)
    d = d[d != 0]
    if len(d) == 0:
        return float("nan"), float("nan"), "none"
    exact = len(d) < 50 and len(np.unique(np.abs(d))) == len(d)
    method = "exact" if exact else "asymptotic"
    res = st.wilcoxon(d, zero_method="wilcox", correction=not exact, method=method, alternative="two-sided")
    ranks = st.rankdata(np.abs(d))
    w_plus = float(ranks[d > 0].sum())
    return w_plus, float(res.pvalue), method


def paired_test(
    x: np.ndarray,
    y: np.ndarray,
    *,
    measure: str = "",
    test: str = "paired",
    conditions: tuple[str, str] = ("x", "y"),
) -> pd.DataFrame:
    """Compare aligned scores ``x`` (condition a) and ``y`` (condition b) of the same participants.

    Parameters
    ----------
    x, y : array-like
        Scores of the same participants in the same order, no missing values.
    measure : str
        Name written in the ``measure`` column.
    test : {"paired", "student"}
        Which t-test fills ``t``, ``dof`` and ``p``: the paired t-test (default) or the
        paper's Student's independent-samples t-test with equal variances.
    conditions : tuple of str
        The ids ``(a, b)`` of the two conditions, which name the mean and SD columns.

    Returns
    -------
    pandas.DataFrame
        One row with columns ``measure, kind, n, mean_<a>, sd_<a>, mean_<b>, sd_<b>,
        mean_diff, ci_low, ci_high, test, t, dof, p,
        cohen_dz, cohen_dav, wilcoxon_W, wilcoxon_p``. ``ci_low``/``ci_high`` bound the 95%
        CI of the mean difference under the chosen test (scipy; pingouin's is rounded).
        Statistics are NaN with fewer than two pairs.
    """
    if test not in TESTS:
        raise ValueError(f"unknown test {test!r}; choose one of {', '.join(TESTS)}")
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    if x.shape != y.shape or np.isnan(x).any() or np.isnan(y).any():
        raise ValueError(f"{measure}: paired scores must be aligned arrays of equal length without NaN")
    n = len(x)
    a, b = conditions
    columns = result_columns(conditions)
    row: dict[str, object] = dict.fromkeys(columns, float("nan"))
    row.update(measure=measure, kind="item", n=n, test=test)
    if n:
        row.update({f"mean_{a}": x.mean(), f"mean_{b}": y.mean(), "mean_diff": (x - y).mean()})
    if n >= 2:
        sd_x, sd_y, sd_d = x.std(ddof=1), y.std(ddof=1), (x - y).std(ddof=1)
        row.update({f"sd_{a}": sd_x, f"sd_{b}": sd_y})
        diff = row["mean_diff"]
        with np.errstate(divide="ignore", invalid="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore")
            row["cohen_dz"] = diff / sd_d if sd_d > 0 else float("nan")
            sd_av = np.sqrt((sd_x**2 + sd_y**2) / 2)
            row["cohen_dav"] = diff / sd_av if sd_av > 0 else float("nan")
        res = t_test(x, y, paired=(test == "paired"))
        row.update(t=res.t, dof=res.dof, p=res.p, ci_low=res.ci_low, ci_high=res.ci_high)
        row["wilcoxon_W"], row["wilcoxon_p"], _ = wilcoxon_test(x, y)
    return pd.DataFrame([row], columns=columns)


def scale_scores(responses: pd.DataFrame, design: StudyDesign) -> pd.DataFrame:
    """Each participant's mean over a scale's items per condition (NaN unless all items are present).

    ``responses`` hold reverse-scored items already turned round (``analysis.design.reverse_scored``).

    Returns
    -------
    pandas.DataFrame
        Columns ``participant, condition, item, score`` where ``item`` is the scale's name.
    """
    clean = aggregate_replicates(responses, ["participant", "condition", "item"], "score").data
    parts = []
    for name, items in design.scale_items:
        sub = clean[clean["item"].isin(items)]
        if sub.empty:
            continue
        wide = sub.pivot(index=["participant", "condition"], columns="item", values="score")
        wide = wide.reindex(columns=list(items))
        score = wide.mean(axis=1).where(wide.notna().all(axis=1))
        parts.append(score.rename("score").reset_index().assign(item=name))
    if not parts:
        return pd.DataFrame(columns=["participant", "condition", "item", "score"])
    return pd.concat(parts, ignore_index=True)[["participant", "condition", "item", "score"]]


def measure_order(items: list[str] | set[str], design: StudyDesign) -> list[str]:
    """The items in the questionnaire's order, then any others sorted."""
    known = list(design.items)
    present = set(items)
    return [i for i in known if i in present] + sorted(present - set(known))


def within_subjects(
    responses: pd.DataFrame,
    design: StudyDesign,
    *,
    test: str = "paired",
    holm: bool = False,
) -> pd.DataFrame:
    """Test every item and every scale between the two conditions.

    Replicate rows are averaged and each measure uses the participants with a score in
    both conditions (``analysis.load.paired_wide``).

    Parameters
    ----------
    responses : pandas.DataFrame
        Tidy ``participant, condition, item, score``, reverse-scored items turned round.
    design : StudyDesign
        The study: its two conditions (differences are first minus second), items and scales.
    test : {"paired", "student"}
        The t-test of the ``t, dof, p`` columns (see ``paired_test``).
    holm : bool
        Add ``p_holm``: Holm-adjusted ``p`` within each family (items; scales).

    Returns
    -------
    pandas.DataFrame
        One row per measure, items first (questionnaire order), then scales, with the
        columns of ``paired_test`` (``kind`` is ``"item"`` or ``"scale"``), plus ``p_holm``
        when ``holm`` is set.
    """
    if len(design.conditions) != 2:
        raise ValueError(
            f"protocol {design.name} has {len(design.conditions)} conditions; the paired tests compare two"
        )
    a, b = design.conditions
    clean = aggregate_replicates(responses, ["participant", "condition", "item"], "score").data
    scored = scale_scores(clean, design)
    rows = []
    for kind, frame, names in (
        ("item", clean, measure_order(set(clean["item"]), design)),
        ("scale", scored, [s for s in design.scales if s in set(scored["item"])]),
    ):
        for name in names:
            wide, _ = paired_wide(frame, name, design.conditions)
            row = paired_test(wide[a], wide[b], measure=name, test=test, conditions=(a, b))
            rows.append(row.assign(kind=kind))
    if not rows:
        raise ValueError("no scores to analyse; the responses hold no rows with both conditions")
    table = pd.concat(rows, ignore_index=True)
    if holm:
        table["p_holm"] = float("nan")
        for kind in ("item", "scale"):
            mask = (table["kind"] == kind) & table["p"].notna()
            if mask.any():
                _, adjusted = pg.multicomp(table.loc[mask, "p"].to_numpy(), method="holm")
                table.loc[mask, "p_holm"] = adjusted
    return table


def exclusions(responses: pd.DataFrame, design: StudyDesign) -> pd.DataFrame:
    """Participants left out of a measure's test because a condition's score is missing.

    Returns
    -------
    pandas.DataFrame
        Columns ``participant, measure, reason``, one row per participant and measure.
    """
    clean = aggregate_replicates(responses, ["participant", "condition", "item"], "score").data
    everyone = sorted(set(clean["participant"]))
    rows = []
    for frame, names in (
        (clean, measure_order(set(clean["item"]), design)),
        (scale_scores(clean, design), list(design.scales)),
    ):
        for name in names:
            sub = frame[frame["item"] == name]
            if sub.empty:
                continue
            wide, dropped = paired_wide(frame, name, design.conditions)
            absent = [p for p in everyone if p not in set(sub["participant"])]
            for p in sorted(set(dropped) | set(absent)):
                rows.append((p, name, "incomplete (a score is missing in one or more conditions)"))
    return pd.DataFrame(rows, columns=["participant", "measure", "reason"])


def reliability(responses: pd.DataFrame, design: StudyDesign) -> pd.DataFrame:
    """Cronbach's alpha of each multi-item scale, per condition (participants with all items).

    Returns
    -------
    pandas.DataFrame
        Columns ``scale, condition, n, n_items, alpha, ci_low, ci_high`` (pingouin's
        ``cronbach_alpha`` with its 95% CI; NaN with fewer than two complete participants).
    """
    clean = aggregate_replicates(responses, ["participant", "condition", "item"], "score").data
    rows = []
    for name, items in design.scale_items:
        for cond in design.conditions:
            sub = clean[(clean["condition"] == cond) & clean["item"].isin(items)]
            if sub.empty:
                continue
            wide = sub.pivot(index="participant", columns="item", values="score").reindex(columns=list(items))
            wide = wide.dropna()
            alpha, low, high = float("nan"), float("nan"), float("nan")
            if len(wide) >= 2 and (wide.var(ddof=1).sum() > 0):
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    alpha, ci = pg.cronbach_alpha(data=wide, nan_policy="listwise")
                low, high = float(ci[0]), float(ci[1])
            rows.append((name, cond, len(wide), len(items), float(alpha), low, high))
    return pd.DataFrame(rows, columns=["scale", "condition", "n", "n_items", "alpha", "ci_low", "ci_high"])
