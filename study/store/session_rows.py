"""The participants and their sessions: ``participants``, ``sessions``, ``session_steps``, ``agents``,
``answers`` and ``learner_errors``. Every statement on these tables is here.
"""

from __future__ import annotations

import json
from typing import Any

import numpy as np
import pandas as pd

from study.definition.ids import check_participant_id
from study.store.db import Connection, StoreError, check_choice, found, write
from study.store.db import now as _now
from study.store.schema import SESSION_STATUSES
from study.store.shared import json_text, query_frame

__all__ = [
    "responses",
    "answers",
    "sessions",
    "participants",
    "answers_for",
    "session_steps",
    "session_for",
    "agents",
    "agents_for",
    "learner_failures",
    "add_participant",
    "start_session",
    "set_session_status",
    "log_step",
    "add_agents",
    "record_answer",
    "add_learner_error",
    "taken_orders",
    "recent_participants",
    "participant_ids",
    "session_outcomes",
    "learner_errors",
    "unfinished_sessions",
    "steps_table",
    "session_exists",
    "ORDER_SEP",
    "IDENTIFYING_KEYS",
]

ORDER_SEP = ">"

IDENTIFYING_KEYS = frozenset(
    {"name", "first_name", "last_name", "surname", "full_name", "email", "phone", "address", "birthday"}
)


def responses(conn: Connection) -> pd.DataFrame:
    """One row per questionnaire answer.

    Returns columns ``participant, condition, item, score`` (score an integer).
    """
    return query_frame(
        conn,
        "SELECT s.participant, a.condition, a.item, a.value "
        "FROM answers a JOIN sessions s ON s.id = a.session_id "
        "ORDER BY s.participant, s.id, a.condition, a.instrument, a.item",
        columns=["participant", "condition", "item", "score"],
    )


def answers(conn: Connection) -> pd.DataFrame:
    """Every answer with its instrument and time.

    Returns columns ``participant, session_id, condition, instrument, item, value, answered_at``.
    """
    return query_frame(
        conn,
        "SELECT s.participant, a.session_id, a.condition, a.instrument, a.item, a.value, a.answered_at "
        "FROM answers a JOIN sessions s ON s.id = a.session_id "
        "ORDER BY s.participant, a.session_id, a.condition, a.instrument, a.item",
    )


def sessions(conn: Connection) -> pd.DataFrame:
    """One row per session.

    Returns columns ``participant, session_id, order`` (condition ids in play order
    joined by ``>``), ``status, simulated`` (bool), ``seed, protocol_id, protocol,
    created_at, updated_at, finished_at``.
    """
    df = query_frame(
        conn,
        'SELECT s.participant, s.id AS session_id, s.condition_order AS "order", s.status, s.simulated, '
        "s.seed, "
        "s.protocol_id, p.name AS protocol, s.created_at, s.updated_at, s.finished_at "
        "FROM sessions s LEFT JOIN protocols p ON p.id = s.protocol_id ORDER BY s.id",
    )
    df["order"] = [ORDER_SEP.join(json.loads(o)) for o in df["order"]]
    df["simulated"] = df["simulated"].astype(bool)
    return df


def participants(conn: Connection) -> pd.DataFrame:
    """One row per participant: ``participant, simulated, consent_time`` and one
    ``demo_<key>`` column per demographic answer the protocol asked for."""
    rows = conn.execute(
        "SELECT participant, simulated, consent_time, demographics FROM participants ORDER BY participant"
    ).fetchall()
    base = pd.DataFrame(
        [(r["participant"], bool(r["simulated"]), r["consent_time"]) for r in rows],
        columns=["participant", "simulated", "consent_time"],
    )
    answers = [json.loads(r["demographics"]) for r in rows]
    flat = [{k: json.dumps(v) if isinstance(v, dict | list) else v for k, v in a.items()} for a in answers]
    demo = pd.DataFrame(flat, index=base.index)
    demo.columns = [f"demo_{c}" for c in demo.columns]
    return pd.concat([base, demo[sorted(demo.columns)]], axis=1)


def answers_for(conn: Connection, session_id: int) -> dict[tuple[str, str], int]:
    """A session's answers so far as ``{(condition, item): value}``."""
    rows = conn.execute(
        "SELECT condition, item, value FROM answers WHERE session_id = ? ORDER BY answered_at",
        (int(session_id),),
    )
    return {(r["condition"], r["item"]): int(r["value"]) for r in rows}


def session_steps(conn: Connection, session_id: int) -> list[str]:
    """The steps a session has completed, in the order they were done."""
    rows = conn.execute(
        "SELECT step FROM session_steps WHERE session_id = ? ORDER BY seq", (int(session_id),)
    )
    return [r["step"] for r in rows]


