"""The study report: Table II, Fig 7 and Fig 8 (and Table I, Fig 6) with the design summary.

``write_report`` is the library entry point (``make demo`` and ``haru analyze`` call it):
it writes the tables and figures into ``out_dir`` and a ``report.md`` and a self-contained
``report.html`` that embed them. Whenever any participant or player is simulated, the
report, its tables and its figures carry a SIMULATED DATA banner.
"""

from __future__ import annotations

import base64
import html
import re
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from analysis import figures, tables
from analysis.conditions import comparisons, omnibus
from analysis.design import StudyDesign, design_from_stored, reverse_scored
from analysis.formats import NOT_SIGNIFICANT, star_legend
from analysis.learning_study import curve_summary, table1, table1_tests
from analysis.load import (
    aggregate_replicates,
    check_design,
    check_responses,
    check_sessions,
    is_simulated,
    keep_complete_sessions,
    read_curves_csv,
    read_db,
    read_protocols_csv,
    read_responses_csv,
    read_scores_csv,
    read_sessions_csv,
    simulated_participants,
)
from analysis.stats import TESTS, exclusions, reliability, within_subjects
from study.store.files import private_dir, private_open

__all__ = [
    "Block",
    "correction_note",
    "design_summary",
    "html_table",
    "write_report",
    "report_from_db",
    "report_from_files",
]


@dataclass(frozen=True)
class Block:
    """One piece of the report: ``kind`` is h1, h2, h3, p, table (``df``) or img (``text`` = stem)."""

    kind: str
    text: str = ""
    df: pd.DataFrame | None = None


def _who(people: pd.DataFrame | None) -> str:
    if people is None or not len(people):
        return "none"
    return "; ".join(f"{p}: {s}" for p, s in zip(people["participant"], people["status"], strict=True))


def design_summary(
    responses: pd.DataFrame,
    sessions: pd.DataFrame | None,
    excluded: pd.DataFrame,
    test: str,
    replicates: int,
    *,
    not_complete: pd.DataFrame | None = None,
    kept_incomplete: pd.DataFrame | None = None,
) -> pd.DataFrame:
    """The design in a few lines.

    ``not_complete`` and ``kept_incomplete`` (``participant, status``, from
    ``load.keep_complete_sessions``) are the participants left out because their session is
    not complete, and those kept all the same (``include_incomplete``).

    Returns
    -------
    pandas.DataFrame
        Columns ``what, value``: participants, simulated participants, those with complete
        pairs on every measure, participants per order, session status, exclusions, replicate
        rows averaged and the test used.
    """
    ids = sorted(set(responses["participant"]))
    rows = [("participants with responses", str(len(ids)))]
    rows.append(("of them simulated", str(len(simulated_participants(ids, sessions)))))
    rows.append(("complete pairs on every measure", str(len(set(ids) - set(excluded["participant"])))))
    if sessions is not None and len(sessions):
        mine = sessions[sessions["participant"].isin(ids)]
        for order, count in mine["order"].replace("", "(none)").value_counts().sort_index().items():
            rows.append((f"order {order}", str(count)))
        unknown = sorted(set(ids) - set(mine["participant"]))
        if unknown:
            rows.append(("without a session record (order unknown)", ", ".join(unknown)))
        for status, count in mine["status"].replace("", "(none)").value_counts().sort_index().items():
            rows.append((f"status {status}", str(count)))
    else:
        rows.append(("orders", "unknown (no sessions.csv beside the responses, or no sessions stored)"))
    if sessions is None:
        rows.append(("excluded (session not complete)", "unknown: no session status to check"))
    else:
        rows.append(("excluded (session not complete)", _who(not_complete)))
        if kept_incomplete is not None and len(kept_incomplete):
            rows.append(
                ("kept although the session is not complete (include_incomplete)", _who(kept_incomplete))
            )
    if len(excluded):
        per = excluded.groupby("participant")["measure"].apply(lambda m: ", ".join(m))
        rows.append(
            ("excluded from a measure (incomplete pair)", "; ".join(f"{p}: {m}" for p, m in per.items()))
        )
    else:
        rows.append(("excluded from a measure (incomplete pair)", "none"))
    rows.append(("replicate rows averaged", str(replicates)))
    rows.append(("test", f"{tables.TEST_NAMES[test]}; Wilcoxon signed-rank test beside it"))
    return pd.DataFrame(rows, columns=["what", "value"])


