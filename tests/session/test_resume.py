"""Resume after a real SIGKILL at several steps: nothing saved is lost, the session ends as if whole."""

from __future__ import annotations

import signal
import subprocess
import sys
from pathlib import Path

import pytest
from session_helpers import HARU, ROOT

from study.game.model_file import file_sha256
from study.session.manager import registered_agents
from study.store import model_rows, round_rows, session_rows
from study.store.db import open_db

DRIVER = str(Path(__file__).with_name("sim_driver.py"))
SEED = 4242


def drive(db: Path, protocol: Path, kill_at: str, env: dict) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, DRIVER, str(db), str(protocol), str(SEED), kill_at],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
        cwd=ROOT,
    )


def snapshot(db: Path) -> dict:
    conn = open_db(db)
    session = session_rows.session_for(conn, "SIM01")
    rounds = round_rows.rounds(conn)
    return {
        "status": session["status"],
        "steps": session_rows.session_steps(conn, session["id"]),
        "answers": session_rows.answers_for(conn, session["id"]),
        "rounds": sorted(zip(rounds["condition"], rounds["round"], rounds["status"], strict=True)),
    }


@pytest.fixture(scope="module")
def reference(tmp_path_factory, protocol_module, child_env) -> dict:
    db = tmp_path_factory.mktemp("ref") / "ref.db"
    done = drive(db, protocol_module, "never", child_env)
    assert done.returncode == 0, done.stderr
    return snapshot(db)


@pytest.fixture(scope="module")
def protocol_module(tmp_path_factory) -> Path:
    from session_helpers import write_protocol

    return write_protocol(tmp_path_factory.mktemp("protocol"))


@pytest.fixture(scope="module")
def child_env() -> dict:
    import os

    return dict(os.environ, SDL_VIDEODRIVER="dummy", SDL_AUDIODRIVER="dummy", PYTHONPATH=str(ROOT))


@pytest.mark.slow
@pytest.mark.parametrize(
    ("kill_at", "steps_before", "answers_before", "interrupted"),
    [
        ("briefing", 1, 0, 0),  # only registered (its agents in the agents table)
        ("round", 3, 0, 1),  # registered, briefing, intro; the first round cut
        ("answers:2", 4, 2, 0),  # inside the first questionnaire part, two answers in
        ("answers:13", 9, 13, 0),  # second condition's questionnaire, part 1, two answers in
        ("debriefing", 12, 22, 0),  # everything but the debriefing
    ],
)
def test_resume_after_kill(
    tmp_path, protocol_module, child_env, reference, kill_at, steps_before, answers_before, interrupted
):
    db = tmp_path / "killed.db"
    killed = drive(db, protocol_module, kill_at, child_env)
    assert killed.returncode == -signal.SIGKILL, killed.stderr
    before = snapshot(db)
    assert before["status"] == "running"
    assert len(before["steps"]) == steps_before
    assert len(before["answers"]) == answers_before
    assert before["steps"] == reference["steps"][:steps_before]
    assert all(reference["answers"][k] == v for k, v in before["answers"].items())

    resumed = subprocess.run(
        [HARU, "session", "resume", "SIM01", "--db", str(db)],
        capture_output=True,
        text=True,
        env=child_env,
        timeout=120,
    )
    assert resumed.returncode == 0, resumed.stderr
    after = snapshot(db)
    assert after["status"] == "complete"
    assert after["steps"] == reference["steps"]
    assert after["answers"] == reference["answers"]  # same answers, none lost, none asked twice
    complete = [r for r in after["rounds"] if r[2] == "complete"]
    assert complete == [r for r in reference["rounds"]]
    cut = [r for r in after["rounds"] if r[2] == "interrupted"]
    assert len(cut) == interrupted
    if interrupted:
        first = reference["steps"][3].split(":")[1]
        assert cut == [(first, 1, "interrupted")]


@pytest.mark.slow
def test_resume_errors_are_one_line(tmp_path, protocol_module, child_env, reference):
    db = tmp_path / "r.db"
    assert drive(db, protocol_module, "never", child_env).returncode == 0
    cases = {
        "P99": "no participant 'P99' in",
        "SIM01": "session is complete; there is nothing to resume",
    }
    for who, message in cases.items():
        done = subprocess.run(
            [HARU, "session", "resume", who, "--db", str(db)],
            capture_output=True,
            text=True,
            env=child_env,
            timeout=60,
        )
        assert done.returncode == 2
        assert done.stderr.startswith("haru: error: ") and message in done.stderr
        assert done.stderr.count("\n") == 1
    done = subprocess.run(
        [HARU, "session", "resume", "P01", "--db", str(tmp_path / "none.db")],
        capture_output=True,
        text=True,
        env=child_env,
        timeout=60,
    )
    assert done.returncode == 2 and "no database at" in done.stderr


@pytest.mark.slow
def test_resume_loads_the_models_registered_with_the_session_from_any_folder(tmp_path, child_env):
    # The session keeps the model's path relative to the protocol's folder (mine/own_b.zip, no
    # home folder named) and its sha256; resume finds it from the database's folder.
    import shutil

    from session_helpers import write_protocol

    folder = tmp_path / "study_a"
    (folder / "mine").mkdir(parents=True)
    for suffix in (".zip", ".json"):
        shutil.copy(ROOT / "models" / f"haru_ppo{suffix}", folder / "mine" / f"own_b{suffix}")
    protocol = write_protocol(folder)
    protocol.write_text(protocol.read_text().replace("agent: s2", "agent: mine/own_b.zip"))
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()

    def resume(db: Path) -> subprocess.CompletedProcess:
        return subprocess.run(
            [HARU, "session", "resume", "SIM01", "--db", str(db)],
            capture_output=True,
            text=True,
            env=child_env,
            timeout=120,
            cwd=elsewhere,
        )

    db = folder / "a.db"
    assert drive(db, protocol, "briefing", child_env).returncode == -signal.SIGKILL
    conn = open_db(db)
    stored = registered_agents(conn, session_rows.session_for(conn, "SIM01")["id"])
    conn.close()
    assert stored["self_learned"] == {
        "path": "mine/own_b.zip",
        "sha256": file_sha256(folder / "mine" / "own_b.zip"),
    }
    done = resume(db)
    assert done.returncode == 0, done.stderr
    conn = open_db(db)
    rounds = round_rows.rounds(conn)
    played = rounds[rounds["agent"] == "mine/own_b.zip"]
    assert len(played) == 1 and (played["status"] == "complete").all()
    assert played["model_sha256"].iloc[0] == model_rows.models(conn)["sha256"].iloc[0]
    conn.close()

    # The model file is replaced (a consistent model and sidecar, but not the registered one): refused.
    db = folder / "b.db"
    assert drive(db, protocol, "briefing", child_env).returncode == -signal.SIGKILL
    for suffix in (".zip", ".json"):
        shutil.copy(ROOT / "models" / f"haru_gailhf_s1{suffix}", folder / "mine" / f"own_b{suffix}")
    done = resume(db)
    assert done.returncode == 2
    assert done.stderr.startswith("haru: error: ") and done.stderr.count("\n") == 1
    assert "changed since the session was registered" in done.stderr and "own_b.zip" in done.stderr
    conn = open_db(db)
    assert round_rows.rounds(conn).empty
