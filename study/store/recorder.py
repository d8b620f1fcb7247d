"""``RoundRecorder``, the match listener that writes a round; its statements are ``round_rows``'.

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

from study.store.db import Connection, StoreError, db_path, reopen
from study.store.db import now as _now
from study.store.round_rows import claim_round, finish_round, insert_recorded
from study.store.shared import state_blob

__all__ = ["RoundRecorder"]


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
            insert_recorded(self.conn, self.round_id, batch, feedback, score)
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
        claim_round(conn, self.round_id)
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
