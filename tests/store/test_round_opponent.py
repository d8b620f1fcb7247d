"""Who played a round (issue 30): the participant or a watch round's scripted opponent, on both engines.

A database of schema version 4 holds a teaching session whose watch rounds were stored as the
participant's (``winner = 'human'``); version 6 records them as what they were: Haru against
the protocol's opponent. New rounds say who played from the start.
"""

from __future__ import annotations

import sqlite3
from pathlib import Path

import pytest
import yaml

from study.store import round_rows
from study.store.db import migrate, open_db
from study.store.round_rows import finish_round, start_round

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(params=["sqlite", "postgresql"])
def target(request, tmp_path: Path) -> str:
    if request.param == "sqlite":
        return str(tmp_path / "study.db")
    return request.getfixturevalue("pg_url")


def _version_4(target: str):
    """A connection to a new study at schema version 4 (nothing newer applied)."""
    if "://" in target:
        from study.store.postgres import connect

        conn = connect(target)
    else:
        conn = sqlite3.connect(target, isolation_level=None)
        conn.row_factory = sqlite3.Row
    assert migrate(conn, target=4) == [1, 2, 3, 4]
    return conn


def test_an_old_teaching_sessions_watch_rounds_migrate_to_haru_against_their_opponent(target):
    conn = _version_4(target)
    teach = yaml.safe_dump(yaml.safe_load((ROOT / "protocols" / "teach.yaml").read_text()))
    rows = [
        "INSERT INTO protocols (id, name, sha256, yaml_text, created_at) VALUES (1, 'teach', 'a', ?, 't')",
        "INSERT INTO protocols (id, name, sha256, yaml_text, created_at) VALUES (2, 'other', 'b', ?, 't')",
    ]
    conn.execute(rows[0], (teach,))
    conn.execute(rows[1], ("conditions: [{id: watching, role: play}]\n",))  # same id, not a watch role
    conn.execute("INSERT INTO participants VALUES ('P55', '{}', 't', 0, 't')")
    for sid, protocol in ((1, 1), (2, 2)):
        conn.execute(
            "INSERT INTO sessions (id, participant, protocol_id, condition_order, seed, status, simulated, "
            "created_at, updated_at) VALUES (?, 'P55', ?, '[]', 1, 'complete', 0, 't', 't')",
            (sid, protocol),
        )
    played = [  # (id, session, condition, haru, right, winner as version 4 stored it)
        (1, 1, "demonstration", 1, 2, "human"),
        (2, 1, "watching", 0, 2, "human"),
        (3, 1, "watching", 2, 1, "haru"),
        (4, 1, "final_test", 2, 2, "tie"),
        (5, 2, "watching", 0, 2, "human"),
    ]
    for rid, sid, cond, left, right, winner in played:
        conn.execute(
            "INSERT INTO rounds (id, session_id, condition, round_index, agent, score_left, score_right, "
            "winner, status, started_at) VALUES (?, ?, ?, 1, 'taught', ?, ?, ?, 'complete', 't')",
            (rid, sid, cond, left, right, winner),
        )
    conn.execute(
        "INSERT INTO feedback (round_id, frame, value, state, simulated, given_at) "
        "VALUES (2, 50, 0.1, ?, 0, 't')",
        (bytes(28),),
    )
    assert migrate(conn) == [5, 6]
    table = round_rows.rounds(conn).set_index("round_id")
    got = table[["opponent", "score_haru", "score_opponent", "winner"]].astype(object).values.tolist()
    assert got == [
        ["participant", 1, 2, "participant"],
        ["s1", 0, 2, "opponent"],
        ["s1", 2, 1, "haru"],
        ["participant", 2, 2, "tie"],
        ["participant", 0, 2, "participant"],  # a play condition that happens to be called watching
    ]
    assert table["score_human"].isna().tolist() == [False, True, True, False, False]
    labels = round_rows.feedback_events(conn)
    assert labels["press_frame"].tolist() == [50] and labels["credited_frame"].isna().all()  # not recorded
    conn.close()


def test_a_new_watch_round_records_its_opponent_and_winner(target):
    from study.store.protocol_rows import add_protocol
    from study.store.session_rows import add_participant, start_session

    conn = open_db(target)
    pid = add_protocol(conn, name="teach", yaml_text="name: teach\n")
    add_participant(conn, participant="SIM01", demographics={}, consent_time=None, simulated=True)
    sid = start_session(conn, participant="SIM01", protocol_id=pid, order=["a"], seed=1, simulated=True)
    common = dict(session_id=sid, condition="a", model_id=None, model_sha256=None, agent="s2")
    own = start_round(conn, round_index=1, **common)
    watched = start_round(conn, round_index=2, opponent="s1", **common)
    finish_round(conn, own, score_left=1, score_right=3, status="complete")
    finish_round(conn, watched, score_left=1, score_right=3, status="complete")
    table = round_rows.rounds(conn)
    assert table["winner"].tolist() == ["participant", "opponent"]
    assert table["opponent"].tolist() == ["participant", "s1"]
    assert table["score_human"].astype(object).tolist()[0] == 3 and table["score_human"].isna().tolist()[1]
    with pytest.raises(Exception, match="(?i)check"):
        conn.execute("UPDATE rounds SET winner = 'human' WHERE id = ?", (own,))
    conn.close()


def test_the_codebook_states_the_credit_rule_the_game_applies():
    """Issue 30, item 6: feedback.csv's credited frame is described by the rule ``play_match`` uses."""
    from study.game.feedback import CreditWindow
    from study.store.export import describe

    delay = CreditWindow().delay
    assert f"press_frame - {delay}" in describe("feedback", "credited_frame")
    assert "credited_frame" in describe("feedback", "haru_ball_x") and "not at the press" in describe(
        "feedback", "haru_ball_x"
    )


def test_db_check_counts_a_timed_watch_round_as_ended_not_capped(tmp_path: Path):
    """A watch round ends capped at its set time: ``db check --strict`` lists it as a watch round."""
    from study.store.check import check_db
    from study.store.protocol_rows import add_protocol
    from study.store.session_rows import add_participant, start_session

    conn = open_db(tmp_path / "s.db")
    pid = add_protocol(conn, name="teach", yaml_text="name: teach\n")
    add_participant(conn, participant="SIM01", demographics={}, consent_time=None, simulated=True)
    sid = start_session(conn, participant="SIM01", protocol_id=pid, order=["a"], seed=1, simulated=True)
    common = dict(session_id=sid, condition="a", model_id=None, model_sha256=None, agent="s2")
    watched = start_round(conn, round_index=1, opponent="s1", **common)
    own = start_round(conn, round_index=2, **common)
    for rid in (watched, own):
        finish_round(conn, rid, score_left=0, score_right=9, status="capped")
    report = check_db(conn, strict=True)
    assert report.capped == [own] and report.watched == [watched]
    assert report.problems[0] == "1 capped rounds (--strict)"  # (then: the session is unfinished)
    assert "capped rounds: 1 (round 2)" in report.lines()
    conn.close()
