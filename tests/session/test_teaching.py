"""Live teaching (issue 10): the learner beside the game, model versions and labels in the store.

Everything here is real: the session manager, paced rounds of the real game, the learner
process (GAILHF on the real env), the SQLite store. The budgets are tiny; what is checked
is the plumbing: versions, labels with the version they judged, resume and clean-up.
"""

from __future__ import annotations

import json
import multiprocessing
import os
import re
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import pytest
import yaml
from session_helpers import ROOT

from study.definition.protocol import load_protocol
from study.definition.schema import SpecError
from study.session.manager import plan
from study.session.registration import load_agents
from study.session.simulate import simulate_study
from study.store import model_rows, round_rows, session_rows
from study.store.db import open_db
from study.store.model_rows import taught_versions


def tiny_teach(
    folder: Path,
    *,
    rounds: int = 2,
    test_rounds: int = 1,
    round_steps: int = 512,
    label_steps: int = 8,
    chunk: int = 256,
    seconds: int = 10,
) -> Path:
    """protocols/teach.yaml at a tiny budget; the partner Haru is random (short rounds, no model load)."""
    data = yaml.safe_load((ROOT / "protocols" / "teach.yaml").read_text())
    data["conditions"][0].update(rounds=rounds, agent="random")
    data["conditions"][1].update(rounds=rounds, seconds=seconds)
    data["conditions"][2]["rounds"] = test_rounds
    data["teaching"].update(round_steps=round_steps, label_steps=label_steps, chunk=chunk, version_wait=60)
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
        (lambda d: d["conditions"][0].update(agent="taught"), "agent 'taught' goes with role watch or test"),
        (lambda d: d["conditions"][2].update(role="play"), "agent 'taught' goes with role watch or test"),
        (lambda d: d.pop("teaching"), "teach conditions need a 'teaching' block"),
        (lambda d: d.update(feedback=False), "watch rounds take P/N labels"),
        (lambda d: d["conditions"][1].pop("opponent"), "'opponent' goes with role watch"),
        (lambda d: d["conditions"][1].update(opponent="human"), "opponent 'human' is not one of"),
        (lambda d: d["conditions"][1].update(rounds=3), "goes right after a teach condition with as many"),
        (
            lambda d: d.update(conditions=d["conditions"][2:] + d["conditions"][:2]),
            "test conditions come after",
        ),
        (lambda d: d["teaching"].update(opponents=["s3"]), "teaching.opponents ['s3']"),
        (lambda d: d["counterbalance"].update(scheme="permuted_blocks"), "counterbalance scheme: fixed"),
    ],
)
def test_a_teaching_protocol_is_checked_on_load(tmp_path: Path, change, says: str):
    data = yaml.safe_load((ROOT / "protocols" / "teach.yaml").read_text())
    change(data)
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    with pytest.raises(SpecError, match=re.escape(says)):
        load_protocol(path)


def test_teach_and_watch_rounds_take_turns():
    protocol = load_protocol(ROOT / "protocols" / "teach.yaml")
    keys = [s.key for s in plan(protocol, protocol.condition_ids) if s.kind == "round"]
    turns = [k for r in range(1, 5) for k in (f"1:demonstration:round:{r}", f"2:watching:round:{r}")]
    assert keys == [*turns, "3:final_test:round:1", "3:final_test:round:2"]


