"""The simulated evaluator: a stand-in for a person pressing the feedback keys (labelled simulated).

It judges Haru by a teacher's rule (``teachers``: ``style``, ``skill``, ``mixed``,
``random`` or a plug-in) and presses like a person: at a poll where the rule has an
opinion it decides, with probability ``rate``, to press; the press comes a delay drawn
uniformly from ``delay_frames`` (0.3 to 1 s at 60 Hz) after the behaviour it judged,
and with probability ``mistake_rate`` it is the wrong key. ``budget`` caps the labels.
Which state a press is credited to is the platform's rule (``study.game.feedback``),
not the evaluator's. Presses still pending when a round ends are dropped (a person
does not judge the last rally after the round has gone). It implements
``study.game.match.FeedbackSource``; polls must come with the frame number.
"""

from __future__ import annotations

import collections
from dataclasses import dataclass, replace

import numpy as np

from study.game.feedback import HUMAN_DELAY_FRAMES
from study.game.match import MatchConfig, play_match
from study.game.players import ScriptedConfig, make_player, scripted_class, scripted_player
from study.learning.teachers import FEEDBACK, check_teacher, make_rule

__all__ = ["EvaluatorConfig", "SimulatedEvaluator", "record_demonstrations", "FEEDBACK"]


@dataclass(frozen=True, slots=True)
class EvaluatorConfig:
    """Who the simulated evaluator is: its teacher's rule and its human timing."""

    strategy: str = "s1"  # the demonstrated strategy it judges style by (s1, s2 or package.module:Class)
    rate: float = 0.05  # probability of pressing at a poll where the rule has an opinion
    mistake_rate: float = 0.0  # probability that a press is the wrong key
    budget: int | None = None  # stop after this many labels (None: never)
    seed: int = 0
    teacher: str = "style"  # style, skill, mixed, random or package.module:Class (teachers)
    delay_frames: tuple[int, int] = HUMAN_DELAY_FRAMES  # press this many frames after the behaviour

    def __post_init__(self) -> None:
        scripted_class(self.strategy)  # one line naming the bad strategy
        check_teacher(self.teacher)
        for name in ("rate", "mistake_rate"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"{name}={value} must be a probability in [0, 1]")
        low, high = self.delay_frames
        if not 0 <= low <= high:
            raise ValueError(
                f"delay_frames={self.delay_frames} must be (min, max) frames, 0 <= min <= max, e.g. (18, 60)"
            )


class SimulatedEvaluator:
    """Feedback source: a teacher's rule pressed with human timing (see the module docstring)."""

    simulated = True

    def __init__(self, config: EvaluatorConfig | None = None) -> None:
        self.config = config or EvaluatorConfig()
        self.rule = make_rule(self.config.teacher, strategy=self.config.strategy, seed=self.config.seed)
        self.name = f"simulated-evaluator-{self.rule.name}-{self.config.strategy}"
        self.rng = np.random.default_rng(self.config.seed)
        self.given = 0
        self.pending: collections.deque[tuple[int, float]] = collections.deque()  # (due frame, value)

    def reset(self) -> None:
        """Forget the last round (its pending presses too); the label count is kept."""
        self.rule.reset()
        self.pending.clear()

    def judge(self, state: np.ndarray, action: int) -> float | None:
        """The rule's +0.1 / -0.1 for Haru's ``action`` in ``state`` (before mistakes), None for none."""
        return self.rule.judge(state, action)

    def poll(self, frame: int, haru_state: np.ndarray, haru_action: int) -> float | None:
        """Judge this frame's behaviour (maybe scheduling a press); the press due by ``frame``, if any."""
        cfg = self.config
        if cfg.budget is None or self.given + len(self.pending) < cfg.budget:
            verdict = self.judge(haru_state, haru_action)
            if verdict is not None and self.rng.random() < cfg.rate:
                low, high = cfg.delay_frames
                delay = int(self.rng.integers(low, high + 1))
                if self.rng.random() < cfg.mistake_rate:
                    verdict = -verdict
                self.pending.append((int(frame) + delay, float(verdict)))
        if self.pending and self.pending[0][0] <= frame:
            self.given += 1
            return self.pending.popleft()[1]
        return None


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

    The demonstrator plays ``strategy`` (``s1``, ``s2`` or a plug-in ``package.module:Class``) with
    ``player_config``'s skill (default: 4-frame reaction, 5% noise).
    Returns the ``Trajectory`` list; they are simulated data.
    """
    scripted_class(strategy)  # a bad strategy fails before any round is played
    trajs = []
    for r in range(rounds):
        cfg = replace(player_config or ScriptedConfig(), seed=seed * 1000 + 100 + r)
        demonstrator = scripted_player(strategy, cfg)
        opp = make_player(opponent, seed=seed * 1000 + r)
        trajs.append(
            play_match(
                opp,
                demonstrator,
                config=MatchConfig(points=points, seed=seed * 1000 + r, max_frames=max_frames),
            )
        )
    return trajs
