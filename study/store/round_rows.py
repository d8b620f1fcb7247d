"""The rounds and what they recorded: ``rounds``, ``frames``, ``feedback`` and ``serves``. Every
statement on these tables is here (``recorder.RoundRecorder`` writes through it).
"""

from __future__ import annotations

import json
import socket
from collections.abc import Iterable
from typing import Any

import numpy as np
import pandas as pd

from study.state import STATE_FIELDS
from study.store.db import Connection, StoreError, check_choice, found, write
from study.store.db import now as _now
from study.store.recovery import process_alive, process_identity
from study.store.schema import PARTICIPANT, ROUND_STATUSES, winner_case
from study.store.session_rows import session_exists
from study.store.shared import nullable_ints, query_frame, states_from_blobs

__all__ = [
    "rounds",
    "demonstrations",
    "feedback",
    "frames",
    "serves",
    "feedback_events",
    "running_writers",
    "round_models",
    "round_state",
    "start_round",
    "finish_round",
    "claim_round",
    "insert_recorded",
    "status_counts",
    "ended_ids",
    "watch_round_ids",
    "running_ids",
    "stand_in_ids",
    "stale_rounds",
    "recover_interrupted",
    "ROUND_ENDS",
]

ROUND_ENDS = tuple(s for s in ROUND_STATUSES if s != "running")  # how a round can end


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
    df = query_frame(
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
    df.insert(df.columns.get_loc("model_id") + 1, "model_version", nullable_ints(versions))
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
    return query_frame(
        conn,
        "SELECT s.participant, v.round_id, v.frame, v.side, v.delay_frames, v.source FROM serves v "
        f"JOIN rounds r ON r.id = v.round_id JOIN sessions s ON s.id = r.session_id{where} "
        "ORDER BY v.round_id, v.frame",
        params,
    )


def feedback_events(conn: Connection) -> pd.DataFrame:
    """One row per feedback event: ``participant, round_id, press_frame`` (the frame of the
    press), ``credited_frame`` (the frame whose state it labels; empty where not recorded),
    ``value, simulated, given_at`` and Haru's ego state at the credited frame as ``haru_<field>``."""
    df = query_frame(
        conn,
        "SELECT s.participant, b.round_id, b.frame AS press_frame, b.credited_frame, b.value, b.simulated, "
        "b.given_at, b.state FROM feedback b "
        "JOIN rounds r ON r.id = b.round_id JOIN sessions s ON s.id = r.session_id ORDER BY b.round_id, b.id",
    )
    states = states_from_blobs(list(df.pop("state")))
    df["credited_frame"] = nullable_ints(
        [None if v is None or v != v else int(v) for v in df["credited_frame"]]
    )
    df["simulated"] = df["simulated"].astype(bool)
    for j, name in enumerate(STATE_FIELDS):
        df[f"haru_{name}"] = states[:, j]
    return df


def running_writers(conn: Connection, session_id: int) -> list[tuple[int | None, str | None]]:
    """(writer pid, writer start) of each round of the session still marked ``running``."""
    rows = conn.execute(
        "SELECT writer_pid, writer_start FROM rounds WHERE session_id = ? AND status = 'running'",
        (int(session_id),),
    )
    return [(r[0], r[1]) for r in rows]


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


def start_round(
    conn: Connection,
    *,
    session_id: int,
    condition: str,
    round_index: int,
    model_id: int | None,
    model_sha256: str | None,
    agent: str,
    opponent: str = PARTICIPANT,
) -> int:
    """A new round, status ``running``, owned by this process; its id.

    ``opponent`` is who plays the right paddle against Haru: ``participant``, or the name of the
    scripted player of a watch round (``s1``).
    """
    pid, host, start = process_identity()
    with write(conn):
        if not session_exists(conn, int(session_id)):
            raise StoreError(f"no session {session_id} in the database; start_session first")
        cur = conn.execute(
            "INSERT INTO rounds (session_id, condition, round_index, agent, model_id, model_sha256, "
            "status, started_at, writer_pid, writer_host, writer_start, opponent) "
            "VALUES (?, ?, ?, ?, ?, ?, 'running', ?, ?, ?, ?, ?) RETURNING id",
            (
                int(session_id),
                condition,
                int(round_index),
                agent,
                model_id,
                model_sha256,
                _now(),
                pid,
                host,
                start,
                str(opponent),
            ),
        )
        return int(cur.fetchall()[0][0])  # to the end: the statement is done


def _winner(score_left: int, score_right: int, opponent: str) -> str:
    """haru, participant (who played the right paddle), opponent (a scripted one) or tie."""
    if score_left == score_right:
        return "tie"
    if score_left > score_right:
        return "haru"
    return PARTICIPANT if opponent == PARTICIPANT else "opponent"


def finish_round(
    conn: Connection,
    round_id: int,
    *,
    score_left: int,
    score_right: int,
    status: str,
    serves: Iterable = (),
) -> None:
    """Close a round with its final scores (left = Haru, right = its opponent), how it ended, its serves.

    ``status`` is one of ``ROUND_ENDS``; ``serves`` are ``match.Serve`` records (``frame,
    side, delay_frames, source``), written in the same transaction.
    """
    check_choice(status, ROUND_ENDS, "round status")
    rows = [(int(round_id), int(v.frame), str(v.side), int(v.delay_frames), str(v.source)) for v in serves]
    with write(conn):
        row = conn.execute("SELECT opponent FROM rounds WHERE id = ?", (int(round_id),)).fetchone()
        opponent = PARTICIPANT if row is None else str(row[0])
        cur = conn.execute(
            "UPDATE rounds SET score_left = ?, score_right = ?, winner = ?, status = ?, finished_at = ? "
            "WHERE id = ?",
            (
                int(score_left),
                int(score_right),
                _winner(score_left, score_right, opponent),
                status,
                _now(),
                int(round_id),
            ),
        )
        found(cur, "round", round_id)
        conn.executemany("INSERT INTO serves VALUES (?, ?, ?, ?, ?)", rows)


def claim_round(conn: Connection, round_id: int) -> None:
    """Record this process as the writer of ``round_id``, which must be ``running``."""
    pid, host, start = process_identity()
    with write(conn):
        row = conn.execute("SELECT status FROM rounds WHERE id = ?", (round_id,)).fetchone()
        if row is None:
            raise StoreError(f"no round {round_id} in the database; start_round first")
        if row["status"] != "running":
            raise StoreError(f"round {round_id} is already {row['status']}; start_round a new one")
        conn.execute(
            "UPDATE rounds SET writer_pid = ?, writer_host = ?, writer_start = ? WHERE id = ?",
            (pid, host, start, round_id),
        )


def insert_recorded(
    conn: Connection,
    round_id: int,
    batch: list[tuple],
    feedback: tuple | None,
    score: tuple[int, int],
) -> None:
    with write(conn, f"cannot save round {round_id} to", exclusive=False):
        if batch:
            conn.executemany("INSERT INTO frames VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)", batch)
        if feedback is not None:
            conn.execute(
                "INSERT INTO feedback (round_id, frame, value, state, simulated, given_at, credited_frame) "
                "VALUES (?, ?, ?, ?, ?, ?, ?)",
                feedback,
            )
        conn.execute("UPDATE rounds SET score_left = ?, score_right = ? WHERE id = ?", (*score, round_id))


def status_counts(conn: Connection) -> dict[str, int]:
    """Rounds per status."""
    return {r[0]: int(r[1]) for r in conn.execute("SELECT status, COUNT(*) FROM rounds GROUP BY status")}


def ended_ids(conn: Connection, status: str) -> list[int]:
    """The rounds that ended ``status``; a watch round (no participant playing) capped at its set time
    ended as it should and is left out."""
    sql = "SELECT id FROM rounds WHERE status = ? AND NOT (status = 'capped' AND opponent <> ?) ORDER BY id"
    return [int(r[0]) for r in conn.execute(sql, (status, PARTICIPANT))]


def watch_round_ids(conn: Connection) -> list[int]:
    """The rounds a scripted opponent played against Haru (a teaching session's watch rounds)."""
    sql = "SELECT id FROM rounds WHERE opponent <> ? ORDER BY id"
    return [int(r[0]) for r in conn.execute(sql, (PARTICIPANT,))]


def running_ids(conn: Connection) -> list[int]:
    """The rounds marked ``running``."""
    return [int(r[0]) for r in conn.execute("SELECT id FROM rounds WHERE status = 'running' ORDER BY id")]


def stand_in_ids(conn: Connection) -> list[int]:
    """The taught rounds played with no taught version (a random stand-in)."""
    sql = "SELECT id FROM rounds WHERE agent = 'taught' AND model_id IS NULL ORDER BY id"
    return [int(r[0]) for r in conn.execute(sql)]


def stale_rounds(conn: Connection) -> tuple[list[int], list[tuple[int, str]]]:
    """Running rounds whose writer is gone (ids) and those written on other hosts (id, host)."""
    host = socket.gethostname()
    dead: list[int] = []
    elsewhere: list[tuple[int, str]] = []
    rows = conn.execute(
        "SELECT id, writer_pid, writer_host, writer_start FROM rounds WHERE status = 'running' ORDER BY id"
    ).fetchall()
    for row in rows:
        if row["writer_host"] not in (None, host):
            elsewhere.append((int(row["id"]), str(row["writer_host"])))
        elif row["writer_pid"] is None or not process_alive(int(row["writer_pid"]), row["writer_start"]):
            dead.append(int(row["id"]))
    return dead, elsewhere


def recover_interrupted(conn: Connection, *, other_hosts: bool = False) -> list[int]:
    """Mark ``interrupted`` the running rounds whose writing process on this host is gone; their ids.

    The score kept is the last one committed with the round's frames. Rounds written
    on another host are left alone (run this there) unless ``other_hosts``: use that
    only when no other station is playing. A live writer's round here is untouched.
    """
    dead, elsewhere = stale_rounds(conn)
    if other_hosts:
        dead = sorted(dead + [rid for rid, _ in elsewhere])
    if not dead:
        return []
    with write(conn, "cannot mark interrupted rounds in"):
        stamp = _now()
        marked = []
        for round_id in dead:
            cur = conn.execute(
                f"UPDATE rounds SET status = 'interrupted', finished_at = ?, winner = {winner_case()} "
                "WHERE id = ? AND status = 'running'",
                (stamp, round_id),
            )
            if cur.rowcount:
                marked.append(round_id)
    return marked