def session_for(conn: Connection, participant: str) -> dict[str, Any] | None:
    """A participant's latest session (``id, participant, protocol_id, order`` as a list,
    ``seed, status, simulated, created_at, updated_at, finished_at``), or None."""
    row = conn.execute(
        "SELECT id, participant, protocol_id, condition_order, seed, status, simulated, created_at, "
        "updated_at, "
        "finished_at FROM sessions WHERE participant = ? ORDER BY id DESC LIMIT 1",
        (participant,),
    ).fetchone()
    if row is None:
        return None
    out = dict(row)
    out["order"] = json.loads(out.pop("condition_order"))
    out["simulated"] = bool(out["simulated"])
    return out


def agents(conn: Connection) -> pd.DataFrame:
    """The agents registered with each session: ``participant, session_id, condition, path,
    sha256`` (empty for a scripted player), ``registered_at``."""
    return query_frame(
        conn,
        "SELECT s.participant, a.session_id, a.condition, a.path, a.sha256, a.registered_at FROM agents a "
        "JOIN sessions s ON s.id = a.session_id ORDER BY a.session_id, a.condition",
    )


def agents_for(conn: Connection, session_id: int) -> dict[str, dict[str, str | None]] | None:
    """``{condition: {"path", "sha256"}}`` registered with a session; None when none were stored."""
    rows = conn.execute(
        "SELECT condition, path, sha256 FROM agents WHERE session_id = ? ORDER BY condition",
        (int(session_id),),
    ).fetchall()
    return {r["condition"]: {"path": r["path"], "sha256": r["sha256"]} for r in rows} or None


def learner_failures(conn: Connection) -> pd.DataFrame:
    """One row per live learner failure: ``participant, session_id, message, created_at``."""
    return query_frame(
        conn,
        "SELECT s.participant, e.session_id, e.message, e.created_at FROM learner_errors e "
        "JOIN sessions s ON s.id = e.session_id ORDER BY e.id",
    )


def add_participant(
    conn: Connection,
    *,
    participant: str,
    demographics: dict,
    consent_time: str | None,
    simulated: bool,
) -> None:
    """Register a pseudonymous participant; adding one again merges the new answers in."""
    try:
        check_participant_id(participant, simulated=bool(simulated))  # the session's own rule
    except ValueError as exc:
        raise StoreError(str(exc)) from None
    named = IDENTIFYING_KEYS.intersection(k.lower() for k in demographics)
    if named:
        raise StoreError(
            f"demographics hold identifying field(s) {sorted(named)}; the store never keeps names or "
            "contact details, remove them from the protocol's demographics"
        )
    with write(conn):
        row = conn.execute(
            "SELECT demographics, consent_time, simulated FROM participants WHERE participant = ?",
            (participant,),
        ).fetchone()
        if row is None:
            conn.execute(
                "INSERT INTO participants (participant, demographics, consent_time, simulated, created_at) "
                "VALUES (?, ?, ?, ?, ?)",
                (participant, json_text(demographics, "demographics"), consent_time, int(simulated), _now()),
            )
            return
        merged = {**json.loads(row["demographics"]), **demographics}
        conn.execute(
            "UPDATE participants SET demographics = ?, consent_time = ? WHERE participant = ?",
            (json_text(merged, "demographics"), consent_time or row["consent_time"], participant),
        )


def start_session(
    conn: Connection,
    *,
    participant: str,
    protocol_id: int | None,
    order: list[str],
    seed: int,
    simulated: bool,
    status: str = "registered",
) -> int:
    """A new session of ``participant`` with its condition order; its id."""
    check_choice(status, SESSION_STATUSES, "session status")
    if not order or not all(isinstance(c, str) and c for c in order):
        raise StoreError(f"order {order!r} must be a non-empty list of condition ids")
    stamp = _now()
    with write(conn):
        if (
            conn.execute("SELECT 1 FROM participants WHERE participant = ?", (participant,)).fetchone()
            is None
        ):
            raise StoreError(f"participant {participant!r} is not registered; call add_participant first")
        cur = conn.execute(
            "INSERT INTO sessions (participant, protocol_id, condition_order, seed, status, simulated, "
            "created_at, updated_at, finished_at) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?) RETURNING id",
            (
                participant,
                protocol_id,
                json.dumps(list(order)),
                int(seed),
                status,
                int(simulated),
                stamp,
                stamp,
                stamp if status in ("complete", "abandoned") else None,
            ),
        )
        return int(cur.fetchall()[0][0])  # to the end: the statement is done


