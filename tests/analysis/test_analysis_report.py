"""The report and the `haru analyze` / `haru power` commands, from CSV files and from the database."""

from __future__ import annotations

import re
import sys
from pathlib import Path

import pandas as pd
import pytest

from analysis.load import is_simulated, read_sessions_csv
from analysis.report import write_report
from analysis.sources import report_from_db, report_from_files
from study.cli import main

BANNER = "SIMULATED DATA"
SHIPPED = Path(__file__).resolve().parents[2] / "protocols" / "user_study.yaml"


def run_haru(monkeypatch, capsys, *args: str) -> tuple[int, str, str]:
    monkeypatch.setattr(sys, "argv", ["haru", *args])
    with pytest.raises(SystemExit) as exit_:
        main()
    out = capsys.readouterr()
    return int(exit_.value.code or 0), out.out, out.err


def has_row(md: str, *cells: str) -> bool:
    """Whether a Markdown table in ``md`` has a row that starts with ``cells`` (padding aside)."""
    pattern = r"^\| *" + r" *\| *".join(map(re.escape, cells)) + r" *\|"
    return re.search(pattern, md, flags=re.MULTILINE) is not None


@pytest.mark.slow
def test_write_report_outputs_and_banner(responses, sessions, tmp_path, design):
    report = write_report(responses, sessions, tmp_path / "out", design=design, holm=True)
    path, out = report.path, report.path.parent
    assert report.simulated
    assert path.name == "report.html"
    for name in (
        "table2.csv",
        "table2.md",
        "table2.tex",
        "fig7.png",
        "fig7.svg",
        "fig8.png",
        "fig8.svg",
        "report.md",
    ):
        assert (out / name).is_file(), name
    table = pd.read_csv(out / "table2.csv")
    assert {"measure", "t", "dof", "p", "cohen_dz", "p_holm"} <= set(table.columns) and len(table) == 13
    assert table["simulated"].all()
    html, md = path.read_text(), (out / "report.md").read_text()
    assert BANNER in html and BANNER in md and BANNER in (out / "table2.md").read_text()
    assert "data:image/png;base64," in html and "![fig7](fig7.png)" in md
    assert has_row(md, "order imitated>self_learned", "9") and "paired t-test" in md
    assert r"\toprule" in (out / "table2.tex").read_text()


@pytest.mark.slow
def test_no_banner_for_people_but_banner_for_any_simulated(synth, tmp_path, design):
    people = synth.responses(n=8, prefix="P")
    report = write_report(people, synth.sessions(people, simulated=False), tmp_path / "a", design=design)
    assert not report.simulated  # the flag comes from the data, the banner follows it
    assert BANNER not in report.path.read_text() and BANNER not in (tmp_path / "a" / "report.md").read_text()
    mixed = pd.concat([people, synth.responses(n=1, prefix="SIM")])
    report = write_report(mixed, None, tmp_path / "b", design=design)
    assert report.simulated and BANNER in report.path.read_text()
    flagged = synth.sessions(people, simulated=False)
    flagged.loc[0, "simulated"] = True
    assert is_simulated(people, flagged)
    assert BANNER in write_report(people, flagged, tmp_path / "c", design=design).path.read_text()


@pytest.mark.slow
def test_report_lists_exclusions_and_replicates(responses, sessions, tmp_path, design):
    df = responses[~((responses["participant"] == "SIM005") & (responses["condition"] == "imitated"))]
    df = pd.concat([df, df.iloc[:1]])
    write_report(df, sessions, tmp_path, design=design)
    md = (tmp_path / "report.md").read_text()
    assert "SIM005: q1_humanlike" in md and has_row(md, "complete pairs on every measure", "17")
    assert "1 replicate row(s) averaged" in md


@pytest.mark.slow
def test_student_test_replicates_the_paper_option(responses, sessions, tmp_path, design):
    write_report(responses, sessions, tmp_path, design=design, test="student")
    table = pd.read_csv(tmp_path / "table2.csv")
    assert (table["test"] == "student").all() and (table["dof"] == 34).all()
    with pytest.raises(ValueError, match="unknown test"):
        write_report(responses, sessions, tmp_path, design=design, test="welch")


@pytest.mark.slow
def test_cli_analyze_from_exported_files(synth, monkeypatch, capsys, tmp_path):
    r = synth.responses()
    r.to_csv(tmp_path / "responses.csv", index=False)
    synth.sessions(r).to_csv(tmp_path / "sessions.csv", index=False)
    assert read_sessions_csv(tmp_path / "sessions.csv")["simulated"].all()
    code, out, _ = run_haru(
        monkeypatch,
        capsys,
        "analyze",
        "--responses",
        str(tmp_path / "responses.csv"),
        "--protocol",
        str(SHIPPED),
        "--out",
        str(tmp_path / "out"),
    )
    assert code == 0 and "report.html" in out and BANNER in out
    assert (tmp_path / "out" / "fig8.svg").is_file()
    # Without the protocol (no protocols.csv beside, no --protocol) the study is unknown: one line.
    code, _, err = run_haru(
        monkeypatch,
        capsys,
        "analyze",
        "--responses",
        str(tmp_path / "responses.csv"),
        "--out",
        str(tmp_path / "x"),
    )
    assert code == 2 and err.count("\n") == 1 and "protocol is unknown" in err and "--protocol" in err