def _count(n: int, noun: str) -> str:
    return f"{n} {noun}{'' if n == 1 else 's'}"


def correction_note(results: pd.DataFrame, *, holm: bool) -> str:
    """What the p values of ``results`` (``within_subjects``'s table) are corrected for.

    Without ``holm`` the note says the tests are uncorrected and how to get Holm-corrected p
    values (``haru analyze --holm``); with it, that ``p (Holm)`` and the marks are corrected.
    """
    kinds = results["kind"].value_counts()
    items, scales = _count(int(kinds.get("item", 0)), "item"), _count(int(kinds.get("scale", 0)), "scale")
    family = f"within the {items} and within the {scales}"
    if holm:
        return (
            f"p (Holm) is Holm-corrected for the {_count(len(results), 'test')}, {family}, and the "
            "figures' marks use it; the p column is uncorrected."
        )
    return (
        f"The {_count(len(results), 'test')} ({items}, {scales}) are not corrected for multiple "
        f"comparisons: p and the marks are uncorrected. For Holm-corrected p values ({family}), run "
        "haru analyze with --holm."
    )


def _user_study(
    responses: pd.DataFrame,
    sessions: pd.DataFrame | None,
    out: Path,
    design: StudyDesign,
    *,
    test: str,
    holm: bool,
    rounds: pd.DataFrame | None,
    not_complete: pd.DataFrame | None = None,
    kept_incomplete: pd.DataFrame | None = None,
) -> tuple[list[Block], bool]:
    simulated = is_simulated(responses, sessions)
    turned, reverse_notes = reverse_scored(responses, design)
    cleaned = aggregate_replicates(turned, ["participant", "condition", "item"], "score")
    data = cleaned.data
    many = len(design.conditions) > 2
    if many and test != "paired":
        raise ValueError(
            f"--test {test} compares two conditions and protocol {design.name} has "
            f"{len(design.conditions)}; leave --test out (paired comparisons after the omnibus tests)"
        )
    if many:
        results, omni = comparisons(data, design), omnibus(data, design)
        tables.write_table2_conditions(results, omni, out, design, simulated=simulated)
        holm = True  # the pairs are always Holm-corrected within each measure
    else:
        results = within_subjects(data, design, test=test, holm=holm)
        tables.write_table2(results, out, design, simulated=simulated)
    excluded = exclusions(data, design)
    alpha = reliability(data, design)
    p_column = "p_holm" if holm else "p"
    names = [design.label(c) for c in design.conditions]
    blocks = [Block("h2", f"User study ({design.name}): {' vs '.join(names)}")]
    summary = design_summary(
        data,
        sessions,
        excluded,
        test,
        cleaned.replicates,
        not_complete=not_complete,
        kept_incomplete=kept_incomplete,
    )
    blocks.append(Block("table", df=summary))
    blocks += [Block("p", note) for note in (*reverse_notes, *cleaned.notes)]
    if many:
        pairs = len(design.conditions) * (len(design.conditions) - 1) // 2
        blocks += [
            Block(
                "p",
                f"Table II: {len(design.conditions)} conditions. Per measure, a one-way repeated-measures "
                "ANOVA (Mauchly's test of sphericity; Greenhouse-Geisser corrected p) and the Friedman "
                "test beside it:",
            ),
            Block("table", df=tables.omnibus_display(omni, design)),
            Block(
                "p",
                f"Then the {pairs} pairs of conditions per measure: differences are a - b; t, dof and p "
                "from the paired t-test; p (Holm) Holm-corrected within the measure's pairs "
                f"(pingouin.pairwise_tests), and the figures' marks use it.",
            ),
            Block("table", df=tables.comparisons_display(results, design)),
        ]
    else:
        blocks.append(
            Block(
                "p",
                f"Table II: differences are {names[0]} - {names[1]}; t, dof and p from the "
                + tables.TEST_NAMES[test]
                + ", Wilcoxon W and p from the Wilcoxon signed-rank test. "
                + correction_note(results, holm=holm),
            )
        )
        blocks.append(Block("table", df=tables.table2_display(results, design)))
    if len(alpha):
        blocks += [
            Block("p", "Cronbach's alpha of the scales, per condition (95% CI):"),
            Block("table", df=tables.alpha_display(alpha, design)),
        ]
    p_name = "p (Holm)" if holm else "p"
    marks = f"Marks: {star_legend(p_name)}; {p_name} of the {tables.TEST_NAMES[test]}."
    drawn: list[str] = []
    for stem, make, caption in (
        (
            "fig7",
            figures.fig7,
            "Fig 7: the single items' scores per condition (boxes, every participant, paired lines).",
        ),
        (
            "fig8",
            figures.fig8,
            "Fig 8: "
            + " and ".join(f"({chr(97 + k)}) {design.label(s).lower()}" for k, s in enumerate(design.scales))
            + f" items, means with 95% CI, on the {design.points}-point scale (1-{design.points}).",
        ),
    ):
        try:
            fig = make(data, results, design, p_column=p_column, simulated=simulated)
        except ValueError as exc:
            blocks.append(Block("p", f"{stem} not drawn: {exc}"))
            continue
        figures.save_figure(fig, out, stem)
        drawn += [t.get_text() for ax in fig.axes for t in ax.get_xticklabels()]
        blocks += [Block("img", stem), Block("p", f"{caption} {marks}")]
    if (
        rounds is not None
        and len(rounds)
        and {"condition", "score_haru", "score_human"} <= set(rounds.columns)
    ):
        if "status" in rounds.columns:
            rounds = rounds[rounds["status"].astype(str) == "complete"]
        if len(rounds):
            text = "Game scores per condition (completed rounds; points of Haru and of the participant):"
            blocks += [Block("p", text), Block("table", df=tables.game_scores_display(rounds, design))]
    known = tables.abbreviations(design)
    used = [a for a in drawn if a in known]
    used += [design.short(m) for m in results["measure"] if design.short(m) in known]
    used += ["n", "M", "SD", "Diff", "95% CI", "t", "dof", "p"]
    used += ["p (Holm)"] if holm else []
    if many:
        used += ["F", "ε (GG)", "p (GG)", "Mauchly p", "Friedman Q", "Friedman p", "d_z", "Wilcoxon W"]
        used += ["Wilcoxon p (Holm)", *(design.short(c) for c in design.conditions)]
    else:
        used += ["d_z", "d_av", "Wilcoxon W", "Wilcoxon p"]
    used += ["α"] if len(alpha) else []
    used += ["*, **, ***", NOT_SIGNIFICANT] if drawn else []
    blocks += [Block("h3", "Key to the abbreviations"), Block("table", df=tables.key_display(used, design))]
    return blocks, simulated


