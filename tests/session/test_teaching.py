"""Live teaching (issue 10): the learner beside the game, model versions and labels in the store.

Everything here is real: the session manager, paced rounds of the real game, the learner
process (GAILHF on the real env), the SQLite store. The budgets are tiny; what is checked
is the plumbing: versions, labels with the version they judged, resume and clean-up.
"""

from __future__ import annotations

import json
import multiprocessing
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from session_helpers import ROOT

from study.definition.protocol import load_protocol
from study.definition.schema import SpecError
from study.session.registration import load_agents
from study.session.simulate import simulate_study
from study.store import read
from study.store.db import open_db
from study.store.lookups import taught_versions


def tiny_teach(
    folder: Path, *, rounds: int = 2, test_rounds: int = 1, steps: int = 768, chunk: int = 256
) -> Path:
    """protocols/teach.yaml at a tiny budget."""
    data = yaml.safe_load((ROOT / "protocols" / "teach.yaml").read_text())
    data["conditions"][0]["rounds"] = rounds
    data["conditions"][1]["rounds"] = test_rounds
    data["teaching"].update(steps=steps, chunk=chunk, version_wait=60)
    path = folder / "teach_tiny.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def _learners(parent: int) -> list[int]:
    """Pids of the processes whose parent is ``parent`` (from /proc)."""
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == parent:
            out.append(int(stat.parent.name))
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.parametrize(
    "change, says",
    [
        (lambda d: d["conditions"][0].update(agent="s1"), "agent 'taught' goes with role teach or test"),
        (lambda d: d["conditions"][1].update(role="play"), "agent 'taught' goes with role teach or test"),
        (lambda d: d.pop("teaching"), "teach conditions need a 'teaching' block"),
        (lambda d: d.update(feedback=False), "a teaching session takes P/N labels"),
        (lambda d: d.update(conditions=d["conditions"][::-1]), "test conditions come after the teach"),
        (lambda d: d["teaching"].update(opponents=["s3"]), "teaching.opponents ['s3']"),
    ],
)
def test_a_teaching_protocol_is_checked_on_load(tmp_path: Path, change, says: str):
    data = yaml.safe_load((ROOT / "protocols" / "teach.yaml").read_text())
    change(data)
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    with pytest.raises(SpecError, match=says.replace("(", r"\(").replace("[", r"\[")):
        load_protocol(path)


def test_a_simulated_teaching_session_end_to_end(tmp_path: Path):
    """Versions come from the learner, every label's round names the version it judged, the test
    rounds play the last version, the learner process is gone, and the model exports."""
    protocol = load_protocol(tiny_teach(tmp_path, rounds=3, steps=1024))
    db = tmp_path / "t.db"
    conn = open_db(db)
    protocol = protocol.model_copy(update={"points": 2})
    ids = simulate_study(conn, protocol, load_agents(protocol), participants=1, seed=3, progress=False)
    assert ids == ["SIM01"]
    assert multiprocessing.active_children() == []  # the learner ended with the session
    assert list(read.sessions(conn)["status"]) == ["complete"]
    versions = taught_versions(conn, participant="SIM01")
    assert versions, "the learner stored no version"
    numbers = [v["teaching"]["version"] for v in versions]
    assert numbers == list(range(1, len(numbers) + 1))
    assert all(Path(v["path"]).is_file() and v["teaching"]["simulated"] for v in versions)
    rounds = read.rounds(conn)
    teach, test = rounds[rounds["condition"] == "demonstration"], rounds[rounds["condition"] == "final_test"]
    assert len(teach) == 3 and len(test) == 1 and (rounds["status"] == "complete").all()
    by_id = {v["model_id"]: v for v in versions}
    assert pd_none(teach["model_id"].iloc[0])  # before any version: the random Haru
    for row in teach.itertuples():  # each round played a version stored before it began
        if not pd_none(row.model_id):
            assert by_id[int(row.model_id)]["created_at"] <= row.started_at
    assert int(test["model_id"].iloc[0]) == versions[-1]["model_id"]
    labels = read.feedback_events(conn)
    assert len(labels) > 0 and labels["simulated"].all()
    stored_with = dict(zip(rounds["round_id"], rounds["model_id"], strict=True))
    for round_id in labels["round_id"]:  # a label's version: the one its round played (None: random)
        model_id = stored_with[round_id]
        assert pd_none(model_id) or int(model_id) in by_id
    last = versions[-1]["teaching"]
    assert last["rounds"] and set(last["rounds"]) <= set(int(i) for i in teach["round_id"])
    conn.close()
    out = tmp_path / "taught.zip"
    export = [sys.executable, "-m", "study.cli", "model", "export", "--db", str(db), "--out", str(out)]
    run = subprocess.run([*export, "--participant", "SIM01"], capture_output=True, text=True, cwd=ROOT)
    assert run.returncode == 0, run.stderr
    meta = json.loads(out.with_suffix(".json").read_text())
    assert meta["data"]["teaching"]["participant"] == "SIM01"
    assert [v["version"] for v in meta["data"]["teaching"]["exported"]["versions"]] == numbers
    missing = subprocess.run([*export, "--participant", "P07"], capture_output=True, text=True, cwd=ROOT)
    assert missing.returncode == 2 and "P07 has no taught model" in missing.stderr
    assert len(missing.stderr.strip().splitlines()) == 1


