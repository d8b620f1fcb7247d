"""A database made by the previous schema version is migrated in place, losing nothing."""

from __future__ import annotations

import json
import sqlite3

import pytest

from study.store import round_rows, session_rows
from study.store.check import check_db
from study.store.db import SCHEMA_VERSION, StoreError, migrate, open_db
from study.store.export import export
from study.store.round_rows import recover_interrupted
from study.store.session_rows import add_agents, log_step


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
    assert conn.execute("PRAGMA user_version").fetchone()[0] == SCHEMA_VERSION == 6
    names = [tuple(r) for r in conn.execute("SELECT version, name FROM schema_migrations ORDER BY version")]
    assert names == [
        (1, "initial schema"),
        (2, "rounds record their writer process"),
        (3, "rounds may end stalled or capped; serves"),
        (4, "registered agents in their own table"),
        (5, "the study's identity; learner errors"),
        (6, "rounds record their opponent; winner participant or opponent; feedback's credited frame"),
    ]
    columns = {r[1] for r in conn.execute("PRAGMA table_info(rounds)")}
    assert {"writer_pid", "writer_host", "writer_start"} <= columns
    assert session_rows.responses(conn).values.tolist() == [["P001", "self_learned", "gs1", 4]]
    assert session_rows.sessions(conn).loc[0, "order"] == "self_learned>imitated"
    assert round_rows.demonstrations(conn)[1].tolist() == [1]
    # The round version 1 left running has no writer on record: it cannot be alive.
    assert recover_interrupted(conn) == [2]
    table = round_rows.rounds(conn)
    assert table[["status", "winner", "score_human"]].values.tolist() == [
        ["complete", "haru", 9],
        ["interrupted", "participant", 5],
    ]
    assert conn.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    conn.close()
    again = open_db(db_path)  # a second open migrates nothing
    assert again.execute("SELECT COUNT(*) FROM schema_migrations").fetchone()[0] == SCHEMA_VERSION


# Sessions as version 3 kept their agents: one ``agents=`` step of JSON (an older haru's absolute
# path in session 1, a scripted player without sha256 in session 2).
OLD_AGENTS = {
    1: {
        "imitated": {"path": "/home/alice/study/models/a.zip", "sha256": "aa11"},
        "self_learned": {"path": "models/b.zip", "sha256": "bb22"},
    },
    2: {"imitated": {"path": "s1", "sha256": None}, "self_learned": {"path": "s2", "sha256": None}},
}


def _version_3(path) -> list[tuple]:
    """A version 3 database whose sessions keep their agents as steps; every row of session_steps."""
    conn = sqlite3.connect(path, isolation_level=None)
    assert migrate(conn, target=3) == [1, 2, 3]
    conn.execute("BEGIN")
    conn.execute("INSERT INTO protocols VALUES (1, 'p', 'abc', 'conditions: []', 't')")
    for sid, participant in ((1, "P001"), (2, "SIM01"), (3, "P002")):
        conn.execute(f"INSERT INTO participants VALUES ('{participant}', '{{}}', NULL, {int(sid == 2)}, 't')")
        order = json.dumps(["imitated", "self_learned"])
        conn.execute(
            "INSERT INTO sessions VALUES (?, ?, 1, ?, 5, 'paused', ?, 't', 't', NULL)",
            (sid, participant, order, int(sid == 2)),
        )
        conn.execute("INSERT INTO session_steps VALUES (?, 'registered:slot=0', 1, 't1')", (sid,))
        if sid in OLD_AGENTS:
            step = "agents=" + json.dumps(OLD_AGENTS[sid], sort_keys=True)
            conn.execute("INSERT INTO session_steps VALUES (?, ?, 2, ?)", (sid, step, f"t2-{sid}"))
        else:  # a damaged record is left where it is, never lost
            conn.execute("INSERT INTO session_steps VALUES (3, 'agents={not json', 2, 't2')")
        conn.execute("INSERT INTO session_steps VALUES (?, 'briefing', 3, 't3')", (sid,))
    conn.execute("COMMIT")
    rows = conn.execute("SELECT * FROM session_steps ORDER BY 1, 3").fetchall()
    conn.close()
    return rows


def test_version_3_agents_steps_move_into_the_agents_table(db_path, tmp_path):
    before = _version_3(db_path)
    conn = open_db(db_path)
    assert conn.execute("PRAGMA user_version").fetchone()[0] == SCHEMA_VERSION == 6
    for sid, agents in OLD_AGENTS.items():
        assert session_rows.agents_for(conn, sid) == agents
        assert session_rows.session_steps(conn, sid) == ["registered:slot=0", "briefing"]
    assert session_rows.agents_for(conn, 3) is None
    assert session_rows.session_steps(conn, 3) == ["registered:slot=0", "agents={not json", "briefing"]
    moved = [tuple(r) for r in conn.execute("SELECT * FROM session_steps ORDER BY 1, 3")]
    assert moved == [tuple(r) for r in before if not (r[1].startswith("agents=") and r[0] in OLD_AGENTS)]
    times = {tuple(r) for r in conn.execute("SELECT session_id, registered_at FROM agents")}
    assert times == {(1, "t2-1"), (2, "t2-2")}  # the step's time is kept
    log_step(conn, 1, "1:imitated:intro")  # numbered after the last step, never beside one
    assert session_rows.session_steps(conn, 1)[-1] == "1:imitated:intro"
    report = check_db(conn)
    assert report.problems == [] and report.counts["agents"] == 4
    export(conn, tmp_path / "out", parquet=False)
    exported = (tmp_path / "out" / "agents.csv").read_text().splitlines()
    assert exported[0] == "participant,session_id,condition,path,sha256,registered_at" and len(exported) == 5
    conn.close()


def test_agents_are_stored_per_condition_and_replaced_again(conn, session_id):
    assert session_rows.agents_for(conn, session_id) is None
    add_agents(
        conn,
        session_id,
        {
            "imitated": {"path": "models/a.zip", "sha256": "ab"},
            "self_learned": {"path": "s1", "sha256": None},
        },
    )
    add_agents(conn, session_id, {"imitated": {"path": "models/c.zip", "sha256": "cd"}})
    assert session_rows.agents_for(conn, session_id) == {
        "imitated": {"path": "models/c.zip", "sha256": "cd"},
        "self_learned": {"path": "s1", "sha256": None},
    }
    assert session_rows.agents(conn)[["participant", "condition", "path"]].values.tolist() == [
        ["SIM001", "imitated", "models/c.zip"],
        ["SIM001", "self_learned", "s1"],
    ]
    with pytest.raises(StoreError, match="no session 99"):
        add_agents(conn, 99, {"imitated": {"path": "s1", "sha256": None}})
    with pytest.raises(StoreError, match="has no path"):
        add_agents(conn, session_id, {"imitated": {"path": "", "sha256": None}})