@pytest.mark.slow
def test_a_session_without_a_stored_protocol_is_refused_in_one_line(responses, tmp_path, monkeypatch, capsys):
    db = tmp_path / "bare.db"
    _fill_db(db, responses, protocol=False)
    code, _, err = run_haru(monkeypatch, capsys, "analyze", "--db", str(db), "--out", str(tmp_path / "o"))
    assert code == 2 and err.count("\n") == 1
    assert "18 session(s) analysed have no protocol stored with them" in err and "--protocol" in err
    # the protocol given by hand is used instead, and the built-in study is never guessed
    code, out, _ = run_haru(
        monkeypatch,
        capsys,
        "analyze",
        "--db",
        str(db),
        "--protocol",
        str(SHIPPED),
        "--out",
        str(tmp_path / "o"),
    )
    assert code == 0 and (tmp_path / "o" / "table2.csv").is_file()


def test_cli_analyze_learning_study(synth, monkeypatch, capsys, tmp_path):
    synth.scores().to_csv(tmp_path / "scores.csv", index=False)
    synth.curves().to_csv(tmp_path / "curves.csv", index=False)
    code, out, _ = run_haru(
        monkeypatch,
        capsys,
        "analyze",
        "--scores",
        str(tmp_path / "scores.csv"),
        "--curves",
        str(tmp_path / "curves.csv"),
        "--out",
        str(tmp_path / "o"),
    )
    assert code == 0
    o = tmp_path / "o"
    assert {"table1.csv", "table1.md", "fig6.png", "fig6.svg", "report.html"} <= {p.name for p in o.iterdir()}
    assert BANNER in (o / "table1.md").read_text() and BANNER in (o / "report.html").read_text()
    assert "GAILHF vs GAIL" in (o / "table1.md").read_text()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["analyze", "--responses", "missing.csv", "--out", "o"], "no responses file at missing.csv"),
        (["analyze", "--out", "o"], "nothing to analyse"),
        (["analyze", "--db", "nowhere.db", "--out", "o"], "no database at nowhere.db"),
        (["power", "--participants", "1"], "too few"),
    ],
)
def test_cli_bad_input_is_one_line_and_exit_2(args, message, monkeypatch, capsys, tmp_path):
    monkeypatch.chdir(tmp_path)
    code, _, err = run_haru(monkeypatch, capsys, *args)
    assert code == 2 and err.startswith("haru: error: ") and message in err and err.count("\n") == 1


def test_cli_wrong_columns(tmp_path, monkeypatch, capsys):
    pd.DataFrame({"participant": ["P1"], "cond": ["imitated"], "item": ["amity"], "score": [3]}).to_csv(
        tmp_path / "responses.csv", index=False
    )
    code, _, err = run_haru(
        monkeypatch,
        capsys,
        "analyze",
        "--responses",
        str(tmp_path / "responses.csv"),
        "--out",
        str(tmp_path / "o"),
    )
    assert code == 2 and "lacks column(s) condition" in err


def test_cli_power(monkeypatch, capsys):
    code, out, _ = run_haru(
        monkeypatch, capsys, "power", "--participants", "18", "--effect", "0.5", "--cohorts", "1000"
    )
    assert code == 0 and "n = 18: power" in out and "n needed for power 0.8: 34" in out


def _fill_db(
    path, responses: pd.DataFrame, statuses: dict[str, str] | None = None, *, protocol: bool = True
) -> None:
    """A database of ``responses``, each session stored with the shipped protocol (or with none)."""
    from study.definition.protocol import load_protocol
    from study.store.db import open_db
    from study.store.protocol_rows import add_protocol
    from study.store.session_rows import add_participant, record_answer, start_session

    conn = open_db(path)
    try:
        shipped = load_protocol(SHIPPED, agents=False)
        protocol_id = add_protocol(conn, name=shipped.name, yaml_text=shipped.to_yaml()) if protocol else None
        for i, (pid, rows) in enumerate(responses.groupby("participant")):
            sim = pid.startswith("SIM")
            add_participant(conn, participant=pid, demographics={}, consent_time=None, simulated=sim)
            order = ["imitated", "self_learned"] if i % 2 == 0 else ["self_learned", "imitated"]
            sid = start_session(
                conn,
                participant=pid,
                protocol_id=protocol_id,
                order=order,
                seed=i,
                simulated=sim,
                status=(statuses or {}).get(pid, "complete"),
            )
            for r in rows.itertuples():
                record_answer(
                    conn,
                    session_id=sid,
                    condition=r.condition,
                    instrument="haru_experience",
                    item=r.item,
                    value=int(r.score),
                )
    finally:
        conn.close()


