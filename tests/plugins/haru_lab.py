"""A researcher's own simulated participant, as a plug-in (loaded by name in the tests).

Put this folder on ``PYTHONPATH`` and name ``haru_lab:StayHome`` as a strategy,
``haru_lab:LikesUp`` as a teacher or ``haru_lab:margin`` as a behaviour measure.
"""

from __future__ import annotations

import numpy as np

from study.game.players import ScriptedPlayer
from study.game.pong import HOME_Y, Action
from study.learning.teachers import FEEDBACK, TeacherRule

__all__ = ["StayHome", "LikesUp", "NotAPlayer", "margin"]


class StayHome(ScriptedPlayer):
    """Keeps the paddle in the middle of the field, whatever the ball does."""

    name = "stay-home"

    def target(self, state: np.ndarray) -> float | None:
        return HOME_Y


class LikesUp(TeacherRule):
    """+0.1 whenever Haru moves up while a ball is in play, -0.1 for anything else."""

    name = "likes-up"

    def judge(self, state: np.ndarray, action: int) -> float | None:
        if state[6] < 0.5:
            return None
        return FEEDBACK if int(action) == int(Action.UP) else -FEEDBACK


class NotAPlayer:
    """Neither a ScriptedPlayer nor a TeacherRule: refused by both loaders."""


def margin(traj) -> int:
    """A measure (``study.learning.measures.Measure``): Haru's points minus the opponent's (the score)."""
    left, right = traj.final_score
    return left - right
