"""Rounds that end stalled or capped: stored as such with their serves, listed by db check, never scores."""

from __future__ import annotations

import sqlite3

import pandas as pd
import pytest

from study.game.match import MatchConfig, Serve, play_match
from study.game.players import ScriptedConfig, Strategy1
from study.store import round_rows
from study.store.check import check_db
from study.store.db import SCHEMA_VERSION, StoreError, migrate, open_db
from study.store.export import export
from study.store.recorder import RoundRecorder
from study.store.round_rows import finish_round, start_round


class Never:
    """A player that never moves and never serves."""

    name = "never"
    simulated = True

    def reset(self) -> None: ...

    def act(self, state) -> int:
        return 0  # NOOP


class NoServe(Strategy1):
    """Strategy 1 that stops pressing FIRE after its first serve: it wins points but serves once."""

    name = "noserve"
    serve_source = "scripted"

    def reset(self) -> None:
        super().reset()
        self.frames = 0

    def act(self, state) -> int:
        self.frames += 1
        action = super().act(state)
        return 0 if action == 1 and self.frames > 400 else action


# Haru wins a point at frame 253, serves once (frame ~320), wins again and then never serves.
# Its player is seeded: an unseeded one drew its own reaction and serve delays, and once in a
# parallel run of the suite served no ball at all.
STALL = MatchConfig(points=3, seed=0, serve_stall_frames=120, point_stall_frames=600)


def _round(conn, session_id, index=1) -> int:
    return start_round(
        conn,
        session_id=session_id,
        condition="imitated",
        round_index=index,
        model_id=None,
        model_sha256=None,
        agent="noserve",
    )


@pytest.fixture(scope="module")
def stalled():
    """A real stalled match (headless Pong), played once for the module."""
    return play_match(NoServe(ScriptedConfig(seed=0)), Never(), config=STALL)


def test_a_stalled_match_is_stored_stalled_with_its_serves(conn, session_id):
    round_id = _round(conn, session_id)
    haru = NoServe(ScriptedConfig(seed=0))
    trajectory = play_match(haru, Never(), config=STALL, listeners=(RoundRecorder(conn, round_id),))
    assert trajectory.status == "stalled" and len(trajectory.serves) == 1 and trajectory.final_score == (2, 0)
    row = round_rows.rounds(conn).iloc[0]
    assert row["status"] == "stalled" and row["frames"] == len(trajectory)
    assert (row["score_haru"], row["score_human"]) == trajectory.final_score
    serves = round_rows.serves(conn)
    assert serves.columns.tolist() == ["participant", "round_id", "frame", "side", "delay_frames", "source"]
    assert [Serve(int(r.frame), r.side, int(r.delay_frames), r.source) for r in serves.itertuples()] == (
        trajectory.serves
    )
    assert set(serves["round_id"]) == {round_id} and set(serves["participant"]) == {"SIM001"}
    assert round_rows.serves(conn, round_ids=[round_id + 1]).empty


def test_a_recorder_that_failed_marks_a_stalled_round_interrupted(conn, session_id, stalled):
    round_id = _round(conn, session_id)
    recorder = RoundRecorder(conn, round_id, background=False)
    recorder.failed = True  # as after a failed frame write (disk full)
    recorder.on_end(stalled)
    assert round_rows.rounds(conn).loc[0, "status"] == "interrupted"
    assert round_rows.serves(conn).empty


def test_finish_round_takes_every_end_and_its_serves_in_one_transaction(conn, session_id):
    ids = [_round(conn, session_id, i) for i in range(4)]
    for rid, status in zip(ids, ("complete", "interrupted", "stalled", "capped"), strict=True):
        finish_round(conn, rid, score_left=1, score_right=0, status=status)
    assert round_rows.rounds(conn)["status"].tolist() == ["complete", "interrupted", "stalled", "capped"]
    extra = _round(conn, session_id, 5)
    with pytest.raises(StoreError, match="round status 'running' is not one of"):
        finish_round(conn, extra, score_left=0, score_right=0, status="running")
    twice = [Serve(10, "left", 30, "rule"), Serve(10, "right", 3, "human")]  # same frame: refused
    with pytest.raises(StoreError):
        finish_round(conn, extra, score_left=0, score_right=0, status="stalled", serves=twice)
    assert round_rows.rounds(conn).iloc[-1]["status"] == "running" and round_rows.serves(conn).empty


def test_db_check_lists_stalled_and_capped_rounds(conn, session_id):
    ids = [_round(conn, session_id, i) for i in range(4)]
    for rid, status in zip(ids, ("complete", "stalled", "capped", "stalled"), strict=True):
        finish_round(conn, rid, score_left=0, score_right=1, status=status)
    report = check_db(conn)
    assert report.stalled == [ids[1], ids[3]] and report.capped == [ids[2]] and not report.problems
    lines = report.lines()
    assert f"stalled rounds: 2 (rounds {ids[1]}, {ids[3]})" in lines  # a count, then the rounds named
    assert f"capped rounds: 1 (round {ids[2]})" in lines
    assert "rounds: 1 capped, 1 complete, 2 stalled" in lines
    strict = check_db(conn, strict=True)
    assert {"2 stalled rounds (--strict)", "1 capped rounds (--strict)"} <= set(strict.problems)