def pd_none(value) -> bool:
    return value is None or value != value  # NULL reads as None or NaN


def test_kill_9_mid_training_then_resume_goes_on_from_the_last_version(tmp_path: Path, env: dict[str, str]):
    path = tiny_teach(tmp_path, rounds=3, steps=200_000, chunk=256)
    db = tmp_path / "t.db"
    cmd = [sys.executable, "-m", "study.cli", "simulate", "--protocol", str(path), "--participants", "1",
           "--seed", "4", "--db", str(db), "--points", "3", "--no-progress"]  # fmt: skip
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 240
        before: list[dict] = []
        while time.monotonic() < deadline and len(before) < 2:
            time.sleep(0.5)
            assert proc.poll() is None, proc.stderr.read().decode()
            if db.exists():
                conn = open_db(db, create=False)
                try:
                    before = taught_versions(conn, participant="SIM01")
                finally:
                    conn.close()
        assert len(before) >= 2, "no versions within 240 s"
        learners = _learners(proc.pid)
        assert learners, "no learner process beside the session"
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and any(_alive(p) for p in learners):
        time.sleep(0.2)
    assert not any(_alive(p) for p in learners), "the learner outlived its killed session"
    conn = open_db(db, create=False)
    killed = taught_versions(conn, participant="SIM01")
    labels_before = len(read.feedback_events(conn))
    conn.close()
    resume = subprocess.run(
        [sys.executable, "-m", "study.cli", "session", "resume", "SIM01", "--db", str(db)],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert resume.returncode == 0, resume.stderr
    conn = open_db(db, create=False)
    after = taught_versions(conn, participant="SIM01")
    assert list(read.sessions(conn)["status"]) == ["complete"]
    assert len(read.feedback_events(conn)) >= labels_before  # no acknowledged label lost
    conn.close()
    numbers = [v["teaching"]["version"] for v in after]
    assert numbers == list(range(1, len(numbers) + 1))  # numbering goes on, nothing overwritten
    assert len(after) > len(killed)
    resumed = after[len(killed)]["teaching"]
    assert resumed["steps"] > killed[-1]["teaching"]["steps"]  # trained on from the last version


def test_the_learner_stops_when_the_session_is_paused(tmp_path: Path):
    """Ctrl-C at the second round's prompt pauses the session, and the learner process is gone."""
    from study.session.manager import SessionPaused, SessionRunner
    from study.session.registration import register
    from study.session.simulate import SimulatedParticipant

    protocol = load_protocol(tiny_teach(tmp_path, rounds=3, steps=100_000))
    protocol = protocol.model_copy(update={"points": 1})
    agents = load_agents(protocol)
    conn = open_db(tmp_path / "p.db")

    class Leaves(SimulatedParticipant):
        readies = 0

        def ready(self, caption: str) -> None:
            self.readies += 1
            if self.readies == 2:
                time.sleep(8)  # the learner is up and training on round 1
                assert [p.name for p in multiprocessing.active_children()] == ["haru-learner"]
                raise KeyboardInterrupt

    person = Leaves(protocol, 1)
    session = register(conn, protocol, person, "SIM01", seed=1, agents=agents)
    runner = SessionRunner(conn, session, protocol, person, agents)
    with pytest.raises(SessionPaused, match="session resume SIM01"):
        runner.run()
    assert multiprocessing.active_children() == []
    assert list(read.sessions(conn)["status"]) == ["paused"]
    conn.close()
