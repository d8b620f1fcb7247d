"""Fixtures for the store tests: real SQLite files in a temporary folder."""

from __future__ import annotations

from pathlib import Path

import pytest

from study.store.db import open_db
from study.store.protocol_rows import add_protocol
from study.store.session_rows import add_participant, start_session


@pytest.fixture
def db_path(tmp_path: Path) -> Path:
    return tmp_path / "study.db"


@pytest.fixture
def conn(db_path: Path):
    c = open_db(db_path)
    yield c
    c.close()


@pytest.fixture
def session_id(conn) -> int:
    """A registered simulated participant's session with two conditions."""
    protocol = add_protocol(conn, name="test", yaml_text="conditions: [imitated, self_learned]\n")
    add_participant(conn, participant="SIM001", demographics={"age": 31}, consent_time=None, simulated=True)
    return start_session(
        conn,
        participant="SIM001",
        protocol_id=protocol,
        order=["imitated", "self_learned"],
        seed=7,
        simulated=True,
    )