@pytest.mark.slow
def test_a_simulated_teaching_session_end_to_end(tmp_path: Path):
    """Versions come from the learner; watch rounds play them and every label's round names the
    version it judged; the test rounds play the last version; the learner process is gone; the
    model exports."""
    protocol = load_protocol(tiny_teach(tmp_path, rounds=2))
    db = tmp_path / "t.db"
    conn = open_db(db)
    protocol = protocol.model_copy(update={"points": 2})
    ids = simulate_study(conn, protocol, load_agents(protocol), participants=1, seed=3, progress=False)
    assert ids == ["SIM01"]
    assert multiprocessing.active_children() == []  # the learner ended with the session
    assert list(session_rows.sessions(conn)["status"]) == ["complete"]
    versions = taught_versions(conn, participant="SIM01")
    assert versions, "the learner stored no version"
    numbers = [v["teaching"]["version"] for v in versions]
    assert numbers == list(range(1, len(numbers) + 1))
    assert all(Path(v["path"]).is_file() and v["teaching"]["simulated"] for v in versions)
    rounds = round_rows.rounds(conn)
    assert list(rounds["condition"]) == ["demonstration", "watching"] * 2 + ["final_test"]
    assert (rounds["status"] == rounds["condition"].map({"watching": "capped"}).fillna("complete")).all()
    teach, watch = rounds[rounds["condition"] == "demonstration"], rounds[rounds["condition"] == "watching"]
    assert teach["model_id"].map(pd_none).all() and (teach["agent"] == "random").all()  # the partner
    by_id = {v["model_id"]: v for v in versions}
    for row in watch.itertuples():  # each watch round played a version stored before it began
        assert by_id[int(row.model_id)]["created_at"] <= row.started_at
    assert int(rounds["model_id"].iloc[-1]) == versions[-1]["model_id"]  # the test round: the last
    labels = round_rows.feedback_events(conn)
    assert len(labels) > 0 and labels["simulated"].all()
    assert set(labels["round_id"]) <= set(watch["round_id"])  # labels judge the taught versions only
    stored_with = dict(zip(rounds["round_id"], rounds["model_id"], strict=True))
    assert all(int(stored_with[r]) in by_id for r in labels["round_id"])
    last = versions[-1]["teaching"]
    # Haru learned from everything the person gave: the last version has seen every teach round
    # and every label, and training went on after each teach round (issue 30, item 1).
    assert last["rounds"] == [int(i) for i in teach["round_id"]]
    assert last["labels"] == len(labels) and last["labelled_rounds"] == sorted(set(labels["round_id"]))
    for k in range(1, len(teach) + 1):
        steps = [v["teaching"]["steps"] for v in versions if len(v["teaching"]["rounds"]) == k]
        before = [v["teaching"]["steps"] for v in versions if len(v["teaching"]["rounds"]) < k]
        assert steps and max(steps) > max(before, default=0), f"no training after teach round {k}"
    assert rounds["model_version"].dropna().astype(int).tolist() == [
        by_id[int(m)]["teaching"]["version"] for m in rounds["model_id"].dropna()
    ]
    runs = model_rows.training_runs(conn)
    assert len(runs) == 1 and int(runs["model_id"].iloc[0]) == versions[-1]["model_id"]
    # Watch rounds are Haru against the protocol's opponent, for their set time (items 2 and 4).
    assert watch["opponent"].tolist() == ["s1"] * len(watch)
    assert (teach["opponent"] == "participant").all() and watch["score_human"].isna().all()
    assert set(watch["winner"]) <= {"haru", "opponent", "tie"}
    assert (watch["frames"] == 10 * 60).all()  # the set time, whatever the score
    assert set(rounds["winner"]) <= {"haru", "participant", "opponent", "tie"}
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


