"""Exports: tidy CSV (and Parquet) that load back to the same values, a full codebook, no identifiers."""

from __future__ import annotations

import socket
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from study.game.match import MatchConfig, play_match
from study.game.players import make_player
from study.store import round_rows
from study.store.export import EXPORTS, export
from study.store.model_rows import add_curve_points, add_model, add_training_run
from study.store.protocol_rows import add_protocol
from study.store.recorder import RoundRecorder
from study.store.round_rows import start_round
from study.store.session_rows import add_participant, log_step, record_answer, start_session

PYTHON = sys.executable
YAML = "name: main\nconditions:\n  - imitated\n  - self_learned\n"
# db check hashes every recorded model file: the fixture's fake model is no file
MISSING_G_ZIP = "model 1 file models/g.zip is missing; restore it from a backup (sha256 cdcdcdcdcdcd)"


class EveryFortieth:
    simulated = True

    def poll(self, frame, haru_state, haru_action):
        return 0.1 if frame % 40 == 39 else None


@pytest.fixture(scope="module")
def study_db(tmp_path_factory):
    """A small study: a person and a simulated participant, each with a played round and answers."""
    from study.store.db import open_db

    path = tmp_path_factory.mktemp("study") / "study.db"
    conn = open_db(path)
    protocol = add_protocol(conn, name="main", yaml_text=YAML)
    model = add_model(
        conn, kind="gail", path="models/g.zip", sha256="cd" * 32, config={"lr": 0.001}, data={"p": ["P001"]},
        metrics={"win": 0.25},
    )  # fmt: skip
    run = add_training_run(conn, model_id=model, method="gail", strategy="s2", seed=1, config={"n": 2})
    add_curve_points(conn, run, [(0, -20.5), (1000, -3.25)])
    people = [
        ("P001", False, {"age": 27, "gender": "woman"}, "2026-02-01T09:00:00+00:00"),
        ("SIM002", True, {}, None),
    ]
    for k, (pid, sim, demo, consent) in enumerate(people):
        add_participant(conn, participant=pid, demographics=demo, consent_time=consent, simulated=sim)
        order = ["imitated", "self_learned"][:: 1 if k == 0 else -1]
        session = start_session(
            conn, participant=pid, protocol_id=protocol, order=order, seed=k, simulated=sim
        )
        log_step(conn, session, "consent")
        round_id = start_round(
            conn,
            session_id=session,
            condition=order[0],
            round_index=0,
            model_id=model,
            model_sha256="cd" * 32,
            agent="gail",
        )
        play_match(
            make_player("s1", seed=k),
            make_player("s2", seed=k + 10),
            config=MatchConfig(points=1, seed=k),
            listeners=(RoundRecorder(conn, round_id),),
            feedback_sources=(EveryFortieth(),),
        )
        for c, cond in enumerate(order):
            for i in range(3):
                record_answer(
                    conn,
                    session_id=session,
                    condition=cond,
                    instrument="godspeed",
                    item=f"gs{i}",
                    value=c + i + k,
                )
    conn.close()
    return path


def _plain(values: pd.Series) -> list:
    return [None if pd.isna(v) else v for v in values]


def _same(loaded: pd.DataFrame, expected: pd.DataFrame) -> None:
    assert list(loaded.columns) == list(expected.columns)
    assert len(loaded) == len(expected)
    for col in expected.columns:
        want = expected[col].reset_index(drop=True)
        got = loaded[col].reset_index(drop=True)
        if want.dtype == np.float32:
            got = got.astype(np.float32)  # the CSV holds float32 text; back to float32 it is exact
        if want.dtype == object:
            assert _plain(got) == _plain(want), col
        else:
            pd.testing.assert_series_equal(got, want, check_dtype=False, check_exact=True, obj=col)


def test_export_loads_back_the_same_values(study_db, tmp_path):
    from study.store.db import open_db

    conn = open_db(study_db)
    written = export(conn, tmp_path / "out")
    assert (tmp_path / "out" / "codebook.md") in written
    for name, fn in EXPORTS.items():
        expected = fn(conn)
        _same(pd.read_csv(tmp_path / "out" / f"{name}.csv", keep_default_na=True), expected)
        pd.testing.assert_frame_equal(pd.read_parquet(tmp_path / "out" / f"{name}.parquet"), expected)
    responses = pd.read_csv(tmp_path / "out" / "responses.csv")
    assert list(responses.columns) == ["participant", "condition", "item", "score"]
    assert len(responses) == 12 and responses["score"].dtype == np.int64
    sessions = pd.read_csv(tmp_path / "out" / "sessions.csv")
    assert sessions[["participant", "order", "status", "simulated"]].values.tolist() == [
        ["P001", "imitated>self_learned", "registered", False],
        ["SIM002", "self_learned>imitated", "registered", True],
    ]
    rounds = pd.read_csv(tmp_path / "out" / "rounds.csv")
    assert {"participant", "condition", "round", "score_haru", "score_human"} <= set(rounds.columns)
    assert (rounds[["score_haru", "score_human"]].max(axis=1) == 1).all() and (rounds["frames"] > 0).all()
    frames = pd.read_csv(tmp_path / "out" / "frames.csv")
    states, actions = round_rows.demonstrations(conn)
    np.testing.assert_array_equal(frames["action_human"], actions)
    np.testing.assert_array_equal(frames["human_ball_x"].astype(np.float32), states[:, 0])
    assert pd.read_csv(tmp_path / "out" / "protocols.csv").loc[0, "yaml_text"] == YAML