def _learning_study(
    scores: pd.DataFrame | None, curves: pd.DataFrame | None, out: Path
) -> tuple[list[Block], bool]:
    blocks = [Block("h2", "Learning study: GAIL and GAILHF vs demonstrations")]
    simulated = True
    if scores is not None:
        simulated = bool(scores["simulated"].any()) if "simulated" in scores.columns else True
        table, cleaned = table1(scores)
        tests = table1_tests(table)
        tables.write_table1(table, tests, out, simulated=simulated)
        blocks += [Block("p", note) for note in cleaned.notes]
        blocks.append(Block("p", "Table I: players' scores, mean ± sd over rounds."))
        blocks.append(Block("table", df=tables.table1_display(table)))
        blocks.append(Block("p", "Comparisons across players, on the players' mean scores:"))
        blocks.append(Block("table", df=tables.table1_tests_display(tests)))
        dropped = {d for d in tests["dropped"] if d}
        if dropped:
            blocks.append(
                Block("p", f"Players left out of a comparison (a method missing): {'; '.join(dropped)}")
            )
    if curves is not None:
        summary, cleaned = curve_summary(curves)
        blocks += [Block("p", note) for note in cleaned.notes]
        figures.save_figure(figures.fig6(summary, simulated=simulated), out, "fig6")
        seeds = int(summary["n_seeds"].max())
        blocks += [
            Block("img", "fig6"),
            Block("p", f"Fig 6: mean episode reward over {seeds} seed(s), 95% CI band."),
        ]
    used = ["GAIL", "GAILHF", "S1, S2"]
    used += ["sd", "t", "dof", "p"] if scores is not None else ["95% CI"]
    blocks += [Block("h3", "Key to the abbreviations"), Block("table", df=tables.key_display(used))]
    return blocks, simulated


