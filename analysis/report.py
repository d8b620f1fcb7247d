"""The study report: Table II, Fig 7 and Fig 8 (and Table I, Fig 6) with the design summary.

``write_report`` is the library entry point (``analysis.sources.report_from_db`` and
``report_from_files`` read the data for it): the data are prepared once
(``analysis.prepare``), each section runs its tests and writes its tables and figures
into ``out_dir`` (``analysis.sections``), and ``analysis.render`` writes a ``report.md``
and a self-contained ``report.html`` from the templates. Whenever any participant or
player is simulated, the report, its tables and its figures carry a SIMULATED DATA
banner, and the ``Report`` returned says so. ``clear_outputs`` is the rule for a folder
that holds an earlier report: refused unless forced, and then removed first, so that
nothing is written through a link an earlier run (or anyone) left there.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from analysis.design import StudyDesign
from analysis.prepare import prepare_learning_study, prepare_user_study
from analysis.render import Block, render_report
from analysis.sections import learning_study_blocks, user_study_blocks
from analysis.stats import TESTS
from study.store.files import TargetExists, private_dir, refuse_model_folder

__all__ = ["Report", "write_report", "OUTPUTS", "clear_outputs"]

# The stems of every file a report writes (each as .csv, .md, .tex, .png, .svg or .html).
OUTPUTS = frozenset({"table1", "table1_tests", "table2", "table2_omnibus", "fig6", "fig7", "fig8", "report"})


def clear_outputs(out: str | Path, *, force: bool) -> None:
    """Refuse a folder holding an earlier report (``TargetExists``) unless ``force``; then remove its files.

    Links count as files and are removed, never followed.
    """
    folder = Path(out)
    refuse_model_folder(folder, "--out")
    if os.path.islink(folder):
        raise ValueError(f"--out {folder} is a symbolic link; give the folder itself")
    if not folder.is_dir():
        return
    earlier = sorted(p for p in folder.iterdir() if p.stem in OUTPUTS and (p.is_symlink() or p.is_file()))
    if earlier and not force:
        raise TargetExists(
            f"--out {folder} holds an earlier report ({earlier[0].name} and {len(earlier) - 1} more); "
            "give --force to replace it, or write into a new folder"
        )
    for path in earlier:
        path.unlink()


@dataclass(frozen=True)
class Report:
    """A report written: ``path`` of its report.html; ``simulated`` when any data were simulated
    (the banner is on the report, its tables and its figures)."""

    path: Path
    simulated: bool


def write_report(
    responses_df: pd.DataFrame | None,
    sessions_df: pd.DataFrame | None,
    out_dir: str | Path,
    *,
    design: StudyDesign | None = None,
    test: str = "paired",
    holm: bool = False,
    rounds_df: pd.DataFrame | None = None,
    scores_df: pd.DataFrame | None = None,
    curves_df: pd.DataFrame | None = None,
    source: str = "",
    include_incomplete: bool = False,
) -> Report:
    """Write the tables, figures and report of the given data into ``out_dir``; the ``Report`` written.

    Only participants whose session is ``complete`` are analysed (when ``sessions_df`` is
    given); the others are listed with their status in the design summary.

    Parameters
    ----------
    responses_df : pandas.DataFrame or None
        Tidy ``participant, condition, item, score`` of the user study (Table II, Fig 7, Fig 8).
    sessions_df : pandas.DataFrame or None
        ``participant, order, status, simulated`` for the design summary and the banner.
    out_dir : str or Path
        Folder for the outputs (created if missing).
    design : StudyDesign
        The study the responses belong to (``analysis.design``: from the protocol stored with
        the sessions, or a protocol file); required with ``responses_df``.
    test : {"paired", "student"}
        The t-test of Table II: paired (default) or the paper's Student's t-test.
    holm : bool
        Add Holm-adjusted p values (and use them for the figures' marks).
    rounds_df, scores_df, curves_df, source
        The rounds' game scores; the learning study's ``scores`` (Table I) and ``curves``
        (Fig 6); a line naming where the data came from.
    include_incomplete : bool
        Keep participants whose session is still registered, running or paused too;
        abandoned sessions (withdrawn participants) are always left out.
    """
    if test not in TESTS:
        raise ValueError(f"unknown test {test!r}; choose --test {' or --test '.join(TESTS)}")
    if responses_df is None and scores_df is None and curves_df is None:
        raise ValueError("nothing to analyse; give --db, --responses, or --scores (with --curves)")
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out} is a file; give a folder for the report")
    private_dir(out)
    blocks = [Block("h1", "haru-study report")]
    if source:
        blocks.append(Block("p", f"Data: {source}"))
    simulated = False
    if responses_df is not None:
        if design is None:
            raise ValueError(
                "the study's definition is missing: give the protocol the responses belong to "
                "(haru analyze --protocol protocols/....yaml)"
            )
        study = prepare_user_study(
            responses_df, sessions_df, design, rounds_df=rounds_df, include_incomplete=include_incomplete
        )
        blocks += user_study_blocks(study, out, test=test, holm=holm)
        simulated |= study.simulated
    if scores_df is not None or curves_df is not None:
        learning = prepare_learning_study(scores_df, curves_df)
        blocks += learning_study_blocks(learning, out)
        simulated |= learning.simulated
    return Report(render_report(blocks, out, simulated=simulated), simulated)
