"""PostgreSQL's own cases on the tests' real server: one clear line for each bad ``--db``, and a
station that loses the server pauses its session in one line and goes on once the server is back."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from study.definition.protocol import load_protocol
from study.session.manager import SessionPaused, SessionRunner
from study.session.registration import load_agents, register
from study.session.simulate import SimulatedParticipant
from study.store import read
from study.store.db import StoreError, open_db

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "session"))
from session_helpers import write_protocol  # noqa: E402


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


def test_every_bad_url_login_or_server_is_one_line_saying_how_to_fix_it(
    postgres_server, pg_url, monkeypatch, capsys, tmp_path
):
    port = postgres_server.port
    free = postgres_server.url("nothing").replace(f":{port}/", ":1/")  # nothing listens on port 1
    cases = [
        (f"postgresql://haru:secret@127.0.0.1:{port}/x", "holds a password: never put it in --db"),
        (f"postgresql://haru@127.0.0.1:{port}", "names no database"),
        ("postgresql://haru@127.0.0.1:port/x", "give --db as postgresql://user@host:port/dbname"),
        (free, "the PostgreSQL server cannot be reached (Connection refused"),
        (postgres_server.url("nothing"), 'database "nothing" does not exist; create it first'),
        (pg_url.replace("//haru@", "//nobody@"), "put the user's password in ~/.pgpass"),
        (pg_url, "holds no haru study yet; start one there"),
    ]
    for url, want in cases:
        code, out, err = _haru(monkeypatch, capsys, "db", "check", "--db", url)
        assert code == 2 and err.count("\n") == 1 and want in err, (url, out, err)
        assert "secret" not in err
    monkeypatch.setenv("PGPASSFILE", str(tmp_path / "none"))
    monkeypatch.setenv("PGPASSWORD", "wrong")
    with pytest.raises(StoreError, match='password authentication failed for user "haru"'):
        open_db(pg_url)


def test_a_lost_server_pauses_the_session_in_one_line_and_it_goes_on_once_the_server_is_back(
    postgres_server, pg_url, tmp_path
):
    protocol = load_protocol(write_protocol(tmp_path))
    agents = load_agents(protocol)
    conn = open_db(pg_url)
    session = register(conn, protocol, SimulatedParticipant(protocol, 1), "SIM01", seed=1, agents=agents)

    class ServerGoesAway(SimulatedParticipant):
        def show(self, title: str, text: str) -> None:
            if title == "Welcome":  # the server stops while the briefing is read
                postgres_server.stop()

    try:
        with pytest.raises(SessionPaused) as caught:
            SessionRunner(conn, session, protocol, ServerGoesAway(protocol, 1), agents).run()
    finally:
        postgres_server.start()
    text = str(caught.value)
    assert "\n" not in text and "the PostgreSQL server cannot be reached" in text, text
    assert "SIM01's session is paused at briefing; nothing acknowledged was lost" in text, text
    assert text.endswith(f"continue it with: haru session resume SIM01 --db {pg_url}"), text
    # The same connection object opens itself again: the session goes on where it stopped.
    SessionRunner(conn, session, protocol, SimulatedParticipant(protocol, 1), agents).run()
    assert read.session_for(conn, "SIM01")["status"] == "complete"
    assert read.session_steps(conn, session.id).count("briefing") == 1
    conn.close()


# The station role of the README's PostgreSQL section, granted by the study's owner (haru here).
STATION_GRANTS = [
    "CREATE ROLE station1 LOGIN PASSWORD '{password}'",
    "GRANT CONNECT ON DATABASE {dbname} TO station1",
    "GRANT USAGE ON SCHEMA public TO station1",
    "GRANT SELECT, INSERT, UPDATE ON ALL TABLES IN SCHEMA public TO station1",
    "GRANT USAGE ON ALL SEQUENCES IN SCHEMA public TO station1",
]


def test_a_station_role_writes_a_session_but_cannot_delete_or_change_the_schema(postgres_server, pg_url):
    from study.store.records import add_participant, add_protocol, record_answer, start_session

    open_db(pg_url).close()  # the owner creates the schema
    dbname = pg_url.rsplit("/", 1)[1]
    for statement in STATION_GRANTS:
        text = statement.format(password=postgres_server.password, dbname=dbname)
        postgres_server.admin(text, dbname=dbname)
    with postgres_server.pgpass.open("a") as fh:
        fh.write(f"127.0.0.1:{postgres_server.port}:*:station1:{postgres_server.password}\n")
    station = open_db(pg_url.replace("//haru@", "//station1@"))
    protocol = add_protocol(station, name="main", yaml_text="x: 1\n")
    add_participant(station, participant="SIM01", demographics={}, consent_time=None, simulated=True)
    sid = start_session(station, participant="SIM01", protocol_id=protocol, order=["a", "b"], seed=1,
                        simulated=True)  # fmt: skip
    record_answer(station, session_id=sid, condition="a", instrument="q", item="i", value=2)
    record_answer(station, session_id=sid, condition="a", instrument="q", item="i", value=3)
    assert read.answers_for(station, sid) == {("a", "i"): 3}
    for statement in ("DELETE FROM answers", "DROP TABLE answers"):
        with pytest.raises(StoreError, match="the server's user may not do this"):
            station.execute(statement)
    station.close()
    postgres_server.drop(pg_url)
    postgres_server.admin("DROP ROLE station1")
