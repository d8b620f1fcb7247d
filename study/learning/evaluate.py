"""Evaluation: test rounds of a policy against an opponent, scored as the game scores them.

A round here is shorter than the ROM's 21 points to save time: it ends when a side
has ``points`` points (default 5), or is ``capped`` after ``max_frames`` frames
(default 18,000, 5 min of play), or ``stalled`` (``MatchConfig``'s limits). Only
``complete`` rounds are scores: Haru's points minus the opponent's (negative = lost),
as in the paper's Table I; capped and stalled rounds are counted apart. Each round is
also classified by ``fidelity``, and its skill is measured the same way for every
player on the same side (``round_skill``): points won and lost, the share of balls
that came to its side that it returned, and its serve delays.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from study.game.match import MatchConfig, Trajectory, play_match
from study.game.players import Player, ScriptedConfig, make_player
from study.game.pong import SCREEN_WIDTH
from study.learning.fidelity import STRATEGIES, StrategyClassifier, default_classifier, round_features

__all__ = ["EvalConfig", "EvalResult", "evaluate", "make_opponent", "round_skill"]

SERVE_OK_FRAMES = 120  # a serve within 2 s of the point beats the game's serve timer


@dataclass(frozen=True, slots=True)
class EvalConfig:
    """How test rounds are played."""

    rounds: int = 10
    points: int = 5
    max_frames: int = 18_000
    seed: int = 0
    reaction_frames: int = 4  # skill of a scripted opponent
    noise: float = 0.05

    def __post_init__(self) -> None:
        if self.rounds < 1:
            raise ValueError(f"--rounds {self.rounds} must be at least 1")


def round_skill(traj: Trajectory, side: str = "left") -> dict:
    """One side's skill in a round: points won and lost, balls returned, serve delays (frames)."""
    states = traj.state_left if side == "left" else traj.state_right
    left, right = traj.final_score
    won, lost = (left, right) if side == "left" else (right, left)
    in_play = states[:, 6] >= 0.5
    dx, near = states[:, 2], states[:, 0] < SCREEN_WIDTH / 2  # ego frame: own paddle on the left
    returns = int(np.sum(in_play[1:] & in_play[:-1] & near[1:] & (dx[:-1] < 0) & (dx[1:] > 0)))
    delays = [v.delay_frames for v in traj.serves if v.side == side]
    return {"won": won, "lost": lost, "returns": returns, "serve_delays": delays}


@dataclass
class EvalResult:
    """Per-round outcomes: statuses, scores of the complete rounds, strategy labels and skill."""

    statuses: list[str]
    points: list[tuple[int, int]]  # (own, other) of every round, complete or not
    labels: list[str]
    skills: list[dict]
    trajectories: list[Trajectory] = field(default_factory=list, repr=False)

    @property
    def scores(self) -> list[int]:
        """Own minus other points of the complete rounds (capped and stalled ones are no score)."""
        return [o - t for (o, t), st in zip(self.points, self.statuses, strict=True) if st == "complete"]

    @property
    def mean_score(self) -> float:
        return float(np.mean(self.scores)) if self.scores else float("nan")

    @property
    def sd(self) -> float:
        return float(np.std(self.scores, ddof=1)) if len(self.scores) > 1 else 0.0

    def skill(self) -> dict:
        """Skill over the complete rounds: points won/lost per round, share returned, serves."""
        done = [k for k, st in zip(self.skills, self.statuses, strict=True) if st == "complete"]
        returns, lost = sum(k["returns"] for k in done), sum(k["lost"] for k in done)
        delays = [d for k in self.skills for d in k["serve_delays"]]
        return {
            "points_won": float(np.mean([k["won"] for k in done])) if done else float("nan"),
            "points_lost": float(np.mean([k["lost"] for k in done])) if done else float("nan"),
            "returned_share": returns / (returns + lost) if returns + lost else float("nan"),
            "serves": len(delays),
            "serve_delay_s": float(np.mean(delays)) / 60.0 if delays else float("nan"),
            "serves_within_2s": float(np.mean([d < SERVE_OK_FRAMES for d in delays]))
            if delays
            else float("nan"),
        }

    def strategy_fractions(self) -> dict[str, float]:
        return {s: float(np.mean([label == s for label in self.labels])) for s in STRATEGIES}

    def summary(self) -> dict:
        """The JSON object ``haru evaluate --json`` prints (null where nothing was measured)."""
        out = {
            "mean_score": self.mean_score,
            "sd": self.sd,
            "rounds": len(self.statuses),
            "complete": self.statuses.count("complete"),
            "capped": self.statuses.count("capped"),
            "stalled": self.statuses.count("stalled"),
            "scores": self.scores,
            **self.skill(),
            "strategy_fractions": self.strategy_fractions(),
        }
        return {k: None if isinstance(v, float) and np.isnan(v) else v for k, v in out.items()}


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
    cfg = config or EvalConfig()
    clf = classifier or default_classifier()
    statuses, labels, points, skills, kept = [], [], [], [], []
    for r in range(cfg.rounds):
        seed = cfg.seed * 100_003 + r
        opp = make_opponent(opponent, cfg, seed) if isinstance(opponent, str) else opponent
        traj = play_match(
            haru, opp, config=MatchConfig(points=cfg.points, seed=seed, max_frames=cfg.max_frames)
        )
        skill = round_skill(traj, side)
        statuses.append(traj.status)
        points.append((skill["won"], skill["lost"]))
        skills.append(skill)
        states = traj.state_left if side == "left" else traj.state_right
        labels.append(clf.predict(round_features(states))[0])
        if keep_trajectories:
            kept.append(traj)
    return EvalResult(statuses, points, labels, skills, kept)
