"""Issues 10 and 30: a simulated human-like person teaches Haru live; the loop stays real-time.

Usage:
  python bench/teaching.py session [--strategies s1,s2] [--points 5] [--rounds 20]
                                   [--protocol protocols/teach.yaml]
  python bench/teaching.py realtime [--seconds 60] [--repeats 2]

``session``: for each strategy, one simulated participant with human-like skill (250 ms
reaction, 20% noise) plays ``protocols/teach.yaml`` at ``--points`` through the real
session manager in real time (60 Hz, headless), with the learner process beside it and a
simulated style evaluator pressing P/N on Haru's watch rounds at a person's pace. Prints
the session's wall time (the participant's time), every round (who played, score, winner,
length), the steps trained after each teach round (what the versions that had seen k
teach rounds added), the labels given, the watched seconds per press and whether H(s')
was trained, the longest wait between two rounds; then the exported taught model and the
demonstrator itself, both on Haru's (left) side, ``--rounds`` 5-point rounds against s2
(and s1): mean score, balls returned, serves within 2 s, style fidelity; and the targets
(learning after every teach round, 200 labels, session 20 min, waits 10 s, watch rounds
stored as Haru against their opponent, fidelity 0.9, score within 1).

``realtime``: the paced loop's per-frame work (everything but the pacing sleep: the game,
both players, the store's recorder) over ``--seconds`` of a real 60 Hz round with a taught
model as Haru, with the learner process training beside it and without, alternated
``--repeats`` times; p50/p99/max and late frames (target: p99 at most 2 ms with the learner).

Everything here is simulated.
"""

from __future__ import annotations

import argparse
import dataclasses
import multiprocessing
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from machine import machine_line

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")

ROOT = Path(__file__).resolve().parents[1]


def _header() -> None:
    print(machine_line(load=True))


def teach_session(protocol_path: str, strategy: str, db: Path, seed: int, points: int | None = None):
    """One simulated human-like participant through a teaching session; (participant, seconds)."""
    from study.definition.protocol import load_protocol
    from study.game.players import HUMANLIKE
    from study.session.manager import SessionRunner
    from study.session.registration import load_agents, register
    from study.session.simulate import SimulatedParticipant
    from study.store.db import open_db

    protocol = load_protocol(protocol_path)
    conditions = tuple(c.model_copy(update={"strategy": strategy}) for c in protocol.conditions)
    protocol = protocol.model_copy(update={"conditions": conditions, "points": points or protocol.points})
    agents = load_agents(protocol)
    conn = open_db(db)
    person = SimulatedParticipant(protocol, seed)
    person.skill = dataclasses.replace(HUMANLIKE, patience=person.skill.patience)  # a human-like demonstrator
    who = f"SIM{seed:02d}"
    session = register(conn, protocol, person, who, seed=seed, agents=agents)
    t0 = time.perf_counter()
    SessionRunner(conn, session, protocol, person, agents).run()
    seconds = time.perf_counter() - t0
    conn.close()
    return who, seconds


def _gaps(db: Path, who: str) -> tuple[list[float], int, int, list[float]]:
    """(waits between rounds in s, versions, labels, round lengths in s)."""
    import pandas as pd

    from study.store.db import open_db
    from study.store.model_rows import taught_versions
    from study.store.round_rows import feedback_events, rounds

    conn = open_db(db, create=False)
    table = rounds(conn)
    table = table[table["participant"] == who]
    start = pd.to_datetime(table["started_at"], format="ISO8601")
    end = pd.to_datetime(table["finished_at"], format="ISO8601")
    waits = [(start.iloc[i + 1] - end.iloc[i]).total_seconds() for i in range(len(table) - 1)]
    lengths = [(e - s).total_seconds() for s, e in zip(start, end, strict=True)]
    versions = len(taught_versions(conn, participant=who))
    labels = int((feedback_events(conn)["participant"] == who).sum())
    conn.close()
    return waits, versions, labels, lengths


def _learning(db: Path, who: str) -> dict:
    """Rounds, versions and labels of ``who``'s session, read back from the store."""
    from study.store.db import open_db
    from study.store.model_rows import taught_versions
    from study.store.round_rows import rounds

    conn = open_db(db, create=False)
    table = rounds(conn)
    table = table[table["participant"] == who]
    versions = [v["teaching"] for v in taught_versions(conn, participant=who)]
    conn.close()
    teach = table[table["opponent"] == "participant"]
    teach = teach[teach["agent"] != "taught"]  # the demonstrations (the test rounds play the taught Haru)
    after = []
    for k in range(1, len(teach) + 1):
        seen = [v["steps"] for v in versions if len(v["rounds"]) == k]
        before = [v["steps"] for v in versions if len(v["rounds"]) < k]
        after.append(max(seen, default=0) - max(before, default=0) if seen else 0)
    watch = table[table["opponent"] != "participant"]
    return {"rounds": table, "after": after, "last": versions[-1], "watched_s": watch["frames"].sum() / 60}


