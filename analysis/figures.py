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

from analysis.design import StudyDesign
from analysis.formats import stars
from analysis.load import aggregate_replicates, paired_wide

__all__ = ["COLORS", "stars", "fig6", "fig7", "fig8", "save_figure"]

COLORS = {"gail": "#4C72B0", "gailhf": "#E07B39"}
# The conditions' colours, by position in the protocol (the shipped study's imitated Haru orange).
CONDITION_COLORS = ("#E07B39", "#4C72B0", "#55A868", "#8172B2", "#C44E52", "#937860")
BANNER_TEXT = "SIMULATED DATA"
METHOD_LABELS = {"gail": "GAIL", "gailhf": "GAILHF", "demonstrations": "Demonstrations"}
SCALE_MIN = 1  # answers run 1..points (the instrument's): the axes of Fig 7 and Fig 8


def condition_color(design: StudyDesign, condition: str) -> str:
    """The colour of ``condition``: by its position in the protocol."""
    return CONDITION_COLORS[design.conditions.index(condition) % len(CONDITION_COLORS)]


def _banner(fig: Figure, simulated: bool) -> None:
    if simulated:
        fig.suptitle(BANNER_TEXT, color="#B00020", fontsize=13, weight="bold")


def _p_of(results: pd.DataFrame, measure: str, p_column: str) -> float:
    row = results[results["measure"] == measure]
    return float(row[p_column].iloc[0]) if len(row) else float("nan")


def _bracket(ax, x1: float, x2: float, y: float, text: str) -> None:
    ax.plot([x1, x1, x2, x2], [y, y + 0.12, y + 0.12, y], color="black", lw=1)
    ax.text((x1 + x2) / 2, y + 0.15, text, ha="center", va="bottom", fontsize=10)


def _marks(results: pd.DataFrame, measure: str, p_column: str) -> list[tuple[int, int, str]]:
    """``(position a, position b, mark)`` of each comparison of ``measure`` in ``results``.

    Two conditions: one mark from the measure's row. More: one per pair of conditions
    (``results``' ``a`` and ``b`` columns name them by position in the protocol).
    """
    rows = results[results["measure"] == measure]
    if not len(rows):
        return [(0, 1, stars(float("nan")))]
    if "pos_a" not in rows.columns:
        return [(0, 1, stars(float(rows[p_column].iloc[0])))]
    return [(int(r.pos_a), int(r.pos_b), stars(float(getattr(r, p_column)))) for r in rows.itertuples()]


