"""The simulated evaluator: a stand-in for a person pressing the feedback keys (labelled simulated).

It holds the demonstrated strategy (a noise-free, delay-free scripted player) and,
with probability ``rate`` per poll, judges Haru's action in that state: ``+0.1`` when
Haru does what the strategy would do, ``-0.1`` when it does otherwise. With
probability ``mistake_rate`` the judgement is flipped. While no ball is in play it
gives no feedback (when to serve is a matter of taste). FIRE during a rally moves
nothing, so it counts as NOOP. It implements ``study.game.match.FeedbackSource``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from study.game.players import SCRIPTED, ScriptedConfig
from study.game.pong import Action

__all__ = ["EvaluatorConfig", "SimulatedEvaluator", "record_demonstrations"]

FEEDBACK = 0.1


@dataclass(frozen=True, slots=True)
class EvaluatorConfig:
    """How often and how reliably the simulated evaluator gives feedback."""

    strategy: str = "s1"  # the demonstrated strategy it judges by
    rate: float = 0.05  # probability of giving feedback at a poll
    mistake_rate: float = 0.0  # probability that a given judgement is flipped
    budget: int | None = None  # stop after this many labels (None: never)
    seed: int = 0

    def __post_init__(self) -> None:
        if self.strategy not in SCRIPTED:
            raise ValueError(f"evaluator strategy {self.strategy!r} unknown; use one of {sorted(SCRIPTED)}")
        for name in ("rate", "mistake_rate"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"{name}={value} must be a probability in [0, 1]")


class SimulatedEvaluator:
    """Feedback source judging Haru against the demonstrated strategy."""

    simulated = True

    def __init__(self, config: EvaluatorConfig | None = None) -> None:
        self.config = config or EvaluatorConfig()
        self.name = f"simulated-evaluator-{self.config.strategy}"
        self.expert = SCRIPTED[self.config.strategy](
            ScriptedConfig(reaction_frames=0, noise=0.0, aim_sd=0.0, serve_frames=0, seed=self.config.seed)
        )
        self.rng = np.random.default_rng(self.config.seed)
        self.given = 0

    def reset(self) -> None:
        """Forget the expert's memory of the last round (the label count is kept)."""
        self.expert.reset()

    def judge(self, state: np.ndarray, action: int) -> float | None:
        """+0.1 / -0.1 for Haru's ``action`` in ``state`` (before mistakes), None while waiting."""
        expert = self.expert.act(state)
        if state[6] < 0.5:
            return None
        same = _moving(expert) == _moving(int(action))
        return FEEDBACK if same else -FEEDBACK

    def poll(self, frame: int, haru_state: np.ndarray, haru_action: int) -> float | None:
        cfg = self.config
        if cfg.budget is not None and self.given >= cfg.budget:
            return None  # spent: no more judging
        verdict = self.judge(haru_state, haru_action)
        if verdict is None:
            return None
        if self.rng.random() >= cfg.rate:
            return None
        self.given += 1
        if self.rng.random() < cfg.mistake_rate:
            verdict = -verdict
        return verdict


def _moving(action: int) -> int:
    """-1 up, +1 down, 0 still (NOOP and FIRE)."""
    return {int(Action.UP): -1, int(Action.DOWN): 1}.get(int(action), 0)


def record_demonstrations(
    strategy: str,
    *,
    rounds: int = 4,
    seed: int = 0,
    player_config: ScriptedConfig | None = None,
    opponent: str = "s1",
    points: int = 5,
    max_frames: int = 6000,
) -> list:
    """``rounds`` recorded rounds of a simulated demonstrator (right side) against ``opponent``.

    The demonstrator plays ``strategy`` with ``player_config``'s skill (default: 4-frame
    reaction, 5% noise). Returns the ``Trajectory`` list; they are simulated data.
    """
    from study.game.match import MatchConfig, play_match
    from study.game.players import make_player

    trajs = []
    for r in range(rounds):
        cfg = replace(player_config or ScriptedConfig(), seed=seed * 1000 + 100 + r)
        demonstrator = SCRIPTED[strategy](cfg)
        opp = make_player(opponent, seed=seed * 1000 + r)
        trajs.append(
            play_match(
                opp,
                demonstrator,
                config=MatchConfig(points=points, seed=seed * 1000 + r, max_frames=max_frames),
            )
        )
    return trajs
