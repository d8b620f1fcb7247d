"""Writes to the study database, one function per record kind; each call commits.

Frames go through ``RoundRecorder``, a match listener that commits frames in batches
(at least every half second of play) and each feedback event at once. A process that
dies mid-round leaves its round ``running``; ``recover_interrupted`` (in
``study.store.recovery``) marks such rounds ``interrupted`` once their writer is gone.
"""

from __future__ import annotations

import hashlib
import json
import sqlite3
from typing import Any

import numpy as np

from study.store.db import StoreError, write
from study.store.db import now as _now
from study.store.recovery import process_identity, recover_interrupted
from study.store.schema import MODEL_KINDS, SESSION_STATUSES

__all__ = [
    "add_protocol",
    "add_participant",
    "start_session",
    "set_session_status",
    "log_step",
    "start_round",
    "finish_round",
    "RoundRecorder",
    "record_answer",
    "add_model",
    "add_training_run",
    "add_curve_points",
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


def state_blob(state: np.ndarray) -> bytes:
    """An ego state as 7 little-endian float32 values."""
    return np.asarray(state, dtype="<f4").tobytes()


def add_protocol(conn: sqlite3.Connection, *, name: str, yaml_text: str) -> int:
    """Store a protocol's YAML text once (same sha256, same id); its id."""
    sha = hashlib.sha256(yaml_text.encode("utf-8")).hexdigest()
    with write(conn):
        conn.execute(
            "INSERT OR IGNORE INTO protocols (name, sha256, yaml_text, created_at) VALUES (?, ?, ?, ?)",
            (name, sha, yaml_text, _now()),
        )
        return int(conn.execute("SELECT id FROM protocols WHERE sha256 = ?", (sha,)).fetchone()[0])


def add_participant(
    conn: sqlite3.Connection,
    *,
    participant: str,
    demographics: dict,
    consent_time: str | None,
    simulated: bool,
) -> None:
    """Register a pseudonymous participant; adding one again merges the new answers in."""
    if not isinstance(participant, str) or not participant.strip():
        raise StoreError(f"participant id {participant!r} must be a non-empty text id such as P001")
    if bool(simulated) != participant.startswith("SIM"):
        raise StoreError(
            f"participant {participant!r} with simulated={bool(simulated)}: simulated participants' "
            "ids start with SIM and only theirs do"
        )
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
    conn: sqlite3.Connection,
    *,
    participant: str,
    protocol_id: int | None,
    order: list[str],
    seed: int,
    simulated: bool,
    status: str = "registered",
) -> int:
    """A new session of ``participant`` with its condition order; its id."""
    _check(status, SESSION_STATUSES, "session status")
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
            "created_at, updated_at, finished_at) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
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
        return int(cur.lastrowid)


def set_session_status(conn: sqlite3.Connection, session_id: int, status: str) -> None:
    """Move a session to ``status`` (registered|running|paused|complete|abandoned)."""
    _check(status, SESSION_STATUSES, "session status")
    stamp = _now()
    finished = stamp if status in ("complete", "abandoned") else None
    with write(conn):
        cur = conn.execute(
            "UPDATE sessions SET status = ?, updated_at = ?, finished_at = ? WHERE id = ?",
            (status, stamp, finished, int(session_id)),
        )
        _found(cur, "session", session_id)


def log_step(conn: sqlite3.Connection, session_id: int, step: str) -> None:
    """Record that ``step`` of a session is done (again is a no-op)."""
    with write(conn):
        if conn.execute("SELECT 1 FROM sessions WHERE id = ?", (int(session_id),)).fetchone() is None:
            raise StoreError(f"no session {session_id} in the database; start_session first")
        conn.execute(
            "INSERT OR IGNORE INTO session_steps (session_id, step, seq, done_at) VALUES "
            "(?, ?, (SELECT COUNT(*) + 1 FROM session_steps WHERE session_id = ?), ?)",
            (int(session_id), step, int(session_id), _now()),
        )