def session_bench(args) -> None:
    import pandas as pd

    from study.game.players import PolicyPlayer, make_player
    from study.learning.evaluate import EvalConfig, evaluate
    from study.learning.live import export_taught

    _header()
    ev = EvalConfig(rounds=args.rounds, seed=7)
    misses = []
    with tempfile.TemporaryDirectory() as tmp:
        for k, strategy in enumerate(args.strategies.split(",")):
            db = Path(tmp) / f"teach_{strategy}.db"
            who, seconds = teach_session(args.protocol, strategy, db, seed=k + 1, points=args.points)
            waits, versions, labels, lengths = _gaps(db, who)
            info = _learning(db, who)
            print(
                f"{strategy}-human teaches at {args.points} points: session {seconds / 60:.1f} min, "
                f"{len(lengths)} rounds, longest wait between rounds {max(waits):.1f} s, "
                f"{versions} versions; load {os.getloadavg()}",
                flush=True,
            )
            for row, length in zip(info["rounds"].itertuples(), lengths, strict=True):
                version = "-" if pd.isna(row.model_version) else ""
                print(
                    f"  {row.condition:13s} {row.round} vs {row.opponent:11s} Haru {row.score_haru}-"
                    f"{row.score_opponent} winner {row.winner:11s} {row.status:8s} {length:5.1f} s "
                    f"{row.feedback:3d} labels, version {version or int(row.model_version)}"
                )
            last = info["last"]
            per_press = info["watched_s"] / labels if labels else float("inf")
            print(
                f"  steps trained after each teach round: {', '.join(f'{s:,}' for s in info['after'])}; "
                f"{last['steps']:,} in all"
            )
            print(
                f"  labels {labels} in {info['watched_s']:.0f} s watched ({per_press:.2f} s per press); "
                f"the last version saw {last['labels']}, human reward {last['human_reward']}"
            )
            out = Path(tmp) / f"taught_{strategy}.zip"
            meta = export_taught(str(db), who, out)
            t = meta["data"]["teaching"]
            print(f"  taught model: version {t['version']}, {t['steps']} steps, reward {t['human_reward']}")
            taught, own = PolicyPlayer(out), make_player(f"{strategy}-human", seed=99)
            for opp in args.opponents.split(","):
                r_t, r_d = evaluate(taught, opp, ev), evaluate(own, opp, ev)
                for name, r in (("taught", r_t), ("demonstrator", r_d)):
                    k_ = r.skill()
                    frac = r.strategy_fractions()
                    print(
                        f"  {name:12s} vs {opp}: score {r.mean_score:+.2f} | "
                        f"returned {k_['returned_share']:.1%} | "
                        f"serves {k_['serves']} ({(k_['serves_within_2s'] or 0):.0%} in 2 s) | "
                        f"{' '.join(f'{s} {v:.2f}' for s, v in frac.items())} | "
                        f"{r.statuses.count('complete')}/{len(r.statuses)} complete",
                        flush=True,
                    )
                checks = {
                    "fidelity >= 0.9": r_t.strategy_fractions()[strategy] >= 0.9,
                    "score within 1": abs(r_t.mean_score - r_d.mean_score) <= 1.0,
                }
                misses += [f"{strategy} vs {opp}: {c}" for c, ok in checks.items() if not ok]
            table = info["rounds"]
            watch = table[table["opponent"] != "participant"]
            checks = {
                "steps trained after every teach round": min(info["after"]) > 0,
                f"labels {labels} >= 200": labels >= 200,
                "H(s') trained": last["human_reward"] == "H(s')",
                f"session {seconds / 60:.1f} min <= 20": seconds <= 20 * 60,
                f"longest wait {max(waits):.1f} s <= 10": max(waits) <= 10,
                "watch rounds stored as Haru vs their opponent": len(watch) > 0
                and watch["score_human"].isna().all()
                and set(watch["winner"]) <= {"haru", "opponent", "tie"},
            }
            misses += [f"{strategy}: {c}" for c, ok in checks.items() if not ok]
    print(f"targets missed: {len(misses)}" + "".join(f"\n  {m}" for m in misses))


class _Timing:
    """A match listener and sleep: the per-frame work is the period between frames less the sleep."""

    def __init__(self) -> None:
        self.stamps: list[float] = []
        self.slept: list[float] = [0.0]

    def sleep(self, seconds: float) -> None:
        t0 = time.perf_counter()
        time.sleep(seconds)
        self.slept[-1] += time.perf_counter() - t0

    def on_frame(self, frame) -> None:
        self.stamps.append(time.perf_counter())
        self.slept.append(0.0)

    def on_point(self, *a) -> None:
        pass

    def on_feedback(self, event) -> None:
        pass

    def on_end(self, trajectory) -> None:
        pass

    def work_ms(self) -> np.ndarray:
        periods = np.diff(self.stamps)
        return (periods - np.asarray(self.slept[1 : len(periods) + 1])) * 1e3


