"""The report's one number format and its significance marks.

Every number the report, its tables (Markdown, LaTeX, HTML) and its figures show goes
through these helpers (the CSV files keep full precision):

- statistics (means, SDs, differences, CI bounds, t, W, effect sizes, alpha): 2 decimals;
- degrees of freedom and counts: whole numbers (a fractional dof keeps 2 decimals);
- p values: 3 decimals without the leading zero, ``<.001`` below .001;
- a missing value: ``n/a``.

``STAR_LEVELS`` is the one definition of the marks that ``stars`` draws and
``star_legend`` explains.
"""

from __future__ import annotations

import math

__all__ = [
    "STAR_LEVELS",
    "NOT_SIGNIFICANT",
    "MISSING",
    "stars",
    "star_legend",
    "format_stat",
    "format_count",
    "format_dof",
    "format_p",
    "format_ci",
    "format_m_sd",
]

STAR_LEVELS: tuple[tuple[float, str], ...] = ((0.001, "***"), (0.01, "**"), (0.05, "*"))
"""(threshold, mark), strictest first: a p below the threshold gets the mark."""
NOT_SIGNIFICANT = "n.s."
MISSING = "n/a"
STAT_DIGITS = 2
P_DIGITS = 3


def _missing(x: object) -> bool:
    if x is None:
        return True
    try:
        return not math.isfinite(float(x))  # NaN, inf and pandas' NA are shown as missing
    except (TypeError, ValueError):
        return True


def _p_text(threshold: float) -> str:
    return f"{threshold:.{P_DIGITS}f}".rstrip("0").removeprefix("0")


def stars(p: float | None) -> str:
    """The significance mark of ``p`` by ``STAR_LEVELS`` (``***``, ``**``, ``*``), else ``n.s.``."""
    if _missing(p):
        return MISSING
    for threshold, mark in STAR_LEVELS:
        if float(p) < threshold:
            return mark
    return NOT_SIGNIFICANT


def star_legend(p_name: str = "p") -> str:
    """The marks explained, e.g. ``* p < .05, ** p < .01, *** p < .001, n.s. p ≥ .05``."""
    ordered = sorted(STAR_LEVELS, reverse=True)
    parts = [f"{mark} {p_name} < {_p_text(t)}" for t, mark in ordered]
    return ", ".join([*parts, f"{NOT_SIGNIFICANT} {p_name} ≥ {_p_text(ordered[0][0])}"])


def format_stat(x: float | None, digits: int = STAT_DIGITS) -> str:
    """A statistic with ``digits`` decimals (2), or ``n/a``."""
    return MISSING if _missing(x) else f"{float(x):.{digits}f}"


def format_count(x: float | None) -> str:
    """A count as a whole number, or ``n/a``."""
    return MISSING if _missing(x) else str(int(round(float(x))))


def format_dof(x: float | None) -> str:
    """Degrees of freedom: a whole number when whole (paired, Student), else 2 decimals."""
    if _missing(x):
        return MISSING
    return format_count(x) if float(x).is_integer() else format_stat(x)


def format_p(p: float | None) -> str:
    """``p`` with three decimals and no leading zero (``.016``), ``<.001`` below .001, or ``n/a``."""
    if _missing(p):
        return MISSING
    p = float(p)
    if p < 0.001:
        return "<.001"
    return f"{p:.{P_DIGITS}f}".removeprefix("0")


def format_ci(low: float | None, high: float | None) -> str:
    """An interval as ``[low, high]``."""
    return f"[{format_stat(low)}, {format_stat(high)}]"


def format_m_sd(mean: float | None, sd: float | None) -> str:
    """A mean and its SD as ``M (SD)``."""
    return f"{format_stat(mean)} ({format_stat(sd)})"
