"""A damaged database file: every command says so in one line, exits 2, and never writes into it."""

from __future__ import annotations

import hashlib
import shutil
import sqlite3
from pathlib import Path

import pytest
from simulated_study import haru, scripted_protocol, simulated_db

from study.store.db import SCHEMA_VERSION, StoreError, open_db, open_existing


@pytest.fixture(scope="module")
def healthy(tmp_path_factory) -> Path:
    return simulated_db(tmp_path_factory.mktemp("healthy"))


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _damage(healthy: Path, folder: Path) -> Path:
    """A copy of the study with 4 pages in the middle of the file overwritten."""
    path = folder / "study.db"
    shutil.copy(healthy, path)
    raw = sqlite3.connect(healthy.resolve().as_uri() + "?mode=ro", uri=True)
    page_size, pages = (raw.execute(f"PRAGMA {p}").fetchone()[0] for p in ("page_size", "page_count"))
    raw.close()
    assert pages > 20
    with open(path, "r+b") as fh:
        fh.seek(page_size * (pages // 2))
        fh.write(b"\xa5" * page_size * 4)
    return path


@pytest.fixture
def damaged(healthy: Path, tmp_path: Path) -> Path:
    return _damage(healthy, tmp_path)


def _refused(code: int, out: str, err: str, path: Path) -> None:
    assert code == 2, (out, err)
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert err.startswith(f"haru: error: {path} is damaged ("), err
    assert "restore it from a backup" in err and f"sqlite3 {path} .recover" in err


@pytest.mark.slow
@pytest.mark.parametrize(
    "command",
    [
        ("db", "check"),
        ("export", "--out", "{tmp}/export"),
        ("analyze", "--out", "{tmp}/report"),
        ("study", "status"),
        ("simulate", "--participants", "1", "--points", "1", "--protocol", "{tmp}/user_study.yaml"),
        ("session", "resume", "SIM01"),
    ],
    ids=lambda c: " ".join(c[:2]),
)
def test_every_command_refuses_a_damaged_file_in_one_line_and_leaves_it_untouched(
    command, damaged, tmp_path, monkeypatch, capsys
):
    scripted_protocol(tmp_path)
    before = _digest(damaged)
    args = [a.format(tmp=tmp_path) for a in command]
    code, out, err = haru(monkeypatch, capsys, *args, "--db", str(damaged))
    _refused(code, out, err, damaged)
    assert _digest(damaged) == before
    assert not (tmp_path / "export").exists() and not (tmp_path / "report").exists()
    wal = damaged.with_name(damaged.name + "-wal")
    assert not wal.exists() or wal.stat().st_size == 0  # nothing waits to be checkpointed into it


def test_the_library_refuses_it_for_writing_and_for_reading(damaged):
    before = _digest(damaged)
    for open_it in (
        lambda: open_db(damaged),
        lambda: open_db(damaged, create=False),
        lambda: open_db(damaged, readonly=True),
        lambda: open_existing(damaged),
    ):
        with pytest.raises(StoreError, match=r"is damaged \(.*\); restore it from a backup"):
            open_it()
    assert _digest(damaged) == before


def test_a_healthy_copy_still_opens_and_checks_ok(healthy, tmp_path, monkeypatch, capsys):
    path = tmp_path / "copy.db"
    shutil.copy(healthy, path)
    code, out, err = haru(monkeypatch, capsys, "db", "check", "--db", str(path))
    assert code == 0, out + err
    assert "integrity ok" in out


def test_a_database_of_a_newer_schema_says_update_haru_not_migrate(healthy, tmp_path, monkeypatch, capsys):
    path = tmp_path / "newer.db"
    shutil.copy(healthy, path)
    raw = sqlite3.connect(path)
    raw.execute(f"PRAGMA user_version = {SCHEMA_VERSION + 1}")
    raw.close()
    want = f"made by a newer haru (schema version {SCHEMA_VERSION + 1} > {SCHEMA_VERSION}); update haru"
    for command in (
        ("analyze", "--out", str(tmp_path / "r")),
        ("db", "check"),
        ("export", "--out", str(tmp_path / "e")),
    ):
        code, out, err = haru(monkeypatch, capsys, *command, "--db", str(path))
        assert code == 2 and err.count("\n") == 1, (command, out, err)
        assert want in err and "db check" not in err and "to migrate it" not in err, (command, err)
    with pytest.raises(StoreError, match="newer haru"):
        open_db(path, readonly=True)


def test_a_file_is_checked_once_while_this_process_holds_it_open(healthy, tmp_path, monkeypatch):
    from study.store import db, sqlite

    checks: list[str] = []
    quick_check = sqlite._quick_check

    def counted(conn):
        checks.append(db.db_path(conn))
        return quick_check(conn)

    monkeypatch.setattr(sqlite, "_quick_check", counted)
    path = tmp_path / "copy.db"
    shutil.copy(healthy, path)
    first = open_db(path)
    assert len(checks) == 1
    second = open_db(path, busy_timeout=1.0)  # a round's writer beside its session: not checked again
    assert len(checks) == 1
    second.close()
    first.close()
    open_db(path, readonly=True).close()  # no longer held: checked again
    assert len(checks) == 2
    open_db(tmp_path / "new.db").close()  # a file just created needs no check
    assert len(checks) == 2
