"""PostgreSQL's own cases on the tests' real server: one clear line for each bad ``--db``, and a
station that loses the server pauses its session in one line and goes on once the server is back."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from study.definition.protocol import load_protocol
from study.session.manager import SessionPaused, SessionRunner
from study.session.registration import load_agents, register
from study.session.simulate import SimulatedParticipant
from study.store import round_rows, session_rows
from study.store.db import StoreError, open_db

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "session"))
from session_helpers import ROOT, write_protocol  # noqa: E402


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
    assert session_rows.session_for(conn, "SIM01")["status"] == "complete"
    assert session_rows.session_steps(conn, session.id).count("briefing") == 1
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
    from study.store.protocol_rows import add_protocol
    from study.store.session_rows import add_participant, record_answer, start_session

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
    assert session_rows.answers_for(station, sid) == {("a", "i"): 3}
    for statement in ("DELETE FROM answers", "DROP TABLE answers"):
        with pytest.raises(StoreError, match="the server's user may not do this"):
            station.execute(statement)
    station.close()
    postgres_server.drop(pg_url)
    postgres_server.admin("DROP ROLE station1")


# A station on the server, in its own process (paced_station.py), killed or cut off mid-round.
STATION = str(Path(__file__).with_name("paced_station.py"))
HARU = str(Path(sys.executable).with_name("haru"))
SEED = 1  # its paced round lasts about 17 s (1002 frames): every kill and loss below falls inside it
MAX_LOST = 60  # one second of play at 60 fps (the recorder hands frames over every 0.5 s)


def _station(url: str, protocol: Path) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, STATION, url, str(protocol), str(SEED)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=ROOT,
    )


def _until(child: subprocess.Popen, lines: list[str], want: str) -> None:
    """Read the station's lines into ``lines`` until one is ``want``."""
    while True:
        line = child.stdout.readline()
        assert line, f"the station ended before {want!r}: {child.communicate()[1][-3000:]}"
        lines.append(line.strip())
        if lines[-1] == want:
            return


def _acknowledged(lines: list[str]) -> dict[tuple[str, str], int]:
    return {(w[1], w[2]): int(w[3]) for w in (x.split() for x in lines) if w[0] == "A"}


def _handed(lines: list[str]) -> int:
    """Frames of the (last) paced round handed to the recorder."""
    start = max(i for i, x in enumerate(lines) if x.startswith("P "))
    return sum(x.startswith("F ") for x in lines[start:])


def _frames(conn, round_id: int) -> list[int]:
    rows = conn.execute("SELECT idx FROM frames WHERE round_id = ? ORDER BY idx", (round_id,))
    return [int(r[0]) for r in rows]


def _stamps(conn, sid: int) -> dict:
    """When each step and answer was stored: an answer asked again, or a step done twice, moves it."""
    steps = conn.execute("SELECT step, seq, done_at FROM session_steps WHERE session_id = ?", (sid,))
    answers = conn.execute(
        "SELECT condition, item, value, answered_at FROM answers WHERE session_id = ?", (sid,)
    )
    return {**{r[0]: tuple(r[1:]) for r in steps}, **{(r[0], r[1]): tuple(r[2:]) for r in answers}}


def read_sid(url: str) -> int:
    conn = open_db(url)
    try:
        return int(session_rows.session_for(conn, "SIM01")["id"])
    finally:
        conn.close()


