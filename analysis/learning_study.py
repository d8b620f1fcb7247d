"""The preliminary learning study: Table I (scores per player and method) and Fig 6's curves.

Table I gives, per player, the mean +- sd over rounds of the demonstrations' score and of
Haru's score after learning via GAIL and GAILHF. The comparisons run across players on the
players' mean scores: GAIL vs demonstrations and GAILHF vs GAIL, each with the paper's
Student's t-test (independent, equal variances: how the published t = 0.06 and t = 3.29
were computed) and with the paired t-test (the same players under each method).
"""

from __future__ import annotations

import re

import numpy as np
import pandas as pd
from scipy import stats as st

from analysis.load import METHODS, Cleaned, aggregate_replicates
from analysis.stats import paired_test

__all__ = ["COMPARISONS", "player_order", "table1", "table1_tests", "curve_summary"]

COMPARISONS: tuple[tuple[str, str], ...] = (("gail", "demonstrations"), ("gailhf", "gail"))


def player_order(players: list[str] | set[str]) -> list[str]:
    """Players sorted by letter prefix, then number (S1, S2, P1, P2, ..., P10)."""

    def key(p: str) -> tuple[int, str, int, str]:
        m = re.fullmatch(r"([A-Za-z]*)(\d*)(.*)", p)
        prefix, num, rest = m.groups() if m else (p, "", "")
        rank = {"S": 0, "P": 1}.get(prefix.upper(), 2)
        return rank, prefix, int(num) if num else -1, rest

    return sorted(set(players), key=key)


def table1(scores: pd.DataFrame) -> tuple[pd.DataFrame, Cleaned]:
    """Per-player mean and sd of the score over rounds, per method.

    Returns
    -------
    tuple
        A frame with columns ``player``, then ``<method>_mean``, ``<method>_sd`` and
        ``<method>_rounds`` for ``demonstrations``, ``gail`` and ``gailhf`` (NaN where a
        player lacks a method), one row per player; and the ``Cleaned`` record of the
        replicate (player, method, round) rows averaged on the way.
    """
    cleaned = aggregate_replicates(scores, ["player", "method", "round"], "score")
    grouped = cleaned.data.groupby(["player", "method"])["score"].agg(["mean", "std", "count"])
    rows = []
    for player in player_order(set(cleaned.data["player"])):
        row: dict[str, object] = {"player": player}
        for method in METHODS:
            if (player, method) in grouped.index:
                g = grouped.loc[(player, method)]
                row.update(
                    {
                        f"{method}_mean": g["mean"],
                        f"{method}_sd": g["std"],
                        f"{method}_rounds": int(g["count"]),
                    }
                )
            else:
                row.update({f"{method}_mean": np.nan, f"{method}_sd": np.nan, f"{method}_rounds": 0})
        rows.append(row)
    return pd.DataFrame(rows), cleaned


def table1_tests(table: pd.DataFrame) -> pd.DataFrame:
    """GAIL vs demonstrations and GAILHF vs GAIL across players, on the players' mean scores.

    ``table`` needs ``player`` and ``<method>_mean`` columns (``table1``'s output, or a
    table of published means). A player lacking either method of a comparison is left out
    of it and named in ``dropped``.

    Returns
    -------
    pandas.DataFrame
        Columns ``comparison, test, n_players, mean_a, mean_b, mean_diff, t, dof, p, dropped``,
        one row per comparison and test (``student`` first, then ``paired``).
    """
    rows = []
    for a, b in COMPARISONS:
        both = table[["player", f"{a}_mean", f"{b}_mean"]].dropna()
        dropped = ",".join(sorted(set(table["player"]) - set(both["player"])))
        x, y = both[f"{a}_mean"].to_numpy(float), both[f"{b}_mean"].to_numpy(float)
        for test in ("student", "paired"):
            res = paired_test(x, y, measure=f"{a} vs {b}", test=test, conditions=(a, b)).iloc[0]
            rows.append(
                (f"{a} vs {b}", test, len(both), res[f"mean_{a}"], res[f"mean_{b}"],
                 res["mean_diff"], res["t"], res["dof"], res["p"], dropped)
            )  # fmt: skip
    columns = ["comparison", "test", "n_players", "mean_a", "mean_b", "mean_diff", "t", "dof", "p", "dropped"]
    return pd.DataFrame(rows, columns=columns)


def _on_common_steps(data: pd.DataFrame, bins: int) -> pd.DataFrame:
    """Each seed's episodes averaged in ``bins`` equal-width step bins (empty bins carry the last value).

    Episodes end at different steps in different seeds, so raw steps rarely line up;
    a bin's step is its right edge.
    """
    rows = []
    for (method, strategy), group in data.groupby(["method", "strategy"]):
        edges = np.linspace(0, group["step"].max(), bins + 1)
        for seed, run in group.groupby("seed"):
            idx = np.clip(np.searchsorted(edges, run["step"].to_numpy(), side="left"), 1, bins)
            means = pd.Series(run["episode_reward"].to_numpy()).groupby(idx).mean()
            means = means.reindex(range(1, bins + 1)).ffill()
            for b, value in means.dropna().items():
                rows.append((method, strategy, seed, float(edges[b]), float(value)))
    return pd.DataFrame(rows, columns=["method", "strategy", "seed", "step", "episode_reward"])


def curve_summary(curves: pd.DataFrame, *, bins: int | None = None) -> tuple[pd.DataFrame, Cleaned]:
    """Mean episode reward over seeds along training, with a t-based 95% CI across seeds.

    Where every seed reports the same steps they are used as they are; otherwise (or
    with ``bins``) each seed's episodes are first averaged in ``bins`` (default 30)
    equal-width step bins, so that seeds are compared at the same steps.

    Returns
    -------
    tuple
        A frame with columns ``method, strategy, step, n_seeds, mean, ci_low, ci_high``
        (the CI is NaN where only one seed has the step), and the ``Cleaned`` record of
        replicate (method, strategy, seed, step) rows averaged.
    """
    keys = ["method", "strategy", "seed", "step"]
    cleaned = aggregate_replicates(curves, keys, "episode_reward")
    data = cleaned.data
    seeds = data.groupby(["method", "strategy"])["seed"].nunique().rename("all")
    per_step = data.groupby(["method", "strategy", "step"])["seed"].nunique().rename("n").reset_index()
    aligned = bool((per_step.join(seeds, on=["method", "strategy"]).eval("n == all")).all())
    if bins is not None or not aligned:
        data = _on_common_steps(data, bins or 30)
    g = data.groupby(["method", "strategy", "step"])["episode_reward"]
    out = g.agg(n_seeds="count", mean="mean", sd="std").reset_index()
    half = st.t.ppf(0.975, np.maximum(out["n_seeds"] - 1, 1)) * out["sd"] / np.sqrt(out["n_seeds"])
    half = half.where(out["n_seeds"] > 1)
    out["ci_low"] = out["mean"] - half
    out["ci_high"] = out["mean"] + half
    out = out.sort_values(["strategy", "method", "step"]).reset_index(drop=True)
    return out[["method", "strategy", "step", "n_seeds", "mean", "ci_low", "ci_high"]], cleaned