def fig7(
    responses: pd.DataFrame,
    results: pd.DataFrame,
    design: StudyDesign,
    *,
    items: tuple[str, ...] | None = None,
    p_column: str = "p",
    simulated: bool = False,
    paired_lines: bool = True,
    seed: int = 0,
) -> Figure:
    """Fig 7: per single item (an item in no scale), a box per condition with every participant's score.

    Only participants with a score in every condition are drawn (those the tests used);
    ``results`` is ``analysis.stats``' table, whose ``p_column`` gives each comparison's mark.
    """
    items = design.single_items if items is None else items
    conditions = design.conditions
    k_cond = len(conditions)
    top = design.points
    clean = aggregate_replicates(responses, ["participant", "condition", "item"], "score").data
    present = [i for i in items if i in set(clean["item"])]
    if not present:
        raise ValueError(
            f"no scores for {', '.join(items) or 'single items'}; Fig 7 needs the questionnaire's items "
            "that belong to no scale"
        )
    fig = Figure(figsize=(max(3.2, 1.3 * k_cond + 0.6) * len(present), 3.8), layout="constrained")
    axes = fig.subplots(1, len(present), squeeze=False)[0]
    rng = np.random.default_rng(seed)
    positions = np.arange(1, k_cond + 1, dtype=float)
    for k, (ax, item) in enumerate(zip(axes, present, strict=True)):
        wide, _ = paired_wide(clean, item, conditions)
        data = [wide[c].to_numpy() for c in conditions]
        box = ax.boxplot(
            data,
            positions=positions,
            widths=0.5,
            patch_artist=True,
            showfliers=False,
            medianprops={"color": "black"},
        )
        for patch, cond in zip(box["boxes"], conditions, strict=True):
            patch.set_facecolor(condition_color(design, cond))
            patch.set_alpha(0.35)
        jitter = rng.uniform(-0.12, 0.12, size=(len(wide), k_cond))
        xs = positions + jitter
        if paired_lines:
            for xrow, yrow in zip(xs, wide[list(conditions)].to_numpy(), strict=True):
                ax.plot(xrow, yrow, color="grey", lw=0.6, alpha=0.4, zorder=1)
        for j, cond in enumerate(conditions):
            color = condition_color(design, cond)
            ax.scatter(xs[:, j], data[j], s=14, color=color, edgecolor="black", lw=0.4, zorder=3)
        marks = _marks(results, item, p_column)
        for level, (pa, pb, mark) in enumerate(marks):
            _bracket(ax, positions[pa], positions[pb], top + 0.25 + 0.45 * level, mark)
        ax.set_xticks(positions, [design.short(c) for c in conditions])
        ax.set_ylim(SCALE_MIN - 0.5, top + 1.0 + 0.45 * (len(marks) - 1))
        ax.set_yticks(range(SCALE_MIN, top + 1))
        ax.set_ylabel(f"Score ({SCALE_MIN}-{top})")
        ax.set_title(f"({chr(97 + k)}) {design.label(item)}")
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
    design: StudyDesign,
    *,
    p_column: str = "p",
    simulated: bool = False,
) -> Figure:
    """Fig 8: a panel per scale (the shipped study: game performance, game experience), means per item.

    Bars rise from the scale's floor (1) to each condition's mean over the participants with
    a score in every condition, with t-based 95% CI error bars; the axis runs over the answer
    scale (1..points, room above for the marks). With two conditions the test's mark (from
    ``results[p_column]``) stands above each item; with more, the marks are in Table II.
    """
    conditions = design.conditions
    k_cond = len(conditions)
    top = design.points
    clean = aggregate_replicates(responses, ["participant", "condition", "item"], "score").data
    panels = [(name, [i for i in items if i in set(clean["item"])]) for name, items in design.scale_items]
    panels = [(name, items) for name, items in panels if items]
    if not panels:
        raise ValueError("no scores for the scale items; Fig 8 needs the questionnaire's scales")
    fig = Figure(figsize=(max(4.6, 1.15 * k_cond + 1.5) * len(panels), 3.8), layout="constrained")
    axes = fig.subplots(1, len(panels), squeeze=False)[0]
    width = 0.76 / k_cond
    for k, (ax, (name, items)) in enumerate(zip(axes, panels, strict=True)):
        x = np.arange(len(items))
        tops = np.zeros(len(items))
        for j, cond in enumerate(conditions):
            stats = [_mean_ci(paired_wide(clean, item, conditions)[0][cond].to_numpy()) for item in items]
            means = np.array([s[0] for s in stats])
            halves = np.array([s[1] for s in stats])
            offset = (j - (k_cond - 1) / 2) * width
            ax.bar(
                x + offset,
                means - SCALE_MIN,
                width,
                bottom=SCALE_MIN,
                yerr=halves,
                capsize=3,
                color=condition_color(design, cond),
                alpha=0.85,
                label=design.label(cond),
                error_kw={"lw": 1},
            )
            tops = np.maximum(tops, np.nan_to_num(means + np.nan_to_num(halves)))
        if k_cond == 2:
            for i, item in enumerate(items):
                _bracket(
                    ax, i - width / 2, i + width / 2, tops[i] + 0.2, stars(_p_of(results, item, p_column))
                )
        ax.set_xticks(x, [design.short(i) for i in items])
        ax.set_ylim(SCALE_MIN, max(top + 1.2, float(tops.max()) + 0.8))
        ax.set_yticks(range(SCALE_MIN, top + 1))
        ax.set_ylabel("Mean score (95% CI)")
        ax.set_title(f"({chr(97 + k)}) {design.label(name)}")
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=k_cond, fontsize=9, frameon=False)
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
