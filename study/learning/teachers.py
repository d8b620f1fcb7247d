"""Teacher models of the simulated evaluator: what a simulated person judges good or bad (simulated).

A teacher's rule looks at Haru's ego state and action each frame and gives ``+0.1``
(good), ``-0.1`` (bad) or None (no opinion). ``simulated.SimulatedEvaluator`` adds the
human part: how often the person presses at all, the delay of the press and the mistakes.

- ``style``: conformity to the demonstrated strategy (a noise-free scripted player):
  +0.1 when Haru moves as it would, -0.1 otherwise, while a ball is in play.
- ``skill``: good play, whatever the style. A return (the ball turning back off Haru's
  paddle) is +0.1, conceding a point -0.1. While the ball comes towards Haru: +0.1 for
  moving towards where it will arrive (``pong.intercept_y``) when the paddle is off by
  more than a quarter paddle, -0.1 for keeping still or moving away; keeping still when
  already there is +0.1. While the ball goes away: no opinion (where to wait is style).
- ``mixed``: skill's verdict where it has one, else style's (a person who judges play
  first and the style where play does not matter).
- ``random``: the null control: +0.1 or -0.1 with equal chance while a ball is in play,
  drawn from its own stream, independent of Haru's action and of the state beyond
  ``in_play``.

Plug-ins: a ``TeacherRule`` subclass in the researcher's own module, named
``package.module:Class`` (``haru train gailhf --teacher``, the experiment's
``--teacher``); it is built as ``Class(strategy=..., seed=...)``. Naming one imports
and runs that module, as intended (the researcher's own code, named on their command line).
"""

from __future__ import annotations

import numpy as np

from study.game.players import ScriptedConfig, is_plugin, load_class, scripted_player
from study.game.pong import PADDLE_HEIGHT, SCREEN_WIDTH, Action, intercept_y

__all__ = [
    "FEEDBACK",
    "moving",
    "TeacherRule",
    "StyleRule",
    "SkillRule",
    "MixedRule",
    "RandomRule",
    "TEACHERS",
    "make_rule",
    "check_teacher",
    "teacher_class",
]

FEEDBACK = 0.1


def moving(action: int) -> int:
    """-1 up, +1 down, 0 still (NOOP and FIRE: FIRE during a rally moves nothing)."""
    return {int(Action.UP): -1, int(Action.DOWN): 1}.get(int(action), 0)


class TeacherRule:
    """Base class of a teacher's judgement. Contract for a subclass (a plug-in teacher):

    - ``name``: a short class attribute;
    - ``__init__(*, strategy: str = "s1", seed: int = 0)``: the demonstrated strategy (a spec
      of ``players.scripted_class``) and a seed for any randomness of the rule;
    - ``reset()``: forget the last round (called between rounds);
    - ``judge(state, action) -> float | None``: +0.1, -0.1 or None for Haru's ``action`` in
      ego ``state``. Called every frame (or env step) in order, so it may keep memory.
    """

    name = "teacher"

    def __init__(self, *, strategy: str = "s1", seed: int = 0) -> None:
        self.strategy, self.seed = strategy, seed

    def reset(self) -> None:
        """Forget the last round."""

    def judge(self, state: np.ndarray, action: int) -> float | None:  # pragma: no cover - abstract
        raise NotImplementedError


class StyleRule(TeacherRule):
    """+0.1 when Haru moves as the noise-free demonstrated strategy would, -0.1 otherwise."""

    name = "style"

    def __init__(self, *, strategy: str = "s1", seed: int = 0) -> None:
        super().__init__(strategy=strategy, seed=seed)
        self.expert = scripted_player(
            strategy, ScriptedConfig(reaction_frames=0, noise=0.0, aim_sd=0.0, serve_frames=0, seed=seed)
        )

    def reset(self) -> None:
        self.expert.reset()

    def judge(self, state: np.ndarray, action: int) -> float | None:
        expert = self.expert.act(state)  # every frame: the expert keeps its own memory
        if state[6] < 0.5:
            return None  # no ball: when to serve is a matter of taste
        return FEEDBACK if moving(expert) == moving(action) else -FEEDBACK


