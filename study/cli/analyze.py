"""`haru analyze` and `haru power`: the study's statistics, tables, figures and report.

Thin: parse, call ``analysis``, print. pandas, pingouin and matplotlib are imported inside
the commands so that ``haru --help`` answers at once. The report folder (when created) is
``0700`` and every file written ``0600`` (``study.store.files``); a folder that holds an
earlier report is refused unless ``--force`` (``analysis.report.clear_outputs``).
"""

from __future__ import annotations

import time
from pathlib import Path

import typer

from study.cli._help import HaruCommand

__all__ = ["register"]


def analyze(
    out: Path = typer.Option(
        ..., "--out", help="Folder for table2/fig7/fig8 (or table1/fig6) and report.html."
    ),
    db: str | None = typer.Option(
        None, "--db", help="The study database: study.db, or postgresql://user@host:port/dbname."
    ),
    responses: Path | None = typer.Option(
        None, "--responses", help="Exported responses.csv; sessions.csv and rounds.csv beside it are used."
    ),
    scores: Path | None = typer.Option(None, "--scores", help="The learning study's scores.csv (Table I)."),
    curves: Path | None = typer.Option(None, "--curves", help="The learning study's curves.csv (Fig 6)."),
    test: str = typer.Option(
        "paired", "--test", help="paired (right for this within-subjects design) or student (the paper's)."
    ),
    holm: bool = typer.Option(
        False,
        "--holm",
        help="Add Holm-corrected p values (within the items and within the scales); the marks use them.",
    ),
    include_incomplete: bool = typer.Option(
        False,
        "--include-incomplete",
        help="Also analyse registered, running and paused sessions (abandoned ones never are).",
    ),
    protocol: Path | None = typer.Option(
        None,
        "--protocol",
        help="The study's protocol YAML (conditions, items, scales); default: the protocol stored "
        "with the sessions (the database's, or protocols.csv beside --responses).",
    ),
    force: bool = typer.Option(False, "--force", help="Replace an earlier report in --out."),
) -> None:
    """Analyse the user study (Table II, Fig 7, Fig 8) and/or the learning study (Table I, Fig 6)."""
    if db is not None and responses is not None:
        raise ValueError("give either --db or --responses, not both")
    if db is None and responses is None and scores is None and curves is None:
        raise ValueError(
            "nothing to analyse; give --db study.db, --responses responses.csv, or --scores scores.csv"
        )
    from analysis.design import design_from_file
    from analysis.report import OUTPUTS, clear_outputs

    start = time.perf_counter()
    design = design_from_file(protocol) if protocol is not None else None
    # pandas and matplotlib write the tables and figures: the umask makes new files 0600; the
    # outputs an earlier run left behind are removed first (--force), so none is written through a link.
    clear_outputs(out, force=force)
    report = _report(out, db, responses, scores, curves, test, holm, design, include_incomplete)
    path, banner = report.path, "  [SIMULATED DATA]" if report.simulated else ""
    typer.echo(f"wrote {path} ({time.perf_counter() - start:.1f} s){banner}")
    for name in sorted(p.name for p in path.parent.iterdir() if p.stem in OUTPUTS):
        typer.echo(f"  {path.parent / name}")


def _report(
    out: Path,
    db: str | None,
    responses: Path | None,
    scores: Path | None,
    curves: Path | None,
    test: str,
    holm: bool,
    design,
    include_incomplete: bool,
):
    """The report from the store (``db``) or the exported files, written into ``out`` with private files."""
    from analysis.load import read_curves_csv, read_scores_csv
    from analysis.sources import report_from_db, report_from_files
    from study.store.db import database_errors, explain
    from study.store.files import private_files

    options = {"test": test, "holm": holm, "design": design, "include_incomplete": include_incomplete}
    with private_files():
        try:
            if db is not None:
                scores_df = read_scores_csv(scores) if scores is not None else None
                curves_df = read_curves_csv(curves) if curves is not None else None
                return report_from_db(db, out, scores_df=scores_df, curves_df=curves_df, **options)
            return report_from_files(out, responses=responses, scores=scores, curves=curves, **options)
        except database_errors() as exc:  # one line, never a traceback (a damaged file is refused on open)
            raise explain(exc, str(db), "cannot read") from exc


def power(
    participants: int = typer.Option(18, "--participants", help="Participants per cohort (each rates both)."),
    effect: float = typer.Option(
        0.5, "--effect", help="Cohen's d_z: mean difference / sd of the differences."
    ),
    cohorts: int = typer.Option(1000, "--cohorts", help="Simulated cohorts."),
    alpha: float = typer.Option(0.05, "--alpha", help="Two-sided significance level."),
    target: float = typer.Option(0.8, "--target", help="Power wanted, for the n needed."),
    seed: int = typer.Option(0, "--seed", help="Random seed of the simulation."),
) -> None:
    """The paired t-test's power by simulating cohorts, and the n needed for the target power."""
    from analysis.power import power_table

    table = power_table(participants, effect, cohorts=cohorts, alpha=alpha, target=target, seed=seed)
    given, needed = table.iloc[0], table.iloc[-1]
    typer.echo(
        f"paired t-test, d_z = {effect:g}, alpha = {alpha:g}, "
        f"{cohorts} simulated cohorts (normal differences)"
    )
    typer.echo(
        f"n = {int(given.participants)}: power {given.power_simulated:.3f} simulated "
        f"(95% CI {given.ci_low:.3f}-{given.ci_high:.3f}), {given.power_analytic:.3f} analytic"
    )
    typer.echo(
        f"n needed for power {target:g}: {int(needed.participants)} "
        f"(analytic {needed.power_analytic:.3f}, simulated {needed.power_simulated:.3f})"
    )


def register(app: typer.Typer) -> None:
    """Add this module's commands to ``app``."""
    app.command("analyze", cls=HaruCommand)(analyze)
    app.command("power", cls=HaruCommand)(power)
