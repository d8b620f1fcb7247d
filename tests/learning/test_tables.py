"""The preliminary study's tables and paired test have one home each: ``study.tables`` writes what
``analysis.load`` reads, and the summary's test is the analysis' test (``study.ttest``)."""

from __future__ import annotations

import numpy as np
import pytest

from analysis.load import read_curves_csv, read_scores_csv
from analysis.stats import paired_test as analysis_paired_test
from study.learning.experiment import paired_test as summary_paired_test
from study.tables import write_curves, write_scores


def test_written_tables_read_back(tmp_path):
    write_scores(
        tmp_path / "scores.csv",
        ["waits_high"],
        [("S1", "demonstrations", 1, 3, None), ("S1", "gailhf", 1, -2, 0.25), ("S1", "gailhf", 2, 1, None)],
    )
    write_curves(tmp_path / "curves.csv", [("gailhf", "S1", 0, 256, -1.5), ("gailhf", "S1", 0, 512, 0.125)])
    assert (tmp_path / "scores.csv").read_text().splitlines() == [
        "player,method,round,score,waits_high",
        "S1,demonstrations,1,3,",
        "S1,gailhf,1,-2,0.25",
        "S1,gailhf,2,1,",
    ]
    scores = read_scores_csv(tmp_path / "scores.csv")
    assert list(scores["score"]) == [3.0, -2.0, 1.0] and scores["simulated"].all()
    curves = read_curves_csv(tmp_path / "curves.csv")
    assert list(curves["step"]) == [256, 512] and list(curves["episode_reward"]) == [-1.5, 0.125]


def test_the_summary_test_is_the_analysis_test():
    gailhf, gail = [1.0, 2.5, 0.5, 3.0], [0.5, 1.0, 1.0, 1.5]
    summary = summary_paired_test(gailhf, gail)
    row = analysis_paired_test(np.array(gailhf), np.array(gail)).iloc[0]
    assert (summary["t"], summary["p"]) == (row["t"], row["p"])
    assert summary["mean_diff"] == pytest.approx(row["mean_diff"]) and summary["n_players"] == row["n"]
    assert summary_paired_test([1.0, 2.0], [0.0, 1.0])["t"] is None  # no spread in the differences
