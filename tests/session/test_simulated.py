"""A whole simulated session end to end: real store, real game, the same manager as a person."""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import pytest
from session_helpers import HARU

from study.definition.protocol import load_protocol
from study.session.manager import plan
from study.session.registration import load_agents
from study.session.simulate import SimulatedParticipant, simulate_study
from study.store import round_rows, session_rows
from study.store.db import open_db


@pytest.mark.slow
def test_two_simulated_participants_store_everything(tmp_path: Path, protocol_file: Path):
    path = protocol_file.with_name("two.yaml")
    path.write_text(protocol_file.read_text().replace("rounds_per_condition: 1", "rounds_per_condition: 2"))
    protocol = load_protocol(path)
    conn = open_db(tmp_path / "sim.db")
    ids = simulate_study(conn, protocol, load_agents(protocol), participants=2, seed=5, progress=False)
    assert ids == ["SIM01", "SIM02"]
    sessions = session_rows.sessions(conn)
    assert list(sessions["status"]) == ["complete", "complete"]
    assert sessions["simulated"].all()
    assert set(sessions["order"]) == {"imitated>self_learned", "self_learned>imitated"}
    participants = session_rows.participants(conn)
    assert participants["simulated"].all() and participants["consent_time"].notna().all()
    rounds = round_rows.rounds(conn)
    per = rounds.groupby(["participant", "condition"]).size()
    assert (per == 2).all() and len(per) == 4
    assert (rounds["status"] == "complete").all() and (rounds["frames"] > 100).all()
    assert set(rounds["agent"]) == {"s1", "s2"}
    assert (rounds[["score_haru", "score_human"]].max(axis=1) == 1).all()
    answers = session_rows.responses(conn)
    assert (answers.groupby(["participant", "condition"]).size() == 11).all()
    assert answers["score"].between(1, 7).all()
    for row in sessions.itertuples():
        order = row.order.split(">")
        steps = session_rows.session_steps(conn, row.session_id)
        assert steps[0].startswith("registered:slot=")
        assert steps[1:] == [s.key for s in plan(protocol, order)]
        assert set(session_rows.agents_for(conn, row.session_id)) == set(order)


def test_simulated_answers_follow_the_response_model(protocol_file: Path):
    protocol = load_protocol(protocol_file)
    instrument = protocol.instrument
    diffs = {item: [] for item in instrument.item_ids}
    for seed in range(300):
        person = SimulatedParticipant(protocol, seed)
        for item in instrument.item_ids:
            diffs[item].append(
                person.answer(instrument, "imitated", item) - person.answer(instrument, "self_learned", item)
            )
    effects = protocol.simulation.effects["imitated"]
    for item, values in diffs.items():
        assert abs(np.mean(values) - effects[item]) < 0.35, item
    assert np.mean(diffs["q1_humanlike"]) > np.mean(diffs["intelligence"]) + 1.0
    again = SimulatedParticipant(protocol, 11)
    assert again.answer(instrument, "imitated", "like") == SimulatedParticipant(protocol, 11).answer(
        instrument, "imitated", "like"
    )


@pytest.mark.slow
def test_haru_simulate_and_study_status_commands(tmp_path: Path, protocol_file: Path, env: dict):
    db = tmp_path / "cli.db"
    cmd = [HARU, "simulate", "--participants", "2", "--seed", "7", "--db", str(db), "--points", "1"]
    done = subprocess.run(
        [*cmd, "--protocol", str(protocol_file)], capture_output=True, text=True, env=env, timeout=120
    )
    assert done.returncode == 0, done.stderr
    assert "simulated 2 participants (SIM01..SIM02)" in done.stdout
    again = subprocess.run(
        [*cmd, "--protocol", str(protocol_file), "--participants", "1"],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
    )
    assert again.returncode == 0 and "(SIM03..SIM03)" in again.stdout
    status = subprocess.run(
        [HARU, "study", "status", "--db", str(db)], capture_output=True, text=True, env=env
    )
    assert status.returncode == 0
    assert "SIM01" in status.stdout and "SIM03" in status.stdout
    missing = subprocess.run(
        [*cmd, "--protocol", str(tmp_path / "nope.yaml")], capture_output=True, text=True, env=env
    )
    assert missing.returncode == 2
    assert missing.stderr.startswith("haru: error: protocol file") and missing.stderr.count("\n") == 1


@pytest.mark.slow
def test_two_simulations_into_one_database_at_once_take_distinct_ids(
    tmp_path: Path, protocol_file: Path, env: dict
):
    import sqlite3

    db = tmp_path / "both.db"
    cmd = [
        HARU,
        "simulate",
        "--participants",
        "3",
        "--db",
        str(db),
        "--points",
        "1",
        "--no-progress",
        "--protocol",
        str(protocol_file),
    ]
    procs = [
        subprocess.Popen(
            [*cmd, "--seed", str(s)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env
        )
        for s in (1, 2)
    ]
    outs = [p.communicate(timeout=180) for p in procs]
    assert all(p.returncode == 0 for p in procs), [o[1] for o in outs]
    with sqlite3.connect(db) as conn:
        rows = conn.execute("SELECT participant, status FROM sessions ORDER BY participant").fetchall()
    assert [r[0] for r in rows] == [f"SIM0{i}" for i in range(1, 7)]
    assert {r[1] for r in rows} == {"complete"}
