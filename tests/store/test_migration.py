"""A database made by the previous schema version is migrated in place, losing nothing."""

from __future__ import annotations

import sqlite3

from study.store import read
from study.store.db import SCHEMA_VERSION, migrate, open_db
from study.store.records import recover_interrupted


def _version_1(path) -> None:
    """A study database as schema version 1 wrote it, with a round cut off mid-play."""
    conn = sqlite3.connect(path, isolation_level=None)
    conn.execute("PRAGMA journal_mode = WAL")
    assert migrate(conn, target=1) == [1]
    conn.executescript(
        """
        BEGIN;
        INSERT INTO participants VALUES ('P001', '{"age": 40}', '2026-01-05T10:00:00+00:00', 0, 't');
        INSERT INTO sessions
            VALUES (1, 'P001', NULL, '["self_learned", "imitated"]', 11, 'paused', 0, 't', 't', NULL);
        INSERT INTO rounds
            VALUES (1, 1, 'self_learned', 0, 's1', NULL, NULL, 21, 9, 'haru', 'complete', 't', 't');
        INSERT INTO rounds
            VALUES (2, 1, 'imitated', 0, 's1', NULL, NULL, 3, 5, NULL, 'running', 't', NULL);
        INSERT INTO frames VALUES (2, 0, 0.0, zeroblob(28), zeroblob(28), 0, 1, 0.0, 0.0, 3, 5);
        INSERT INTO answers VALUES (1, 'self_learned', 'godspeed', 'gs1', 4, 't');
        COMMIT;
        """
    )
    assert conn.execute("PRAGMA user_version").fetchone()[0] == 1
    conn.close()


def test_version_1_database_migrates_and_keeps_its_data(db_path):
    _version_1(db_path)
    conn = open_db(db_path)
    assert conn.execute("PRAGMA user_version").fetchone()[0] == SCHEMA_VERSION == 3
    names = [tuple(r) for r in conn.execute("SELECT version, name FROM schema_migrations ORDER BY version")]
    assert names == [
        (1, "initial schema"),
        (2, "rounds record their writer process"),
        (3, "rounds may end stalled or capped; serves"),
    ]
    columns = {r[1] for r in conn.execute("PRAGMA table_info(rounds)")}
    assert {"writer_pid", "writer_host", "writer_start"} <= columns
    assert read.responses(conn).values.tolist() == [["P001", "self_learned", "gs1", 4]]
    assert read.sessions(conn).loc[0, "order"] == "self_learned>imitated"
    assert read.demonstrations(conn)[1].tolist() == [1]
    # The round version 1 left running has no writer on record: it cannot be alive.
    assert recover_interrupted(conn) == [2]
    table = read.rounds(conn)
    assert table[["status", "winner", "score_human"]].values.tolist() == [
        ["complete", "haru", 9],
        ["interrupted", "human", 5],
    ]
    assert conn.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    conn.close()
    again = open_db(db_path)  # a second open migrates nothing
    assert again.execute("SELECT COUNT(*) FROM schema_migrations").fetchone()[0] == SCHEMA_VERSION
