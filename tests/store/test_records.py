"""The write API and its reads, on a real SQLite file."""

from __future__ import annotations

import numpy as np
import pytest

from study.store import model_rows, protocol_rows, round_rows, session_rows
from study.store.db import SCHEMA_VERSION, StoreError, open_db
from study.store.model_rows import add_curve_points, add_model, add_training_run
from study.store.protocol_rows import add_protocol
from study.store.round_rows import finish_round, start_round
from study.store.session_rows import (
    add_participant,
    log_step,
    record_answer,
    set_session_status,
    start_session,
)


def test_open_db_sets_wal_foreign_keys_busy_timeout_and_version(conn, db_path):
    assert conn.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    assert conn.execute("PRAGMA foreign_keys").fetchone()[0] == 1
    assert conn.execute("PRAGMA busy_timeout").fetchone()[0] == 30000
    assert conn.execute("PRAGMA user_version").fetchone()[0] == SCHEMA_VERSION
    versions = [r[0] for r in conn.execute("SELECT version FROM schema_migrations ORDER BY version")]
    assert versions == list(range(1, SCHEMA_VERSION + 1))
    again = open_db(db_path)  # opening again applies nothing twice
    assert again.execute("SELECT COUNT(*) FROM schema_migrations").fetchone()[0] == SCHEMA_VERSION
    again.close()


def test_protocol_is_stored_once_per_text(conn):
    a = add_protocol(conn, name="main", yaml_text="x: 1\n")
    assert add_protocol(conn, name="main again", yaml_text="x: 1\n") == a
    assert add_protocol(conn, name="main", yaml_text="x: 2\n") != a
    assert len(protocol_rows.protocols(conn)) == 2


def test_participants_are_pseudonymous_and_flagged(conn):
    with pytest.raises(StoreError, match="start with SIM"):
        add_participant(conn, participant="P001", demographics={}, consent_time=None, simulated=True)
    with pytest.raises(StoreError, match="start with SIM"):
        add_participant(conn, participant="SIM9", demographics={}, consent_time=None, simulated=False)
    with pytest.raises(StoreError, match="identifying"):
        add_participant(
            conn, participant="P001", demographics={"Name": "Ada"}, consent_time=None, simulated=False
        )
    add_participant(conn, participant="P001", demographics={"age": 30}, consent_time="t0", simulated=False)
    add_participant(
        conn, participant="P001", demographics={"hand": "left"}, consent_time=None, simulated=False
    )
    table = session_rows.participants(conn)
    assert table.to_dict("records") == [
        {"participant": "P001", "simulated": False, "consent_time": "t0", "demo_age": 30, "demo_hand": "left"}
    ]


def test_session_status_steps_and_lookup(conn, session_id):
    assert session_rows.session_for(conn, "nobody") is None
    info = session_rows.session_for(conn, "SIM001")
    assert info["id"] == session_id and info["order"] == ["imitated", "self_learned"]
    assert info["status"] == "registered" and info["simulated"] is True and info["seed"] == 7
    set_session_status(conn, session_id, "running")
    with pytest.raises(StoreError, match="not one of"):
        set_session_status(conn, session_id, "done")
    with pytest.raises(StoreError, match="no session 999"):
        set_session_status(conn, 999, "paused")
    for step in ("consent", "demographics", "round:imitated:0", "consent"):
        log_step(conn, session_id, step)
    assert session_rows.session_steps(conn, session_id) == ["consent", "demographics", "round:imitated:0"]
    set_session_status(conn, session_id, "complete")
    table = session_rows.sessions(conn)
    assert table.loc[0, "order"] == "imitated>self_learned"
    assert table.loc[0, "status"] == "complete" and isinstance(table.loc[0, "finished_at"], str)
    with pytest.raises(StoreError, match="add_participant first"):
        start_session(conn, participant="P404", protocol_id=None, order=["a"], seed=1, simulated=False)


def test_answers_commit_at_once_and_replace(conn, db_path, session_id):
    record_answer(
        conn, session_id=session_id, condition="imitated", instrument="godspeed", item="gs1", value=2
    )
    other = open_db(db_path)  # a second connection sees it: it is committed
    assert session_rows.answers_for(other, session_id) == {("imitated", "gs1"): 2}
    record_answer(
        conn, session_id=session_id, condition="imitated", instrument="godspeed", item="gs1", value=5
    )
    record_answer(
        conn, session_id=session_id, condition="self_learned", instrument="godspeed", item="gs1", value=1
    )
    assert session_rows.answers_for(other, session_id) == {("imitated", "gs1"): 5, ("self_learned", "gs1"): 1}
    assert session_rows.responses(other).values.tolist() == [
        ["SIM001", "imitated", "gs1", 5],
        ["SIM001", "self_learned", "gs1", 1],
    ]
    with pytest.raises(StoreError, match="must be an integer"):
        record_answer(conn, session_id=session_id, condition="imitated", instrument="g", item="x", value=2.5)
    with pytest.raises(StoreError, match="no session"):
        record_answer(conn, session_id=12345, condition="imitated", instrument="g", item="x", value=2)
    other.close()


