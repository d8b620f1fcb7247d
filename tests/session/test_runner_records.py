"""What the session runner stores: a model's sidecar in the models table, no round before readiness."""

from __future__ import annotations

import io
import json
from pathlib import Path

import pytest
from session_helpers import ROOT, write_protocol

from study.definition.protocol import load_protocol
from study.session.console import Console
from study.session.manager import SessionPaused, SessionRunner
from study.session.registration import load_agents, register
from study.session.simulate import SimulatedParticipant
from study.store import model_rows, round_rows, session_rows
from study.store.db import open_db

MODEL = ROOT / "models" / "haru_gailhf_s1.zip"


def test_a_sessions_model_row_carries_the_sidecars_config_data_and_metrics(tmp_path: Path):
    path = write_protocol(tmp_path)
    path.write_text(path.read_text().replace("agent: s1", f"agent: {MODEL}", 1))
    protocol = load_protocol(path)
    agents = load_agents(protocol)
    conn = open_db(tmp_path / "study.db")
    person = SimulatedParticipant(protocol, 3)
    session = register(conn, protocol, person, "SIM01", seed=3, agents=agents)
    SessionRunner(conn, session, protocol, person, agents).run()
    sidecar = json.loads(MODEL.with_suffix(".json").read_text())
    models = model_rows.models(conn)
    assert len(models) == 1
    row = models.iloc[0]
    assert row["sha256"] == sidecar["sha256"] and row["kind"] == "gailhf"
    assert json.loads(row["data"]) == sidecar["data"] and json.loads(row["data"])["simulated"] is True
    assert json.loads(row["config"]) == sidecar["config"]
    assert json.loads(row["metrics"]) == sidecar["metrics"]
    rounds = round_rows.rounds(conn)
    assert rounds.loc[rounds["agent"] == str(MODEL), "model_id"].notna().all()


class Keys(io.StringIO):
    """Lines typed at the console; ``None`` is a Ctrl-C at that prompt."""

    def __init__(self, lines: list[str | None]) -> None:
        super().__init__()
        self.lines = list(lines)

    def readline(self, *args) -> str:
        if not self.lines:
            return ""
        line = self.lines.pop(0)
        if line is None:
            raise KeyboardInterrupt
        return line + "\n"


def test_pausing_at_the_ready_prompt_stores_no_round(tmp_path: Path):
    protocol = load_protocol(write_protocol(tmp_path))
    agents = load_agents(protocol)
    conn = open_db(tmp_path / "study.db")
    session = register(conn, protocol, SimulatedParticipant(protocol, 1), "SIM01", seed=1, agents=agents)
    out = io.StringIO()
    # Briefing, Haru A's introduction, then Ctrl-C at "press Enter when the participant is ready" and pause.
    console = Console(Keys(["", "", None, "p"]), out)
    with pytest.raises(SessionPaused, match="stopped at round 1 of 1 with Haru A"):
        SessionRunner(conn, session, protocol, console, agents).run()
    assert "press Enter when the participant is ready" in out.getvalue()
    assert round_rows.rounds(conn).empty
    assert session_rows.session_for(conn, "SIM01")["status"] == "paused"