def start_round(
    conn: sqlite3.Connection,
    *,
    session_id: int,
    condition: str,
    round_index: int,
    model_id: int | None,
    model_sha256: str | None,
    agent: str,
) -> int:
    """A new round, status ``running``, owned by this process; its id."""
    pid, host, start = process_identity()
    with write(conn):
        if conn.execute("SELECT 1 FROM sessions WHERE id = ?", (int(session_id),)).fetchone() is None:
            raise StoreError(f"no session {session_id} in the database; start_session first")
        cur = conn.execute(
            "INSERT INTO rounds (session_id, condition, round_index, agent, model_id, model_sha256, "
            "status, started_at, writer_pid, writer_host, writer_start) "
            "VALUES (?, ?, ?, ?, ?, ?, 'running', ?, ?, ?, ?)",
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
            ),
        )
        return int(cur.lastrowid)


def _winner(score_left: int, score_right: int) -> str:
    return "haru" if score_left > score_right else "human" if score_right > score_left else "tie"


def finish_round(
    conn: sqlite3.Connection, round_id: int, *, score_left: int, score_right: int, status: str
) -> None:
    """Close a round with its final scores (left = Haru, right = human) as complete or interrupted."""
    _check(status, ("complete", "interrupted"), "round status")
    with write(conn):
        cur = conn.execute(
            "UPDATE rounds SET score_left = ?, score_right = ?, winner = ?, status = ?, finished_at = ? "
            "WHERE id = ?",
            (
                int(score_left),
                int(score_right),
                _winner(score_left, score_right),
                status,
                _now(),
                int(round_id),
            ),
        )
        _found(cur, "round", round_id)


class RoundRecorder:
    """A match listener that writes one round's frames and feedback to the store.

    Frames are buffered and committed when ``flush_frames`` are waiting or
    ``flush_seconds`` of play time have passed, and at every point, so a kill loses
    at most that much; a feedback event commits at once (with the frames before it).
    ``on_end`` finishes the round, ``interrupted`` when the trajectory says so.
    """

    def __init__(
        self,
        conn: sqlite3.Connection,
        round_id: int,
        *,
        flush_seconds: float = 0.5,
        flush_frames: int = 30,
    ) -> None:
        if not 0 < flush_seconds <= 1.0:
            raise StoreError(f"flush_seconds={flush_seconds}: must be in (0, 1] so a kill loses under 1 s")
        self.conn = conn
        self.round_id = int(round_id)
        self.flush_seconds = flush_seconds
        self.flush_frames = max(1, int(flush_frames))
        self.frames_written = 0
        self.feedback_written = 0
        self.failed = False
        self._buffer: list[tuple] = []
        self._last_flush_time = 0.0
        self._time = 0.0
        self._score = (0, 0)
        pid, host, start = process_identity()
        with write(conn):
            row = conn.execute("SELECT status FROM rounds WHERE id = ?", (self.round_id,)).fetchone()
            if row is None:
                raise StoreError(f"no round {round_id} in the database; start_round first")
            if row["status"] != "running":
                raise StoreError(f"round {round_id} is already {row['status']}; start_round a new one")
            conn.execute(
                "UPDATE rounds SET writer_pid = ?, writer_host = ?, writer_start = ? WHERE id = ?",
                (pid, host, start, self.round_id),
            )

    def on_frame(self, frame) -> None:
        """Buffer a frame; commit the batch when it is due."""
        self._buffer.append(
            (
                self.round_id,
                int(frame.index),
                float(frame.time),
                state_blob(frame.state_left),
                state_blob(frame.state_right),
                int(frame.action_left),
                int(frame.action_right),
                float(frame.reward_left),
                float(frame.reward_right),
                int(frame.score_left),
                int(frame.score_right),
            )
        )
        self._score = (int(frame.score_left), int(frame.score_right))
        self._time = float(frame.time)
        if len(self._buffer) >= self.flush_frames or self._time - self._last_flush_time >= self.flush_seconds:
            self.flush()

    def on_point(self, scorer: str, score_left: int, score_right: int) -> None:
        """Commit at every point, with the running score on the round."""
        self._score = (int(score_left), int(score_right))
        self.flush()

    def on_feedback(self, event) -> None:
        """Commit a feedback event (and the frames buffered before it) at once."""
        self._commit(
            (
                self.round_id,
                int(event.frame),
                float(event.value),
                state_blob(event.state),
                int(bool(getattr(event, "simulated", False))),
                _now(),
            )
        )
        self.feedback_written += 1

    def on_end(self, trajectory) -> None:
        """Commit what is left and finish the round (``interrupted`` if it was cut short)."""
        failed_before = self.failed
        status = "interrupted" if trajectory.interrupted or self.failed else "complete"
        score = trajectory.final_score if len(trajectory) else self._score
        try:
            self.flush()
            finish_round(self.conn, self.round_id, score_left=score[0], score_right=score[1], status=status)
        except StoreError:
            if not failed_before:  # a first failure is news; after one, the match is already stopping on it
                raise

    def flush(self) -> None:
        """Commit the buffered frames now."""
        if self._buffer:
            self._commit(None)

    def _commit(self, feedback: tuple | None) -> None:
        batch = self._buffer
        try:
            with write(self.conn, f"cannot save round {self.round_id} to"):
                if batch:
                    self.conn.executemany(
                        "INSERT INTO frames VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)", batch
                    )
                if feedback is not None:
                    self.conn.execute(
                        "INSERT INTO feedback (round_id, frame, value, state, simulated, given_at) "
                        "VALUES (?, ?, ?, ?, ?, ?)",
                        feedback,
                    )
                self.conn.execute(
                    "UPDATE rounds SET score_left = ?, score_right = ? WHERE id = ?",
                    (*self._score, self.round_id),
                )
        except StoreError:
            self.failed = True
            raise
        self.frames_written += len(batch)
        self._buffer = []
        self._last_flush_time = self._time


