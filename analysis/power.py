"""Power of the paired t-test for a within-subjects study, by simulating cohorts.

A cohort is ``participants`` people whose imitated - self-learned differences are drawn
from a normal distribution with mean ``effect`` (Cohen's d_z) and sd 1; the power is the
share of cohorts whose two-sided paired t-test has p < alpha. The analytic power from the
noncentral t distribution (pingouin's ``power_ttest(contrast="paired")``) is given beside it,
as is the smallest n that reaches the target power.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pingouin as pg
from scipy import stats as st

__all__ = ["simulate_power", "analytic_power", "n_for_power", "power_table"]


def _check(participants: int, effect: float, alpha: float) -> None:
    if participants < 2:
        raise ValueError(f"--participants {participants} is too few; a paired t-test needs at least 2")
    if not 0 < alpha < 1:
        raise ValueError(f"alpha {alpha} must lie between 0 and 1 (e.g. 0.05)")
    if not math.isfinite(effect):
        raise ValueError(f"--effect {effect} is not a finite number; give Cohen's d_z such as 0.5")


def simulate_power(
    participants: int, effect: float, *, cohorts: int = 1000, alpha: float = 0.05, seed: int = 0
) -> float:
    """Share of simulated cohorts in which the paired t-test rejects at ``alpha`` (two-sided)."""
    _check(participants, effect, alpha)
    if cohorts < 1:
        raise ValueError(f"--cohorts {cohorts} must be at least 1 (1000 or more for a stable estimate)")
    rng = np.random.default_rng(seed)
    diffs = rng.normal(loc=effect, scale=1.0, size=(cohorts, participants))
    # the paired t-test on (x, y) is the one-sample t-test on x - y
    t = diffs.mean(axis=1) / (diffs.std(axis=1, ddof=1) / math.sqrt(participants))
    p = 2 * st.t.sf(np.abs(t), df=participants - 1)
    return float((p < alpha).mean())


def analytic_power(participants: int, effect: float, *, alpha: float = 0.05) -> float:
    """The paired t-test's power from the noncentral t distribution (pingouin)."""
    _check(participants, effect, alpha)
    return float(pg.power_ttest(d=effect, n=participants, alpha=alpha, contrast="paired"))


def n_for_power(effect: float, *, power: float = 0.8, alpha: float = 0.05) -> int:
    """The smallest number of participants whose analytic paired-test power reaches ``power``."""
    _check(2, effect, alpha)
    if effect == 0:
        raise ValueError("--effect 0 has no sample size with power above alpha; give a non-zero d_z")
    if not alpha < power < 1:
        raise ValueError(f"target power {power} must lie between alpha ({alpha}) and 1")
    n_real = float(pg.power_ttest(d=abs(effect), power=power, alpha=alpha, contrast="paired"))
    n = max(2, math.floor(n_real))
    while analytic_power(n, abs(effect), alpha=alpha) < power:
        n += 1
    return n


def power_table(
    participants: int,
    effect: float,
    *,
    cohorts: int = 1000,
    alpha: float = 0.05,
    target: float = 0.8,
    seed: int = 0,
) -> pd.DataFrame:
    """Power at ``participants`` and the n needed for ``target``, simulated and analytic.

    Returns
    -------
    pandas.DataFrame
        Columns ``participants, effect, alpha, cohorts, power_simulated, ci_low, ci_high,
        power_analytic``: one row for the given n and one for the n needed for ``target``
        (ci: 95% Wilson interval of the simulated share).
    """
    needed = n_for_power(effect, power=target, alpha=alpha)
    rows = []
    for i, n in enumerate(dict.fromkeys([participants, needed])):
        sim = simulate_power(n, effect, cohorts=cohorts, alpha=alpha, seed=seed + i)
        low, high = _wilson(sim, cohorts)
        rows.append((n, effect, alpha, cohorts, sim, low, high, analytic_power(n, effect, alpha=alpha)))
    columns = ["participants", "effect", "alpha", "cohorts", "power_simulated", "ci_low", "ci_high"]
    return pd.DataFrame(rows, columns=columns + ["power_analytic"])


def _wilson(share: float, trials: int, z: float = 1.959964) -> tuple[float, float]:
    centre = (share + z * z / (2 * trials)) / (1 + z * z / trials)
    half = z * math.sqrt(share * (1 - share) / trials + z * z / (4 * trials * trials)) / (1 + z * z / trials)
    return centre - half, centre + half
