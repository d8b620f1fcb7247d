"""What the experimenter reads when the session stops: a locked or full store pauses it and says how
to go on; a pause before registration says nothing was stored; every resume hint names --db."""

from __future__ import annotations

import io
import sqlite3
import sys
from pathlib import Path

import pytest
from session_helpers import write_protocol

from study.definition.protocol import load_protocol
from study.session.manager import SessionPaused, SessionRunner
from study.session.registration import load_agents, register
from study.session.simulate import SimulatedParticipant
from study.store import protocol_rows, session_rows
from study.store.db import explain, now, open_db


def _haru(monkeypatch, capsys, *args: str) -> tuple[int, str, str]:
    from study.cli import main

    monkeypatch.setattr(sys, "argv", ["haru", *args])
    capsys.readouterr()
    try:
        main()
        code = 0
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else 1
    out = capsys.readouterr()
    return code, out.out, out.err


def _start(tmp_path: Path, person_class=SimulatedParticipant, *, busy_timeout: float = 30.0):
    protocol = load_protocol(write_protocol(tmp_path))
    agents = load_agents(protocol)
    db = tmp_path / "study.db"
    conn = open_db(db, busy_timeout=busy_timeout)
    person = person_class(protocol, 1)
    session = register(conn, protocol, person, "SIM01", seed=1, agents=agents)
    return conn, db, protocol, agents, person, session


def _says_paused_and_how_to_resume(text: str, db: Path, what: str) -> None:
    assert "\n" not in text
    assert what in text, text
    assert "SIM01's session is paused at" in text and "nothing acknowledged was lost" in text, text
    assert text.endswith(f"continue it with: haru session resume SIM01 --db {db.resolve()}"), text


def test_a_database_locked_by_another_process_pauses_the_session_and_says_how_to_resume(tmp_path: Path):
    other = sqlite3.connect(tmp_path / "study.db", isolation_level=None)

    class LockedAfterTheBriefing(SimulatedParticipant):
        def show(self, title: str, text: str) -> None:
            if title == "Welcome":  # another process takes the write lock while the briefing is read
                other.execute("BEGIN IMMEDIATE")

    conn, db, protocol, agents, _, session = _start(tmp_path, LockedAfterTheBriefing, busy_timeout=0.2)
    with pytest.raises(SessionPaused) as caught:
        SessionRunner(conn, session, protocol, LockedAfterTheBriefing(protocol, 1), agents).run()
    _says_paused_and_how_to_resume(str(caught.value), db, "stayed locked by another process")
    assert "paused at briefing" in str(caught.value)
    other.execute("ROLLBACK")
    other.close()
    SessionRunner(conn, session, protocol, SimulatedParticipant(protocol, 1), agents).run()
    assert session_rows.session_for(conn, "SIM01")["status"] == "complete"


def test_a_full_disk_pauses_the_session_and_says_how_to_resume(tmp_path: Path, monkeypatch):
    conn, db, protocol, agents, person, session = _start(tmp_path)
    log_step = session_rows.log_step

    def full_at_the_first_round(conn, session_id, step):
        if ":round:" in step:
            raise explain(sqlite3.OperationalError("database or disk is full"), str(db), "cannot write to")
        return log_step(conn, session_id, step)

    monkeypatch.setattr(session_rows, "log_step", full_at_the_first_round)
    with pytest.raises(SessionPaused) as caught:
        SessionRunner(conn, session, protocol, person, agents).run()
    _says_paused_and_how_to_resume(str(caught.value), db, "the disk (or the database's size limit) is full")
    assert session_rows.session_for(conn, "SIM01")["status"] == "paused"
    monkeypatch.setattr(session_rows, "log_step", log_step)
    SessionRunner(conn, session, protocol, SimulatedParticipant(protocol, 1), agents).run()
    assert session_rows.session_for(conn, "SIM01")["status"] == "complete"


def test_pausing_at_consent_says_nothing_was_stored_and_how_to_register_again(
    tmp_path: Path, monkeypatch, capsys
):
    protocol = write_protocol(tmp_path)
    db = tmp_path / "study.db"
    monkeypatch.setattr(sys, "stdin", io.StringIO(""))  # the input closes at the consent question
    code, out, err = _haru(
        monkeypatch,
        capsys,
        "session",
        "run",
        "--protocol",
        str(protocol),
        "--participant",
        "P07",
        "--db",
        str(db),
    )
    assert code == 3, out + err
    assert err.count("\n") == 1 and "Consent" in out, (out, err)
    assert "nothing was stored" in err and "resume" not in err, err
    assert err.rstrip().endswith(f"haru session run --protocol {protocol} --participant P07 --db {db}"), err
    conn = open_db(db)
    assert session_rows.session_for(conn, "P07") is None
    assert conn.execute("SELECT COUNT(*) FROM participants").fetchone()[0] == 0


def test_the_hint_for_a_participant_who_already_has_a_session_names_the_database(
    tmp_path: Path, monkeypatch, capsys
):
    protocol = write_protocol(tmp_path)
    db = tmp_path / "other folder.db"
    conn = open_db(db)
    pid = protocol_rows.add_protocol(conn, name="user_study", yaml_text="x: 1\n")
    session_rows.add_participant(
        conn, participant="P07", demographics={}, consent_time=now(), simulated=False
    )
    session_rows.start_session(
        conn, participant="P07", protocol_id=pid, order=["imitated", "self_learned"], seed=1, simulated=False
    )
    conn.close()
    code, out, err = _haru(
        monkeypatch,
        capsys,
        "session",
        "run",
        "--protocol",
        str(protocol),
        "--participant",
        "P07",
        "--db",
        str(db),
    )
    assert code == 2 and err.count("\n") == 1, (out, err)
    assert err.rstrip().endswith(f"continue it with: haru session resume P07 --db '{db}'"), err