def record_answer(
    conn: sqlite3.Connection, *, session_id: int, condition: str, instrument: str, item: str, value: int
) -> None:
    """Store one questionnaire answer now; answering the same item again replaces it."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise StoreError(f"answer to {instrument}/{item} must be an integer, got {value!r}")
    with write(conn, "cannot save the answer to"):
        if conn.execute("SELECT 1 FROM sessions WHERE id = ?", (int(session_id),)).fetchone() is None:
            raise StoreError(f"no session {session_id} in the database; start_session first")
        conn.execute(
            "INSERT INTO answers (session_id, condition, instrument, item, value, answered_at) "
            "VALUES (?, ?, ?, ?, ?, ?) ON CONFLICT (session_id, condition, instrument, item) "
            "DO UPDATE SET value = excluded.value, answered_at = excluded.answered_at",
            (int(session_id), condition, instrument, item, int(value), _now()),
        )


def add_model(
    conn: sqlite3.Connection, *, kind: str, path: str, sha256: str, config: dict, data: dict, metrics: dict
) -> int:
    """Record a model file (scripted|ppo|gail|gailhf) with how it was made; its id."""
    _check(kind, MODEL_KINDS, "model kind")
    with write(conn):
        cur = conn.execute(
            "INSERT INTO models (kind, path, sha256, config, data, metrics, created_at) "
            "VALUES (?, ?, ?, ?, ?, ?, ?)",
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
        return int(cur.lastrowid)


def add_training_run(
    conn: sqlite3.Connection,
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
            "VALUES (?, ?, ?, ?, ?, ?)",
            (model_id, method, strategy, int(seed), _json(config, "config"), _now()),
        )
        return int(cur.lastrowid)


def add_curve_points(conn: sqlite3.Connection, run_id: int, rows: list[tuple[int, float]]) -> None:
    """Add (step, episode_reward) points to a run's learning curve (a step again replaces it)."""
    data = [(int(run_id), int(step), float(reward)) for step, reward in rows]
    with write(conn):
        if conn.execute("SELECT 1 FROM training_runs WHERE id = ?", (int(run_id),)).fetchone() is None:
            raise StoreError(f"no training run {run_id} in the database; add_training_run first")
        conn.executemany("INSERT OR REPLACE INTO curve_points VALUES (?, ?, ?)", data)


def _check(value: str, allowed: tuple[str, ...], what: str) -> None:
    if value not in allowed:
        raise StoreError(f"{what} {value!r} is not one of {', '.join(allowed)}")


def _found(cur: sqlite3.Cursor, what: str, ident: int) -> None:
    if cur.rowcount == 0:
        raise StoreError(f"no {what} {ident} in the database")