def test_codebook_describes_every_column_and_nothing_identifies(study_db, tmp_path):
    from study.store.db import open_db

    export(open_db(study_db), tmp_path, parquet=False)
    book = (tmp_path / "codebook.md").read_text()
    host = socket.gethostname()
    for name in EXPORTS:
        text = (tmp_path / f"{name}.csv").read_text()
        assert host not in text and "writer" not in text
        assert f"## {name}.csv" in book
        for col in pd.read_csv(tmp_path / f"{name}.csv", nrows=0).columns:
            assert f"| `{col}` | " in book and f"| `{col}` | None |" not in book, f"{name}.{col}"
    assert not list(tmp_path.glob("*.parquet"))


def test_export_can_leave_simulated_participants_out(study_db, tmp_path):
    from study.store.db import open_db

    export(open_db(study_db), tmp_path, simulated=False)
    for name in ("responses", "sessions", "rounds", "participants", "feedback"):
        assert set(pd.read_csv(tmp_path / f"{name}.csv")["participant"]) == {"P001"}, name
    kept_rounds = set(pd.read_csv(tmp_path / "rounds.csv")["round_id"])
    assert set(pd.read_csv(tmp_path / "frames.csv")["round_id"]) == kept_rounds


def _haru(*args: str) -> subprocess.CompletedProcess:
    code = "import sys; from study.cli import main; sys.argv[0] = 'haru'; main()"
    return subprocess.run([PYTHON, "-c", code, *args], capture_output=True, text=True, timeout=120)


@pytest.mark.slow
def test_cli_export_and_db_check(study_db, tmp_path):
    done = _haru("export", "--db", str(study_db), "--out", str(tmp_path / "e"))
    assert done.returncode == 0, done.stderr
    assert "exported 15 tables" in done.stdout and (tmp_path / "e" / "responses.csv").exists()
    done = _haru("db", "check", "--db", str(study_db))
    # the one problem: the fixture's fake model file, which db check hashes and finds missing
    assert done.returncode == 1, done.stdout + done.stderr
    assert (
        "integrity ok" in done.stdout
        and "rounds: 2 complete" in done.stdout
        and done.stdout.splitlines()[-1] == f"problems: {MISSING_G_ZIP}"
    )
    assert "unfinished sessions: 2" in done.stdout
    assert _haru("db", "check", "--db", str(study_db), "--strict").returncode == 1

    missing = _haru("db", "check", "--db", str(tmp_path / "nope.db"))
    assert missing.returncode == 2
    assert missing.stderr.strip().startswith("haru: error: no database at") and "--db" in missing.stderr
    assert not (tmp_path / "nope.db").exists()
    assert _haru("export", "--db", str(tmp_path / "nope.db"), "--out", str(tmp_path / "x")).returncode == 2


def test_db_check_recovers_a_round_whose_writer_died(study_db, tmp_path):
    import shutil

    from study.store.db import open_db

    path = tmp_path / "copy.db"
    shutil.copy(study_db, path)
    conn = open_db(path)
    round_id = start_round(
        conn,
        session_id=1,
        condition="self_learned",
        round_index=0,
        model_id=None,
        model_sha256=None,
        agent="s1",
    )
    gone = subprocess.Popen([sys.executable, "-c", "pass"])
    gone.wait()  # a process that has exited: its pid is free
    conn.execute("UPDATE rounds SET writer_pid = ?, writer_start = NULL WHERE id = ?", (gone.pid, round_id))
    first = _haru("db", "check", "--db", str(path))
    assert first.returncode == 1
    assert f"rounds {round_id} were left running by a process that died" in first.stdout
    assert round_rows.rounds(conn).set_index("round_id").loc[round_id, "status"] == "interrupted"
    second = _haru("db", "check", "--db", str(path))
    assert f"interrupted rounds: 1 (round {round_id})" in second.stdout
    # what is left is the fixture's fake model file, which db check hashes and finds missing
    assert second.returncode == 1 and second.stdout.splitlines()[-1] == f"problems: {MISSING_G_ZIP}"


def test_codebook_numbers_rounds_as_the_session_plan_does():
    from pathlib import Path

    from study.definition.protocol import load_protocol
    from study.session.manager import plan
    from study.store.export import CODEBOOK

    root = Path(__file__).resolve().parents[2]
    protocol = load_protocol(root / "protocols" / "user_study.yaml", agents=False)
    first = min(s.round_index for s in plan(protocol, protocol.condition_ids) if s.kind == "round")
    assert first == 1
    assert CODEBOOK["rounds"]["round"].startswith("round index within the condition, from 1")
