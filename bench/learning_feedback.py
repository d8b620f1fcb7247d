"""Why (or whether) human feedback changes GAILHF: reward scales, BC anchor vs PPO, labels over time.

Trains one GAILHF run on a simulated player's demonstrations and prints, per quarter
of training: D's reward (mean, sd), the human reward (share of steps with one, mean
|r_h|, H's predictions once used), the reward normaliser's scale, labels given, and
the policy change (mean KL on demonstrated states) from the per-rollout BC anchor
steps versus from PPO's update, and the training's reward diagnostics (D and H held
out, ``train.reward_diagnostics``). The teacher and the human reward's weight are
options. Example::

    python bench/learning_feedback.py --player S1 --steps 6000 --teacher skill --human-weight 2
"""

from __future__ import annotations

import argparse
import json

import numpy as np
import torch
from stable_baselines3.common.callbacks import BaseCallback

from study.game.pong import observation
from study.learning import gailhf
from study.learning.config import BCConfig, PPOConfig, TrainConfig, defaults_for
from study.learning.data import decision_pairs, from_trajectories
from study.learning.env import EnvConfig
from study.learning.experiment import PLAYERS
from study.learning.human_reward import HumanRewardConfig
from study.learning.simulated import record_demonstrations
from study.learning.train import train


def _probs(policy, obs: torch.Tensor) -> torch.Tensor:
    with torch.no_grad():
        return policy.get_distribution(obs).distribution.probs


def _kl(p: torch.Tensor, q: torch.Tensor) -> float:
    return float((p * (p.clamp_min(1e-8).log() - q.clamp_min(1e-8).log())).sum(-1).mean())


class Probe(BaseCallback):
    """Collects per-step reward parts and per-rollout policy changes."""

    def __init__(self, demo_obs: np.ndarray) -> None:
        super().__init__()
        self.obs = torch.as_tensor(demo_obs[:2000])
        self.rows: list[dict] = []
        self.kl_anchor: list[float] = []
        self.kl_ppo: list[float] = []
        self.after_anchor: torch.Tensor | None = None
        self.before_anchor: torch.Tensor | None = None

    def _on_rollout_start(self) -> None:  # runs after the anchor steps of this rollout
        now = _probs(self.model.policy, self.obs)
        if self.before_anchor is not None:
            self.kl_anchor.append(_kl(self.before_anchor, now))
        if self.after_anchor is not None and self.before_anchor is not None:
            self.kl_ppo.append(_kl(self.after_anchor, self.before_anchor))
        self.after_anchor = now

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:  # the rollout's rewards, set before its advantages
        env = self.model.rollout_rewards
        norm = env.normalizer
        scale = 1.0 / np.sqrt(norm.ret_rms.var + 1e-8) if norm is not None else 1.0
        parts = env.last_rollout
        human = parts.get("human", np.zeros_like(parts["disc"]))
        first = self.num_timesteps - parts["disc"].size  # the step count after each step, as before
        for t, (d_row, h_row) in enumerate(zip(parts["disc"], human, strict=True)):
            step = first + (t + 1) * len(d_row)
            for d, h in zip(d_row, h_row, strict=True):
                self.rows.append({"step": step, "disc": float(d), "human": float(h), "scale": float(scale)})


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--player", default="S1")
    ap.add_argument("--steps", type=int, default=6000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--anchor-steps", type=int, default=BCConfig().anchor_steps)
    ap.add_argument("--rate", type=float, default=None, help="label rate (default: TrainConfig's auto)")
    ap.add_argument("--lr", type=float, default=1e-4, help="PPO learning rate")
    ap.add_argument("--teacher", default="style", help="style, skill, mixed, random or package.module:Class")
    ap.add_argument("--human-weight", type=float, default=1.0, help="weight of r_h beside D's reward")
    args = ap.parse_args()
    player = {p.name: p for p in PLAYERS}[args.player]
    trajs = record_demonstrations(player.strategy, rounds=4, seed=1, player_config=player.scripted())
    demos = from_trajectories(trajs)
    env = EnvConfig(opponents=("s1", "s2"), frame_skip=defaults_for("gailhf").frame_skip)  # haru train's
    probe = Probe(observation(decision_pairs(demos, env.frame_skip)[0]))
    # see the policy just before each rollout's anchor steps
    original = gailhf.Anchor.step

    def hooked(self, policy, done):
        probe.before_anchor = _probs(policy, probe.obs)
        return original(self, policy, done)

    gailhf.Anchor.step = hooked
    cfg = TrainConfig(
        method="gailhf",
        steps=args.steps,
        seed=args.seed,
        env=env,
        ppo=PPOConfig(learning_rate=args.lr, ent_coef=0.0),
        bc=BCConfig(anchor_steps=args.anchor_steps),
        feedback_strategy=player.strategy,
        feedback_rate=args.rate,
        feedback_mistakes=player.mistake_rate,
        teacher=args.teacher,
        human=HumanRewardConfig(weight=args.human_weight),
        eval_every=0,
    )
    result = train(cfg, demos, callbacks=[probe])
    rows = probe.rows
    steps = np.array([r["step"] for r in rows])
    disc = np.array([r["disc"] for r in rows])
    human = np.array([r["human"] for r in rows])
    scale = np.array([r["scale"] for r in rows])
    out = {"teacher": args.teacher, "labels_given": result.feedback_labels, "quarters": []}
    for q in range(4):
        m = (steps > q * args.steps / 4) & (steps <= (q + 1) * args.steps / 4)
        out["quarters"].append(
            {
                "steps": f"{q * args.steps // 4}-{(q + 1) * args.steps // 4}",
                "disc_mean": round(float(disc[m].mean()), 4),
                "disc_sd": round(float(disc[m].std()), 4),
                "human_nonzero": round(float((human[m] != 0).mean()), 4),
                "human_abs_mean": round(float(np.abs(human[m]).mean()), 4),
                "human_sd": round(float(human[m].std()), 4),
                "norm_scale": round(float(scale[m].mean()), 4),
            }
        )
    out["kl_anchor_mean"] = float(np.mean(probe.kl_anchor)) if probe.kl_anchor else None
    out["kl_ppo_mean"] = float(np.mean(probe.kl_ppo)) if probe.kl_ppo else None
    out["diagnostics"] = result.diagnostics
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