def _resume_completes(url: str, protocol_path: Path, sid: int, kept: dict, cut: dict[int, int]) -> None:
    """``haru session resume`` completes the session: every step once, what was stored before unchanged.

    ``kept``: the stamps stored before (none may change); ``cut``: frames stored per cut round.
    """
    resumed = subprocess.run([HARU, "session", "resume", "SIM01", "--db", url], capture_output=True,
                             text=True, timeout=120, cwd=ROOT)  # fmt: skip
    assert resumed.returncode == 0, resumed.stderr
    from study.session.manager import plan

    protocol = load_protocol(protocol_path)
    conn = open_db(url)
    session = session_rows.session_for(conn, "SIM01")
    assert session["status"] == "complete"
    steps = session_rows.session_steps(conn, sid)
    expected = [s.key for s in plan(protocol, session["order"])]
    assert steps[0].startswith("registered:slot=") and steps[1:] == expected  # each once, in order
    person = SimulatedParticipant(protocol, session["seed"])
    want = {
        (c, item.id): person.answer(protocol.instrument, c, item.id)
        for c in session["order"]
        for section in protocol.instrument.sections
        for item in section.items
    }
    assert session_rows.answers_for(conn, sid) == want
    after = _stamps(conn, sid)
    assert {k: after[k] for k in kept} == kept  # no answer asked again, no step done again
    table = round_rows.rounds(conn)
    assert sorted(table[table["status"] == "complete"]["condition"]) == sorted(session["order"])
    interrupted = table[table["status"] == "interrupted"]
    assert sorted(interrupted["round_id"]) == sorted(cut)
    assert set(table["status"]) <= {"complete", "interrupted"}
    for round_id, frames in zip(table["round_id"], table["frames"], strict=True):
        stored = _frames(conn, int(round_id))
        assert stored == list(range(len(stored))) == list(range(int(frames)))
        if int(round_id) in cut:
            assert len(stored) == cut[int(round_id)], "a cut round's saved frames changed"
    conn.close()


@pytest.mark.slow
def test_a_station_killed_mid_round_loses_under_a_second_and_its_session_resumes_complete(pg_url, tmp_path):
    import random

    rng = random.Random()  # a fresh moment every run: the bound must hold at any moment
    protocol = write_protocol(tmp_path)
    conn = open_db(pg_url)
    cut: dict[int, int] = {}
    lost_per_kill, kept = [], {}
    for kill in range(3):  # the first station registers SIM01, the next ones reopen its session
        child = _station(pg_url, protocol)
        lines: list[str] = []
        try:
            _until(child, lines, "F 0")  # the second condition's round, in real time, after the answers
            time.sleep(rng.uniform(0.3, 3.0))
        finally:
            child.send_signal(signal.SIGKILL)
            rest, err = child.communicate(timeout=30)
        assert child.returncode == -signal.SIGKILL, err
        lines += rest.splitlines()
        assert not any(x.startswith("E ") for x in lines), "the round ended before the kill"
        sid = session_rows.session_for(conn, "SIM01")["id"]
        running = [int(r[0]) for r in conn.execute("SELECT id FROM rounds WHERE status = 'running'")]
        assert len(running) == 1, running  # the dead station's round (the earlier ones are recovered)
        stored = _frames(conn, running[0])
        assert stored == list(range(len(stored))), "frames must be a gap-free, duplicate-free prefix"
        lost = _handed(lines) - len(stored)
        assert 0 <= lost <= MAX_LOST, f"kill {kill} lost {lost} frames"
        lost_per_kill.append(lost)
        cut[running[0]] = len(stored)
        answers = session_rows.answers_for(conn, sid)
        assert all(answers.get(k) == v for k, v in _acknowledged(lines).items()), "an acknowledged answer"
        if kill == 0:
            kept = _stamps(conn, sid)
        else:
            assert _stamps(conn, sid) == kept  # the reopened session asked and stored nothing again
    conn.close()
    print(f"frames lost per kill on PostgreSQL: {lost_per_kill}")
    _resume_completes(pg_url, protocol, sid, kept, cut)