class SkillRule(TeacherRule):
    """Judges good play: returns, conceded points and moving to where the ball will arrive."""

    name = "skill"

    def __init__(self, *, strategy: str = "s1", seed: int = 0) -> None:
        super().__init__(strategy=strategy, seed=seed)
        self.prev: np.ndarray | None = None

    def reset(self) -> None:
        self.prev = None

    def judge(self, state: np.ndarray, action: int) -> float | None:
        prev, self.prev = self.prev, np.asarray(state, dtype=np.float32)
        if prev is not None and prev[6] >= 0.5:
            if state[6] < 0.5:  # the ball left play: on Haru's side, a conceded point
                return -FEEDBACK if prev[2] < 0 and prev[0] < SCREEN_WIDTH / 2 else None
            if prev[2] < 0 < state[2] and state[0] < SCREEN_WIDTH / 2:
                return FEEDBACK  # returned off Haru's paddle
        if state[6] < 0.5 or state[2] >= 0:
            return None
        gap = float(intercept_y(state)) - float(state[4])
        move = moving(action)
        if abs(gap) <= PADDLE_HEIGHT / 4:
            return FEEDBACK if move == 0 else None
        return FEEDBACK if move == int(np.sign(gap)) else -FEEDBACK


class MixedRule(TeacherRule):
    """Skill's verdict where it has one, else style's."""

    name = "mixed"

    def __init__(self, *, strategy: str = "s1", seed: int = 0) -> None:
        super().__init__(strategy=strategy, seed=seed)
        self.skill = SkillRule(strategy=strategy, seed=seed)
        self.style = StyleRule(strategy=strategy, seed=seed)

    def reset(self) -> None:
        self.skill.reset()
        self.style.reset()

    def judge(self, state: np.ndarray, action: int) -> float | None:
        style = self.style.judge(state, action)  # both see every frame
        skill = self.skill.judge(state, action)
        return skill if skill is not None else style


class RandomRule(TeacherRule):
    """The null control: +0.1 or -0.1 at random while a ball is in play, whatever Haru does."""

    name = "random"

    def __init__(self, *, strategy: str = "s1", seed: int = 0) -> None:
        super().__init__(strategy=strategy, seed=seed)
        self.rng = np.random.default_rng([seed, 0x5EED])

    def judge(self, state: np.ndarray, action: int) -> float | None:
        if state[6] < 0.5:
            return None
        return FEEDBACK if self.rng.random() < 0.5 else -FEEDBACK


TEACHERS: dict[str, type[TeacherRule]] = {
    "style": StyleRule,
    "skill": SkillRule,
    "mixed": MixedRule,
    "random": RandomRule,
}


def check_teacher(spec: str) -> str:
    """``spec`` if it names a teacher (built-in or ``package.module:Class``), else a one-line ValueError."""
    if spec in TEACHERS or is_plugin(spec):
        return spec
    raise ValueError(
        f"unknown teacher {spec!r}; use {', '.join(TEACHERS)} or a plug-in package.module:Class "
        "(a study.learning.teachers.TeacherRule subclass)"
    )


def teacher_class(spec: str) -> type[TeacherRule]:
    """The ``TeacherRule`` class teacher ``spec`` names; a plug-in is imported and checked here.

    A bad name, a module that does not import or a class that is not a ``TeacherRule`` is a
    one-line ValueError (``check_teacher`` checks the name's form only, importing nothing).
    """
    check_teacher(spec)
    cls = TEACHERS.get(spec) or load_class(spec, what="teacher")
    if not issubclass(cls, TeacherRule):
        raise ValueError(
            f"teacher {spec!r} is not a TeacherRule subclass; subclass study.learning.teachers.TeacherRule "
            "and give it judge(state, action)"
        )
    return cls


def make_rule(spec: str, *, strategy: str = "s1", seed: int = 0) -> TeacherRule:
    """The rule of teacher ``spec`` judging by ``strategy`` (the style part)."""
    cls = teacher_class(spec)
    rule = cls(strategy=strategy, seed=seed)
    if cls.name == TeacherRule.name:
        rule.name = spec
    return rule
