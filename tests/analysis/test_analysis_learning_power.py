"""Table I against the paper's published tests, the learning curves' CI, and the power simulation."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy import stats as st

from analysis.learning_study import curve_summary, player_order, table1, table1_tests
from analysis.load import read_scores_csv
from analysis.power import analytic_power, n_for_power, power_table, simulate_power

# The paper's Table I: each player's mean score (demonstrations, GAIL, GAILHF)
PAPER_MEANS = pd.DataFrame(
    {
        "player": ["P1", "P2", "P3", "P4", "P5"],
        "demonstrations_mean": [-18.00, -15.50, -11.25, -3.75, 3.00],
        "gail_mean": [-12.78, -10.63, -8.15, -7.45, -5.34],
        "gailhf_mean": [-2.65, -4.87, 4.9, -4.83, -0.03],
    }
)


def test_paper_table1_tests_reproduced():
    # Published (Sec. V-B, Student's t-test across the five players' means):
    # GAIL vs demonstrations t = 0.06, p = 0.96; GAILHF vs GAIL t = 3.29, p = 0.01.
    # The same numbers come from R: t.test(gail, demos, var.equal = TRUE) on the means above.
    tests = table1_tests(PAPER_MEANS).set_index(["comparison", "test"])
    a = tests.loc[("gail vs demonstrations", "student")]
    b = tests.loc[("gailhf vs gail", "student")]
    assert round(a["t"], 2) == 0.06 and round(a["p"], 2) == 0.96 and a["dof"] == 8
    assert round(b["t"], 2) == 3.29 and round(b["p"], 2) == 0.01 and b["dof"] == 8
    paired = tests.loc[("gailhf vs gail", "paired")]
    ref = st.ttest_rel(PAPER_MEANS["gailhf_mean"], PAPER_MEANS["gail_mean"])
    assert paired["t"] == pytest.approx(ref.statistic) and paired["dof"] == 4


def test_table1_means_sds_and_missing_method(synth):
    scores = synth.scores()
    scores = scores[~((scores["player"] == "P3") & (scores["method"] == "gailhf"))]
    table, cleaned = table1(scores)
    assert list(table["player"]) == ["S1", "S2", "P1", "P2", "P3", "P4", "P5"]
    p1 = scores[(scores["player"] == "P1") & (scores["method"] == "gail")]["score"]
    row = table.set_index("player").loc["P1"]
    assert row["gail_mean"] == pytest.approx(p1.mean()) and row["gail_sd"] == pytest.approx(p1.std(ddof=1))
    assert row["demonstrations_rounds"] == 4 and cleaned.replicates == 0
    tests = table1_tests(table).set_index(["comparison", "test"])
    assert tests.loc[("gailhf vs gail", "paired"), "n_players"] == 6
    assert tests.loc[("gailhf vs gail", "paired"), "dropped"] == "P3"
    assert tests.loc[("gail vs demonstrations", "student"), "n_players"] == 7


def test_player_order_is_natural():
    assert player_order(["P10", "P2", "S2", "P1", "S1"]) == ["S1", "S2", "P1", "P2", "P10"]


def test_scores_csv_flags_simulated_and_rejects_unknown_method(tmp_path, synth):
    path = tmp_path / "scores.csv"
    synth.scores().to_csv(path, index=False)
    assert read_scores_csv(path)["simulated"].all()  # the platform's learning-study players are simulated
    synth.scores().assign(method="bc").to_csv(path, index=False)
    with pytest.raises(ValueError, match="unknown method"):
        read_scores_csv(path)


def test_curve_summary_t_interval(synth):
    curves = synth.curves()
    summary, _ = curve_summary(curves)
    row = summary[
        (summary["method"] == "gail") & (summary["strategy"] == "S1") & (summary["step"] == 1000)
    ].iloc[0]
    vals = curves[(curves["method"] == "gail") & (curves["strategy"] == "S1") & (curves["step"] == 1000)]
    vals = vals["episode_reward"].to_numpy()
    low, high = st.t.interval(0.95, len(vals) - 1, loc=vals.mean(), scale=st.sem(vals))
    assert (
        row["n_seeds"] == 3 and row["ci_low"] == pytest.approx(low) and row["ci_high"] == pytest.approx(high)
    )


def test_n_for_power_matches_pwr():
    # R: pwr::pwr.t.test(d = 0.5, power = 0.8, type = "paired") -> n = 33.36713, so 34 participants
    assert n_for_power(0.5) == 34
    assert analytic_power(33, 0.5) < 0.8 <= analytic_power(34, 0.5)


def test_analytic_power_is_the_noncentral_t():
    n, d = 18, 0.5
    crit = st.t.ppf(0.975, n - 1)
    nc = d * np.sqrt(n)
    expected = st.nct.sf(crit, n - 1, nc) + st.nct.cdf(-crit, n - 1, nc)
    assert analytic_power(n, d) == pytest.approx(expected, abs=1e-6)


def test_simulated_power_agrees_with_analytic_and_is_deterministic():
    sim = simulate_power(18, 0.5, cohorts=4000, seed=1)
    assert sim == pytest.approx(analytic_power(18, 0.5), abs=0.03)  # sd of the estimate ~0.008
    assert simulate_power(18, 0.5, cohorts=500, seed=3) == simulate_power(18, 0.5, cohorts=500, seed=3)
    assert simulate_power(18, 0.0, cohorts=4000, seed=2) == pytest.approx(0.05, abs=0.015)  # type I error
    table = power_table(18, 0.5, cohorts=1000)
    assert list(table["participants"]) == [18, 34]
    assert (table["ci_low"] <= table["power_simulated"]).all() and (
        table["power_simulated"] <= table["ci_high"]
    ).all()


def test_power_rejects_bad_settings():
    with pytest.raises(ValueError, match="at least 2"):
        simulate_power(1, 0.5)
    with pytest.raises(ValueError, match="cohorts"):
        simulate_power(10, 0.5, cohorts=0)
    with pytest.raises(ValueError, match="non-zero"):
        n_for_power(0.0)


def test_curves_whose_seeds_end_episodes_at_different_steps_are_compared_on_common_steps():
    rng = np.random.default_rng(3)
    rows = []
    for seed in range(3):
        steps = np.sort(rng.choice(np.arange(1, 10_000), size=80, replace=False))
        for step in steps:  # reward rises from -5 to 0 along training, plus noise
            rows.append(("gail", "S1", seed, int(step), -5 + 5 * step / 10_000 + rng.normal(0, 0.3)))
    curves = pd.DataFrame(rows, columns=["method", "strategy", "seed", "step", "episode_reward"])
    summary, _ = curve_summary(curves)
    assert len(summary) <= 30 and (summary["n_seeds"].iloc[3:] == 3).all()
    assert summary["ci_high"].iloc[5:].notna().all()
    first, last = summary["mean"].iloc[1], summary["mean"].iloc[-1]
    assert first < -3.5 and last > -1.0  # the trend survives the binning


def test_fig6_shows_the_two_strategies_when_other_players_are_in_the_file(synth):
    from analysis.figures import fig6

    curves = synth.curves()
    extra = curves[curves["strategy"] == "S1"].assign(strategy="P3")
    summary, _ = curve_summary(pd.concat([curves, extra]))
    fig = fig6(summary)
    titles = [ax.get_title() for ax in fig.axes]
    assert titles == ["Strategy 1 (S1)", "Strategy 2 (S2)"]