def set_session_status(conn: Connection, session_id: int, status: str) -> None:
    """Move a session to ``status`` (registered|running|paused|complete|abandoned)."""
    check_choice(status, SESSION_STATUSES, "session status")
    stamp = _now()
    finished = stamp if status in ("complete", "abandoned") else None
    with write(conn):
        cur = conn.execute(
            "UPDATE sessions SET status = ?, updated_at = ?, finished_at = ? WHERE id = ?",
            (status, stamp, finished, int(session_id)),
        )
        found(cur, "session", session_id)


def log_step(conn: Connection, session_id: int, step: str) -> None:
    """Record that ``step`` of a session is done (again is a no-op)."""
    with write(conn):
        if conn.execute("SELECT 1 FROM sessions WHERE id = ?", (int(session_id),)).fetchone() is None:
            raise StoreError(f"no session {session_id} in the database; start_session first")
        conn.execute(
            "INSERT INTO session_steps (session_id, step, seq, done_at) VALUES "
            "(?, ?, (SELECT COALESCE(MAX(seq), 0) + 1 FROM session_steps WHERE session_id = ?), ?) "
            "ON CONFLICT (session_id, step) DO NOTHING",
            (int(session_id), step, int(session_id), _now()),
        )


def add_agents(conn: Connection, session_id: int, agents: dict[str, dict[str, str | None]]) -> None:
    """Store each condition's agent loaded at registration: ``{condition: {"path", "sha256"}}``.

    ``path`` is the model file relative to the protocol's project folder (or a scripted
    player's name); ``sha256`` is None for a scripted player. A condition again replaces it.
    """
    rows = []
    for condition, agent in sorted(agents.items()):
        path, sha = agent.get("path"), agent.get("sha256")
        if not isinstance(path, str) or not path:
            raise StoreError(f"agent of condition {condition!r} has no path {path!r}; give its model file")
        rows.append((int(session_id), condition, path, sha, _now()))
    with write(conn):
        if conn.execute("SELECT 1 FROM sessions WHERE id = ?", (int(session_id),)).fetchone() is None:
            raise StoreError(f"no session {session_id} in the database; start_session first")
        conn.executemany(
            "INSERT INTO agents (session_id, condition, path, sha256, registered_at) "
            "VALUES (?, ?, ?, ?, ?) ON CONFLICT (session_id, condition) DO UPDATE SET "
            "path = excluded.path, sha256 = excluded.sha256, registered_at = excluded.registered_at",
            rows,
        )


def record_answer(
    conn: Connection, *, session_id: int, condition: str, instrument: str, item: str, value: int
) -> None:
    """Store one questionnaire answer now; answering the same item again replaces it."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise StoreError(f"answer to {instrument}/{item} must be an integer, got {value!r}")
    with write(conn, "cannot save the answer to", exclusive=False):
        if conn.execute("SELECT 1 FROM sessions WHERE id = ?", (int(session_id),)).fetchone() is None:
            raise StoreError(f"no session {session_id} in the database; start_session first")
        conn.execute(
            "INSERT INTO answers (session_id, condition, instrument, item, value, answered_at) "
            "VALUES (?, ?, ?, ?, ?, ?) ON CONFLICT (session_id, condition, instrument, item) "
            "DO UPDATE SET value = excluded.value, answered_at = excluded.answered_at",
            (int(session_id), condition, instrument, item, int(value), _now()),
        )


def add_learner_error(conn: Connection, session_id: int, message: str) -> int:
    """Record that the session's live learner failed, ``message`` on one line; its id."""
    line = " ".join(str(message).split())[:2000]
    with write(conn):
        cur = conn.execute(
            "INSERT INTO learner_errors (session_id, message, created_at) VALUES (?, ?, ?) RETURNING id",
            (int(session_id), line, _now()),
        )
        return int(cur.fetchall()[0][0])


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


def unfinished_sessions(conn: Connection) -> list[tuple[int, str, str]]:
    """(id, participant, status) of every session not complete or abandoned."""
    sql = (
        "SELECT id, participant, status FROM sessions "
        "WHERE status IN ('registered', 'running', 'paused') ORDER BY id"
    )
    return [(int(r[0]), str(r[1]), str(r[2])) for r in conn.execute(sql)]


def steps_table(conn: Connection):
    """Every done step of every session: ``participant, session_id, step, seq, done_at``."""
    return query_frame(
        conn,
        "SELECT s.participant, t.session_id, t.step, t.seq, t.done_at FROM session_steps t "
        "JOIN sessions s ON s.id = t.session_id ORDER BY t.session_id, t.seq",
    )


def session_exists(conn: Connection, session_id: int) -> bool:
    """Whether the store has the session ``session_id``."""
    return conn.execute("SELECT 1 FROM sessions WHERE id = ?", (int(session_id),)).fetchone() is not None
