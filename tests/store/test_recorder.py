"""RoundRecorder on a real headless Pong match: what is played is what is stored."""

from __future__ import annotations

import numpy as np
import pytest

from study.game.match import Listener, MatchConfig, play_match
from study.game.players import make_player
from study.store import round_rows
from study.store.db import StoreError, open_db
from study.store.recorder import RoundRecorder
from study.store.round_rows import start_round


class Feedback:
    """Simulated evaluator: +0.1 every 40th frame, -0.1 every 55th."""

    simulated = True

    def poll(self, frame, haru_state, haru_action):
        return 0.1 if frame % 40 == 39 else -0.1 if frame % 55 == 54 else None


class Watcher:
    """Listener after the recorder: checks from a second connection how far commits lag."""

    def __init__(self, db_path, round_id: int) -> None:
        self.conn = open_db(db_path)
        self.round_id = round_id
        self.worst = 0

    def on_frame(self, frame) -> None:
        committed = self.conn.execute(
            "SELECT COUNT(*) FROM frames WHERE round_id = ?", (self.round_id,)
        ).fetchone()[0]
        self.worst = max(self.worst, frame.index + 1 - committed)

    def on_point(self, *args) -> None:
        pass

    def on_feedback(self, event) -> None:
        rows = self.conn.execute("SELECT frame FROM feedback WHERE round_id = ?", (self.round_id,)).fetchall()
        assert event.frame in [r[0] for r in rows], "feedback must be committed before play goes on"

    def on_end(self, trajectory) -> None:
        pass


def _round(conn, session_id, index=0) -> int:
    return start_round(
        conn,
        session_id=session_id,
        condition="imitated",
        round_index=index,
        model_id=None,
        model_sha256=None,
        agent="s1",
    )


def test_stored_round_equals_the_trajectory(conn, db_path, session_id):
    round_id = _round(conn, session_id)
    recorder = RoundRecorder(conn, round_id)
    watcher = Watcher(db_path, round_id)
    trajectory = play_match(
        make_player("s1", seed=0),
        make_player("s2", seed=1),
        config=MatchConfig(points=3, seed=0),
        listeners=(recorder, watcher),
        feedback_sources=(Feedback(),),
    )
    states, actions = round_rows.demonstrations(conn, participant="SIM001")
    np.testing.assert_array_equal(states, trajectory.state_right)
    np.testing.assert_array_equal(actions, trajectory.action_right)
    fb_states, values = round_rows.feedback(conn, round_ids=[round_id])
    assert len(values) == len(trajectory.feedback) > 0
    np.testing.assert_array_equal(fb_states, np.stack([e.state for e in trajectory.feedback]))
    np.testing.assert_array_equal(values, np.array([e.value for e in trajectory.feedback], dtype=np.float32))
    frames = round_rows.frames(conn)
    np.testing.assert_array_equal(frames["time"], trajectory.time)
    np.testing.assert_array_equal(frames["haru_ball_y"], trajectory.state_left[:, 1])
    np.testing.assert_array_equal(frames["score_human"], trajectory.score_right)
    row = round_rows.rounds(conn).iloc[0]
    assert (row["score_haru"], row["score_human"]) == trajectory.final_score
    assert row["status"] == "complete" and row["frames"] == len(trajectory)
    assert row["winner"] == (
        "haru" if trajectory.final_score[0] > trajectory.final_score[1] else "participant"
    )
    assert round_rows.demonstrations(conn, participant="SIM002")[0].shape == (0, 7)
    with pytest.raises(StoreError, match="already complete"):
        RoundRecorder(conn, round_id)


def test_inline_recorder_never_leaves_more_than_one_batch_uncommitted(conn, db_path, session_id):
    round_id = _round(conn, session_id)
    recorder = RoundRecorder(conn, round_id, background=False, flush_frames=20)
    watcher = Watcher(db_path, round_id)
    trajectory = play_match(
        make_player("s1", seed=6),
        make_player("s2", seed=7),
        config=MatchConfig(points=2, seed=6),
        listeners=(recorder, watcher),
        feedback_sources=(Feedback(),),
    )
    assert 0 < watcher.worst <= 20
    assert recorder.frames_written == len(trajectory) == round_rows.rounds(conn).loc[0, "frames"]


def test_a_round_stopped_at_max_frames_is_capped_with_its_frames(conn, session_id):
    round_id = _round(conn, session_id)
    trajectory = play_match(
        make_player("s1", seed=2),
        make_player("s2", seed=3),
        config=MatchConfig(points=21, seed=2, max_frames=500),
        listeners=(RoundRecorder(conn, round_id),),
    )
    assert trajectory.interrupted and trajectory.status == "capped"
    row = round_rows.rounds(conn).iloc[0]
    assert row["status"] == "capped" and row["frames"] == 500
    assert (row["score_haru"], row["score_human"]) == trajectory.final_score


def test_an_exception_in_play_marks_the_round_interrupted(conn, session_id):
    class Crash(Listener):
        def on_frame(self, frame):
            if frame.index == 100:
                raise RuntimeError("window crashed")

    round_id = _round(conn, session_id)
    with pytest.raises(RuntimeError, match="window crashed"):
        play_match(
            make_player("s1", seed=4),
            make_player("s2", seed=5),
            config=MatchConfig(points=21, seed=4),
            listeners=(RoundRecorder(conn, round_id), Crash()),
        )
    row = round_rows.rounds(conn).iloc[0]
    assert row["status"] == "interrupted" and row["frames"] == 101


def test_a_recorder_whose_match_never_ran_can_be_closed(conn, session_id):
    import threading

    recorder = RoundRecorder(conn, _round(conn, session_id))
    assert any(t.name.startswith("haru-store-round-") for t in threading.enumerate())
    recorder.close()
    recorder.close()  # twice is fine
    assert not any(t.name.startswith("haru-store-round-") for t in threading.enumerate())
    assert round_rows.rounds(conn).loc[0, "status"] == "running"  # the caller decides how it ends
