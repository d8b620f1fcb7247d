"""Load: 4 lab stations simulating one study at once into one PostgreSQL database.

Run: ``.venv/bin/python bench/stations.py [--db postgresql://...] [--stations 4] [--participants 36]
[--points 1]``

Without ``--db`` a throwaway server is started in a temporary folder (``tests/pg_server.py``:
``initdb`` + ``pg_ctl``, fsync on, as in a lab) and removed afterwards. Each station is its
own process running the real session code (``simulate_study``: registration with its
counterbalancing slot, every step, the rounds through ``RoundRecorder``, the questionnaires)
with the protocol's agents replaced by the scripted strategies s1 and s2 (no torch), each
station taking the next free participant id. Checked afterwards: the orders are balanced
(half each), every session is complete with every answer, every round complete with its
frames contiguous (nothing lost), and no station failed or waited out a lock; then the study
is copied to SQLite (``haru db copy``) and ``haru analyze`` must give the same ``table2.csv``
from both. Printed:
frames/s per station (frames stored / the station's wall time) and the p50/p99 of an
answer's commit (``session_rows.record_answer``, timed in each station).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                              check=True, cwd=ROOT).stdout.strip()  # fmt: skip
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def _protocol(folder: Path, points: int) -> Path:
    """The shipped user study with scripted agents and ``points`` to win."""
    text = (ROOT / "protocols" / "user_study.yaml").read_text()
    text = text.replace("agent: models/haru_gailhf_s1.zip", "agent: s1").replace(
        "agent: models/haru_ppo.zip", "agent: s2"
    )
    text = text.replace("points: 21", f"points: {points}")
    text = text.replace("instrument: questionnaires/", f"instrument: {ROOT / 'questionnaires'}/")
    path = folder / "stations_study.yaml"
    path.write_text(text)
    return path


def station(db: str, protocol_path: str, participants: int, seed: int, go: str) -> None:
    """One station (a child process): simulate ``participants`` sessions, print a JSON summary."""
    from study.definition.protocol import load_protocol, search_roots
    from study.session.registration import load_agents
    from study.session.simulate import simulate_study
    from study.store import round_rows, session_rows
    from study.store.db import open_db

    protocol = load_protocol(protocol_path)
    agents = load_agents(protocol, search_roots(protocol_path), protocol_path)
    conn = open_db(db)
    commits: list[float] = []
    record_answer = session_rows.record_answer

    def timed(*args, **kwargs):
        start = time.perf_counter()
        record_answer(*args, **kwargs)
        commits.append(time.perf_counter() - start)

    session_rows.record_answer = timed
    print("ready", flush=True)
    while not os.path.exists(go):
        time.sleep(0.005)
    start = time.perf_counter()
    ids = simulate_study(conn, protocol, agents, participants=participants, seed=seed, progress=False)
    wall = time.perf_counter() - start

    rounds = round_rows.rounds(conn)
    frames = int(rounds.loc[rounds["participant"].isin(ids), "frames"].sum())
    print(json.dumps({"ids": ids, "wall": wall, "frames": frames, "commits": commits}), flush=True)


def _quantile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(q * len(ordered)))] if ordered else float("nan")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--db", help="an empty PostgreSQL study database (default: a throwaway server)")
    parser.add_argument("--stations", type=int, default=4)
    parser.add_argument("--participants", type=int, default=36)
    parser.add_argument("--points", type=int, default=1, help="points to win a round (21 in the study)")
    parser.add_argument("--station", nargs=5, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.station:
        db, protocol, count, seed, go = args.station
        station(db, protocol, int(count), int(seed), go)
        return
    if args.participants % args.stations:
        parser.error(f"--participants {args.participants} must be a multiple of --stations {args.stations}")
    print(f"machine: {platform.node()} {platform.machine()} {os.cpu_count()} cores, python "
          f"{platform.python_version()}, commit {_commit()}")  # fmt: skip
    server = None
    folder = Path(tempfile.mkdtemp(prefix="haru-stations-"))
    db = args.db
    if db is None:
        sys.path.insert(0, str(ROOT / "tests"))
        from pg_server import PgServer

        server = PgServer(fsync=True)
        os.environ["PGPASSFILE"] = str(server.pgpass)
        db = server.new_database()
    try:
        _run(db, folder, args)
    finally:
        if server is not None:
            server.close()
        shutil.rmtree(folder, ignore_errors=True)


def _run(db: str, folder: Path, args: argparse.Namespace) -> None:
    from study.store import round_rows, session_rows
    from study.store.db import open_db

    open_db(db).close()
    protocol = _protocol(folder, args.points)
    go = folder / "go"
    per = args.participants // args.stations
    command = [sys.executable, __file__, "--station", db, str(protocol), str(per)]
    children = [
        subprocess.Popen([*command, str(k), str(go)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True, cwd=ROOT)
        for k in range(1, args.stations + 1)
    ]  # fmt: skip
    for child in children:
        line = child.stdout.readline().strip()
        if line != "ready":
            sys.exit(f"a station did not start: {line} {child.stderr.read()[-2000:]}")
    go.touch()
    start = time.perf_counter()
    results = []
    for k, child in enumerate(children, 1):
        out, err = child.communicate(timeout=3600)
        if child.returncode != 0:
            sys.exit(f"station {k} failed: {err.strip()[-2000:]}")
        results.append(json.loads(out.strip().splitlines()[-1]))
    total = time.perf_counter() - start
    conn = open_db(db)
    sessions = session_rows.sessions(conn)
    rounds = round_rows.rounds(conn)
    answers = session_rows.answers(conn)
    orders = Counter(sessions["order"])
    ids = [i for r in results for i in r["ids"]]
    frames = round_rows.frames(conn)
    contiguous = frames.groupby("round_id")["frame"].agg(["count", "max"])
    problems = []
    if len(set(ids)) != args.participants or len(sessions) != args.participants:
        problems.append(f"{len(sessions)} sessions, {len(set(ids))} distinct ids for {args.participants}")
    if len(set(orders.values())) != 1:
        problems.append(f"orders not balanced: {dict(orders)}")
    if set(sessions["status"]) != {"complete"} or set(rounds["status"]) != {"complete"}:
        ended = dict(Counter(rounds["status"]))
        problems.append(f"sessions {dict(Counter(sessions['status']))}, rounds {ended}")
    if not (contiguous["count"] == contiguous["max"] + 1).all() or len(contiguous) != len(rounds):
        problems.append("a round's frames have gaps")
    per_session = answers.groupby("session_id").size()
    if per_session.nunique() != 1 or len(per_session) != args.participants:
        problems.append(f"answers per session differ: {per_session.value_counts().to_dict()}")
    commits = [c for r in results for c in r["commits"]]
    print(f"{args.stations} stations, {args.participants} participants, points {args.points}, {db}")
    for k, r in enumerate(results, 1):
        rate = r["frames"] / r["wall"]
        print(f"  station {k}: {len(r['ids'])} participants ({r['ids'][0]}..{r['ids'][-1]}), "
              f"{r['frames']} frames in {r['wall']:.1f} s = {rate:.0f} frames/s")  # fmt: skip
    print(f"orders: {', '.join(f'{o} {n}' for o, n in sorted(orders.items()))}")
    print(f"rows: sessions {len(sessions)}, rounds {len(rounds)}, frames {len(frames)}, "
          f"answers {len(answers)}")  # fmt: skip
    print(f"answer commit: n {len(commits)}, p50 {_quantile(commits, 0.5) * 1000:.1f} ms, "
          f"p99 {_quantile(commits, 0.99) * 1000:.1f} ms, max {max(commits) * 1000:.1f} ms")  # fmt: skip
    verdict = "problems: " + "; ".join(problems) if problems else "checks: balanced, nothing lost, none stuck"
    print(f"all stations done in {total:.1f} s; {verdict}")
    conn.close()
    if not problems:
        problems += _copy_and_analyze(db, folder)
    if problems:
        sys.exit(1)


def _haru(*args: str) -> str:
    command = [sys.executable, "-m", "study.cli", *args]
    done = subprocess.run(command, capture_output=True, text=True, cwd=ROOT)
    if done.returncode != 0:
        sys.exit(f"haru {' '.join(args)} failed: {done.stderr.strip()}")
    return done.stdout


def _copy_and_analyze(db: str, folder: Path) -> list[str]:
    """``haru db copy`` the study to a SQLite file, ``haru analyze`` both: the same table2.csv?"""
    copied = folder / "copied.db"
    print(_haru("db", "copy", "--from", db, "--to", str(copied)).splitlines()[0])
    tables = {}
    for name, source in (("postgresql", db), ("sqlite", str(copied))):
        _haru("analyze", "--db", source, "--out", str(folder / f"report-{name}"))
        tables[name] = (folder / f"report-{name}" / "table2.csv").read_bytes()
    same = tables["postgresql"] == tables["sqlite"]
    print(f"haru analyze: table2.csv {'identical' if same else 'DIFFERENT'} from PostgreSQL and the copy")
    return [] if same else ["table2.csv differs between the backends"]


if __name__ == "__main__":
    main()
