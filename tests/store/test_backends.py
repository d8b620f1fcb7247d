"""The store on both backends: a SQLite file and a real PostgreSQL server (``pg_server``).

The tests that matter for a second engine run on each: the schema and its migrations,
records written and read back, counterbalancing slots and participant ids under several
stations at once, ``db check``, and ``haru db copy`` both ways with exports that come out
byte-identical. The rest of the store's suite (locks, damaged files, kills) is SQLite's own.
"""

from __future__ import annotations

import filecmp
import sqlite3
import subprocess
import sys
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from study.game.match import Frame, Serve, Trajectory
from study.store import model_rows, protocol_rows, round_rows, session_rows, shared
from study.store.check import check_db
from study.store.copy import copy_study
from study.store.db import SCHEMA_VERSION, StoreError, open_db, write
from study.store.export import export
from study.store.model_rows import add_curve_points, add_model, add_training_run
from study.store.protocol_rows import add_protocol
from study.store.recorder import RoundRecorder
from study.store.round_rows import start_round
from study.store.session_rows import add_agents, add_participant, log_step, record_answer, start_session

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
sys.path.insert(0, str(ROOT / "tests" / "session"))
from session_helpers import write_protocol  # noqa: E402


@pytest.fixture(params=["sqlite", "postgresql"])
def target(request, tmp_path: Path) -> str:
    """A new study's ``--db``: a file, or an empty database on the tests' server."""
    if request.param == "sqlite":
        return str(tmp_path / "study.db")
    return request.getfixturevalue("pg_url")


# db check hashes every recorded model file: the fake model these tests record is missing.
MISSING_M_ZIP = "model 1 file m.zip is missing; restore it from a backup (sha256 efefefefefef)"


def _columns(conn, table: str) -> list[str]:
    return [d[0] for d in conn.execute(f'SELECT * FROM "{table}" WHERE 1 = 0').description]


def test_each_backend_module_is_a_backend():
    """Both engines provide every member of ``backend.Backend``, with its keyword arguments."""
    import inspect

    from study.store import backend, postgres, sqlite

    protocol = backend.Backend
    members = set(protocol.__annotations__) | {n for n in vars(protocol) if not n.startswith("_")}
    for module in (sqlite, postgres):
        missing = sorted(n for n in members if not hasattr(module, n))
        assert not missing, (module.__name__, missing)
        for name in members - set(protocol.__annotations__):
            wanted = inspect.signature(getattr(protocol, name)).parameters.values()
            keywords = {p.name for p in wanted if p.kind is p.KEYWORD_ONLY}
            given = set(inspect.signature(getattr(module, name)).parameters)
            assert keywords <= given, (module.__name__, name, keywords - given)
        assert module.NAME in ("sqlite", "postgresql") and len(module.MIGRATIONS) == SCHEMA_VERSION


def test_the_schema_and_its_migrations_are_the_same_on_both(target, tmp_path):
    conn = open_db(target)
    rows = [tuple(r) for r in conn.execute("SELECT version, name FROM schema_migrations ORDER BY version")]
    assert [v for v, _ in rows] == list(range(1, SCHEMA_VERSION + 1))
    reference = open_db(tmp_path / "reference.db")
    assert rows == [tuple(r) for r in reference.execute("SELECT version, name FROM schema_migrations")]
    assert shared.table_counts(conn).keys() == shared.table_counts(reference).keys()
    for table in shared.table_counts(reference):
        assert _columns(conn, table) == _columns(reference, table), table
    conn.close()
    again = open_db(target)  # opening again applies nothing twice
    assert again.execute("SELECT COUNT(*) FROM schema_migrations").fetchone()[0] == SCHEMA_VERSION
    again.close()