def test_export_writes_serves_and_documents_round_statuses(conn, session_id, stalled, tmp_path):
    round_id = _round(conn, session_id)
    finish_round(conn, round_id, score_left=1, score_right=0, status="stalled", serves=stalled.serves)
    export(conn, tmp_path / "out", parquet=False)
    serves = pd.read_csv(tmp_path / "out" / "serves.csv")
    assert len(serves) == len(stalled.serves) and set(serves["round_id"]) == {round_id}
    book = (tmp_path / "out" / "codebook.md").read_text()
    assert "## serves.csv" in book and "`delay_frames`" in book
    assert all(word in book for word in ("stalled (ended for lack of progress", "capped (stopped"))
    assert pd.read_csv(tmp_path / "out" / "rounds.csv")["status"].tolist() == ["stalled"]


def _version_2(path) -> dict[str, list[tuple]]:
    """A study database at schema version 2 with a row in every table; its rows per table."""
    conn = sqlite3.connect(path, isolation_level=None)
    conn.execute("PRAGMA journal_mode = WAL")
    conn.execute("PRAGMA foreign_keys = ON")
    assert migrate(conn, target=2) == [1, 2]
    conn.executescript(
        """
        BEGIN;
        INSERT INTO protocols VALUES (1, 'user_study', 'abc', 'conditions: []', 't');
        INSERT INTO participants VALUES ('P001', '{"age": 40}', '2026-01-05T10:00:00+00:00', 0, 't');
        INSERT INTO sessions
            VALUES (1, 'P001', 1, '["self_learned", "imitated"]', 11, 'paused', 0, 't', 't', NULL);
        INSERT INTO session_steps VALUES (1, 'briefing', 1, 't');
        INSERT INTO models VALUES (1, 'ppo', 'm.zip', 'beef', '{}', '{}', '{}', 't');
        INSERT INTO rounds VALUES
            (1, 1, 'self_learned', 1, 'm.zip', 1, 'beef', 21, 9, 'haru', 'complete', 't', 't', 7, 'h', 's'),
            (2, 1, 'self_learned', 2, 'm.zip', 1, 'beef', 3, 5, 'human', 'interrupted', 't', 't', 7, 'h', ''),
            (3, 1, 'imitated', 1, 's1', NULL, NULL, 0, 0, NULL, 'running', 't', NULL, 8, 'h', NULL);
        INSERT INTO frames VALUES (1, 0, 0.0, zeroblob(28), zeroblob(28), 0, 1, 0.0, 0.0, 0, 0),
            (1, 1, 0.1, zeroblob(28), zeroblob(28), 2, 3, 1.0, -1.0, 1, 0),
            (2, 0, 0.0, zeroblob(28), zeroblob(28), 1, 0, 0.0, 0.0, 3, 5);
        INSERT INTO feedback VALUES (1, 1, 1, 0.1, zeroblob(28), 0, 't'),
            (2, 2, 0, -0.1, zeroblob(28), 1, 't');
        INSERT INTO answers VALUES (1, 'self_learned', 'godspeed', 'gs1', 4, 't');
        INSERT INTO training_runs VALUES (1, 1, 'ppo', 's1', 0, '{}', 't');
        INSERT INTO curve_points VALUES (1, 100, 0.5);
        COMMIT;
        """
    )
    conn.execute("PRAGMA foreign_keys = OFF")  # a row left referring to a missing round, as old code could
    conn.execute("INSERT INTO feedback VALUES (3, 99, 0, 0.1, zeroblob(28), 0, 't')")
    tables = [r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type = 'table'")]
    rows = {t: conn.execute(f"SELECT * FROM {t} ORDER BY 1, 2").fetchall() for t in tables}
    conn.close()
    return rows


def test_version_2_database_migrates_keeping_every_row(db_path):
    before = _version_2(db_path)
    conn = open_db(db_path)
    assert conn.execute("PRAGMA user_version").fetchone()[0] == SCHEMA_VERSION == 6
    assert conn.execute("PRAGMA foreign_keys").fetchone()[0] == 1  # back on after the rebuild
    for table, rows in before.items():
        if table != "schema_migrations":
            now = [tuple(r)[: len(rows[0])] for r in conn.execute(f"SELECT * FROM {table} ORDER BY 1, 2")]
            if table == "rounds":  # version 6 names the right paddle's win for who played it
                rows = [tuple("participant" if v == "human" else v for v in r) for r in rows]
            assert now == rows, table
    assert [tuple(r) for r in conn.execute("PRAGMA foreign_key_check")] == [("feedback", 3, "rounds", 0)]
    assert conn.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    indexes = {r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type = 'index'")}
    assert {"rounds_session", "rounds_status", "sessions_participant", "feedback_round"} <= indexes
    conn.execute("UPDATE rounds SET status = 'stalled' WHERE id = 3")  # the new statuses are allowed
    conn.execute("UPDATE rounds SET status = 'capped' WHERE id = 3")
    with pytest.raises(sqlite3.IntegrityError, match="CHECK"):
        conn.execute("UPDATE rounds SET status = 'lost' WHERE id = 3")
    with pytest.raises(sqlite3.IntegrityError, match="FOREIGN KEY"):
        conn.execute("INSERT INTO serves VALUES (42, 10, 'left', 30, 'rule')")
    with pytest.raises(sqlite3.IntegrityError, match="FOREIGN KEY"):
        conn.execute("DELETE FROM rounds WHERE id = 1")  # frames still refer to the rebuilt table
    assert round_rows.rounds(conn)["status"].tolist() == ["complete", "interrupted", "capped"]
    conn.close()
