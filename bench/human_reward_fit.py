"""Can H(s') learn a teacher's labels? Issue 11's diagnostic of the human reward network.

Usage: python bench/human_reward_fit.py [--teachers style,skill,mixed,random] [--rounds 6]
    [--rate 0.05] [--fit-steps 200,1000]

For each teacher, a human-like Strategy 1 player (250 ms reaction, 20% noise) plays
``--rounds`` 5-point rounds as Haru (left) against Strategy 1 while the simulated teacher
watches and presses with human timing (0.3-1 s late, ``simulated.SimulatedEvaluator``).
A fresh H (``human_reward.HumanRewardNet``, the config's lr and batch) is fitted on all
rounds but one and tested on that one, for every round, on four feature sets:

- ``credited``: the state the platform's credit rule picks (``game.feedback``), state only,
  as H sees it in training today;
- ``credited+motion``: the same state with the paddle's last two moves (``observation``'s
  ``prev``/``prev2``);
- ``credited+action``: the credited state and Haru's action there (one-hot), H(s, a) as in
  Deep TAMER, not the paper's H(s');
- ``judged``: the state of the frame whose behaviour the teacher judged (perfect credit),
  state only; ``judged+motion``: with the moves, four frames later (the action's effect);
  ``judged+action``: with the judged action.

Prints held-out sign accuracy per set and the majority share (a constant guess). Everything
here is simulated.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import subprocess
import time

import numpy as np
import torch

from study.game.match import MatchConfig, play_match
from study.game.players import HUMANLIKE, make_player, scripted_player
from study.game.pong import observation
from study.learning.human_reward import HumanRewardConfig, HumanRewardNet
from study.learning.simulated import EvaluatorConfig, SimulatedEvaluator
from study.learning.teachers import TEACHERS

FEATURE_SETS = ("credited", "credited+motion", "credited+action", "judged", "judged+motion", "judged+action")
ACTIONS = np.eye(4, dtype=np.float32)  # one-hot NOOP, FIRE, UP, DOWN


class JudgedFrames(SimulatedEvaluator):
    """The evaluator, noting the frame of each behaviour it decided to press on."""

    def __init__(self, config: EvaluatorConfig) -> None:
        super().__init__(config)
        self.judged: list[int] = []

    def poll(self, frame, haru_state, haru_action):
        before = len(self.pending)
        value = super().poll(frame, haru_state, haru_action)
        if len(self.pending) + (value is not None) > before:
            self.judged.append(int(frame))
        return value


def labels(teacher: str, rounds: int, rate: float) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray]:
    """Feature sets, values and round ids of the labels ``teacher`` gave over ``rounds`` rounds."""
    sets: dict[str, list] = {k: [] for k in FEATURE_SETS}
    values, rid = [], []
    for r in range(rounds):
        haru = scripted_player("s1", dataclasses.replace(HUMANLIKE, seed=r))
        source = JudgedFrames(EvaluatorConfig(strategy="s1", teacher=teacher, rate=rate, seed=r))
        cfg = MatchConfig(points=5, seed=r, max_frames=6000)
        traj = play_match(haru, make_player("s1", seed=100 + r), config=cfg, feedback_sources=[source])
        s, a = traj.state_left, traj.action_left
        last = len(s) - 1
        for event, judged in zip(traj.feedback, source.judged, strict=False):
            c = min(cfg.credit.credited_frame(event.frame), last)  # the platform's credit rule
            j = min(judged + 4, last)
            sets["credited"].append(observation(s[c]))
            sets["credited+motion"].append(observation(s[c], s[max(c - 1, 0)], s[max(c - 2, 0)]))
            sets["judged"].append(observation(s[judged]))
            sets["judged+motion"].append(observation(s[j], s[j - 1], s[j - 2]))
            sets["credited+action"].append(np.concatenate([observation(s[c]), ACTIONS[a[c]]]))
            sets["judged+action"].append(np.concatenate([observation(s[judged]), ACTIONS[a[judged]]]))
            values.append(event.value)
            rid.append(r)
    features = {k: np.stack(v).astype(np.float32) for k, v in sets.items()}
    return features, np.array(values, np.float32), np.array(rid)


def heldout_accuracy(features: np.ndarray, values: np.ndarray, rid: np.ndarray, steps: int) -> float:
    """Leave-one-round-out sign accuracy of a fresh H fitted ``steps`` mini-batches on the rest."""
    cfg = HumanRewardConfig()
    right = 0
    for k in np.unique(rid):
        test = rid == k
        torch.manual_seed(int(k))
        net = HumanRewardNet(cfg.hidden, inputs=features.shape[1])
        opt = torch.optim.Adam(net.parameters(), lr=cfg.lr)
        x, y = torch.as_tensor(features[~test]), torch.as_tensor(values[~test])
        rng = np.random.default_rng(int(k))
        for _ in range(steps):
            idx = torch.as_tensor(rng.integers(0, len(y), min(cfg.batch_size, len(y))))
            loss = ((y[idx] - net(x[idx])) ** 2).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
        with torch.no_grad():
            pred = net(torch.as_tensor(features[test])).numpy()
        right += int((np.sign(pred) == np.sign(values[test])).sum())
    return right / len(values)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--teachers", default=",".join(TEACHERS), help="comma-separated teachers")
    parser.add_argument("--rounds", type=int, default=6, help="5-point rounds watched per teacher")
    parser.add_argument("--rate", type=float, default=0.05, help="the teacher's press probability per frame")
    parser.add_argument("--fit-steps", default="200,1000", help="H's mini-batch steps, comma-separated")
    args = parser.parse_args()
    if args.rounds < 2:
        parser.error("--rounds must be at least 2 (one round is held out at a time)")
    torch.set_num_threads(1)
    git = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True)
    commit = git.stdout.strip()
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs; commit {commit}")
    print("SIMULATED: a scripted human-like player watched by simulated teachers\n")
    steps = [int(s) for s in args.fit_steps.split(",")]
    for teacher in args.teachers.split(","):
        t0 = time.perf_counter()
        sets, values, rid = labels(teacher, args.rounds, args.rate)
        majority = max(float((values > 0).mean()), float((values < 0).mean()))
        print(f"{teacher}: {len(values)} labels in {args.rounds} rounds, majority {majority:.2f}")
        for n in steps:
            accs = "  ".join(f"{k} {heldout_accuracy(f, values, rid, n):.2f}" for k, f in sets.items())
            print(f"  H fitted {n} steps, held-out accuracy: {accs}")
        print(f"  ({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
