"""Bad input and failures give one clear line and keep what was saved."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path

import pytest

from study.game.match import MatchConfig, play_match
from study.game.players import make_player
from study.store import round_rows, session_rows
from study.store.db import StoreError, open_db, open_existing
from study.store.recorder import RoundRecorder
from study.store.round_rows import start_round
from study.store.session_rows import record_answer

PYTHON = sys.executable

ROOT = Path(__file__).resolve().parents[2]


def _answer(conn, session_id, item, value=3):
    record_answer(
        conn, session_id=session_id, condition="imitated", instrument="godspeed", item=item, value=value
    )


def test_missing_database_folder_or_garbage_file(tmp_path):
    with pytest.raises(StoreError, match="no database at .*nope.db; give --db"):
        open_db(tmp_path / "nope.db", create=False)
    assert not (tmp_path / "nope.db").exists()  # refusing must not create it
    with pytest.raises(StoreError, match="folder .* does not exist"):
        open_db(tmp_path / "missing" / "study.db")
    with pytest.raises(StoreError, match="is a folder"):
        open_db(tmp_path)
    junk = tmp_path / "junk.db"
    junk.write_bytes(b"this is not sqlite" * 100)
    with pytest.raises(StoreError, match="not a healthy SQLite database"):
        open_db(junk)


def test_a_database_from_a_newer_haru_is_refused(db_path):
    conn = open_db(db_path)
    conn.execute("PRAGMA user_version = 99")
    conn.close()
    with pytest.raises(StoreError, match="schema version 99 .* update haru-study"):
        open_db(db_path)


def test_locked_database_says_so_and_keeps_both_writers_data(conn, db_path, session_id):
    holder = open_db(db_path)
    holder.execute("BEGIN IMMEDIATE")
    holder.execute(
        "INSERT INTO answers VALUES (?, 'imitated', 'godspeed', 'held', 3, 'now')", (session_id,)
    )  # the holder's transaction stays open
    waiter = open_db(db_path, busy_timeout=0.2)
    with pytest.raises(StoreError, match="locked by another process .* try again"):
        _answer(waiter, session_id, "mine")
    holder.execute("COMMIT")
    _answer(waiter, session_id, "mine")
    assert set(session_rows.answers_for(conn, session_id)) == {("imitated", "held"), ("imitated", "mine")}


def test_full_database_keeps_what_was_saved(conn, db_path, session_id):
    for i in range(5):
        _answer(conn, session_id, f"kept{i}")
    pages = conn.execute("PRAGMA page_count").fetchone()[0]
    conn.execute(f"PRAGMA max_page_count = {pages + 2}")  # SQLite's own 'database or disk is full'
    with pytest.raises(StoreError, match="is full; free some space .*data already saved is kept"):
        for i in range(10_000):
            _answer(conn, session_id, f"more{i:05d}" * 20)
    fresh = open_db(db_path)
    assert fresh.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    kept = session_rows.answers_for(fresh, session_id)
    assert {("imitated", f"kept{i}") for i in range(5)} <= set(kept)


def test_disk_full_during_a_match_stops_it_and_marks_the_round_interrupted(conn, db_path, session_id):
    round_id = start_round(
        conn,
        session_id=session_id,
        condition="imitated",
        round_index=0,
        model_id=None,
        model_sha256=None,
        agent="s1",
    )
    recorder = RoundRecorder(conn, round_id)
    pages = conn.execute("PRAGMA page_count").fetchone()[0]
    recorder.writer_conn.execute(f"PRAGMA max_page_count = {pages + 3}")  # the frames' connection fills up
    with pytest.raises(StoreError, match=f"cannot save round {round_id} .* is full"):
        play_match(
            make_player("s1", seed=0),
            make_player("s2", seed=1),
            config=MatchConfig(points=21, seed=0),
            listeners=(recorder,),
        )
    fresh = open_db(db_path)
    assert fresh.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    row = round_rows.rounds(fresh).iloc[0]
    assert row["status"] == "interrupted"  # never left looking complete
    assert 0 < row["frames"] == recorder.frames_written
    stored = [r[0] for r in fresh.execute("SELECT idx FROM frames ORDER BY idx")]
    assert stored == list(range(len(stored)))


def _child(code: str, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [PYTHON, "-c", textwrap.dedent(code), *args], capture_output=True, text=True, timeout=60, cwd=ROOT
    )


def test_write_error_from_the_operating_system(conn, db_path, session_id):
    """A real failed write(2): the file-size limit makes the OS refuse to grow the file."""
    _answer(conn, session_id, "before")
    limit = os.path.getsize(str(db_path) + "-wal") + 8192
    done = _child(
        """
        import resource, signal, sys
        from study.store.db import StoreError, open_db
        from study.store.session_rows import record_answer
        conn = open_db(sys.argv[1])
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (int(sys.argv[2]), resource.RLIM_INFINITY))
        try:
            for i in range(100000):
                item = "x" * 99 + str(i)
                record_answer(conn, session_id=1, condition="imitated", instrument="g", item=item, value=1)
        except StoreError as exc:
            print(exc)
        """,
        str(db_path),
        str(limit),
    )
    assert done.returncode == 0, done.stderr
    assert "disk I/O error" in done.stdout and "data already saved is kept" in done.stdout
    assert conn.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    assert session_rows.answers_for(conn, session_id)[("imitated", "before")] == 3


def test_read_only_file_is_reported_and_still_readable(conn, db_path, session_id):
    _answer(conn, session_id, "saved")
    conn.close()
    folder = Path(tempfile.mkdtemp(prefix="haru-ro-"))  # a folder another user can reach
    try:
        folder.chmod(0o777)
        target = folder / "study.db"
        shutil.copy(db_path, target)
        target.chmod(0o444)
        done = _child(
            """
            import os, sys

            from study.store.db import StoreError, open_db, open_existing
            from study.store import session_rows
            from study.store.session_rows import record_answer
            import pandas  # noqa: F401  (imported now: after setuid the venv may be unreadable)
            if os.geteuid() == 0:  # root ignores file modes: become an ordinary user
                os.setgid(65534)
                os.setuid(65534)
            try:
                conn = open_db(sys.argv[1])
                record_answer(conn, session_id=1, condition="imitated", instrument="g", item="new", value=1)
            except StoreError as exc:
                print("error:", exc)
            ro, writable = open_existing(sys.argv[1])
            print("writable:", writable, "answers:", session_rows.answers_for(ro, 1))
            """,
            str(target),
        )
        assert done.returncode == 0, done.stderr
        lines = done.stdout.splitlines()
        assert "for writing: the file is read-only" in lines[0] and str(target) in lines[0]
        assert lines[1] == "writable: False answers: {('imitated', 'saved'): 3}"
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    again, writable = open_existing(db_path)
    assert writable and session_rows.answers_for(again, session_id) == {("imitated", "saved"): 3}
