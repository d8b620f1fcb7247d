"""Evaluation: test rounds of a policy against an opponent, scored as the game scores them.

A round here is shorter than the ROM's 21 points to save time: it ends when a side
has ``points`` points (default 5) or after ``max_frames`` frames (default 6000, 100 s
of play). Its score is Haru's points minus the opponent's (negative = lost), as in
the paper's Table I. Each round is also classified by ``fidelity``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from study.game.match import MatchConfig, Trajectory, play_match
from study.game.players import Player, ScriptedConfig, make_player
from study.learning.fidelity import StrategyClassifier, round_features

__all__ = ["EvalConfig", "EvalResult", "evaluate", "make_opponent"]


@dataclass(frozen=True, slots=True)
class EvalConfig:
    """How test rounds are played."""

    rounds: int = 10
    points: int = 5
    max_frames: int = 6000
    seed: int = 0
    reaction_frames: int = 4  # skill of a scripted opponent
    noise: float = 0.05

    def __post_init__(self) -> None:
        if self.rounds < 1:
            raise ValueError(f"--rounds {self.rounds} must be at least 1")


@dataclass
class EvalResult:
    """Per-round scores, their summary and the rounds' strategy labels."""

    scores: list[int]
    labels: list[str]
    points: list[tuple[int, int]]
    trajectories: list[Trajectory] = field(default_factory=list, repr=False)

    @property
    def mean_score(self) -> float:
        return float(np.mean(self.scores))

    @property
    def sd(self) -> float:
        return float(np.std(self.scores, ddof=1)) if len(self.scores) > 1 else 0.0

    def strategy_fractions(self) -> dict[str, float]:
        from study.learning.fidelity import STRATEGIES

        return {s: float(np.mean([label == s for label in self.labels])) for s in STRATEGIES}

    def summary(self) -> dict:
        """The JSON object ``haru evaluate --json`` prints."""
        return {
            "mean_score": self.mean_score,
            "sd": self.sd,
            "rounds": len(self.scores),
            "scores": self.scores,
            "strategy_fractions": self.strategy_fractions(),
        }


def make_opponent(spec: str, config: EvalConfig, seed: int) -> Player:
    """An opponent from ``s1``, ``s2``, ``random`` or a model path."""
    cfg = ScriptedConfig(reaction_frames=config.reaction_frames, noise=config.noise, seed=seed)
    return make_player(spec, seed=seed, config=cfg)


def evaluate(
    haru: Player,
    opponent: str | Player,
    config: EvalConfig | None = None,
    *,
    classifier: StrategyClassifier | None = None,
    keep_trajectories: bool = False,
    side: str = "left",
) -> EvalResult:
    """Play ``config.rounds`` rounds with ``haru`` on the left; score and classify each.

    ``side="right"`` scores and classifies the right paddle instead (for demonstrations).
    """
    from study.learning.fidelity import default_classifier

    cfg = config or EvalConfig()
    clf = classifier or default_classifier()
    scores, labels, points, kept = [], [], [], []
    for r in range(cfg.rounds):
        seed = cfg.seed * 100_003 + r
        opp = make_opponent(opponent, cfg, seed) if isinstance(opponent, str) else opponent
        traj = play_match(
            haru, opp, config=MatchConfig(points=cfg.points, seed=seed, max_frames=cfg.max_frames)
        )
        left, right = traj.final_score
        own, other = (left, right) if side == "left" else (right, left)
        scores.append(own - other)
        points.append((own, other))
        states = traj.state_left if side == "left" else traj.state_right
        labels.append(clf.predict(round_features(states))[0])
        if keep_trajectories:
            kept.append(traj)
    return EvalResult(scores, labels, points, kept)