# A cell of numbers (a statistic, an interval, M (SD), mean±sd, <.001, n/a) is kept on one line.
_NUMBERS = re.compile(r"(?:[-+<]?\.?\d[\d.]*|n/a|[\s,\[\]()±])+")


def html_table(df: pd.DataFrame) -> str:
    """``df`` as an HTML table of class ``t``; the cells of a column of numbers get class ``num``.

    A column is of numbers when every cell is a statistic, an interval ``[low, high]``,
    ``M (SD)``, ``mean±sd``, a p value or ``n/a``: those cells never wrap and are set right;
    text wraps.
    """
    text = [["n/a" if pd.isna(v) else str(v) for v in row] for row in df.itertuples(index=False)]
    numeric = [bool(text) and all(_NUMBERS.fullmatch(row[k]) for row in text) for k in range(len(df.columns))]
    head = "".join(f"<th>{html.escape(str(c))}</th>" for c in df.columns)
    classes = [' class="num"' if number else "" for number in numeric]
    rows = []
    for row in text:
        cells = (f"<td{cls}>{html.escape(cell)}</td>" for cls, cell in zip(classes, row, strict=True))
        rows.append("<tr>" + "".join(cells) + "</tr>")
    body = "\n".join(rows)
    return f'<table class="t">\n<thead><tr>{head}</tr></thead>\n<tbody>\n{body}\n</tbody>\n</table>'


