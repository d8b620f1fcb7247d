"""The small reads of the store's table modules that the session asks for, and ``db.busy_timeout``."""

from __future__ import annotations

import os

from study.store import model_rows, protocol_rows, round_rows, session_rows
from study.store.db import busy_timeout
from study.store.model_rows import add_model
from study.store.protocol_rows import add_protocol
from study.store.round_rows import finish_round, start_round
from study.store.session_rows import add_participant, set_session_status, start_session

YAML = "conditions: [imitated, self_learned]\n"


def _round(conn, session_id: int, condition: str, sha: str | None) -> int:
    return start_round(
        conn,
        session_id=session_id,
        condition=condition,
        round_index=1,
        model_id=None,
        model_sha256=sha,
        agent="models/a.zip" if sha else "s1",
    )


def test_lookups_answer_the_session_layers_questions(conn, session_id):
    add_participant(conn, participant="P002", demographics={}, consent_time="t", simulated=False)
    other = start_session(
        conn,
        participant="P002",
        protocol_id=None,
        order=["self_learned", "imitated"],
        seed=1,
        simulated=False,
    )
    set_session_status(conn, other, "abandoned")
    assert session_rows.taken_orders(conn, "test", ("registered",)) == [("imitated", "self_learned")]
    assert session_rows.taken_orders(conn, "test", ("complete",)) == []
    assert session_rows.recent_participants(conn, 5) == ["P002", "SIM001"]
    assert session_rows.recent_participants(conn, 1) == ["P002"]
    assert session_rows.participant_ids(conn) == ["P002", "SIM001"]
    protocol = add_protocol(conn, name="test", yaml_text=YAML)  # the fixture's, stored once
    assert protocol_rows.stored_protocol(conn, protocol) == ("test", YAML)
    assert (
        protocol_rows.stored_protocol(conn, None) is None and protocol_rows.stored_protocol(conn, 99) is None
    )
    assert protocol_rows.protocol_texts(conn) == [("test", YAML)]

    played = _round(conn, session_id, "imitated", "ab12")
    _round(conn, session_id, "imitated", "ab12")
    running = _round(conn, session_id, "self_learned", None)
    finish_round(conn, played, score_left=1, score_right=0, status="stalled")
    assert round_rows.round_models(conn, session_id) == [("imitated", "ab12")]
    assert round_rows.round_state(conn, played) == {"status": "stalled", "score_left": 1, "score_right": 0}
    assert (
        round_rows.round_state(conn, running)["status"] == "running"
        and round_rows.round_state(conn, 99) is None
    )
    writers = round_rows.running_writers(conn, session_id)
    assert len(writers) == 2 and {pid for pid, _ in writers} == {os.getpid()}
    assert round_rows.running_writers(conn, other) == []

    assert model_rows.model_id_for(conn, "ab12") is None
    model = add_model(conn, kind="ppo", path="models/a.zip", sha256="ab12", config={}, data={}, metrics={})
    add_model(conn, kind="ppo", path="models/a2.zip", sha256="ab12", config={}, data={}, metrics={})
    assert model_rows.model_id_for(conn, "ab12") == model  # the first recorded

    outcomes = session_rows.session_outcomes(conn)
    assert [(o["participant"], o["order"], o["status"], o["protocol"], o["stalled"]) for o in outcomes] == [
        ("SIM001", ("imitated", "self_learned"), "registered", "test", 1),
        ("P002", ("self_learned", "imitated"), "abandoned", "?", 0),
    ]


def test_busy_timeout_is_brief_inside_the_block_and_restored_after(conn):
    with busy_timeout(conn, 1.0):
        assert conn.execute("PRAGMA busy_timeout").fetchone()[0] == 1000
    assert conn.execute("PRAGMA busy_timeout").fetchone()[0] == 30000
