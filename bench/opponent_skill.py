"""Issue 9's targets: does the imitated Haru serve, finish its rounds, and play as well as its demonstrator?

Usage: nice .venv/bin/python bench/opponent_skill.py [--steps 40000] [--rounds 20]
    [--demonstrators s1,s2,s1-human] [--methods gail,gailhf]

For each demonstrator (scripted Strategy 1 or 2, or ``-human``: 250 ms reaction, 20%
noise) it records 4 demonstration rounds (right side, against Strategy 1), trains each
method from them with the CLI's settings, then plays ``--rounds`` 5-point test rounds of
the model and of the demonstrator itself, both on Haru's (left) side, against s1 and s2.
Prints per model and opponent: complete/capped/stalled rounds, mean score (complete
rounds), share of balls returned, serves within 2 s, and the strategy classified,
beside the demonstrator's own figures; then the targets (score within 1 point,
returned share within 5 points, serves 99%, no stalled or capped round, fidelity 0.9).
Everything here is simulated.
"""

from __future__ import annotations

import argparse
import time

from machine import machine_line

from study.game.players import HUMANLIKE, PolicyActor, ScriptedConfig, make_player
from study.learning.config import TrainConfig
from study.learning.data import from_trajectories
from study.learning.evaluate import EvalConfig, evaluate
from study.learning.simulated import record_demonstrations


def _row(name: str, opp: str, res) -> dict:
    k = res.skill()
    st = res.statuses
    return {
        "player": name,
        "opponent": opp,
        "complete": st.count("complete"),
        "capped": st.count("capped"),
        "stalled": st.count("stalled"),
        "mean_score": res.mean_score,
        "returned": k["returned_share"],
        "serves_2s": k["serves_within_2s"],
        "serves": k["serves"],
        "fractions": res.strategy_fractions(),
    }


def _print(r: dict) -> None:
    fr = " ".join(f"{s} {v:.2f}" for s, v in r["fractions"].items())
    print(
        f"  {r['player']:24s} vs {r['opponent']}: {r['complete']:3d} complete {r['capped']} capped "
        f"{r['stalled']} stalled | score {r['mean_score']:+.2f} | returned {r['returned']:.1%} | "
        f"serves {r['serves']} ({r['serves_2s']:.1%} within 2 s) | {fr}",
        flush=True,
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=40_000)
    ap.add_argument("--rounds", type=int, default=20)
    ap.add_argument("--demonstrators", default="s1,s2,s1-human")
    ap.add_argument("--methods", default="gail,gailhf")
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    print(machine_line())
    ev = EvalConfig(rounds=args.rounds, seed=7)
    misses = []
    for spec in args.demonstrators.split(","):
        strategy = spec.removesuffix("-human")
        skill = HUMANLIKE if spec.endswith("-human") else ScriptedConfig()
        t0 = time.perf_counter()
        demos = from_trajectories(
            record_demonstrations(strategy, rounds=4, seed=args.seed, player_config=skill), source=spec
        )
        print(f"demonstrator {spec}: {len(demos.states)} frames in 4 rounds", flush=True)
        own = {
            o: _row(f"{spec} (demonstrator)", o, evaluate(make_player(spec, seed=99), o, ev))
            for o in ("s1", "s2")
        }
        for r in own.values():
            _print(r)
        for method in args.methods.split(","):
            cfg = TrainConfig.for_method(  # haru train's per-method defaults
                method,
                steps=args.steps,
                seed=args.seed,
                feedback_strategy=strategy if method == "gailhf" else None,
                eval_every=0,
            )
            result = train(cfg, demos)
            haru = PolicyActor(result.model, cfg.env.frame_skip, serve=result.config.env.serve, seed=0)
            for o in ("s1", "s2"):
                r = _row(f"{method} from {spec}", o, evaluate(haru, o, ev))
                _print(r)
                d = own[o]
                checks = {
                    "no capped/stalled": r["capped"] + r["stalled"] == 0,
                    "serves >= 99% in 2 s": r["serves_2s"] >= 0.99,
                    "score within 1": abs(r["mean_score"] - d["mean_score"]) <= 1.0,
                    "returned within 5 pts": abs(r["returned"] - d["returned"]) <= 0.05,
                    "fidelity >= 0.9": r["fractions"][strategy] >= 0.9,
                }
                missed = [k for k, ok in checks.items() if not ok]
                print(f"    targets: {'all met' if not missed else 'missed ' + ', '.join(missed)}")
                misses += [(r["player"], o, m) for m in missed]
        print(f"  ({time.perf_counter() - t0:.0f} s for {spec})", flush=True)
    print(f"targets missed: {len(misses)}" + "".join(f"\n  {p} vs {o}: {m}" for p, o, m in misses))


if __name__ == "__main__":
    from study.learning.train import train

    main()
