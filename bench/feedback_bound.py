"""How much could feedback move GAILHF at a budget? GAIL, GAILHF, and GAILHF with an oracle teacher.

Usage: python bench/feedback_bound.py [--player S1] [--teacher skill] [--steps 5000,20000]
    [--seeds 3] [--rounds 20] [--oracle-weight 1] [--jobs 2]

Trains, for each budget and seed, with the preliminary study's settings
(``experiment.train_config``, the player's demonstrations from ``experiment.demonstrations``):

- ``gail``: D's reward alone;
- ``gailhf``: as in the study: the simulated teacher's 200 labels with human timing,
  credited by the platform's rule, then H(s');
- ``oracle``: GAILHF where the teacher's verdict is the human reward of every step it
  judges, at that step (no delay, no budget, never H), weighted ``--oracle-weight``: an
  upper bound on what this teacher's feedback can do through this learner and budget.

Each model plays ``--rounds`` 5-point rounds against s1 and against s2 (the study tests against
s1). Prints per run and per variant the mean scores and style fidelity, and the oracle's and
GAILHF's difference from GAIL paired over seeds. Everything here is simulated.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import subprocess
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

VARIANTS = ("gail", "gailhf", "oracle")


def run(player: str, teacher: str, steps: int, seed: int, variant: str, rounds: int, weight: float) -> dict:
    """One training run and its test rounds (in a worker process, one core)."""
    import torch

    from study.game.feedback import CreditWindow
    from study.game.players import PolicyActor
    from study.learning.data import from_trajectories
    from study.learning.evaluate import EvalConfig, evaluate
    from study.learning.experiment import ExperimentConfig, demonstrations, resolve_players, train_config
    from study.learning.human_reward import HumanRewardConfig
    from study.learning.train import train

    torch.set_num_threads(1)
    config = ExperimentConfig(steps=steps, teacher=teacher)
    sim = resolve_players(config.players)[player]
    demos = from_trajectories(demonstrations(config, player), source=f"simulated {player}")
    tc = train_config(config, sim, "gail" if variant == "gail" else "gailhf", seed, one_core=True)
    if variant == "oracle":
        tc = dataclasses.replace(
            tc,
            feedback_rate=1.0,
            feedback_budget=None,
            feedback_delay=(0, 0),
            credit=CreditWindow(0, 0),
            human=HumanRewardConfig(threshold=10**9, weight=weight),
        )
    t0 = time.perf_counter()
    result = train(tc, demos)
    actor = PolicyActor(result.model, tc.env.frame_skip, serve=result.config.env.serve)
    out = {"variant": variant, "steps": steps, "seed": seed, "train_s": time.perf_counter() - t0}
    for k, opponent in enumerate(("s1", "s2")):
        cfg = EvalConfig(
            rounds=rounds, seed=1000 * (k + 1) + seed, points=config.points, max_frames=config.max_frames
        )
        res = evaluate(actor, opponent, cfg)
        out[f"vs_{opponent}"] = float(res.mean_score)
        if opponent == "s1":
            out["fidelity"] = float(res.strategy_fractions().get(sim.strategy, float("nan")))
    diag = result.diagnostics
    out["labels"] = diag.get("human_reward", {}).get("labels")
    out["human_share"] = diag.get("rewards", {}).get("human_reward_share")
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--player", default="S1", help="a player of the preliminary study (S1, S2, P1..P5)")
    parser.add_argument(
        "--teacher", default="skill", help="style, skill, mixed, random or package.module:Class"
    )
    parser.add_argument("--steps", default="5000,20000", help="training budgets, comma-separated")
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--rounds", type=int, default=20, help="test rounds per model and opponent")
    parser.add_argument("--oracle-weight", type=float, default=1.0, help="the oracle's human reward weight")
    parser.add_argument("--jobs", type=int, default=2, help="runs at once, one core each")
    args = parser.parse_args()
    budgets = [int(s) for s in args.steps.split(",")]
    git = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True)
    machine = platform.processor() or platform.machine()
    print(f"machine: {machine}, {os.cpu_count()} CPUs; commit {git.stdout.strip()}")
    print(f"SIMULATED: player {args.player}, teacher {args.teacher}, oracle weight {args.oracle_weight}\n")
    plan = [(s, seed, v) for s in budgets for seed in range(args.seeds) for v in VARIANTS]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(args.jobs) as pool:
        futures = [
            pool.submit(run, args.player, args.teacher, s, seed, v, args.rounds, args.oracle_weight)
            for s, seed, v in plan
        ]
        results = []
        for future in futures:
            r = future.result()
            results.append(r)
            print(
                f"{r['steps']:>6} steps seed {r['seed']} {r['variant']:<7} vs s1 {r['vs_s1']:+.2f}  "
                f"vs s2 {r['vs_s2']:+.2f}  fidelity {r['fidelity']:.2f}  labels {r['labels']}  "
                f"({r['train_s']:.0f} s training, {time.perf_counter() - t0:.0f} s so far)",
                flush=True,
            )
    print()
    for s in budgets:
        rows = {v: [r for r in results if r["steps"] == s and r["variant"] == v] for v in VARIANTS}
        for v in VARIANTS:
            s1 = np.mean([r["vs_s1"] for r in rows[v]])
            s2 = np.mean([r["vs_s2"] for r in rows[v]])
            fid = np.mean([r["fidelity"] for r in rows[v]])
            line = f"{s:>6} steps {v:<7} vs s1 {s1:+.2f}  vs s2 {s2:+.2f}  fidelity {fid:.2f}"
            if v != "gail":
                d1 = [a["vs_s1"] - b["vs_s1"] for a, b in zip(rows[v], rows["gail"], strict=True)]
                d2 = [a["vs_s2"] - b["vs_s2"] for a, b in zip(rows[v], rows["gail"], strict=True)]
                per_seed = " ".join(f"{d:+.2f}" for d in d1)
                line += f"   - gail: vs s1 {np.mean(d1):+.2f} (seeds {per_seed}), vs s2 {np.mean(d2):+.2f}"
            print(line)


if __name__ == "__main__":
    main()
