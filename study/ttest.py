"""The one t-test of the project: the analysis' tables and the preliminary study's summary report it.

Kept below every room (like ``study.state``) so that ``study.learning`` and ``analysis`` both
compute it here and neither imports the other. Two-sided, through ``scipy.stats``.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from scipy import stats

__all__ = ["TTest", "t_test"]


@dataclass(frozen=True, slots=True)
class TTest:
    """A t-test's statistic, degrees of freedom, p-value and the 95% CI of the mean difference."""

    t: float
    dof: float
    p: float
    ci_low: float
    ci_high: float


def t_test(x: np.ndarray, y: np.ndarray, *, paired: bool = True) -> TTest:
    """``x`` against ``y``: the paired t-test (``ttest_rel``) or, with ``paired=False``, Student's
    independent-samples t-test with equal variances (``ttest_ind``). All NaN with fewer than two
    values on a side, or where the test is undefined (no spread)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    if min(len(x), len(y)) < 2:
        nan = float("nan")
        return TTest(nan, nan, nan, nan, nan)
    with np.errstate(divide="ignore", invalid="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = stats.ttest_rel(x, y) if paired else stats.ttest_ind(x, y, equal_var=True)
        ci = res.confidence_interval(0.95)
    return TTest(float(res.statistic), float(res.df), float(res.pvalue), float(ci.low), float(ci.high))