@pytest.mark.slow
def test_report_from_db_matches_exported_files(responses, tmp_path, monkeypatch, capsys):
    db = tmp_path / "study.db"
    _fill_db(db, responses)
    report = report_from_db(db, tmp_path / "from_db")
    assert report.simulated and BANNER in report.path.read_text()
    md = (tmp_path / "from_db" / "report.md").read_text()
    assert has_row(md, "order imitated>self_learned", "9") and has_row(md, "status complete", "18")
    from study.store.db import open_db
    from study.store.export import export

    conn = open_db(db)
    export(conn, tmp_path / "export", parquet=False)
    conn.close()
    report_from_files(tmp_path / "from_csv", responses=tmp_path / "export" / "responses.csv")
    a = pd.read_csv(tmp_path / "from_db" / "table2.csv")
    b = pd.read_csv(tmp_path / "from_csv" / "table2.csv")
    pd.testing.assert_frame_equal(a, b)
    code, out, _ = run_haru(monkeypatch, capsys, "analyze", "--db", str(db), "--out", str(tmp_path / "cli"))
    assert code == 0 and (tmp_path / "cli" / "fig7.png").is_file()


WITHDRAWN = {"SIM003": "abandoned", "SIM007": "paused", "SIM011": "running"}


def _n(out) -> set[int]:
    return set(pd.read_csv(out / "table2.csv")["n"])


@pytest.mark.slow
def test_only_complete_sessions_are_analysed_from_the_db_and_the_export(responses, tmp_path):
    db = tmp_path / "study.db"
    _fill_db(db, responses, WITHDRAWN)
    from study.store.db import open_db
    from study.store.export import export

    conn = open_db(db)
    export(conn, tmp_path / "export", parquet=False)
    conn.close()
    csv = tmp_path / "export" / "responses.csv"
    assert set(pd.read_csv(csv)["participant"]) >= set(WITHDRAWN)  # the export keeps everything
    for name, make in (
        ("db", lambda out, **kw: report_from_db(db, out, **kw)),
        ("csv", lambda out, **kw: report_from_files(out, responses=csv, **kw)),
    ):
        out = tmp_path / name
        make(out)
        assert _n(out) == {15}, name
        md = (out / "report.md").read_text()
        left_out = "SIM003: abandoned; SIM007: paused; SIM011: running"
        assert has_row(md, "excluded (session not complete)", left_out)
        assert has_row(md, "status complete", "15") and "status abandoned" not in md
        # Paused and running sessions may be kept; an abandoned one never is.
        kept = tmp_path / f"{name}_incomplete"
        make(kept, include_incomplete=True)
        assert _n(kept) == {17}, name
        md = (kept / "report.md").read_text()
        assert has_row(md, "excluded (session not complete)", "SIM003: abandoned")
        assert "SIM007: paused; SIM011: running" in md


@pytest.mark.slow
def test_participants_without_a_complete_session_are_listed_and_left_out(
    responses, sessions, tmp_path, design
):
    sessions = sessions.copy()
    sessions.loc[sessions["participant"] == "SIM002", "status"] = "abandoned"
    sessions = sessions[sessions["participant"] != "SIM004"]  # no session record at all
    write_report(responses, sessions, tmp_path, design=design)
    assert _n(tmp_path) == {16}
    md = (tmp_path / "report.md").read_text()
    assert "SIM002: abandoned; SIM004: no session record" in md
    everyone_out = sessions.assign(status="abandoned")
    with pytest.raises(ValueError, match="has a complete session"):
        write_report(responses, everyone_out, tmp_path / "none", design=design)


def test_design_summary_counts_simulated_participants_as_is_simulated_does(synth):
    from analysis.load import simulated_participants
    from analysis.sections import design_summary

    people = synth.responses(n=4, prefix="P")
    sessions = synth.sessions(people, simulated=False)
    sessions["simulated"] = ["false", "true", "false", "false"]  # as text, the way a CSV may hold it
    mixed = pd.concat([people, synth.responses(n=1, prefix="SIM")])
    none = pd.DataFrame(columns=["participant", "measure"])
    summary = design_summary(mixed, sessions, none, "paired", 0).set_index("what")["value"]
    assert summary["of them simulated"] == "2"
    assert simulated_participants(set(mixed["participant"]), sessions) == {"P002", "SIM001"}
    assert is_simulated(people, sessions)
