"""The ``protocols`` and ``study`` tables: the protocols a study ran and the study's own identity."""

from __future__ import annotations

import hashlib

from study.store.db import Connection, write
from study.store.db import now as _now
from study.store.shared import listing

__all__ = [
    "add_protocol",
    "stored_protocol",
    "protocol_texts",
    "study_id",
    "study_identity",
    "set_study_identity",
    "protocols",
]

protocols = listing(
    "protocols",
    "Protocols: ``protocol_id, name, sha256, yaml_text, created_at``.",
    "SELECT id AS protocol_id, name, sha256, yaml_text, created_at FROM protocols ORDER BY id",
)


def add_protocol(conn: Connection, *, name: str, yaml_text: str) -> int:
    """Store a protocol's YAML text once (same sha256, same id); its id."""
    sha = hashlib.sha256(yaml_text.encode("utf-8")).hexdigest()
    with write(conn):
        conn.execute(
            "INSERT INTO protocols (name, sha256, yaml_text, created_at) VALUES (?, ?, ?, ?) "
            "ON CONFLICT (sha256) DO NOTHING",
            (name, sha, yaml_text, _now()),
        )
        return int(conn.execute("SELECT id FROM protocols WHERE sha256 = ?", (sha,)).fetchone()[0])


def stored_protocol(conn: Connection, protocol_id: int | None) -> tuple[str, str] | None:
    """(name, YAML text) of a stored protocol, or None when there is no such protocol."""
    if protocol_id is None:
        return None
    row = conn.execute("SELECT name, yaml_text FROM protocols WHERE id = ?", (int(protocol_id),)).fetchone()
    return None if row is None else (str(row[0]), str(row[1]))


def protocol_texts(conn: Connection) -> list[tuple[str, str]]:
    """(name, YAML text) of every stored protocol, in the order they were stored."""
    return [(str(r[0]), str(r[1])) for r in conn.execute("SELECT name, yaml_text FROM protocols ORDER BY id")]


def study_id(conn: Connection) -> str:
    """The study's own id: made once with the study, kept by ``haru db copy``."""
    return str(conn.execute("SELECT id FROM study").fetchone()[0])


def study_identity(conn: Connection) -> tuple[str, str]:
    """The study's (id, created_at)."""
    row = conn.execute("SELECT id, created_at FROM study").fetchone()
    return str(row[0]), str(row[1])


def set_study_identity(conn: Connection, study: str, created_at: str) -> None:
    """Make ``conn``'s database the study ``study`` (a copy of it is the same study)."""
    conn.execute("UPDATE study SET id = ?, created_at = ?", (study, created_at))
