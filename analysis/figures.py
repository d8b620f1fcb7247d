"""Figures ready for a paper: Fig 6 (learning curves), Fig 7 (section 1 scores), Fig 8 (scale items).

Figures are built on ``matplotlib.figure.Figure`` (no pyplot state, Agg rendering) and
returned, so tests can look at their axes, and saved as PNG and SVG by ``save_figure``.
A figure of data with a simulated participant or player carries a SIMULATED DATA banner.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from scipy import stats as st

from analysis.formats import stars
from analysis.load import CONDITION_LABELS, CONDITIONS, SCALES, SECTION1, aggregate_replicates, paired_wide
from analysis.tables import MEASURE_LABELS, SHORT_LABELS

__all__ = ["COLORS", "stars", "fig6", "fig7", "fig8", "save_figure"]

COLORS = {"imitated": "#E07B39", "self_learned": "#4C72B0", "gail": "#4C72B0", "gailhf": "#E07B39"}
BANNER_TEXT = "SIMULATED DATA"
METHOD_LABELS = {"gail": "GAIL", "gailhf": "GAILHF", "demonstrations": "Demonstrations"}
SCALE_MIN, SCALE_MAX = 1, 7  # the questionnaire's 7-point scale: the axes of Fig 7 and Fig 8


def _banner(fig: Figure, simulated: bool) -> None:
    if simulated:
        fig.suptitle(BANNER_TEXT, color="#B00020", fontsize=13, weight="bold")


def _p_of(results: pd.DataFrame, measure: str, p_column: str) -> float:
    row = results[results["measure"] == measure]
    return float(row[p_column].iloc[0]) if len(row) else float("nan")


def _bracket(ax, x1: float, x2: float, y: float, text: str) -> None:
    ax.plot([x1, x1, x2, x2], [y, y + 0.12, y + 0.12, y], color="black", lw=1)
    ax.text((x1 + x2) / 2, y + 0.15, text, ha="center", va="bottom", fontsize=10)


def fig7(
    responses: pd.DataFrame,
    results: pd.DataFrame,
    *,
    items: tuple[str, ...] = SECTION1,
    p_column: str = "p",
    simulated: bool = False,
    paired_lines: bool = True,
    seed: int = 0,
) -> Figure:
    """Fig 7: per item, a box per condition with every participant's score and the test's mark.

    Only complete pairs are drawn (the participants that the test used); ``results`` is
    ``analysis.stats.within_subjects``'s table, whose ``p_column`` gives the marks.
    """
    clean = aggregate_replicates(responses, ["participant", "condition", "item"], "score").data
    present = [i for i in items if i in set(clean["item"])]
    if not present:
        raise ValueError(f"no scores for {', '.join(items)}; Fig 7 needs the questionnaire's section 1 items")
    fig = Figure(figsize=(3.2 * len(present), 3.8), layout="constrained")
    axes = fig.subplots(1, len(present), squeeze=False)[0]
    rng = np.random.default_rng(seed)
    for k, (ax, item) in enumerate(zip(axes, present, strict=True)):
        wide, _ = paired_wide(clean, item)
        data = [wide[c].to_numpy() for c in CONDITIONS]
        box = ax.boxplot(
            data,
            positions=[1, 2],
            widths=0.5,
            patch_artist=True,
            showfliers=False,
            medianprops={"color": "black"},
        )
        for patch, cond in zip(box["boxes"], CONDITIONS, strict=True):
            patch.set_facecolor(COLORS[cond])
            patch.set_alpha(0.35)
        jitter = rng.uniform(-0.12, 0.12, size=(len(wide), 2))
        xs = np.array([1.0, 2.0]) + jitter
        if paired_lines:
            for xrow, yrow in zip(xs, wide[list(CONDITIONS)].to_numpy(), strict=True):
                ax.plot(xrow, yrow, color="grey", lw=0.6, alpha=0.4, zorder=1)
        for j, cond in enumerate(CONDITIONS):
            ax.scatter(xs[:, j], data[j], s=14, color=COLORS[cond], edgecolor="black", lw=0.4, zorder=3)
        _bracket(ax, 1, 2, 7.25, stars(_p_of(results, item, p_column)))
        ax.set_xticks([1, 2], [CONDITION_LABELS[c].replace(" Haru", "") for c in CONDITIONS])
        ax.set_ylim(SCALE_MIN - 0.5, SCALE_MAX + 1.0)
        ax.set_yticks(range(SCALE_MIN, SCALE_MAX + 1))
        ax.set_ylabel("Score (1-7)")
        ax.set_title(f"({chr(97 + k)}) {MEASURE_LABELS.get(item, item)}")
    _banner(fig, simulated)
    return fig


def _mean_ci(values: np.ndarray) -> tuple[float, float]:
    n = len(values)
    if n < 2:
        return (float(values.mean()) if n else float("nan")), float("nan")
    half = st.t.ppf(0.975, n - 1) * values.std(ddof=1) / np.sqrt(n)
    return float(values.mean()), float(half)


def fig8(
    responses: pd.DataFrame,
    results: pd.DataFrame,
    *,
    scales: dict[str, tuple[str, ...]] | None = None,
    p_column: str = "p",
    simulated: bool = False,
) -> Figure:
    """Fig 8: a panel per scale (a: game performance, b: game experience), condition means per item.

    Bars rise from the scale's floor (1) to the condition means over complete pairs, with
    t-based 95% CI error bars; the axis runs over the 7-point scale (1-7, room above for the
    marks). The test's mark (from ``results[p_column]``) stands above each item.
    """
    scales = SCALES if scales is None else scales
    clean = aggregate_replicates(responses, ["participant", "condition", "item"], "score").data
    panels = [(name, [i for i in items if i in set(clean["item"])]) for name, items in scales.items()]
    panels = [(name, items) for name, items in panels if items]
    if not panels:
        raise ValueError("no scores for the scale items; Fig 8 needs the questionnaire's sections 2 and 3")
    fig = Figure(figsize=(4.6 * len(panels), 3.8), layout="constrained")
    axes = fig.subplots(1, len(panels), squeeze=False)[0]
    width = 0.38
    for k, (ax, (name, items)) in enumerate(zip(axes, panels, strict=True)):
        x = np.arange(len(items))
        tops = np.zeros(len(items))
        for j, cond in enumerate(CONDITIONS):
            stats = [_mean_ci(paired_wide(clean, item)[0][cond].to_numpy()) for item in items]
            means = np.array([s[0] for s in stats])
            halves = np.array([s[1] for s in stats])
            offset = (j - 0.5) * width
            ax.bar(
                x + offset,
                means - SCALE_MIN,
                width,
                bottom=SCALE_MIN,
                yerr=halves,
                capsize=3,
                color=COLORS[cond],
                alpha=0.85,
                label=CONDITION_LABELS[cond],
                error_kw={"lw": 1},
            )
            tops = np.maximum(tops, np.nan_to_num(means + np.nan_to_num(halves)))
        for i, item in enumerate(items):
            _bracket(ax, i - width / 2, i + width / 2, tops[i] + 0.2, stars(_p_of(results, item, p_column)))
        ax.set_xticks(x, [SHORT_LABELS.get(i, i) for i in items])
        ax.set_ylim(SCALE_MIN, max(SCALE_MAX + 1.2, float(tops.max()) + 0.8))
        ax.set_yticks(range(SCALE_MIN, SCALE_MAX + 1))
        ax.set_ylabel("Mean score (95% CI)")
        ax.set_title(f"({chr(97 + k)}) {MEASURE_LABELS.get(name, name).replace(' (scale)', '')}")
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=len(CONDITIONS), fontsize=9, frameon=False)
    _banner(fig, simulated)
    return fig


_STRATEGY = re.compile(r"(?:s|strategy)?[ _]?(\d+)")


def fig6(summary: pd.DataFrame, *, simulated: bool = True) -> Figure:
    """Fig 6: per strategy, the mean episode reward over seeds with its 95% CI band, per method.

    ``summary`` is ``analysis.learning_study.curve_summary``'s frame.
    """
    if summary.empty:
        raise ValueError("the learning curves are empty; give --curves a curves.csv with rows")
    named = sorted(set(summary["strategy"]))
    # The paper's Fig 6 shows the two demonstrated strategies; other players' curves stay in the CSV.
    strategies = [s for s in named if _STRATEGY.fullmatch(s.strip().lower())] or named
    fig = Figure(figsize=(4.6 * len(strategies), 3.6), layout="constrained")
    axes = fig.subplots(1, len(strategies), squeeze=False, sharey=True)[0]
    for ax, strategy in zip(axes, strategies, strict=True):
        sub = summary[summary["strategy"] == strategy]
        for method in sorted(set(sub["method"])):
            m = sub[sub["method"] == method].sort_values("step")
            color = COLORS.get(method)
            label = METHOD_LABELS.get(method, method)
            ax.plot(m["step"], m["mean"], color=color, lw=2, label=label)
            ax.fill_between(m["step"], m["ci_low"], m["ci_high"], color=color, alpha=0.25, lw=0)
        m = _STRATEGY.fullmatch(strategy.strip().lower())
        ax.set_title(f"Strategy {m.group(1)} (S{m.group(1)})" if m else f"Strategy {strategy}")
        ax.set_xlabel("Training step")
        ax.set_ylabel("Episode reward")
        ax.legend(loc="lower right", fontsize=8)
    _banner(fig, simulated)
    return fig


def save_figure(fig: Figure, out_dir: str | Path, stem: str, *, dpi: int = 200) -> list[Path]:
    """Save ``fig`` as ``<stem>.png`` and ``<stem>.svg`` in ``out_dir``; the paths written."""
    paths = [Path(out_dir) / f"{stem}.png", Path(out_dir) / f"{stem}.svg"]
    fig.savefig(paths[0], dpi=dpi)
    fig.savefig(paths[1])
    return paths
