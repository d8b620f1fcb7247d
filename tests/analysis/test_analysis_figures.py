"""Fig 6, 7 and 8 checked through their matplotlib objects (panels, labels, boxes, bars), not pixels."""

from __future__ import annotations

import pytest
from matplotlib.patches import PathPatch, Rectangle

from analysis.figures import fig6, fig7, fig8, save_figure, stars
from analysis.learning_study import curve_summary
from analysis.load import paired_wide
from analysis.stats import within_subjects


def test_fig7_panels_boxes_points_and_marks(responses, design):
    results = within_subjects(responses, design)
    fig = fig7(responses, results, design, simulated=False)
    axes = fig.axes
    assert [ax.get_title() for ax in axes] == ["(a) Q1 Human-like", "(b) Q2 Overall", "(c) Q3 Continue"]
    for ax, item in zip(axes, ["q1_humanlike", "q2_overall", "q3_continue"], strict=True):
        assert sum(isinstance(p, PathPatch) for p in ax.patches) == 2  # one box per condition
        assert [t.get_text() for t in ax.get_xticklabels()] == ["Imitated", "Self-learned"]
        assert ax.get_ylabel() == "Score (1-7)"
        points = [c for c in ax.collections if len(c.get_offsets()) == 18]
        assert len(points) == 2  # every participant, in each condition
        p = float(results.set_index("measure").loc[item, "p"])
        assert stars(p) in [t.get_text() for t in ax.texts]
    assert fig.get_suptitle() == ""


def test_fig8_two_panels_of_four_items_with_means(responses, design):
    results = within_subjects(responses, design)
    fig = fig8(responses, results, design, simulated=True)
    a, b = fig.axes
    assert a.get_title() == "(a) Game performance" and b.get_title() == "(b) Game experience"
    assert [t.get_text() for t in a.get_xticklabels()] == ["Exp", "Int", "Ant", "Ami"]
    assert [t.get_text() for t in b.get_xticklabels()] == ["Won", "Ple", "Lik", "Sat"]
    bars = [p for p in a.patches if isinstance(p, Rectangle)]
    assert len(bars) == 8
    wide, _ = paired_wide(responses, "expression", design.conditions)
    top = [bar.get_y() + bar.get_height() for bar in bars]
    assert top[0] == pytest.approx(wide["imitated"].mean())  # first bar: imitated, Exp
    assert top[4] == pytest.approx(wide["self_learned"].mean())
    assert fig.get_suptitle() == "SIMULATED DATA"


def test_fig8_axis_runs_over_the_7_point_scale(responses, design):
    # Issue 12 item 12: the axis ran from 0, below the scale's floor of 1.
    fig = fig8(responses, within_subjects(responses, design), design)
    for ax in fig.axes:
        low, high = ax.get_ylim()
        assert low == 1 and high >= 7.5  # room above 7 for the marks
        assert list(ax.get_yticks()) == [1, 2, 3, 4, 5, 6, 7]
        bars = [p for p in ax.patches if isinstance(p, Rectangle)]
        assert {bar.get_y() for bar in bars} == {1}  # every bar rises from the floor
        marks = [t for t in ax.texts if t.get_text() in {"*", "**", "***", "n.s."}]
        assert len(marks) == 4 and all(t.get_position()[1] < high for t in marks)


def test_fig6_strategies_methods_and_bands(synth, tmp_path):
    summary, _ = curve_summary(synth.curves())
    fig = fig6(summary, simulated=True)
    assert [ax.get_title() for ax in fig.axes] == ["Strategy 1 (S1)", "Strategy 2 (S2)"]
    for ax in fig.axes:
        assert [line.get_label() for line in ax.get_lines()] == ["GAIL", "GAILHF"]
        assert len(ax.collections) == 2  # a CI band per method
        assert ax.get_xlabel() == "Training step" and ax.get_ylabel() == "Episode reward"
    assert fig.get_suptitle() == "SIMULATED DATA"
    paths = save_figure(fig, tmp_path, "fig6")
    assert [p.name for p in paths] == ["fig6.png", "fig6.svg"] and all(p.stat().st_size > 1000 for p in paths)


def test_fig7_needs_its_items(responses, design):
    other = responses[~responses["item"].isin(["q1_humanlike", "q2_overall", "q3_continue"])]
    with pytest.raises(ValueError, match="items that belong to no scale"):
        fig7(other, within_subjects(other, design), design)


def test_stars():
    assert [stars(p) for p in (0.0005, 0.005, 0.03, 0.2)] == ["***", "**", "*", "n.s."]
    assert [stars(p) for p in (0.001, 0.01, 0.05)] == ["**", "*", "n.s."]  # a threshold is not below itself
    assert stars(float("nan")) == "n/a"
