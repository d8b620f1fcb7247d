"""Imitation fidelity: behaviour features of a paddle's round and a strategy classifier.

Features of one round of a paddle (its ego states, in-play frames only):

- ``track_err``: mean |ball y - paddle y| while the ball approaches (Strategy 1 follows it);
- ``idle``: share of in-play frames in which the paddle does not move;
- ``home_dist``: mean |paddle y - home| in the second half of the ball's retreat
  (Strategy 1 goes home after a hit, Strategy 2 stays where it hit);
- ``far_move``: share of the paddle's movement while the ball approaches made while
  the ball is still in the far half (Strategy 2 starts late);
- ``follow_corr``: correlation of paddle and ball y during approach.

The classifier is a logistic regression on standardised features, fitted on rounds
of the scripted demonstrators (``Strategy1``/``Strategy2``) of varied skill against
varied opponents. A policy's fidelity to a strategy is the share of its rounds the
classifier assigns to it. The fitted classifier is cached as plain JSON numbers.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from study.game.match import MatchConfig, Trajectory, play_match
from study.game.players import ScriptedConfig, make_player
from study.game.pong import HOME_Y, SCREEN_WIDTH

__all__ = [
    "FEATURES",
    "STRATEGIES",
    "round_features",
    "StrategyClassifier",
    "fit_classifier",
    "default_classifier",
    "strategy_fractions",
    "DEFAULT_PATH",
]

FEATURES: tuple[str, ...] = ("track_err", "idle", "home_dist", "far_move", "follow_corr")
STRATEGIES: tuple[str, ...] = ("s1", "s2")
DEFAULT_PATH = Path(__file__).resolve().parents[2] / "models" / "fidelity_classifier.json"


def round_features(states: np.ndarray) -> np.ndarray:
    """The ``FEATURES`` of one round from a paddle's per-frame ego states."""
    s = np.asarray(states, np.float32)
    if len(s) < 3:
        raise ValueError("a round needs at least 3 frames for behaviour features")
    move = np.abs(np.diff(s[:, 4], prepend=s[0, 4]))
    play = s[:, 6] > 0.5
    approach = play & (s[:, 2] < 0)
    retreat = play & (s[:, 2] > 0)
    late_retreat = retreat & (s[:, 0] > SCREEN_WIDTH / 2)
    far = approach & (s[:, 0] > SCREEN_WIDTH / 2)

    def mean(x: np.ndarray, mask: np.ndarray, default: float) -> float:
        return float(x[mask].mean()) if mask.any() else default

    track = mean(np.abs(s[:, 1] - s[:, 4]), approach, 80.0)
    idle = mean((move < 0.5).astype(np.float32), play, 1.0)
    home = mean(np.abs(s[:, 4] - HOME_Y), late_retreat, 40.0)
    total = move[approach].sum()
    far_move = float(move[far].sum() / total) if total > 0 else 0.0
    if approach.sum() > 2 and s[approach, 4].std() > 0 and s[approach, 1].std() > 0:
        corr = float(np.corrcoef(s[approach, 1], s[approach, 4])[0, 1])
    else:
        corr = 0.0
    return np.array([track / 80.0, idle, home / 80.0, far_move, corr], np.float32)


@dataclass(frozen=True)
class StrategyClassifier:
    """Logistic regression over standardised features; positive logit = ``s2``."""

    mean: np.ndarray
    scale: np.ndarray
    coef: np.ndarray
    intercept: float
    train_accuracy: float = float("nan")

    def logit(self, features: np.ndarray) -> np.ndarray:
        z = (np.atleast_2d(features) - self.mean) / self.scale
        return z @ self.coef + self.intercept

    def predict(self, features: np.ndarray) -> list[str]:
        """The strategy assigned to each feature row."""
        return [STRATEGIES[int(v > 0)] for v in self.logit(features)]

    def to_json(self) -> dict:
        return {
            "features": list(FEATURES),
            "mean": self.mean.tolist(),
            "scale": self.scale.tolist(),
            "coef": self.coef.tolist(),
            "intercept": self.intercept,
            "train_accuracy": self.train_accuracy,
        }

    @classmethod
    def from_json(cls, data: dict) -> StrategyClassifier:
        if list(data.get("features", [])) != list(FEATURES):
            raise ValueError("fidelity classifier file has other features; refit it with fit_classifier")
        return cls(
            np.asarray(data["mean"], np.float64),
            np.asarray(data["scale"], np.float64),
            np.asarray(data["coef"], np.float64),
            float(data["intercept"]),
            float(data.get("train_accuracy", float("nan"))),
        )


def _scripted_rounds(
    rounds_per: int, seed: int, points: int, max_frames: int
) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    feats, labels = [], []
    for label, strategy in enumerate(STRATEGIES):
        for i in range(rounds_per):
            cfg = ScriptedConfig(
                reaction_frames=int(rng.integers(2, 13)),
                noise=float(rng.uniform(0.0, 0.2)),
                aim_sd=float(rng.uniform(0.0, 5.0)),
                serve_frames=int(rng.integers(5, 60)),
                seed=int(rng.integers(1 << 30)),
            )
            opponent = make_player(str(rng.choice(["s1", "s2", "random"])), seed=int(rng.integers(1 << 30)))
            traj = play_match(
                make_player(strategy, config=cfg),
                opponent,
                config=MatchConfig(points=points, seed=seed + i, max_frames=max_frames),
            )
            feats.append(round_features(traj.state_left))
            labels.append(label)
    return np.asarray(feats), np.asarray(labels)


def fit_classifier(
    *, rounds_per: int = 40, seed: int = 0, points: int = 3, max_frames: int = 3000
) -> StrategyClassifier:
    """Fit the classifier on scripted rounds of both strategies (varied skill and opponents)."""
    from sklearn.linear_model import LogisticRegression

    x, y = _scripted_rounds(rounds_per, seed, points, max_frames)
    mean, scale = x.mean(0), x.std(0) + 1e-6
    lr = LogisticRegression(C=1.0, max_iter=1000).fit((x - mean) / scale, y)
    acc = float(lr.score((x - mean) / scale, y))
    return StrategyClassifier(mean, scale, lr.coef_[0].astype(np.float64), float(lr.intercept_[0]), acc)


def default_classifier(path: str | Path = DEFAULT_PATH) -> StrategyClassifier:
    """The cached classifier in ``models/``, fitted (and cached) on first use."""
    p = Path(path)
    if p.is_file():
        return StrategyClassifier.from_json(json.loads(p.read_text()))
    clf = fit_classifier()
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(json.dumps(clf.to_json(), indent=2) + "\n")
    except OSError:
        pass
    return clf


def strategy_fractions(
    trajectories: Iterable[Trajectory], *, side: str = "left", classifier: StrategyClassifier | None = None
) -> dict[str, float]:
    """Share of rounds the classifier assigns to each strategy, e.g. ``{"s1": 0.96, "s2": 0.04}``."""
    clf = classifier or default_classifier()
    feats = [round_features(t.state_left if side == "left" else t.state_right) for t in trajectories]
    if not feats:
        raise ValueError("no rounds to classify")
    labels: Sequence[str] = clf.predict(np.asarray(feats))
    return {s: float(np.mean([label == s for label in labels])) for s in STRATEGIES}