@pytest.mark.slow
def test_a_server_lost_mid_round_pauses_in_one_line_and_the_session_completes_once_back(
    postgres_server, pg_url, tmp_path
):
    protocol = write_protocol(tmp_path)
    conn = open_db(pg_url)
    child = _station(pg_url, protocol)
    lines: list[str] = []
    stopped = False
    try:
        _until(child, lines, "F 120")  # two seconds into the real-time round, frames committed
        round_id = int(conn.execute("SELECT id FROM rounds WHERE status = 'running'").fetchone()[0])
        saved = len(_frames(conn, round_id))  # committed before the loss: none of it may be lost
        handed = _handed(lines)
        postgres_server.stop()
        stopped = True
        out, err = child.communicate(timeout=60)
    finally:
        if child.poll() is None:
            child.kill()
            child.communicate()
        if stopped:
            postgres_server.start()
    lines += out.splitlines()
    assert child.returncode == 3, err
    assert [x.split()[2] for x in lines if x.startswith("E ")] == ["interrupted"], "ended before the loss"
    assert err.count("\n") == 1 and err.startswith("haru: paused: "), err
    assert "the PostgreSQL server cannot be reached" in err, err
    assert "SIM01's session is paused at round 1 of 1 with" in err and "nothing acknowledged was lost" in err
    assert err.rstrip().endswith(f"continue it with: haru session resume SIM01 --db {pg_url}"), err
    assert 0 <= handed - saved <= MAX_LOST, f"{handed - saved} frames were not yet committed"
    conn.close()  # dropped by the restart while idle; a new one to be plain about it
    conn = open_db(pg_url)
    sid = session_rows.session_for(conn, "SIM01")["id"]
    stored = _frames(conn, round_id)
    assert stored == list(range(len(stored))) and len(stored) >= saved, (saved, len(stored))
    answers = session_rows.answers_for(conn, sid)
    acknowledged = _acknowledged(lines)
    assert acknowledged and all(answers.get(k) == v for k, v in acknowledged.items())
    kept = _stamps(conn, sid)
    conn.close()
    _resume_completes(pg_url, protocol, sid, kept, {round_id: len(stored)})


@pytest.mark.slow
def test_connections_cut_mid_round_are_opened_again_and_the_round_goes_on(postgres_server, pg_url, tmp_path):
    """The server stays up and ends the station's connections (``pg_terminate_backend``), as a
    restart of a pooler or an administrator would: the next statement, which changes nothing by
    itself (``BEGIN``), is sent again on a new connection, so the round and the session go on
    with every frame once. Only a loss inside a transaction pauses (the test above)."""
    protocol = write_protocol(tmp_path)
    conn = open_db(pg_url)
    child = _station(pg_url, protocol)
    lines: list[str] = []
    try:
        _until(child, lines, "F 120")  # two seconds into the real-time round, frames committed
        round_id = int(conn.execute("SELECT id FROM rounds WHERE status = 'running'").fetchone()[0])
        gone = conn.execute(
            "SELECT pg_terminate_backend(pid) FROM pg_stat_activity WHERE datname = current_database() "
            "AND application_name = 'haru-study' AND pid <> pg_backend_pid()"
        ).fetchall()
        assert len(gone) == 2, gone  # the session's connection and its round writer's
        out, err = child.communicate(timeout=90)
    finally:
        if child.poll() is None:
            child.kill()
            child.communicate()
    lines += out.splitlines()
    if child.returncode == 3:  # rare: the cut came inside a flush's transaction (ms of each 0.5 s)
        assert err.count("\n") == 1 and err.startswith("haru: paused: "), err
        stored = _frames(conn, round_id)
        assert stored == list(range(len(stored))) and _handed(lines) - len(stored) <= MAX_LOST
        kept = _stamps(conn, session_rows.session_for(conn, "SIM01")["id"])
        conn.close()
        _resume_completes(pg_url, protocol, read_sid(pg_url), kept, {round_id: len(stored)})
        return
    assert child.returncode == 0, err
    assert [x.split()[2] for x in lines if x.startswith("E ")] == ["complete"], lines[-5:]
    sid = session_rows.session_for(conn, "SIM01")["id"]
    assert session_rows.session_for(conn, "SIM01")["status"] == "complete"
    assert _frames(conn, round_id) == list(range(_handed(lines)))  # every handed frame, once
    answers = session_rows.answers_for(conn, sid)
    acknowledged = _acknowledged(lines)
    assert acknowledged and all(answers.get(k) == v for k, v in acknowledged.items())
    steps = session_rows.session_steps(conn, sid)
    assert len(steps) == len(set(steps))  # no step twice
    conn.close()
