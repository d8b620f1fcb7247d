"""Behaviour measures: one number per test round, so a study can ask "did feedback change *this*?".

``haru experiment preliminary --measure package.module:function`` (repeatable) applies each
measure to every complete test round of every model; ``scores.csv`` gets a column per measure
and ``summary.json``'s ``measures`` block compares GAILHF with GAIL over players (see
``experiment``). A measure is a plain function in the researcher's own module; naming it
imports that module (which runs it, as intended) and takes the function by name, nothing
more (``players.load_plugin``). One ships here: ``study.learning.measures:waits_high``.
"""

from __future__ import annotations

import math
from numbers import Real
from typing import Protocol

import numpy as np

from study.game.match import Trajectory
from study.game.players import load_plugin
from study.game.pong import PLAY_HEIGHT
from study.tables import SCORE_COLUMNS

__all__ = ["Measure", "waits_high", "load_measure", "measure_name", "apply_measure"]


class Measure(Protocol):
    """A researcher's behaviour measure. Contract for a plug-in (a function, not a class):

    - ``measure(traj: Trajectory) -> float``: one number for one complete test round
      (``study.game.match.Trajectory``) with Haru on the left. Per frame: ``traj.state_left``
      is Haru's ego state, shape (n, 7), columns ``study.state.STATE_FIELDS`` (``ball_x``,
      ``ball_y``, ``ball_dx`` < 0 towards Haru, ``ball_dy``, ``own_y``, ``opp_y``, ``in_play``;
      play-area pixels, y from the top, 0..``pong.PLAY_HEIGHT``); ``traj.action_left`` Haru's
      actions (``pong.Action``); ``traj.score_left``/``score_right`` the running score.
    - Return a real number (a bool counts as 0 or 1), NaN where the round gives no evidence
      (the round is then left out of the player's mean). Anything else is refused.
    - Its name in the spec (``function``) names the ``scores.csv`` column and the key under
      ``summary["measures"]``, so it must differ from the other measures' and from
      ``player, method, round, score``.
    - Pure: no state kept between rounds. It runs where the model is tested (a Ray worker
      too), so its module must be importable there.
    """

    def __call__(self, traj: Trajectory) -> float: ...


def waits_high(traj: Trajectory) -> float:
    """Share of the frames with the ball in play and coming towards Haru in which Haru's paddle
    centre is in the upper third of the field (``own_y < PLAY_HEIGHT / 3``); NaN with no such frame."""
    states = traj.state_left
    approaching = (states[:, 6] >= 0.5) & (states[:, 2] < 0)
    if not approaching.any():
        return float("nan")
    return float(np.mean(states[approaching, 4] < PLAY_HEIGHT / 3))


def load_measure(spec: str) -> Measure:
    """The measure function ``package.module:function`` names; a bad spec is a one-line ValueError."""
    fn = load_plugin(spec, what="measure", kind="function")
    name = measure_name(spec)
    if name in SCORE_COLUMNS:
        raise ValueError(f"measure {spec!r}: {name!r} is a column of scores.csv already; rename the function")
    return fn


def measure_name(spec: str) -> str:
    """The name a measure's values go under: the function's name in ``package.module:function``."""
    return spec.partition(":")[2]


def apply_measure(fn: Measure, spec: str, traj: Trajectory) -> float | None:
    """``fn(traj)`` as a float (None for NaN, which JSON lacks); a one-line ValueError for a non-number."""
    value = fn(traj)
    if not isinstance(value, Real | np.number | np.bool_) or isinstance(value, np.complexfloating):
        raise ValueError(
            f"measure {spec!r} returned {type(value).__name__} {value!r}; return one real number per round"
        )
    value = float(value)
    return None if math.isnan(value) else value