@pytest.mark.slow
def test_kill_9_mid_training_then_resume_goes_on_from_the_last_version(tmp_path: Path, env: dict[str, str]):
    path = tiny_teach(tmp_path, rounds=3, round_steps=200_000, chunk=256)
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
    labels_before = len(round_rows.feedback_events(conn))
    conn.close()
    resume = subprocess.run(
        [sys.executable, "-m", "study.cli", "session", "resume", "SIM01", "--db", str(db)],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert resume.returncode == 0, resume.stderr
    conn = open_db(db, create=False)
    after = taught_versions(conn, participant="SIM01")
    assert list(session_rows.sessions(conn)["status"]) == ["complete"]
    assert len(round_rows.feedback_events(conn)) >= labels_before  # no acknowledged label lost
    conn.close()
    numbers = [v["teaching"]["version"] for v in after]
    assert numbers == list(range(1, len(numbers) + 1))  # numbering goes on, nothing overwritten
    assert len(after) > len(killed)
    resumed = after[len(killed)]["teaching"]
    assert resumed["steps"] > killed[-1]["teaching"]["steps"]  # trained on from the last version


@pytest.mark.slow
def test_the_learner_stops_when_the_session_is_paused(tmp_path: Path):
    """Ctrl-C at the second round's prompt pauses the session, and the learner process is gone."""
    from study.session.manager import SessionPaused, SessionRunner
    from study.session.registration import register
    from study.session.simulate import SimulatedParticipant

    protocol = load_protocol(tiny_teach(tmp_path, rounds=3, round_steps=100_000))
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
    assert list(session_rows.sessions(conn)["status"]) == ["paused"]
    conn.close()


def test_study_status_lists_only_the_orders_a_protocol_can_give(tmp_path: Path):
    """Issue 30: a fixed order (a teaching protocol's) is one row; permuted blocks list every order."""
    from study.session.status import study_status
    from study.store.protocol_rows import add_protocol

    conn = open_db(tmp_path / "s.db")
    teach = load_protocol(ROOT / "protocols" / "teach.yaml")
    add_protocol(conn, name=teach.name, yaml_text=teach.to_yaml())
    user = load_protocol(ROOT / "protocols" / "user_study.yaml")
    add_protocol(conn, name=user.name, yaml_text=user.to_yaml())
    rows = study_status(conn)
    assert [r.order for r in rows if r.protocol == "teach"] == [teach.condition_ids]
    assert len([r for r in rows if r.protocol == user.name]) == 2 == len(user.conditions)
    conn.close()


def test_the_learners_grant_follows_the_data_and_a_cap_that_ends_learning_early_warns(tmp_path: Path):
    """Issue 30, item 1: teach rounds and labels grant steps; a cap below the rounds' grant warns."""
    from study.learning.live import LearnerSpec, budget

    spec = LearnerSpec(db="x", session_id=1, participant="P1", conditions=("t",), out_dir="o")
    assert budget(spec, 2, 10) == 2 * spec.round_steps + 10 * spec.label_steps
    assert budget(spec, 4, 0) > budget(spec, 3, 0) > 0  # every teach round adds, none is cut off
    capped = LearnerSpec(db="x", session_id=1, participant="P1", conditions=("t",), out_dir="o", steps=1000)
    assert budget(capped, 4, 500) == 1000
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        load_protocol(ROOT / "protocols" / "teach.yaml")  # no cap: no warning
    data = yaml.safe_load((ROOT / "protocols" / "teach.yaml").read_text())
    data["teaching"]["steps"] = 200_000  # what ended learning 2.5 minutes in
    path = tmp_path / "capped.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    with pytest.warns(UserWarning, match="ends learning before the last of the 4 teach rounds"):
        load_protocol(path)


def test_each_watch_round_is_a_game_of_its_own_not_a_replay():
    """Issue 30, item 4: the same deterministic Haru against a watch opponent seeded by the round
    plays another game in each round (and the same game again for the same seed)."""
    import numpy as np

    from study.game.match import MatchConfig, play_match
    from study.game.players import make_player
    from study.session.manager import watch_opponent

    config = MatchConfig(points=21, seed=11, max_frames=1200)

    def watched(seed: int):
        return play_match(make_player("s2", seed=0), watch_opponent("s1", seed), config=config)

    first, second, again = watched(101), watched(102), watched(101)
    assert not np.array_equal(first.action_right, second.action_right)
    assert np.array_equal(first.action_right, again.action_right) and first.final_score == again.final_score


def test_a_timed_watch_round_plays_on_past_a_game_over_for_its_whole_time():
    """Issue 30, item 4: a Haru that loses every ball still gives the person the round's whole time."""
    import numpy as np

    from study.game.match import MatchConfig, play_match
    from study.game.players import make_player
    from study.session.manager import watch_opponent

    config = MatchConfig(seed=3, max_frames=150 * 60, play_on=True)
    t = play_match(make_player("random", seed=1), watch_opponent("s1", 5), config=config)
    assert t.status == "capped" and len(t) == 150 * 60
    assert t.final_score[1] > 21  # a second game began after the ROM's game over, the score carried on
    assert (np.diff(t.score_right) >= 0).all() and (np.diff(t.score_left) >= 0).all()
    assert len(t.serves) >= t.final_score[1] - 1  # the new game's serves are seen like any other
