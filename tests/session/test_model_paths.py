"""Model paths stored with a session name no home folder: relative to the protocol's project, sha256 beside.

The ``agents`` table (``agents.csv``) keeps each condition's model path and sha256. Before,
an ``agents=`` step of ``session_steps`` kept each model's absolute path, e.g.
``/home/alice/haru/models/haru_ppo.zip``; a session stored that way by an older haru still
resumes (schema version 4 moves those steps into the table).
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pandas as pd
import pytest
from session_helpers import ROOT, write_protocol

from study.definition.protocol import load_protocol, portable_agent, search_roots
from study.game.model_file import file_sha256
from study.session.manager import registered_agents
from study.session.registration import load_agents, register
from study.session.simulate import SimulatedParticipant
from study.store import session_rows
from study.store.db import open_db
from study.store.export import export
from study.store.session_rows import add_agents


def study_folder(tmp_path: Path) -> tuple[Path, Path]:
    """A project folder: protocols/p.yaml naming models/a.zip (relative) and models/b.zip (absolute)."""
    project = tmp_path / "home" / "alice" / "study"
    (project / "protocols").mkdir(parents=True)
    (project / "models").mkdir()
    for name in ("a", "b"):
        for suffix in (".zip", ".json"):
            shutil.copy(ROOT / "models" / f"haru_ppo{suffix}", project / "models" / f"{name}{suffix}")
    protocol = write_protocol(project / "protocols", name="p")
    text = protocol.read_text().replace("agent: s1", "agent: models/a.zip")
    protocol.write_text(text.replace("agent: s2", f"agent: {project / 'models' / 'b.zip'}"))
    return project, protocol


def test_portable_agent_is_relative_to_the_first_root_that_holds_the_file(tmp_path):
    project = tmp_path / "study"
    roots = [project, project / "protocols", tmp_path / "cwd"]
    assert portable_agent("models/a.zip", str(project / "models" / "a.zip"), roots) == "models/a.zip"
    assert portable_agent(str(project / "m" / "b.zip"), str(project / "m" / "b.zip"), roots) == "m/b.zip"
    assert portable_agent("/srv/x.zip", "/srv/x.zip", roots) == "/srv/x.zip"  # as the protocol names it
    assert portable_agent("s1", "s1", roots) == "s1"


def test_session_steps_and_exports_keep_relative_model_paths_and_their_sha256(tmp_path):
    project, protocol_file = study_folder(tmp_path)
    protocol = load_protocol(protocol_file)
    agents = load_agents(protocol, search_roots(protocol_file), str(protocol_file))
    conn = open_db(project / "study.db")
    session = register(conn, protocol, SimulatedParticipant(protocol, 1), "SIM01", seed=1, agents=agents)
    stored = registered_agents(conn, session.id)
    assert stored == {
        "imitated": {"path": "models/a.zip", "sha256": file_sha256(project / "models" / "a.zip")},
        "self_learned": {"path": "models/b.zip", "sha256": file_sha256(project / "models" / "b.zip")},
    }
    export(conn, tmp_path / "export", parquet=False)
    exported = pd.read_csv(tmp_path / "export" / "agents.csv")
    assert {r.condition: {"path": r.path, "sha256": r.sha256} for r in exported.itertuples()} == stored
    steps = pd.read_csv(tmp_path / "export" / "session_steps.csv")["step"]
    assert not any(s.startswith("agents=") for s in steps)
    named = sorted(c.name for c in (tmp_path / "export").glob("*.csv") if "alice" in c.read_text("utf-8"))
    assert named == ["protocols.csv"]  # only the protocol's own text, which names b.zip that way
    conn.close()

    # Resumed from another folder: found again from the database's folder, the same paths stored.
    again = load_agents(protocol, [project, tmp_path / "elsewhere"], "resume", registered=stored)
    assert {c: (a.path, a.sha256) for c, a in again.items()} == {
        c: (s["path"], s["sha256"]) for c, s in stored.items()
    }


def test_a_session_stored_with_absolute_paths_by_an_older_haru_still_resumes(tmp_path):
    project, protocol_file = study_folder(tmp_path)
    protocol = load_protocol(protocol_file)
    old = {
        cid: {
            "path": str(project / "models" / f"{n}.zip"),
            "sha256": file_sha256(project / "models" / f"{n}.zip"),
        }
        for cid, n in (("imitated", "a"), ("self_learned", "b"))
    }
    conn = open_db(project / "study.db")
    agents = load_agents(protocol, search_roots(protocol_file), str(protocol_file))
    session = register(conn, protocol, SimulatedParticipant(protocol, 1), "SIM01", seed=1, agents=agents)
    add_agents(conn, session.id, old)  # as the migration of an older haru's database leaves them
    assert registered_agents(conn, session.id) == old
    assert session_rows.session_for(conn, "SIM01")["status"] == "registered"
    conn.close()
    resumed = load_agents(protocol, [tmp_path / "elsewhere"], "resume", registered=old)
    assert {c: a.sha256 for c, a in resumed.items()} == {c: s["sha256"] for c, s in old.items()}


def test_one_sha256_rule_for_every_recorded_model(tmp_path):
    from study.game.model_file import ModelFileError, check_sha256, verify_file

    model = tmp_path / "m.zip"
    model.write_bytes(b"weights")
    assert verify_file(model, file_sha256(model), since="it was made", fix="retrain it") == file_sha256(model)
    check_sha256("s1", None, None, since="the session was registered", fix="restore it")  # scripted
    changed = r"m.zip changed since it was made \(sha256 .* in m.json\); retrain it"
    with pytest.raises(ModelFileError, match=changed):
        verify_file(model, "0" * 64, since="it was made", fix="retrain it", recorded_in="m.json")
