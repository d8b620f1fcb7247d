"""The database, its -wal/-shm/-journal, the exports and the report are 0600, folders made 0700;
the rounds' writer host and pid stay in the database file."""

from __future__ import annotations

import os
import shutil
import stat
from pathlib import Path

import pytest
from simulated_study import haru, simulated_db

from study.store.db import open_db
from study.store.export import export
from study.store.session_rows import add_participant


def _mode(path: Path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


@pytest.fixture(autouse=True)
def open_umask():
    """The usual umask (022: files 0644): the platform must not rely on the user's umask."""
    old = os.umask(0o022)
    yield
    os.umask(old)


@pytest.fixture(scope="module")
def study(tmp_path_factory) -> Path:
    old = os.umask(0o022)
    try:
        return simulated_db(tmp_path_factory.mktemp("study"))
    finally:
        os.umask(old)


def test_a_new_database_its_wal_and_shm_are_0600(tmp_path: Path):
    path = tmp_path / "study.db"
    conn = open_db(path)
    add_participant(conn, participant="SIM001", demographics={}, consent_time=None, simulated=True)
    wal, shm = path.with_name("study.db-wal"), path.with_name("study.db-shm")
    assert wal.stat().st_size > 0  # the write is in the WAL
    assert {p.name: oct(_mode(p)) for p in (path, wal, shm)} == {p.name: "0o600" for p in (path, wal, shm)}
    conn.close()
    assert _mode(path) == 0o600


def test_a_rollback_journal_database_and_its_journal_are_0600(tmp_path: Path):
    path = tmp_path / "shared.db"
    conn = open_db(path, journal="delete")
    conn.execute("BEGIN IMMEDIATE")
    conn.execute("INSERT INTO schema_migrations VALUES (99, 'x', 'y')")  # a write in progress: the journal
    journal = path.with_name("shared.db-journal")
    assert journal.exists() and _mode(journal) == 0o600 and _mode(path) == 0o600
    conn.execute("ROLLBACK")
    conn.close()


def test_an_existing_database_keeps_its_mode(tmp_path: Path):
    path = tmp_path / "study.db"
    open_db(path).close()
    os.chmod(path, 0o640)  # a lab that shares the file with its group on purpose
    open_db(path).close()
    assert _mode(path) == 0o640


def test_private_dir_makes_missing_folders_0700_and_leaves_existing_ones(tmp_path: Path):
    from study.store.files import private_dir

    os.chmod(tmp_path, 0o755)
    private_dir(tmp_path / "a" / "b")
    assert _mode(tmp_path / "a") == 0o700 and _mode(tmp_path / "a" / "b") == 0o700
    assert _mode(tmp_path) == 0o755


def test_private_open_makes_an_old_file_0600_before_writing(tmp_path: Path):
    from study.store.files import private_open

    old = tmp_path / "old.csv"
    old.write_text("stale")
    assert _mode(old) == 0o644
    with private_open(old, "w") as fh:
        assert _mode(old) == 0o600
        fh.write("new")
    assert old.read_text() == "new"


@pytest.mark.slow
def test_export_writes_0600_files_into_a_0700_folder(study: Path, tmp_path: Path):
    out = tmp_path / "deep" / "export"
    conn = open_db(study, readonly=True)
    written = export(conn, out)
    conn.close()
    assert _mode(tmp_path / "deep") == 0o700 and _mode(out) == 0o700
    assert len(written) > 13 and set(written) == set(out.iterdir())
    assert {p.name: oct(_mode(p)) for p in written} == {p.name: "0o600" for p in written}


@pytest.mark.slow
def test_haru_export_and_haru_analyze_write_only_private_files(
    study: Path, tmp_path: Path, monkeypatch, capsys
):
    db = tmp_path / "study.db"
    shutil.copy(study, db)
    os.chmod(db, 0o600)
    code, out, err = haru(monkeypatch, capsys, "export", "--db", str(db), "--out", str(tmp_path / "export"))
    assert code == 0, out + err
    code, out, err = haru(monkeypatch, capsys, "analyze", "--db", str(db), "--out", str(tmp_path / "report"))
    assert code == 0, out + err
    # an existing report folder whose files an earlier haru made 0644: refused, then replaced (--force)
    again = tmp_path / "again"
    again.mkdir()
    (again / "table2.csv").write_text("old")
    (again / "report.html").write_text("old")
    (again / "notes.txt").write_text("mine")
    args = ("analyze", "--responses", str(tmp_path / "export" / "responses.csv"), "--out", str(again))
    code, out, err = haru(monkeypatch, capsys, *args)
    assert code == 2 and f"{again} holds an earlier report (report.html and 1 more)" in err
    code, out, err = haru(monkeypatch, capsys, *args, "--force")
    assert code == 0, out + err
    for folder in ("export", "report"):
        assert _mode(tmp_path / folder) == 0o700, folder
    assert _mode(again) == 0o755 and _mode(again / "notes.txt") == 0o644  # not the platform's: left alone
    files = [p for folder in ("export", "report", "again") for p in (tmp_path / folder).iterdir()]
    files = [p for p in files if p.name != "notes.txt"]
    assert {
        "responses.csv",
        "codebook.md",
        "report.html",
        "report.md",
        "table2.csv",
        "fig7.png",
        "fig8.svg",
    } <= {p.name for p in files}
    assert {str(p): oct(_mode(p)) for p in files} == {str(p): "0o600" for p in files}
    assert {p.name: oct(_mode(p)) for p in tmp_path.iterdir() if p.name.startswith("study.db")} == {
        p.name: "0o600" for p in tmp_path.iterdir() if p.name.startswith("study.db")
    }


def test_exports_leave_the_writer_host_and_pid_in_the_database_and_the_codebook_says_so(
    study: Path, tmp_path: Path
):
    import socket

    import pandas as pd

    from study.store.export import RECOVERY_ONLY

    conn = open_db(study, readonly=True)
    kept = conn.execute("SELECT writer_host, writer_pid, writer_start FROM rounds LIMIT 1").fetchone()
    assert kept["writer_host"] == socket.gethostname() and kept["writer_pid"]  # kept for crash recovery
    written = export(conn, tmp_path / "e", parquet=False)
    conn.close()
    for path in written:
        if path.suffix == ".csv":
            assert not set(RECOVERY_ONLY) & set(pd.read_csv(path, nrows=0).columns), path.name
            assert kept["writer_host"] not in path.read_text(), path.name
    codebook = (tmp_path / "e" / "codebook.md").read_text()
    assert "host names or process ids are stored" not in codebook
    assert (
        "rounds.writer_host, writer_pid, writer_start" in codebook and "stay in the database file" in codebook
    )