def _study(conn) -> dict:
    """Every kind of record, written through the store's API; what was written."""
    protocol = add_protocol(conn, name="main", yaml_text="name: main\n% 100?\n")
    assert add_protocol(conn, name="again", yaml_text="name: main\n% 100?\n") == protocol
    add_participant(conn, participant="P001", demographics={"age": 27}, consent_time="t0", simulated=False)
    add_participant(conn, participant="SIM02", demographics={}, consent_time=None, simulated=True)
    sessions = {}
    for k, pid in enumerate(("P001", "SIM02")):
        sid = start_session(
            conn, participant=pid, protocol_id=protocol, order=["imitated", "self_learned"], seed=k,
            simulated=pid.startswith("SIM"),
        )  # fmt: skip
        sessions[pid] = sid
        for step in ("consent", "demographics", "consent"):
            log_step(conn, sid, step)
        add_agents(conn, sid, {"imitated": {"path": "models/a.zip", "sha256": "ab" * 32}})
        add_agents(conn, sid, {"imitated": {"path": "models/b.zip", "sha256": "cd" * 32}, "self_learned":
                               {"path": "s2", "sha256": None}})  # fmt: skip
        for item, value in (("q1", 3), ("q2", 5), ("q1", 4)):
            record_answer(conn, session_id=sid, condition="imitated", instrument="x", item=item, value=value)
    model = add_model(conn, kind="gail", path="m.zip", sha256="ef" * 32, config={"lr": 1e-3}, data={},
                      metrics={"win": 0.25})  # fmt: skip
    run = add_training_run(conn, model_id=model, method="gail", strategy="s2", seed=1, config={})
    add_curve_points(conn, run, [(0, -20.5), (1000, -3.25), (1000, -3.0)])
    round_id = start_round(conn, session_id=sessions["P001"], condition="imitated", round_index=1,
                           model_id=model, model_sha256="ef" * 32, agent="gail")  # fmt: skip
    recorder = RoundRecorder(conn, round_id, flush_frames=7)
    states = np.random.default_rng(0).normal(size=(50, 7)).astype(np.float32)
    for i in range(50):
        recorder.on_frame(Frame(i, i / 60, states[i], -states[i], i % 4, (i + 1) % 4, 0.0, 0.0, 0, i // 25))

    class Feedback:
        frame, value, state, simulated = 30, 0.1, states[30], True

    recorder.on_feedback(Feedback())
    trajectory = Trajectory(*[np.zeros(0)] * 9)
    trajectory.serves = [Serve(3, "left", 3, "rule")]
    trajectory.status = "complete"
    recorder.on_end(trajectory)
    return {"sessions": sessions, "states": states, "round": round_id}


def test_records_written_on_either_backend_read_back_the_same(target):
    conn = open_db(target)
    wrote = _study(conn)
    assert session_rows.session_steps(conn, wrote["sessions"]["P001"]) == ["consent", "demographics"]
    assert session_rows.agents_for(conn, wrote["sessions"]["SIM02"]) == {
        "imitated": {"path": "models/b.zip", "sha256": "cd" * 32},
        "self_learned": {"path": "s2", "sha256": None},
    }
    assert session_rows.answers_for(conn, wrote["sessions"]["P001"]) == {
        ("imitated", "q1"): 4,
        ("imitated", "q2"): 5,
    }
    assert session_rows.session_for(conn, "SIM02")["order"] == ["imitated", "self_learned"]
    assert session_rows.sessions(conn)["order"].tolist() == ["imitated>self_learned"] * 2
    assert session_rows.participants(conn).to_dict("records")[0]["demo_age"] == 27
    states, actions = round_rows.demonstrations(conn, participant="P001")
    np.testing.assert_array_equal(states, -wrote["states"])
    np.testing.assert_array_equal(actions, (np.arange(50) + 1) % 4)
    fb_states, values = round_rows.feedback(conn, round_ids=[wrote["round"]])
    np.testing.assert_array_equal(fb_states, wrote["states"][30:31])
    assert values.tolist() == [np.float32(0.1)]
    assert round_rows.demonstrations(conn, round_ids=[])[0].shape == (0, 7)
    rounds = round_rows.rounds(conn)
    assert rounds[["status", "frames", "feedback", "score_human"]].values.tolist() == [["complete", 50, 1, 1]]
    assert round_rows.serves(conn)[["frame", "side", "source"]].values.tolist() == [[3, "left", "rule"]]
    assert model_rows.curves(conn)["episode_reward"].tolist() == [-20.5, -3.0]
    assert protocol_rows.protocols(conn)["yaml_text"].tolist() == ["name: main\n% 100?\n"]
    with pytest.raises(StoreError, match="no session 999"):
        record_answer(conn, session_id=999, condition="imitated", instrument="exp", item="q", value=1)
    twice = "INSERT INTO participants (participant, simulated, created_at) VALUES ('P001', 0, 't')"
    with pytest.raises(StoreError, match="check the ids given"), write(conn):  # the same id twice
        conn.execute(twice)
    report = check_db(conn)
    assert report.problems == [MISSING_M_ZIP]  # the only problem: the recorded model m.zip is no file
    assert report.integrity == ["ok"] and report.counts["frames"] == 50
    assert report.lines()[0].startswith(f"{target}: schema version {SCHEMA_VERSION}, ")
    conn.close()


def test_db_check_recovers_a_round_left_running_by_a_dead_station(target):
    conn = open_db(target)
    sid = _study(conn)["sessions"]["SIM02"]
    dead = start_round(conn, session_id=sid, condition="imitated", round_index=1, model_id=None,
                       model_sha256=None, agent="s1")  # fmt: skip
    with write(conn):
        conn.execute("UPDATE rounds SET writer_pid = ?, writer_start = ? WHERE id = ?", (2**22 + 7, "", dead))
    report = check_db(conn)
    assert report.recovered == [dead] and report.rounds_by_status == {"complete": 1, "interrupted": 1}
    assert check_db(conn).problems == [MISSING_M_ZIP]  # nothing else: the fake model m.zip is no file
    conn.close()


def test_stations_registering_at_once_share_no_slot_and_no_participant_id(target, tmp_path):
    protocol = write_protocol(tmp_path)
    open_db(target).close()
    go = tmp_path / "go"
    ids = ",".join(f"SIM{n:02d}" for n in range(1, 9))  # every station tries every id
    children = [
        subprocess.Popen([sys.executable, str(HERE / "station.py"), target, str(protocol), ids, str(go)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=str(ROOT))
        for _ in range(3)
    ]  # fmt: skip
    try:
        for child in children:
            assert child.stdout.readline().strip() == "ready", child.stderr.read()
        go.touch()
        outputs = [child.communicate(timeout=120) for child in children]
    finally:
        for child in children:
            if child.poll() is None:
                child.kill()
    for child, (_, err) in zip(children, outputs, strict=True):
        assert child.returncode == 0, err
    won = [line.split() for out, _ in outputs for line in out.splitlines() if line.startswith("won")]
    assert sorted(w[1] for w in won) == ids.split(","), "an id was won twice or by nobody"
    assert sorted(int(w[2]) for w in won) == list(range(8)), "a slot was taken twice or skipped"
    assert sorted(Counter(w[3] for w in won).values()) == [4, 4]
    conn = open_db(target)
    assert len(session_rows.sessions(conn)) == 8 and len(session_rows.participants(conn)) == 8
    conn.close()


def test_db_copy_moves_a_study_both_ways_and_the_exports_are_identical(pg_url, tmp_path, capsys):
    from study.cli import data

    source = tmp_path / "study.db"
    conn = open_db(source)
    _study(conn)
    conn.close()
    data.copy(source=str(source), target=pg_url)
    out = capsys.readouterr().out
    assert "frames 50" in out and "content checksums of every table match" in out, out
    back = tmp_path / "back.db"
    data.copy(source=pg_url, target=str(back))
    exports = {}
    for name, db in (("sqlite", str(source)), ("postgresql", pg_url), ("back", str(back))):
        conn = open_db(db)
        exports[name] = tmp_path / f"export-{name}"
        export(conn, exports[name], parquet=False)
        conn.close()
    files = sorted(p.name for p in exports["sqlite"].iterdir())
    assert len(files) == 16  # 15 tables and the codebook
    for other in ("postgresql", "back"):
        match, mismatch, errors = filecmp.cmpfiles(exports["sqlite"], exports[other], files, shallow=False)
        assert mismatch == [] and errors == [], (other, mismatch, errors)
    pg = open_db(pg_url)  # the copied ids go on: a new row gets the next one
    assert add_protocol(pg, name="new", yaml_text="x: 2\n") == 2
    with pytest.raises(StoreError, match="already holds data .*nothing was copied"):
        copy_study(open_db(source), pg)
    with pytest.raises(StoreError, match="same database"):
        copy_study(pg, pg)
    pg.close()
    assert sqlite3.connect(back).execute("PRAGMA integrity_check").fetchone()[0] == "ok"