def test_rounds_scores_and_winner(conn, session_id):
    ids = [
        start_round(
            conn,
            session_id=session_id,
            condition="imitated",
            round_index=i,
            model_id=None,
            model_sha256=None,
            agent="s1",
        )
        for i in range(3)
    ]
    finish_round(conn, ids[0], score_left=21, score_right=3, status="complete")
    finish_round(conn, ids[1], score_left=4, score_right=21, status="complete")
    finish_round(conn, ids[2], score_left=2, score_right=2, status="interrupted")
    table = round_rows.rounds(conn)
    assert table[["round", "score_haru", "score_human", "winner", "status"]].values.tolist() == [
        [0, 21, 3, "haru", "complete"],
        [1, 4, 21, "participant", "complete"],
        [2, 2, 2, "tie", "interrupted"],
    ]
    with pytest.raises(StoreError, match="not one of"):
        finish_round(conn, ids[0], score_left=1, score_right=0, status="running")
    with pytest.raises(StoreError, match="no round 77"):
        finish_round(conn, 77, score_left=1, score_right=0, status="complete")


def test_models_training_runs_and_curves(conn):
    with pytest.raises(StoreError, match="model kind 'dqn'"):
        add_model(conn, kind="dqn", path="m.zip", sha256="0" * 64, config={}, data={}, metrics={})
    model = add_model(
        conn, kind="gailhf", path="m.zip", sha256="ab" * 32, config={"lr": 3e-4}, data={"rounds": [1, 2]},
        metrics={"win_rate": np.float64(0.5)},
    )  # fmt: skip
    run = add_training_run(
        conn, model_id=model, method="gailhf", strategy="s1", seed=3, config={"steps": 100}
    )
    add_curve_points(conn, run, [(0, -21.0), (50, -10.5), (100, 3.0)])
    add_curve_points(conn, run, [(100, 4.0)])  # a step again replaces its value
    curve = model_rows.curves(conn)
    assert curve[["method", "strategy", "seed", "step", "episode_reward"]].values.tolist() == [
        ["gailhf", "s1", 3, 0, -21.0],
        ["gailhf", "s1", 3, 50, -10.5],
        ["gailhf", "s1", 3, 100, 4.0],
    ]
    assert model_rows.models(conn).loc[0, "metrics"] == '{"win_rate": 0.5}'
    with pytest.raises(StoreError, match="no training run 9"):
        add_curve_points(conn, 9, [(1, 1.0)])


def test_nested_writes_commit_together_or_not_at_all(conn, session_id):
    from study.store.db import write

    with pytest.raises(StoreError, match="no session"), write(conn):
        record_answer(conn, session_id=session_id, condition="imitated", instrument="g", item="a", value=1)
        record_answer(conn, session_id=404, condition="imitated", instrument="g", item="b", value=1)
    assert session_rows.answers_for(conn, session_id) == {}
    with write(conn):
        record_answer(conn, session_id=session_id, condition="imitated", instrument="g", item="a", value=1)
        record_answer(conn, session_id=session_id, condition="imitated", instrument="g", item="b", value=2)
    assert session_rows.answers_for(conn, session_id) == {("imitated", "a"): 1, ("imitated", "b"): 2}


def test_journal_mode_is_kept_in_the_file(tmp_path):
    path = tmp_path / "shared.db"
    open_db(path, journal="delete").close()
    later = open_db(path)  # a plain open keeps the study's choice
    assert later.execute("PRAGMA journal_mode").fetchone()[0] == "delete"
    later.close()
    with pytest.raises(StoreError, match="journal='fast'"):
        open_db(path, journal="fast")


def test_rounds_of_other_hosts_are_recovered_only_when_asked(conn, session_id):
    from study.store.check import check_db
    from study.store.round_rows import recover_interrupted

    round_id = start_round(
        conn,
        session_id=session_id,
        condition="imitated",
        round_index=0,
        model_id=None,
        model_sha256=None,
        agent="s1",
    )
    assert recover_interrupted(conn) == []  # this process is alive and writing it
    conn.execute("UPDATE rounds SET writer_host = 'station-2' WHERE id = ?", (round_id,))
    report = check_db(conn)
    assert report.running_elsewhere == [(round_id, "station-2")] and not report.problems
    assert any("running on host station-2" in line for line in report.lines())
    report = check_db(conn, other_hosts=True)
    assert report.recovered == [round_id] and report.problems
    assert round_rows.rounds(conn).loc[0, "status"] == "interrupted"
