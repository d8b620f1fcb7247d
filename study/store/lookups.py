"""Small reads the session layer asks for while registering, running, resuming and counting sessions.

One function per question, each a single query; the session code holds no SQL. Rows come
back as plain tuples or dicts (the edges of the store), never as cursors.
"""

from __future__ import annotations

import json
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from study.store.db import Connection

__all__ = [
    "taken_orders",
    "recent_participants",
    "participant_ids",
    "running_writers",
    "stored_protocol",
    "protocol_texts",
    "round_models",
    "round_state",
    "model_id_for",
    "session_outcomes",
    "taught_versions",
    "study_id",
    "learner_errors",
]


def taken_orders(conn: Connection, protocol_name: str, statuses: tuple[str, ...]) -> list[tuple[str, ...]]:
    """Condition orders of the protocol's sessions whose status is one of ``statuses``, oldest first."""
    rows = conn.execute(
        "SELECT s.condition_order FROM sessions s JOIN protocols p ON p.id = s.protocol_id "
        f"WHERE p.name = ? AND s.status IN ({','.join('?' * len(statuses))}) ORDER BY s.id",
        (protocol_name, *statuses),
    )
    return [tuple(json.loads(r[0])) for r in rows]


def recent_participants(conn: Connection, limit: int = 5) -> list[str]:
    """The participants of the latest ``limit`` sessions, newest first."""
    rows = conn.execute("SELECT participant FROM sessions ORDER BY id DESC LIMIT ?", (int(limit),))
    return [str(r[0]) for r in rows]


def participant_ids(conn: Connection) -> list[str]:
    """Every registered participant's id, sorted."""
    return [str(r[0]) for r in conn.execute("SELECT participant FROM participants ORDER BY participant")]


def running_writers(conn: Connection, session_id: int) -> list[tuple[int | None, str | None]]:
    """(writer pid, writer start) of each round of the session still marked ``running``."""
    rows = conn.execute(
        "SELECT writer_pid, writer_start FROM rounds WHERE session_id = ? AND status = 'running'",
        (int(session_id),),
    )
    return [(r[0], r[1]) for r in rows]


def stored_protocol(conn: Connection, protocol_id: int | None) -> tuple[str, str] | None:
    """(name, YAML text) of a stored protocol, or None when there is no such protocol."""
    if protocol_id is None:
        return None
    row = conn.execute("SELECT name, yaml_text FROM protocols WHERE id = ?", (int(protocol_id),)).fetchone()
    return None if row is None else (str(row[0]), str(row[1]))


def protocol_texts(conn: Connection) -> list[tuple[str, str]]:
    """(name, YAML text) of every stored protocol, in the order they were stored."""
    return [(str(r[0]), str(r[1])) for r in conn.execute("SELECT name, yaml_text FROM protocols ORDER BY id")]


def round_models(conn: Connection, session_id: int) -> list[tuple[str, str]]:
    """Distinct (condition, model sha256) of the session's rounds played by a model."""
    rows = conn.execute(
        "SELECT DISTINCT condition, model_sha256 FROM rounds "
        "WHERE session_id = ? AND model_sha256 IS NOT NULL",
        (int(session_id),),
    )
    return [(str(r[0]), str(r[1])) for r in rows]


def round_state(conn: Connection, round_id: int) -> dict[str, Any] | None:
    """A round's ``status, score_left, score_right`` (scores None before one was committed), or None."""
    row = conn.execute(
        "SELECT status, score_left, score_right FROM rounds WHERE id = ?", (int(round_id),)
    ).fetchone()
    return None if row is None else {"status": row[0], "score_left": row[1], "score_right": row[2]}


def model_id_for(conn: Connection, sha256: str) -> int | None:
    """The id of the first model recorded with this sha256, or None."""
    row = conn.execute("SELECT id FROM models WHERE sha256 = ? ORDER BY id LIMIT 1", (sha256,)).fetchone()
    return None if row is None else int(row[0])


def session_outcomes(conn: Connection) -> list[dict[str, Any]]:
    """One dict per session, oldest first: ``participant, order`` (tuple), ``status, protocol``
    (``?`` when none is stored) and ``stalled`` (its rounds that stalled)."""
    rows = conn.execute(
        "SELECT s.participant, s.condition_order, s.status, COALESCE(p.name, '?') AS name, "
        "(SELECT COUNT(*) FROM rounds r WHERE r.session_id = s.id AND r.status = 'stalled') AS stalled "
        "FROM sessions s LEFT JOIN protocols p ON p.id = s.protocol_id ORDER BY s.id"
    )
    return [
        {
            "participant": str(r[0]),
            "order": tuple(json.loads(r[1])),
            "status": str(r[2]),
            "protocol": str(r[3]),
            "stalled": int(r[4]),
        }
        for r in rows
    ]


def taught_versions(
    conn: Connection, *, session_id: int | None = None, participant: str | None = None
) -> list[dict]:
    """The model versions taught live in a session (or in any session of ``participant``), oldest first.

    Each: ``model_id``, ``path``, ``sha256``, ``created_at`` and the model's ``teaching`` data
    (session, participant, version, rounds, labels). A taught model is one whose data holds a
    ``teaching`` entry (``study.learning.live``).
    """
    rows = conn.execute("SELECT id, path, sha256, data, created_at FROM models ORDER BY id")
    out = []
    for model_id, path, sha256, data, created in rows:
        teaching = json.loads(data or "{}").get("teaching")
        if not isinstance(teaching, dict):
            continue
        if session_id is not None and teaching.get("session") != int(session_id):
            continue
        if participant is not None and teaching.get("participant") != participant:
            continue
        out.append(
            {
                "model_id": int(model_id),
                "path": str(path),
                "sha256": str(sha256),
                "created_at": created,
                "teaching": teaching,
            }
        )
    return out


def study_id(conn: Connection) -> str:
    """The study's own id: made once with the study, kept by ``haru db copy``."""
    return str(conn.execute("SELECT id FROM study").fetchone()[0])


def learner_errors(conn: Connection, *, session_id: int | None = None) -> list[tuple[int, int, str, str]]:
    """(id, session_id, message, created_at) of every live learner failure stored, oldest first."""
    if session_id is None:
        rows = conn.execute("SELECT id, session_id, message, created_at FROM learner_errors ORDER BY id")
    else:
        rows = conn.execute(
            "SELECT id, session_id, message, created_at FROM learner_errors WHERE session_id = ? ORDER BY id",
            (int(session_id),),
        )
    return [(int(r[0]), int(r[1]), str(r[2]), str(r[3])) for r in rows]