def _render(blocks: list[Block], out: Path, simulated: bool) -> Path:
    md, body = [], []
    if simulated:
        md.append(f"> **{tables.BANNER}**\n")
        body.append(f'<div class="banner">{html.escape(tables.BANNER)}</div>')
    for b in blocks:
        if b.kind in ("h1", "h2", "h3"):
            level = b.kind[1]
            md.append(f"{'#' * int(level)} {b.text}\n")
            body.append(f"<{b.kind}>{html.escape(b.text)}</{b.kind}>")
        elif b.kind == "p":
            md.append(b.text + "\n")
            body.append(f"<p>{html.escape(b.text)}</p>")
        elif b.kind == "table" and b.df is not None:
            md.append(tables.markdown_table(b.df))
            body.append(html_table(b.df))
        elif b.kind == "img":
            md.append(f"![{b.text}]({b.text}.png)\n\n[{b.text}.svg]({b.text}.svg)\n")
            data = base64.b64encode((out / f"{b.text}.png").read_bytes()).decode("ascii")
            body.append(
                f'<img alt="{b.text}" src="data:image/png;base64,{data}"><br><a href="{b.text}.svg">svg</a>'
            )
    with private_open(out / "report.md", "w", encoding="utf-8") as fh:
        fh.write("\n".join(md))
    style = (
        "body{font-family:sans-serif;max-width:1100px;margin:2em auto;padding:0 1em}"
        ".banner{background:#B00020;color:white;font-weight:bold;padding:.8em;font-size:1.2em;text-align:center}"
        "table.t{border-collapse:collapse;margin:1em 0}"
        "table.t td,table.t th{padding:2px 8px;border-bottom:1px solid #ddd;text-align:left}"
        "table.t td.num{white-space:nowrap;text-align:right}"
        "img{max-width:100%}"
    )
    page = (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8"><title>haru-study report</title>'
        f"<style>{style}</style></head><body>\n" + "\n".join(body) + "\n</body></html>\n"
    )
    path = out / "report.html"
    with private_open(path, "w", encoding="utf-8") as fh:
        fh.write(page)
    return path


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
) -> Path:
    """Write the tables, figures and report of the given data into ``out_dir``; the report.html path.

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
        responses = check_design(check_responses(responses_df), design)
        sessions = check_sessions(sessions_df) if sessions_df is not None else None
        not_complete = kept_incomplete = None
        if sessions is not None:
            everyone = sorted(set(responses["participant"]))
            responses, not_complete, kept_incomplete = keep_complete_sessions(
                responses, sessions, include_incomplete=include_incomplete
            )
            if responses.empty:
                raise ValueError(
                    f"none of the {len(everyone)} participant(s) with responses has a complete session "
                    f"({_who(not_complete)}); finish the sessions, or keep paused ones "
                    "with include_incomplete"
                )
            if rounds_df is not None and "participant" in rounds_df.columns:
                out_ids = set(not_complete["participant"])
                rounds_df = rounds_df[~rounds_df["participant"].astype(str).isin(out_ids)]
        if not set(design.conditions) <= set(responses["condition"]):
            raise ValueError(
                f"the responses hold only condition(s) {', '.join(sorted(set(responses['condition'])))}; "
                f"a within-subjects comparison needs every one of {', '.join(design.conditions)}"
            )
        user, sim = _user_study(
            responses,
            sessions,
            out,
            design,
            test=test,
            holm=holm,
            rounds=rounds_df,
            not_complete=not_complete,
            kept_incomplete=kept_incomplete,
        )
        blocks += user
        simulated |= sim
    if scores_df is not None or curves_df is not None:
        learn, sim = _learning_study(scores_df, curves_df, out)
        blocks += learn
        simulated |= sim
    return _render(blocks, out, simulated)


def _stored_design(protocols: pd.DataFrame, sessions: pd.DataFrame, responses: pd.DataFrame, where: str):
    """The design of the protocols stored with the sessions of the participants who answered."""
    answered = set(responses["participant"].astype(str))
    mine = sessions[sessions["participant"].astype(str).isin(answered)]
    if "protocol_id" not in mine.columns:
        raise ValueError(
            f"{where} has no protocol_id column, so the study's protocol is unknown; export the "
            "database again with haru export, or give --protocol protocols/....yaml"
        )
    return design_from_stored(protocols, mine["protocol_id"], where)


def report_from_db(
    db_path: str | Path, out_dir: str | Path, *, design: StudyDesign | None = None, **kwargs: object
) -> Path:
    """``write_report`` on the responses, sessions and rounds stored in the study database.

    The study is read from the protocols stored with the sessions, unless ``design`` is given.
    """
    responses, sessions, rounds, protocols = read_db(db_path)
    if responses.empty:
        raise ValueError(
            f"{db_path} holds no questionnaire responses yet; run the study (or haru demo) first"
        )
    if design is None:
        design = _stored_design(protocols, sessions, responses, str(db_path))
    return write_report(
        responses,
        sessions,
        out_dir,
        design=design,
        rounds_df=rounds,
        source=f"database {db_path}; study {design.name} from {design.source}",
        **kwargs,
    )


def report_from_files(
    out_dir: str | Path,
    *,
    responses: str | Path | None = None,
    scores: str | Path | None = None,
    curves: str | Path | None = None,
    design: StudyDesign | None = None,
    **kwargs: object,
) -> Path:
    """``write_report`` on exported CSV files (``sessions.csv``, ``rounds.csv``, ``protocols.csv`` beside).

    The study is read from ``protocols.csv`` (the protocols of the sessions in ``sessions.csv``),
    unless ``design`` is given; without either, the responses are refused in one line.
    """
    responses_df = sessions_df = rounds_df = None
    source = []
    if responses is not None:
        responses_df = read_responses_csv(responses)
        beside = Path(responses).with_name("sessions.csv")
        sessions_df = read_sessions_csv(beside) if beside.is_file() else None
        rounds_file = Path(responses).with_name("rounds.csv")
        rounds_df = pd.read_csv(rounds_file) if rounds_file.is_file() else None
        source.append(
            f"{responses}"
            + (f" with {beside}" if sessions_df is not None else " (no sessions.csv beside it)")
        )
        if design is None:
            stored = Path(responses).with_name("protocols.csv")
            if sessions_df is None or not stored.is_file():
                raise ValueError(
                    f"no protocols.csv and sessions.csv beside {responses}, so the study's protocol is "
                    "unknown; put haru export's files together, or give --protocol protocols/....yaml"
                )
            design = _stored_design(read_protocols_csv(stored), sessions_df, responses_df, str(stored))
        source.append(f"study {design.name} from {design.source}")
    scores_df = read_scores_csv(scores) if scores is not None else None
    curves_df = read_curves_csv(curves) if curves is not None else None
    source += [str(p) for p in (scores, curves) if p is not None]
    return write_report(
        responses_df,
        sessions_df,
        out_dir,
        rounds_df=rounds_df,
        scores_df=scores_df,
        curves_df=curves_df,
        design=design,
        source="; ".join(source),
        **kwargs,
    )