def _paced_round(db: Path, seconds: float, model: str, index: int) -> tuple[np.ndarray, int]:
    """A paced 60 Hz round (taught Haru vs a human-like s1) recorded into the store; work ms, late."""
    from study.game.match import MatchConfig, play_match
    from study.game.players import PolicyPlayer, make_player
    from study.store import recorder, round_rows
    from study.store.db import open_db
    from study.store.session_rows import sessions

    conn = open_db(db, create=False)
    sid = int(sessions(conn)["session_id"].iloc[0])
    rid = round_rows.start_round(
        conn,
        session_id=sid,
        condition="demonstration",
        round_index=100 + index,
        model_id=None,
        model_sha256=None,
        agent="bench",
    )
    recorder = recorder.RoundRecorder(conn, rid, flush_frames=30)
    timing = _Timing()
    cfg = MatchConfig(points=21, paced=True, seed=5, max_frames=int(seconds * 60))
    traj = play_match(
        PolicyPlayer(model),
        make_player("s1-human", seed=5),
        config=cfg,
        listeners=(recorder, timing),
        sleep=timing.sleep,
    )
    conn.close()
    return timing.work_ms(), traj.late_frames


def realtime_bench(args) -> None:
    from study.learning.live import LearnerSpec, run_learner

    _header()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        proto = tmp / "tiny.yaml"
        text = (ROOT / "protocols" / "teach.yaml").read_text()
        proto.write_text(text.replace("rounds: 4", "rounds: 1").replace("rounds: 2", "rounds: 1"))
        db = tmp / "rt.db"
        who, _ = teach_session(str(proto), "s1", db, seed=1)  # a session with a round to learn from
        from study.store.db import open_db
        from study.store.model_rows import taught_versions

        conn = open_db(db, create=False)
        model = taught_versions(conn, participant=who)[-1]["path"]
        conn.close()
        spec = LearnerSpec(
            db=str(db), session_id=1, participant=who, conditions=("demonstration",),
            label_conditions=("watching",), out_dir=str(tmp / "versions"), steps=10**9, chunk=2048, seed=1,
            simulated=True,
        )  # fmt: skip
        rows = {"without": [], "with": []}
        late = {"without": 0, "with": 0}
        for k in range(args.repeats):
            for j, mode in enumerate(("without", "with")):
                proc = stop = None
                if mode == "with":
                    ctx = multiprocessing.get_context("spawn")
                    stop = ctx.Event()
                    proc = ctx.Process(target=run_learner, args=(spec, stop, os.getpid()), daemon=True)
                    proc.start()
                    time.sleep(15)  # imports and the warm start: measure while it trains
                work, n_late = _paced_round(db, args.seconds, model, 2 * k + j)
                if proc is not None:
                    stop.set()
                    proc.join(30)
                rows[mode].append(work)
                late[mode] += n_late
                print(
                    f"  {mode:7s} learner: {len(work)} frames, work p50 {np.percentile(work, 50):.2f} ms, "
                    f"p99 {np.percentile(work, 99):.2f} ms, max {work.max():.2f} ms, late {n_late}; "
                    f"load {os.getloadavg()[0]:.1f}",
                    flush=True,
                )
        for mode, parts in rows.items():
            w = np.concatenate(parts)
            print(
                f"{mode} learner: p50 {np.percentile(w, 50):.2f} ms, p99 {np.percentile(w, 99):.2f} ms, "
                f"max {w.max():.2f} ms, late frames {late[mode]} of {len(w)}"
            )
        p99 = np.percentile(np.concatenate(rows["with"]), 99)
        print(f"target p99 <= 2 ms with the learner: {'met' if p99 <= 2.0 else 'missed'} ({p99:.2f} ms)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="what", required=True)
    s = sub.add_parser("session", help="simulated human-like teaching sessions and the taught models' skill")
    s.add_argument("--strategies", default="s1,s2")
    s.add_argument("--rounds", type=int, default=20, help="evaluation rounds per model and opponent")
    s.add_argument("--points", type=int, default=5, help="points of the session's rounds")
    s.add_argument("--opponents", default="s2,s1")
    s.add_argument("--protocol", default=str(ROOT / "protocols" / "teach.yaml"))
    r = sub.add_parser(
        "realtime", help="the paced loop's per-frame work with the learner running and without"
    )
    r.add_argument("--seconds", type=float, default=60.0)
    r.add_argument("--repeats", type=int, default=2)
    args = parser.parse_args()
    sys.path.insert(0, str(ROOT))
    (session_bench if args.what == "session" else realtime_bench)(args)


if __name__ == "__main__":
    main()
