"""Store write throughput: frames per second the store sustains, beside the 60 a second play needs.

Run: ``.venv/bin/python bench/store_throughput.py [--dir FOLDER] [--frames N]``

1. A real headless Pong match (Strategy 1 vs Strategy 2) is played once with no
   listener: the baseline in this process.
2. Its frames are replayed into ``RoundRecorder`` (batches of 30, WAL, full sync on
   every commit) as fast as the store takes them, committing inline and on the
   writer thread (the default): the store's own throughput, and the time the game
   loop spends in ``on_frame`` against the 16.7 ms a frame lasts at 60 fps.
3. The same match is played again with the recorder attached: end-to-end cost.
4. A questionnaire answer is committed 200 times: per-answer latency.
"""

from __future__ import annotations

import argparse
import os
import platform
import sqlite3
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

from study.game.match import Frame, MatchConfig, play_match
from study.game.players import make_player
from study.store.db import open_db
from study.store.recorder import RoundRecorder
from study.store.round_rows import start_round
from study.store.session_rows import add_participant, record_answer, start_session

PLAY_FPS = 60.0


def _commit() -> str:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=True
        )
        return out.stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def _session(conn: sqlite3.Connection) -> int:
    add_participant(conn, participant="SIMBENCH", demographics={}, consent_time=None, simulated=True)
    return start_session(conn, participant="SIMBENCH", protocol_id=None, order=["a"], seed=0, simulated=True)


def _round(conn: sqlite3.Connection, session: int, index: int) -> int:
    return start_round(
        conn,
        session_id=session,
        condition="a",
        round_index=index,
        model_id=None,
        model_sha256=None,
        agent="s1",
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--dir", default=None, help="folder for the benchmark database (default: a temp folder)"
    )
    parser.add_argument("--frames", type=int, default=60_000, help="frames replayed into the store")
    args = parser.parse_args()

    print(
        f"machine: {platform.node()} {platform.machine()} {os.cpu_count()} cpus, {platform.python_version()}"
    )
    print(f"commit: {_commit()}, sqlite {sqlite3.sqlite_version}")
    folder = Path(args.dir or tempfile.mkdtemp(prefix="haru-bench-"))
    conn = open_db(folder / "bench.db")
    session = _session(conn)

    # 1. baseline: the match alone.
    t0 = time.perf_counter()
    base = play_match(
        make_player("s1", seed=0), make_player("s2", seed=1), config=MatchConfig(points=5, seed=0)
    )
    base_s = time.perf_counter() - t0
    n = len(base)
    print(f"baseline: headless match, no store: {n} frames in {base_s:.2f} s = {n / base_s:,.0f} frames/s")

    # 2. the store alone, replaying real frames.
    frames = [
        Frame(i, i / PLAY_FPS, base.state_left[i % n], base.state_right[i % n], int(base.action_left[i % n]),
              int(base.action_right[i % n]), float(base.reward_left[i % n]), float(base.reward_right[i % n]),
              int(base.score_left[i % n]), int(base.score_right[i % n]))
        for i in range(args.frames)
    ]  # fmt: skip
    for mode, background in (("inline", False), ("writer thread", True)):
        recorder = RoundRecorder(conn, _round(conn, session, 10 + int(background)), background=background)
        per_call = np.zeros(len(frames))
        t0 = time.perf_counter()
        for i, frame in enumerate(frames):
            t1 = time.perf_counter()
            recorder.on_frame(frame)
            per_call[i] = time.perf_counter() - t1
        recorder.flush(wait=True)
        store_s = time.perf_counter() - t0
        rate = args.frames / store_s
        ms = per_call * 1000
        print(
            f"store ({mode}): {args.frames} frames in {store_s:.2f} s = {rate:,.0f} frames/s sustained "
            f"= {rate / PLAY_FPS:,.0f}x the {PLAY_FPS:.0f} frames/s play needs"
        )
        print(
            f"store ({mode}): game loop time per frame in on_frame: p99 {np.percentile(ms, 99):.2f} ms, "
            f"max {ms.max():.2f} ms, {int((ms > 1000 / PLAY_FPS).sum())} calls over a frame's "
            f"{1000 / PLAY_FPS:.1f} ms"
        )
        recorder._writer.close()

    # 3. end to end: the match with the recorder attached.
    t0 = time.perf_counter()
    rec2 = RoundRecorder(conn, _round(conn, session, 1))
    both = play_match(
        make_player("s1", seed=0),
        make_player("s2", seed=1),
        config=MatchConfig(points=5, seed=0),
        listeners=(rec2,),
    )
    both_s = time.perf_counter() - t0
    print(
        f"match + store: {len(both)} frames in {both_s:.2f} s = {len(both) / both_s:,.0f} frames/s "
        f"({both_s / base_s:.2f}x the baseline's time)"
    )

    # 4. answers: one commit each.
    t0 = time.perf_counter()
    for i in range(200):
        record_answer(conn, session_id=session, condition="a", instrument="bench", item=f"i{i}", value=i % 7)
    per = (time.perf_counter() - t0) / 200 * 1000
    print(f"answers: {per:.2f} ms per committed answer")
    size = sum(p.stat().st_size for p in folder.glob("bench.db*"))
    stored = conn.execute("SELECT COUNT(*) FROM frames").fetchone()[0]
    print(f"size: {size / stored:.0f} bytes per stored frame on disk (incl. WAL), {stored} frames")
    conn.close()


if __name__ == "__main__":
    main()
