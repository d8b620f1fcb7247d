"""Reads from the study database: tidy DataFrames and numpy arrays, never a write.

The analysis package may import this module and ``study.store.db.open_db``; nothing
here touches identifying fields (the store holds no names; writer pids and hosts
are never returned).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from study.state import STATE_DIM, STATE_FIELDS
from study.store.db import table_names
from study.store.schema import PARTICIPANT

if TYPE_CHECKING:
    from study.store.db import Connection

__all__ = [
    "responses",
    "answers",
    "sessions",
    "participants",
    "rounds",
    "answers_for",
    "session_steps",
    "session_for",
    "agents",
    "agents_for",
    "demonstrations",
    "feedback",
    "feedback_events",
    "frames",
    "serves",
    "curves",
    "models",
    "training_runs",
    "protocols",
    "learner_failures",
    "table_counts",
    "states_from_blobs",
    "ORDER_SEP",
]

ORDER_SEP = ">"


def _frame(conn: Connection, sql: str, params: tuple = (), columns: list[str] | None = None):
    cur = conn.execute(sql, params)
    names = columns or [d[0] for d in cur.description]
    return pd.DataFrame([tuple(r) for r in cur.fetchall()], columns=names)


def states_from_blobs(blobs: list[bytes]) -> np.ndarray:
    """(n, STATE_DIM) float32 ego states from their stored 28-byte blobs."""
    if not blobs:
        return np.zeros((0, STATE_DIM), dtype=np.float32)
    return np.frombuffer(b"".join(blobs), dtype="<f4").reshape(-1, STATE_DIM).astype(np.float32)


def responses(conn: Connection) -> pd.DataFrame:
    """One row per questionnaire answer.

    Returns columns ``participant, condition, item, score`` (score an integer).
    """
    return _frame(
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
    return _frame(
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
    df = _frame(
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


def rounds(conn: Connection) -> pd.DataFrame:
    """One row per round.

    Returns columns ``participant, session_id, condition, round, opponent`` (who played
    the right paddle: ``participant``, or a scripted player such as ``s1`` in a watch round),
    ``score_haru, score_opponent`` (the right paddle's points, whoever played it),
    ``score_human`` (the participant's points; empty when the participant did not play),
    ``winner`` (haru|participant|opponent|tie, empty before a score), ``status, round_id,
    agent, model_id, model_version`` (a taught model's version in its session, else empty),
    ``model_sha256, frames, feedback, started_at, finished_at``.
    Every round is listed: only those with status ``complete`` have a finished score.
    """
    df = _frame(
        conn,
        "SELECT s.participant, r.session_id, r.condition, r.round_index AS round, r.opponent, "
        "r.score_left AS score_haru, r.score_right AS score_opponent, "
        f"CASE WHEN r.opponent = '{PARTICIPANT}' THEN r.score_right END AS score_human, "
        "r.winner, r.status, r.id AS round_id, r.agent, r.model_id, m.data AS model_data, "
        "r.model_sha256, (SELECT COUNT(*) FROM frames f WHERE f.round_id = r.id) AS frames, "
        "(SELECT COUNT(*) FROM feedback b WHERE b.round_id = r.id) AS feedback, r.started_at, r.finished_at "
        "FROM rounds r JOIN sessions s ON s.id = r.session_id LEFT JOIN models m ON m.id = r.model_id "
        "ORDER BY r.id",
    )
    versions = [_taught_version(d) for d in df.pop("model_data")]
    df.insert(df.columns.get_loc("model_id") + 1, "model_version", _nullable_ints(versions))
    return df


def _taught_version(data: object) -> int | None:
    """A model's version in its teaching session (its ``data.teaching.version``), else None."""
    if not isinstance(data, str) or not data:
        return None
    try:
        version = (json.loads(data).get("teaching") or {}).get("version")
    except (ValueError, AttributeError):
        return None
    return int(version) if isinstance(version, int) else None


def _nullable_ints(values: list[int | None]):
    return pd.array(values, dtype="Int64")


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
    return _frame(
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


def _round_filter(participant: str | None, round_ids: list[int] | None):
    where, params = [], []
    if participant is not None:
        where.append("s.participant = ?")
        params.append(participant)
    if round_ids is not None:
        where.append(f"r.id IN ({','.join('?' * len(round_ids))})" if round_ids else "1 = 0")
        params.extend(int(i) for i in round_ids)
    return (" WHERE " + " AND ".join(where)) if where else "", tuple(params)


def _states_with(conn: Connection, select: str, order: str, dtype, participant, round_ids):
    """``select``'s (state blob, value) rows of the rounds chosen, as states and a ``dtype`` array."""
    where, params = _round_filter(participant, round_ids)
    sql = f"{select} JOIN sessions s ON s.id = r.session_id{where} ORDER BY {order}"
    rows = conn.execute(sql, params).fetchall()
    return states_from_blobs([r[0] for r in rows]), np.array([r[1] for r in rows], dtype=dtype)


def demonstrations(
    conn: Connection, *, participant: str | None = None, round_ids: list[int] | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """The human's (right side's) ego states ``(n, 7)`` float32 and actions ``(n,)`` int64,
    in round then frame order, from the rounds selected (all by default)."""
    select = "SELECT f.state_right, f.action_right FROM frames f JOIN rounds r ON r.id = f.round_id"
    return _states_with(conn, select, "f.round_id, f.idx", np.int64, participant, round_ids)


def feedback(
    conn: Connection, *, participant: str | None = None, round_ids: list[int] | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Haru's ego states ``(n, 7)`` float32 at each feedback event and the values ``(n,)`` float32."""
    select = "SELECT b.state, b.value FROM feedback b JOIN rounds r ON r.id = b.round_id"
    return _states_with(conn, select, "b.round_id, b.frame, b.id", np.float32, participant, round_ids)


def frames(conn: Connection, *, round_ids: list[int] | None = None) -> pd.DataFrame:
    """One row per frame: ``round_id, frame, time, action_haru, action_human, reward_haru,
    reward_human, score_haru, score_human``, then Haru's ego state as ``haru_<field>`` and
    the human's as ``human_<field>`` for each of ``pong.STATE_FIELDS``."""
    where, params = _round_filter(None, round_ids)
    rows = conn.execute(
        "SELECT f.round_id, f.idx, f.t, f.action_left, f.action_right, f.reward_left, f.reward_right, "
        "f.score_left, f.score_right, f.state_left, f.state_right FROM frames f "
        f"JOIN rounds r ON r.id = f.round_id JOIN sessions s ON s.id = r.session_id{where} "
        "ORDER BY f.round_id, f.idx",
        params,
    ).fetchall()
    head = [
        "round_id",
        "frame",
        "time",
        "action_haru",
        "action_human",
        "reward_haru",
        "reward_human",
        "score_haru",
        "score_human",
    ]
    df = pd.DataFrame([tuple(r)[:9] for r in rows], columns=head)
    for side, col in (("haru", 9), ("human", 10)):
        states = states_from_blobs([r[col] for r in rows])
        for j, name in enumerate(STATE_FIELDS):
            df[f"{side}_{name}"] = states[:, j]
    return df


def serves(conn: Connection, round_ids: list[int] | None = None) -> pd.DataFrame:
    """One row per serve: ``participant, round_id, frame`` (first frame with the ball in play),
    ``side`` (left = Haru, right = the human), ``delay_frames`` (from the point), ``source``."""
    where, params = _round_filter(None, round_ids)
    return _frame(
        conn,
        "SELECT s.participant, v.round_id, v.frame, v.side, v.delay_frames, v.source FROM serves v "
        f"JOIN rounds r ON r.id = v.round_id JOIN sessions s ON s.id = r.session_id{where} "
        "ORDER BY v.round_id, v.frame",
        params,
    )


def learner_failures(conn: Connection) -> pd.DataFrame:
    """One row per live learner failure: ``participant, session_id, message, created_at``."""
    return _frame(
        conn,
        "SELECT s.participant, e.session_id, e.message, e.created_at FROM learner_errors e "
        "JOIN sessions s ON s.id = e.session_id ORDER BY e.id",
    )


def feedback_events(conn: Connection) -> pd.DataFrame:
    """One row per feedback event: ``participant, round_id, press_frame`` (the frame of the
    press), ``credited_frame`` (the frame whose state it labels; empty where not recorded),
    ``value, simulated, given_at`` and Haru's ego state at the credited frame as ``haru_<field>``."""
    df = _frame(
        conn,
        "SELECT s.participant, b.round_id, b.frame AS press_frame, b.credited_frame, b.value, b.simulated, "
        "b.given_at, b.state FROM feedback b "
        "JOIN rounds r ON r.id = b.round_id JOIN sessions s ON s.id = r.session_id ORDER BY b.round_id, b.id",
    )
    states = states_from_blobs(list(df.pop("state")))
    df["credited_frame"] = _nullable_ints(
        [None if v is None or v != v else int(v) for v in df["credited_frame"]]
    )
    df["simulated"] = df["simulated"].astype(bool)
    for j, name in enumerate(STATE_FIELDS):
        df[f"haru_{name}"] = states[:, j]
    return df


def _listing(name: str, doc: str, sql: str) -> Callable[[Connection], pd.DataFrame]:
    """A reader named ``name`` of one table's rows as ``sql`` selects them, documented by ``doc``."""

    def read(conn: Connection) -> pd.DataFrame:
        return _frame(conn, sql)

    read.__name__ = read.__qualname__ = name
    read.__doc__ = doc
    return read


curves = _listing(
    "curves",
    "Learning curves: ``method, strategy, seed, step, episode_reward, run_id, model_id``.",
    "SELECT t.method, t.strategy, t.seed, c.step, c.episode_reward, t.id AS run_id, t.model_id "
    "FROM curve_points c JOIN training_runs t ON t.id = c.run_id ORDER BY t.id, c.step",
)
models = _listing(
    "models",
    "Models: ``model_id, kind, path, sha256, config, data, metrics`` (JSON text), ``created_at``.",
    "SELECT id AS model_id, kind, path, sha256, config, data, metrics, created_at FROM models ORDER BY id",
)
training_runs = _listing(
    "training_runs",
    "Training runs: ``run_id, model_id, method, strategy, seed, config`` (JSON text), ``created_at``.",
    "SELECT id AS run_id, model_id, method, strategy, seed, config, created_at "
    "FROM training_runs ORDER BY id",
)
protocols = _listing(
    "protocols",
    "Protocols: ``protocol_id, name, sha256, yaml_text, created_at``.",
    "SELECT id AS protocol_id, name, sha256, yaml_text, created_at FROM protocols ORDER BY id",
)


def table_counts(conn: Connection) -> dict[str, int]:
    """Rows per table of the schema."""
    names = table_names(conn)
    return {n: int(conn.execute(f'SELECT COUNT(*) FROM "{n}"').fetchone()[0]) for n in names}
