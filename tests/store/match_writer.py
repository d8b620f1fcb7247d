"""Child process for the kill tests: plays a paced Pong round into the store, printing progress.

``python match_writer.py DB SESSION_ID ROUND_INDEX SEED`` prints ``R <round_id>``, then
``F <index>`` after each frame has been handed to the recorder and ``B <frame>`` after
each feedback event has been handed to it, all flushed at once, so the parent knows
what the store was given before it kills this process.
"""

from __future__ import annotations

import sys

from study.game.match import MatchConfig, play_match
from study.game.players import make_player
from study.store.db import open_db
from study.store.recorder import RoundRecorder
from study.store.round_rows import start_round


class Progress:
    """Prints what the recorder (the listener before this one) has been handed."""

    def on_frame(self, frame) -> None:
        sys.stdout.write(f"F {frame.index}\n")
        sys.stdout.flush()

    def on_point(self, scorer, score_left, score_right) -> None:
        pass

    def on_feedback(self, event) -> None:
        sys.stdout.write(f"B {event.frame}\n")
        sys.stdout.flush()

    def on_end(self, trajectory) -> None:
        sys.stdout.write(f"E {len(trajectory)}\n")
        sys.stdout.flush()


class EveryNth:
    """Simulated evaluator: +0.1 or -0.1 every ``n`` frames."""

    simulated = True

    def __init__(self, n: int) -> None:
        self.n = n

    def poll(self, frame, haru_state, haru_action):
        return (0.1 if (frame // self.n) % 2 else -0.1) if frame % self.n == self.n - 1 else None


def main() -> None:
    db, session_id, round_index, seed = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
    paced = len(sys.argv) < 6 or sys.argv[5] != "headless"
    conn = open_db(db)
    round_id = start_round(
        conn,
        session_id=session_id,
        condition="imitated",
        round_index=round_index,
        model_id=None,
        model_sha256=None,
        agent="s1",
    )
    print(f"R {round_id}", flush=True)
    play_match(
        make_player("s1", seed=seed),
        make_player("s2", seed=seed + 1),
        config=MatchConfig(points=21 if paced else 2, paced=paced, seed=seed),
        listeners=(RoundRecorder(conn, round_id), Progress()),
        feedback_sources=(EveryNth(23),),
    )


if __name__ == "__main__":
    main()
