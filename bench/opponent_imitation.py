"""Can Haru imitate a strategy that watches the opponent? GAIL from a plug-in demonstrator.

Issue 26, item 6: with ``EnvConfig.observe_opponent`` (``haru train --observe-opponent``) the
observation holds the opponent paddle's offset (``pong.observation``'s 13th feature), so a person's
strategy that watches the opponent can be learned. The plug-in demonstrator
``MirrorsOpponent`` follows the ball while it comes (as Strategy 1) and, while the ball goes away,
waits across the field from the opponent's paddle (at ``PLAY_HEIGHT - opponent y``) instead of going
home. The rule ``mirrors`` is the share of the frames with the ball near the opponent and the
opponent away from the middle in which Haru is within a paddle height of that mirrored place; a round
is classed as mirroring at ``MIRRORS`` or more. A ball-follower or Strategy 1 or 2 scores about 0.1,
the demonstrator about 0.8.

Each seed trains GAIL (the imitation methods' defaults, frame skip 1) three times: from 4 recorded
rounds of the demonstrator (``--demo-rounds``, half against Strategy 1, whose paddle follows the
ball, and half against Strategy 2, whose paddle stays where it hit, so that watching the opponent
and watching the ball differ) with the opponent's feature and without it (the default 12
features), and, as the plain ball-follower to tell it from, from as many rounds of Strategy 1 with
the feature. Each
model plays ``--test-rounds`` rounds against each opponent. Fidelity is the share of its rounds
classed as mirroring (the target: 0.9 or more for the demonstrator's GAIL with the feature, near 0
for Strategy 1's).

Everything is simulated: the demonstrators and the opponents.

Usage: ``python bench/opponent_imitation.py [--seeds 3] [--steps 20000] [--demo-rounds 4] [--test-rounds 6]
[--opponents s1,s2] [--jobs 2] [--out DIR]``. Prints one line per model and a summary; with
``--out``, writes ``runs.csv`` and ``summary.json`` there.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))  # this file is the demonstrator's module too

from run_files import write_outputs  # noqa: E402

from study.game.players import Strategy1  # noqa: E402
from study.game.pong import HOME_Y, PADDLE_HEIGHT, PLAY_HEIGHT, SCREEN_WIDTH  # noqa: E402

MIRRORS = 0.5  # a round is classed as mirroring the opponent at this share or more
DEMONSTRATORS = {"mirrors": "opponent_imitation:MirrorsOpponent", "s1": "s1"}
ARMS = (("mirrors", True), ("mirrors", False), ("s1", True))  # (demonstrator, observe_opponent)


class MirrorsOpponent(Strategy1):
    """Follows the ball while it comes; while it goes away, waits across the field from the
    opponent's paddle, where the opponent's return is least likely to be aimed from."""

    name = "mirrors"

    def target(self, state: np.ndarray) -> float | None:
        if state[2] >= 0:
            return PLAY_HEIGHT - float(state[5])
        return super().target(state)


def mirrors(traj) -> float:
    """Share of Haru's (left) frames with the ball going away and past 60% of the field, and the
    opponent at least a paddle height from the middle, in which Haru is within a paddle height of
    ``PLAY_HEIGHT - opponent y``; NaN with no such frame."""
    s = traj.state_left
    judged = (s[:, 6] >= 0.5) & (s[:, 2] > 0) & (s[:, 0] > 0.6 * SCREEN_WIDTH)
    judged &= np.abs(s[:, 5] - HOME_Y) >= PADDLE_HEIGHT
    if not judged.any():
        return float("nan")
    return float(np.mean(np.abs(s[judged, 4] - (PLAY_HEIGHT - s[judged, 5])) < PADDLE_HEIGHT))


def scripted_rounds(spec: str, opponent: str, rounds: int, seed: int) -> list[float]:
    """``mirrors`` of a scripted player's own rounds (on the left) against ``opponent``."""
    from study.game.match import MatchConfig, play_match
    from study.game.players import ScriptedConfig, make_player, scripted_player

    out = []
    for r in range(rounds):
        player = scripted_player(spec, ScriptedConfig(seed=seed * 100 + r))
        other = make_player(opponent, seed=seed * 100 + 50 + r)
        out.append(mirrors(play_match(player, other, config=MatchConfig(points=5, seed=r, max_frames=6000))))
    return out


