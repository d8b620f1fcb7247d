"""Child process for the concurrency test: one lab station writing a whole session.

``python concurrent_writer.py DB PARTICIPANT GO_FILE`` prints ``ready`` and waits for GO_FILE, then writes
``ANSWERS`` answers (each its own commit) interleaved with a round of ``FRAMES``
frames through ``RoundRecorder`` (a commit every 10 frames) and curve points.
"""

from __future__ import annotations

import os
import sys
import time

import numpy as np

from study.game.match import Frame, Trajectory
from study.store.db import open_db
from study.store.model_rows import add_curve_points, add_training_run
from study.store.recorder import RoundRecorder
from study.store.round_rows import start_round
from study.store.session_rows import add_participant, record_answer, start_session

ANSWERS = 300
FRAMES = 6000


def main() -> None:
    db, participant, go = sys.argv[1], sys.argv[2], sys.argv[3]
    conn = open_db(db)
    print("ready", flush=True)
    while not os.path.exists(go):
        time.sleep(0.005)
    start = time.time()
    add_participant(conn, participant=participant, demographics={}, consent_time=None, simulated=True)
    session = start_session(
        conn, participant=participant, protocol_id=None, order=["a", "b"], seed=1, simulated=True
    )
    round_id = start_round(
        conn, session_id=session, condition="a", round_index=0, model_id=None, model_sha256=None, agent="s1"
    )
    run = add_training_run(conn, model_id=None, method="ppo", strategy=participant, seed=0, config={})
    recorder = RoundRecorder(conn, round_id, flush_frames=10)
    state = np.arange(7, dtype=np.float32)
    per_answer = FRAMES // ANSWERS
    for i in range(FRAMES):
        recorder.on_frame(Frame(i, i / 60, state + i, state - i, i % 4, (i + 1) % 4, 0.0, 0.0, 0, 0))
        if i % per_answer == 0:
            k = i // per_answer
            record_answer(
                conn, session_id=session, condition="a", instrument="q", item=f"i{k}", value=k % 7 + 1
            )
            add_curve_points(conn, run, [(k, float(k))])
    empty = np.zeros(0)
    recorder.on_end(Trajectory(empty, empty, empty, empty, empty, empty, empty, empty, empty))
    print(f"done {start} {time.time()}", flush=True)


if __name__ == "__main__":
    main()
