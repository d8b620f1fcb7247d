"""The user study's tests, computed once from its prepared data, and Table II and its figures.

``user_study_results`` runs the tests and writes nothing: two conditions get the paper's
paired tests (``stats.within_subjects``), more get the omnibus tests and Holm-corrected
pairs (``analysis.conditions``). ``write_table2`` and ``write_figures`` write Table II, Fig 7
and Fig 8 from them, and ``abbreviations_used`` says which abbreviations the section's
tables and figures use.
``analysis.sections.user_study_blocks`` puts them into the report.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from analysis import figures, tables
from analysis.conditions import comparisons, omnibus
from analysis.formats import NOT_SIGNIFICANT
from analysis.prepare import StudyData
from analysis.stats import exclusions, reliability, within_subjects

__all__ = ["UserStudyResults", "user_study_results", "write_table2", "write_figures", "abbreviations_used"]

FIGURES = {"fig7": figures.fig7, "fig8": figures.fig8}


@dataclass(frozen=True)
class UserStudyResults:
    """The user study's tests.

    ``results``: ``stats.within_subjects``'s table (two conditions) or
    ``conditions.comparisons``'s (more); ``omnibus``: ``conditions.omnibus``'s table with more
    than two conditions, else None; ``excluded``: ``stats.exclusions``'s incomplete pairs;
    ``alpha``: ``stats.reliability``'s Cronbach's alpha; ``test``: the t-test's key
    (``stats.TESTS``); ``holm``: whether the p values the figures mark are Holm-corrected.
    """

    results: pd.DataFrame
    omnibus: pd.DataFrame | None
    excluded: pd.DataFrame
    alpha: pd.DataFrame
    test: str
    holm: bool

    @property
    def many(self) -> bool:
        """More than two conditions: the omnibus tests, then the pairs."""
        return self.omnibus is not None

    @property
    def p_column(self) -> str:
        """The column of ``results`` whose p values the figures mark."""
        return "p_holm" if self.holm else "p"

    @property
    def p_name(self) -> str:
        """That column's name in the report."""
        return "p (Holm)" if self.holm else "p"


def user_study_results(study: StudyData, *, test: str, holm: bool) -> UserStudyResults:
    """The tests of the user study's prepared data; ``ValueError`` for a two-condition ``test``
    asked of more conditions. With more than two conditions the pairs are always Holm-corrected."""
    design, data = study.design, study.data
    many = len(design.conditions) > 2
    if many and test != "paired":
        raise ValueError(
            f"--test {test} compares two conditions and protocol {design.name} has "
            f"{len(design.conditions)}; leave --test out (paired comparisons after the omnibus tests)"
        )
    if many:
        results, omni = comparisons(data, design), omnibus(data, design)
        holm = True  # the pairs are always Holm-corrected within each measure
    else:
        results, omni = within_subjects(data, design, test=test, holm=holm), None
    return UserStudyResults(
        results=results,
        omnibus=omni,
        excluded=exclusions(data, design),
        alpha=reliability(data, design),
        test=test,
        holm=holm,
    )


def write_table2(tests: UserStudyResults, study: StudyData, out: Path) -> list[Path]:
    """Write Table II (CSV, Markdown, TeX) into ``out``; the paths written."""
    if tests.omnibus is not None:
        return tables.write_table2_conditions(
            tests.results, tests.omnibus, out, study.design, simulated=study.simulated
        )
    return tables.write_table2(tests.results, out, study.design, simulated=study.simulated)


def write_figures(tests: UserStudyResults, study: StudyData, out: Path) -> dict[str, list[str] | ValueError]:
    """Draw Fig 7 and Fig 8 and save them (PNG, SVG) into ``out``.

    Returns, per figure's stem, its tick labels (for the key), or the ``ValueError`` that
    says why it could not be drawn (nothing is saved then).
    """
    drawn: dict[str, list[str] | ValueError] = {}
    for stem, make in FIGURES.items():
        try:
            fig = make(
                study.data, tests.results, study.design, p_column=tests.p_column, simulated=study.simulated
            )
        except ValueError as exc:
            drawn[stem] = exc
            continue
        figures.save_figure(fig, out, stem)
        drawn[stem] = [t.get_text() for ax in fig.axes for t in ax.get_xticklabels()]
    return drawn


def abbreviations_used(tests: UserStudyResults, study: StudyData, drawn: Iterable[str]) -> list[str]:
    """The abbreviations the user study's tables and figures use, for the key (``tables.key_display``).

    ``drawn`` are the figures' tick labels (empty when no figure was drawn).
    """
    design = study.design
    drawn = list(drawn)
    known = tables.abbreviations(design)
    used = [a for a in drawn if a in known]
    used += [design.short(m) for m in tests.results["measure"] if design.short(m) in known]
    used += ["n", "M", "SD", "Diff", "95% CI", "t", "dof", "p"]
    used += ["p (Holm)"] if tests.holm else []
    if tests.many:
        used += ["F", "ε (GG)", "p (GG)", "Mauchly p", "Friedman Q", "Friedman p", "d_z", "Wilcoxon W"]
        used += ["Wilcoxon p (Holm)", *(design.short(c) for c in design.conditions)]
    else:
        used += ["d_z", "d_av", "Wilcoxon W", "Wilcoxon p"]
    used += ["α"] if len(tests.alpha) else []
    used += ["*, **, ***", NOT_SIGNIFICANT] if drawn else []
    return used
