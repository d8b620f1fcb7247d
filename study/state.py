"""The shared vocabulary: the ego-state layout every room reads and writes.

An ego state is seen from one paddle, which is always on the left of the ego
frame (``study.game.pong`` computes it from the emulator's RAM and mirrors it for
the right side). Kept here, below every room, so that the store and the analysis
can name the columns without importing the game.
"""

from __future__ import annotations

__all__ = ["STATE_FIELDS", "STATE_DIM"]

STATE_FIELDS: tuple[str, ...] = (
    "ball_x",  # ball centre x, ego frame (own paddle on the left)
    "ball_y",  # ball centre y, play-area pixels
    "ball_dx",  # ball x velocity per frame, ego frame (negative = towards own paddle)
    "ball_dy",  # ball y velocity per frame
    "own_y",  # own paddle centre y
    "opp_y",  # opponent paddle centre y
    "in_play",  # 1 when a ball is on the field, 0 while waiting for a serve
)
STATE_DIM = len(STATE_FIELDS)
