"""Rounds: starting and finishing one, and ``RoundRecorder``, the match listener that writes it.

Frames are committed in batches (at least every half second of play, and at each
point) by a writer thread, so the game loop never waits on the disk; each feedback
event is committed at once. Ego states are stored as 7 float32 (28 bytes).
A round records the process writing it, so ``recovery.recover_interrupted`` can mark
one left ``running`` by a dead process ``interrupted``. A finished round keeps how it
ended (``schema.ROUND_STATUSES``) and its serves.
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Iterable

import numpy as np

from study.store.db import Connection, StoreError, check_choice, db_path, found, reopen, write
from study.store.db import now as _now
from study.store.recovery import process_identity
from study.store.schema import PARTICIPANT, ROUND_STATUSES

ROUND_ENDS = tuple(s for s in ROUND_STATUSES if s != "running")

__all__ = ["start_round", "finish_round", "RoundRecorder", "state_blob", "ROUND_ENDS"]


def state_blob(state: np.ndarray) -> bytes:
    """An ego state as 7 little-endian float32 values."""
    return np.asarray(state, dtype="<f4").tobytes()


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
        if conn.execute("SELECT 1 FROM sessions WHERE id = ?", (int(session_id),)).fetchone() is None:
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


class _Inline:
    """Commits each job at once, on the caller's thread."""

    def __init__(self, conn: Connection, round_id: int) -> None:
        self.conn, self.round_id = conn, round_id
        self.error: StoreError | None = None
        self.frames_written = 0

    def submit(self, batch: list[tuple], feedback: tuple | None, score: tuple[int, int], wait: bool) -> None:
        if self.error is not None or (not batch and feedback is None):  # nothing to write: a sync point
            return
        try:
            _insert(self.conn, self.round_id, batch, feedback, score)
        except StoreError as exc:
            self.error = exc
            return
        self.frames_written += len(batch)

    def close(self) -> None:
        pass


class _Background(_Inline):
    """Commits the jobs in order on a thread with its own connection, so play never waits on the disk."""

    def __init__(self, conn: Connection, round_id: int) -> None:
        super().__init__(conn, round_id)
        self.queue: queue.Queue = queue.Queue()
        self.thread = threading.Thread(target=self._run, name=f"haru-store-round-{round_id}", daemon=True)
        self.thread.start()

    def submit(self, batch: list[tuple], feedback: tuple | None, score: tuple[int, int], wait: bool) -> None:
        if not self.thread.is_alive():
            if batch or feedback is not None:
                raise StoreError(f"round {self.round_id}'s recorder is closed; start a new RoundRecorder")
            return
        done = threading.Event()
        self.queue.put((batch, feedback, score, done))
        while wait and not done.wait(0.5):
            if not self.thread.is_alive():  # pragma: no cover - the thread catches everything
                raise StoreError(f"the writer of round {self.round_id} stopped; its last frames are lost")

    def _run(self) -> None:
        while (job := self.queue.get()) is not None:
            batch, feedback, score, done = job
            try:
                super().submit(batch, feedback, score, True)
            except BaseException as exc:  # never die silently: the recorder raises it on the next frame
                self.error = StoreError(f"cannot save round {self.round_id}: {exc}")
            done.set()

    def close(self) -> None:
        if self.thread.is_alive():
            self.queue.put(None)
            self.thread.join()
            self.conn.close()


def _insert(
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


class RoundRecorder:
    """A match listener that writes one round's frames and feedback to the store.

    Frames are buffered and handed over for commit when ``flush_frames`` are waiting,
    ``flush_seconds`` of play have passed, or a point is scored, so a kill loses at
    most that much (plus a commit under way). With ``background=True`` (the default
    for a database file) a writer thread on its own connection commits them, so the
    60 Hz game loop never waits for the disk. A feedback event is committed before
    ``on_feedback`` returns. A failed write (disk full) is raised as ``StoreError``
    on the next frame. ``on_end`` finishes the round with the trajectory's status and serves.
    """

    def __init__(
        self,
        conn: Connection,
        round_id: int,
        *,
        flush_seconds: float = 0.5,
        flush_frames: int = 30,
        background: bool = True,
    ) -> None:
        if not 0 < flush_seconds <= 1.0:
            raise StoreError(f"flush_seconds={flush_seconds}: must be in (0, 1] so a kill loses under 1 s")
        self.conn = conn
        self.round_id = int(round_id)
        self.flush_seconds = flush_seconds
        self.flush_frames = max(1, int(flush_frames))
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
        if background and db_path(conn) != ":memory:":
            self._writer: _Inline = _Background(reopen(conn), self.round_id)
        else:
            self._writer = _Inline(conn, self.round_id)

    @property
    def frames_written(self) -> int:
        """Frames committed so far."""
        return self._writer.frames_written

    @property
    def writer_conn(self) -> Connection:
        """The connection the frames are committed on."""
        return self._writer.conn

    def on_frame(self, frame) -> None:
        """Buffer a frame; hand the batch over when it is due."""
        self._raise_failure()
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
            self.flush(wait=False)

    def on_point(self, scorer: str, score_left: int, score_right: int) -> None:
        """Hand the frames over at every point, with the running score for the round."""
        self._score = (int(score_left), int(score_right))
        self.flush(wait=False)

    def on_feedback(self, event) -> None:
        """Commit a feedback event (and the frames buffered before it) before returning."""
        feedback = (
            self.round_id,
            int(event.frame),
            float(event.value),
            state_blob(event.state),
            int(bool(getattr(event, "simulated", False))),
            _now(),
            None if getattr(event, "credited_frame", None) is None else int(event.credited_frame),
        )
        self._hand_over(feedback, wait=True)
        self._raise_failure()
        self.feedback_written += 1

    def on_end(self, trajectory) -> None:
        """Commit what is left and finish the round with the trajectory's status and serves.

        If the frames cannot be saved (disk full), the round is still marked
        ``interrupted`` (without its serves) when that small update fits, so it never looks complete.
        """
        failed_before = self.failed
        error: StoreError | None = None
        try:
            self.flush(wait=True)
        except StoreError as exc:
            error = exc
        finally:
            self._writer.close()
        status = getattr(trajectory, "status", "interrupted" if trajectory.interrupted else "complete")
        status, serves = ("interrupted", ()) if self.failed else (status, getattr(trajectory, "serves", ()))
        score = trajectory.final_score if len(trajectory) else self._score
        try:
            finish_round(
                self.conn,
                self.round_id,
                score_left=score[0],
                score_right=score[1],
                status=status,
                serves=serves,
            )
        except StoreError as exc:
            error = error or exc
        if error is not None and not failed_before:  # after a first failure the match is already stopping
            raise error

    def close(self) -> None:
        """Commit what is buffered and stop the writer thread, without finishing the round.

        ``on_end`` does this itself; call it when a recorder's match never ran.
        """
        try:
            self.flush(wait=True)
        finally:
            self._writer.close()

    def flush(self, wait: bool = True) -> None:
        """Hand the buffered frames over; with ``wait``, return once they are committed."""
        if self._buffer or wait:
            self._hand_over(None, wait=wait)
        if wait:
            self._raise_failure()

    def _hand_over(self, feedback: tuple | None, *, wait: bool) -> None:
        self._writer.submit(self._buffer, feedback, self._score, wait)
        self._buffer = []
        self._last_flush_time = self._time

    def _raise_failure(self) -> None:
        if self._writer.error is not None and not self.failed:
            self.failed = True
            raise self._writer.error
