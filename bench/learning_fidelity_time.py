"""Wall-clock time for GAILHF to reach imitation fidelity 0.9 from 4 demonstration rounds.

Usage: nice .venv/bin/python bench/learning_fidelity_time.py [--max-steps 40000] [--every 5000]
The clock covers recording the 4 simulated Strategy 1 rounds, the BC warm start and
GAILHF training; it is paused during the checkpoints, which play ``--rounds`` test
rounds against Strategy 2 (the other strategy, so that imitation and not mirroring
is measured) and classify them. Checkpoint 0 is the warm start alone.
"""

from __future__ import annotations

import argparse
import time

from machine import machine_line
from stable_baselines3.common.callbacks import BaseCallback

from study.game.players import PolicyActor
from study.learning.config import PPOConfig, TrainConfig
from study.learning.data import from_trajectories
from study.learning.env import EnvConfig
from study.learning.evaluate import EvalConfig, evaluate
from study.learning.simulated import record_demonstrations
from study.learning.train import train


class Checkpoints(BaseCallback):
    """Fidelity to s1 against s2 every ``every`` steps, with the clock paused."""

    def __init__(self, t0: float, every: int, rounds: int) -> None:
        super().__init__()
        self.t0, self.every, self.rounds = t0, every, rounds
        self.paused = 0.0
        self.next = 0
        self.rows: list[tuple[int, float, float, float]] = []

    def _check(self) -> None:
        elapsed = time.perf_counter() - self.t0 - self.paused
        p0 = time.perf_counter()
        res = evaluate(PolicyActor(self.model, 4), "s2", EvalConfig(rounds=self.rounds, points=3, seed=7))
        fid = res.strategy_fractions()["s1"]
        self.rows.append((self.num_timesteps, elapsed, fid, res.mean_score))
        print(
            f"step {self.num_timesteps:6d} {elapsed:6.1f} s fidelity {fid:.2f} score {res.mean_score:+.2f}",
            flush=True,
        )
        self.paused += time.perf_counter() - p0

    def _on_training_start(self) -> None:
        self._check()
        self.next = self.every

    def _on_step(self) -> bool:
        if self.num_timesteps >= self.next:
            self.next += self.every
            self._check()
        return True


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--max-steps", type=int, default=40_000)
    ap.add_argument("--every", type=int, default=5_000)
    ap.add_argument("--rounds", type=int, default=10)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    print(machine_line())
    t0 = time.perf_counter()
    demos = from_trajectories(record_demonstrations("s1", rounds=4, seed=args.seed))
    cb = Checkpoints(t0, args.every, args.rounds)
    cfg = TrainConfig(
        method="gailhf",
        steps=args.max_steps,
        seed=args.seed,
        env=EnvConfig(opponents=("s1", "s2")),
        ppo=PPOConfig(learning_rate=1e-4, ent_coef=0.0),
        feedback_strategy="s1",
        eval_every=0,
    )
    train(cfg, demos, callbacks=[cb])
    reached = [r for r in cb.rows if r[2] >= 0.9]
    if reached:
        step, secs, fid, _ = reached[0]
        print(f"fidelity >= 0.9 first at step {step}, {secs:.1f} s wall clock (goal < 600 s)")
    else:
        print("fidelity 0.9 not reached within the budget")
    held = all(r[2] >= 0.9 for r in cb.rows[cb.rows.index(reached[0]) :]) if reached else False
    print(f"fidelity stayed >= 0.9 at every later checkpoint: {held}")


if __name__ == "__main__":
    main()
