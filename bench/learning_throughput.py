"""GAILHF training throughput vs plain PPO on the same env, measured in one run.

Usage: nice .venv/bin/python bench/learning_throughput.py [--steps 20000] [--n-envs 2]
Both runs use the same env (Haru vs Strategy 1/2, frame skip 4), PPO settings and
VecEnv; GAILHF adds D's reward, the simulated evaluator, H and D's updates. The
demonstrations are 4 simulated Strategy 1 rounds. Prints steps/s of each and the ratio.
"""

from __future__ import annotations

import argparse
import time

from machine import machine_line

from study.learning.config import PPOConfig, TrainConfig
from study.learning.data import from_trajectories
from study.learning.env import EnvConfig
from study.learning.simulated import record_demonstrations
from study.learning.train import train


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=20_000)
    ap.add_argument("--n-envs", type=int, default=2)
    args = ap.parse_args()
    print(machine_line())
    demos = from_trajectories(record_demonstrations("s1", rounds=4, seed=0))
    env = EnvConfig(opponents=("s1", "s2"))
    ppo = PPOConfig(learning_rate=1e-4, ent_coef=0.0)
    rates = {}
    for method in ("ppo", "gailhf", "ppo", "gailhf"):
        cfg = TrainConfig(
            method=method,
            steps=args.steps,
            seed=0,
            n_envs=args.n_envs,
            env=env,
            ppo=ppo,
            feedback_strategy="s1" if method == "gailhf" else None,
            eval_every=0,
        )
        t0 = time.perf_counter()
        result = train(cfg, demos if method != "ppo" else None)
        rates.setdefault(method, []).append(result.steps_per_s)
        print(
            f"{method:7s} {result.steps_per_s:7.0f} steps/s (learn {result.seconds:.1f} s, "
            f"total {time.perf_counter() - t0:.1f} s)"
        )
    ppo_rate = sum(rates["ppo"]) / len(rates["ppo"])
    gail_rate = sum(rates["gailhf"]) / len(rates["gailhf"])
    print(
        f"gailhf/ppo throughput ratio: {gail_rate / ppo_rate:.2f} (target >= 0.8), "
        f"interleaved runs ppo,gailhf,ppo,gailhf"
    )


if __name__ == "__main__":
    main()
