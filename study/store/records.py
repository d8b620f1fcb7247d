"""Writes to the study database, one function per record kind; each call commits.

Frames go through ``RoundRecorder``, a match listener that commits frames in batches
(at least every half second of play) and each feedback event at once. A process that
dies mid-round leaves its round ``running``; ``recover_interrupted`` (in
``study.store.recovery``) marks such rounds ``interrupted`` once their writer is gone.
"""

from __future__ import annotations

import hashlib
import json
from typing import Any

import numpy as np

from study.definition.ids import check_participant_id
from study.store.db import Connection, StoreError, check_choice, found, write
from study.store.db import now as _now
from study.store.recorder import RoundRecorder, finish_round, start_round, state_blob
from study.store.recovery import recover_interrupted
from study.store.schema import MODEL_KINDS, SESSION_STATUSES

__all__ = [
    "add_protocol",
    "add_participant",
    "start_session",
    "set_session_status",
    "log_step",
    "add_agents",
    "start_round",
    "finish_round",
    "RoundRecorder",
    "record_answer",
    "add_model",
    "add_model_file",
    "add_training_run",
    "add_curve_points",
    "add_learner_error",
    "set_run_model",
    "IDENTIFYING_KEYS",
    "state_blob",
    "recover_interrupted",
]

IDENTIFYING_KEYS = frozenset(
    {"name", "first_name", "last_name", "surname", "full_name", "email", "phone", "address", "birthday"}
)


def _json(value: dict, what: str) -> str:
    if not isinstance(value, dict):
        raise StoreError(f"{what} must be a dict, got {type(value).__name__}")
    try:
        return json.dumps(value, sort_keys=True, default=_plain)
    except (TypeError, ValueError) as exc:
        raise StoreError(f"{what} cannot be stored as JSON: {exc}") from exc


def _plain(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"{type(value).__name__} is not JSON serialisable")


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
                (participant, _json(demographics, "demographics"), consent_time, int(simulated), _now()),
            )
            return
        merged = {**json.loads(row["demographics"]), **demographics}
        conn.execute(
            "UPDATE participants SET demographics = ?, consent_time = ? WHERE participant = ?",
            (_json(merged, "demographics"), consent_time or row["consent_time"], participant),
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


def add_model(
    conn: Connection, *, kind: str, path: str, sha256: str, config: dict, data: dict, metrics: dict
) -> int:
    """Record a model file (scripted|ppo|gail|gailhf) with how it was made; its id."""
    check_choice(kind, MODEL_KINDS, "model kind")
    with write(conn):
        cur = conn.execute(
            "INSERT INTO models (kind, path, sha256, config, data, metrics, created_at) "
            "VALUES (?, ?, ?, ?, ?, ?, ?) RETURNING id",
            (
                kind,
                str(path),
                sha256,
                _json(config, "config"),
                _json(data, "data"),
                _json(metrics, "metrics"),
                _now(),
            ),
        )
        return int(cur.fetchall()[0][0])  # to the end: the statement is done


def add_model_file(conn: Connection, path: str, meta: dict) -> int:
    """Record a model file from its sidecar ``meta`` (``kind``, ``sha256``, ``config``, ``data``,
    ``metrics``: ``study.game.model_file``); its id."""
    return add_model(
        conn,
        kind=meta["kind"],
        path=str(path),
        sha256=meta["sha256"],
        config=meta["config"],
        data=meta["data"],
        metrics=meta["metrics"],
    )


def add_training_run(
    conn: Connection,
    *,
    model_id: int | None,
    method: str,
    strategy: str | None,
    seed: int,
    config: dict,
) -> int:
    """Record a training run (its learning curve follows with ``add_curve_points``); its id."""
    with write(conn):
        cur = conn.execute(
            "INSERT INTO training_runs (model_id, method, strategy, seed, config, created_at) "
            "VALUES (?, ?, ?, ?, ?, ?) RETURNING id",
            (model_id, method, strategy, int(seed), _json(config, "config"), _now()),
        )
        return int(cur.fetchall()[0][0])  # to the end: the statement is done


def set_run_model(conn: Connection, run_id: int, model_id: int) -> None:
    """Record ``model_id`` as the newest model a (live) training run has produced."""
    with write(conn):
        cur = conn.execute("UPDATE training_runs SET model_id = ? WHERE id = ?", (int(model_id), int(run_id)))
        found(cur, "training run", run_id)


def add_curve_points(conn: Connection, run_id: int, rows: list[tuple[int, float]]) -> None:
    """Add (step, episode_reward) points to a run's learning curve (a step again replaces it)."""
    data = [(int(run_id), int(step), float(reward)) for step, reward in rows]
    with write(conn):
        if conn.execute("SELECT 1 FROM training_runs WHERE id = ?", (int(run_id),)).fetchone() is None:
            raise StoreError(f"no training run {run_id} in the database; add_training_run first")
        conn.executemany(
            "INSERT INTO curve_points (run_id, step, episode_reward) VALUES (?, ?, ?) "
            "ON CONFLICT (run_id, step) DO UPDATE SET episode_reward = excluded.episode_reward",
            data,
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