def run(job) -> dict:
    """Train GAIL from one demonstrator on one seed and test it against each opponent."""
    demonstrator, opponent_feature, seed, args = job
    import opponent_imitation  # noqa: F401 (this file as the plug-in module the demonstrator is named in)

    from study.game.players import PolicyActor
    from study.learning.config import TrainConfig
    from study.learning.data import from_trajectories
    from study.learning.evaluate import EvalConfig, evaluate
    from study.learning.simulated import record_demonstrations
    from study.learning.train import train

    # half the rounds against an opponent that follows the ball, half against one that does not
    spec, half = DEMONSTRATORS[demonstrator], args.demo_rounds // 2
    rounds = [record_demonstrations(spec, rounds=half, seed=seed, opponent=o) for o in ("s1", "s2")]
    demos = from_trajectories(rounds[0] + rounds[1])
    env = {"observe_opponent": opponent_feature}
    config = TrainConfig.for_method(
        "gail", env=env, steps=args.steps, seed=seed, n_envs=2, subproc=args.jobs == 1, eval_every=0
    )
    t0 = time.perf_counter()
    result = train(config, demos)
    seconds = time.perf_counter() - t0
    actor = PolicyActor(result.model, config.env.frame_skip, serve=result.config.env.serve)
    row = {"arm": _arm(demonstrator, opponent_feature), "seed": seed, "seconds": round(seconds, 1)}
    for opponent in args.opponents.split(","):
        res = evaluate(
            actor, opponent, EvalConfig(rounds=args.test_rounds, seed=2000 + seed), keep_trajectories=True
        )
        shares = [mirrors(t) for t in res.trajectories]
        judged = [x for x in shares if x == x]
        row[f"mirrors_{opponent}"] = float(np.mean(judged)) if judged else float("nan")
        row[f"fidelity_{opponent}"] = (
            float(np.mean([x >= MIRRORS for x in judged])) if judged else float("nan")
        )
        row[f"score_{opponent}"] = float(res.mean_score) if res.scores else float("nan")
        row[f"complete_{opponent}"] = len(res.scores)
    return row


def _arm(demonstrator: str, opponent_feature: bool) -> str:
    return f"{demonstrator} ({13 if opponent_feature else 12} features)"  # no comma: a runs.csv field


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--steps", type=int, default=20_000, help="GAIL's env steps per run")
    parser.add_argument(
        "--demo-rounds", type=int, default=4, help="demonstration rounds, half against s1 and half against s2"
    )
    parser.add_argument("--test-rounds", type=int, default=6, help="test rounds per model and opponent")
    parser.add_argument("--opponents", default="s1,s2", help="comma-separated test opponents")
    parser.add_argument("--jobs", type=int, default=1, help="runs at once, each in one process")
    parser.add_argument("--out", type=Path, default=None, help="folder for runs.csv and summary.json")
    args = parser.parse_args()
    from concurrent.futures import ProcessPoolExecutor

    opponents = args.opponents.split(",")
    arms = [_arm(*arm) for arm in ARMS]
    scripted = {
        name: {o: scripted_rounds(spec, o, 4, 7) for o in opponents} for name, spec in DEMONSTRATORS.items()
    }
    for name, by in scripted.items():
        print(
            f"scripted {name}: mirrors " + ", ".join(f"{o} {np.mean(v):.2f}" for o, v in by.items()),
            flush=True,
        )
    jobs = [(d, o, s, args) for s in range(args.seeds) for d, o in ARMS]
    rows = []
    with ProcessPoolExecutor(args.jobs) as pool:
        for row in pool.map(run, jobs):
            rows.append(row)
            print(json.dumps(row), flush=True)
    summary = {
        "simulated": True,
        "demonstrators": DEMONSTRATORS,
        "method": "gail",
        "frame_skip": 1,
        "threshold": MIRRORS,
        **{k: v for k, v in vars(args).items() if k not in ("out", "jobs")},
        "scripted_mirrors": {n: {o: float(np.mean(v)) for o, v in by.items()} for n, by in scripted.items()},
        "fidelity": {a: {o: _mean(rows, a, f"fidelity_{o}") for o in opponents} for a in arms},
        "mirrors": {a: {o: _mean(rows, a, f"mirrors_{o}") for o in opponents} for a in arms},
        "score": {a: {o: _mean(rows, a, f"score_{o}") for o in opponents} for a in arms},
    }
    print(json.dumps(summary, indent=1))
    if args.out:
        write_outputs(args.out, rows, summary)


def _mean(rows: list[dict], arm: str, key: str) -> float:
    values = [r[key] for r in rows if r["arm"] == arm]
    values = [v for v in values if v == v]
    return float(np.mean(values)) if values else float("nan")


if __name__ == "__main__":
    main()
