"""Rounds: starting and finishing one, and ``RoundRecorder``, the match listener that writes it.

Frames are committed in batches (at least every half second of play, and at each
point), each feedback event at once; ego states are stored as 7 float32 (28 bytes).
A round records the process writing it, so ``recovery.recover_interrupted`` can mark
one left ``running`` by a dead process ``interrupted``.
"""

from __future__ import annotations

import sqlite3

import numpy as np

from study.store.db import StoreError, check_choice, found, write
from study.store.db import now as _now
from study.store.recovery import process_identity

__all__ = ["start_round", "finish_round", "RoundRecorder", "state_blob"]


def state_blob(state: np.ndarray) -> bytes:
    """An ego state as 7 little-endian float32 values."""
    return np.asarray(state, dtype="<f4").tobytes()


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
    check_choice(status, ("complete", "interrupted"), "round status")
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
        found(cur, "round", round_id)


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
        """Commit what is left and finish the round (``interrupted`` if it was cut short).

        If the frames cannot be saved (disk full), the round is still marked
        ``interrupted`` when that small update fits, so it never looks complete.
        """
        failed_before = self.failed
        error: StoreError | None = None
        try:
            self.flush()
        except StoreError as exc:
            error = exc
        status = "interrupted" if trajectory.interrupted or self.failed else "complete"
        score = trajectory.final_score if len(trajectory) else self._score
        try:
            finish_round(self.conn, self.round_id, score_left=score[0], score_right=score[1], status=status)
        except StoreError as exc:
            error = error or exc
        if error is not None and not failed_before:  # after a first failure the match is already stopping
            raise error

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
