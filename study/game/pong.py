"""Two-player Atari Pong (PettingZoo ``pong_v3``, the real ROM) seen as coordinates.

This module is the one place that knows the ROM location, which PettingZoo agent
is which side, the action mapping, the RAM addresses and the ego-centric mirroring.

Sides and actions (established by experiment, pinned in ``tests/game/test_pong.py``):

=============  ===========  =================  ==================
PettingZoo id  screen side  paddle colour      in this platform
=============  ===========  =================  ==================
``first_0``    right        green (92,186,92)  the human
``second_0``   left         orange (213,130,74) Haru
=============  ===========  =================  ==================

``pong_v3``'s minimal action set is ``[NOOP, FIRE, RIGHT, LEFT, RIGHTFIRE, LEFTFIRE]``;
for both paddles RIGHT moves the paddle up the screen and LEFT down. We use the
first four indices under the names NOOP, FIRE, UP, DOWN: one meaning for both sides.

RAM addresses (``obs_type="ram"``), checked against the rendered RGB frame:

======  ==================================================================
``49``  ball x; left edge in screen pixels is ``ram[49] - 49``
``54``  ball y; top edge in screen rows is ``ram[54] - 14``; 0 when no ball is in play
``50``  left (Haru) paddle; top row ``ram[50] - 14``
``51``  right (human) paddle; top row ``ram[51] - 13``
``13``  left player's score
``14``  right player's score
======  ==================================================================

The ball is 2x4 pixels, a paddle 4x16; the play area spans rows 34..193. The left
paddle's columns are 16..19 and the right's 140..143, mirror images about x = 79.5.

The **ego state** (``STATE_FIELDS``) is in play-area pixels (y measured from row 34),
object centres, as seen from one paddle: that paddle is always on the left. For the
right side x is mirrored and the ball's x velocity negated; y is unchanged. So a
human's right-side (state, action) pair is directly a left-side pair for Haru.
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass
from enum import IntEnum
from typing import Literal

import numpy as np

from study.state import STATE_DIM, STATE_FIELDS

__all__ = [
    "Action",
    "ACTIONS",
    "Side",
    "STATE_FIELDS",
    "STATE_DIM",
    "OBS_DIM",
    "PongGame",
    "StepResult",
    "ego_state",
    "mirror_state",
    "observation",
    "rom_folder",
    "AGENT_OF_SIDE",
    "HOME_Y",
    "PLAY_TOP",
    "PLAY_HEIGHT",
    "SCREEN_WIDTH",
    "PADDLE_HEIGHT",
]

Side = Literal["left", "right"]


class Action(IntEnum):
    """The four actions a paddle takes, one meaning for both sides."""

    NOOP = 0
    FIRE = 1
    UP = 2
    DOWN = 3


ACTIONS: tuple[Action, ...] = tuple(Action)
AGENT_OF_SIDE: dict[str, str] = {"left": "second_0", "right": "first_0"}

SCREEN_WIDTH = 160
PLAY_TOP = 34
PLAY_HEIGHT = 160
PADDLE_HEIGHT = 16
BALL_W, BALL_H = 2, 4
PADDLE_X = {"left": 16, "right": 140}
HOME_Y = PLAY_HEIGHT / 2.0

RAM_BALL_X, RAM_BALL_Y = 49, 54
RAM_PADDLE = {"left": 50, "right": 51}
PADDLE_OFFSET = {"left": 14, "right": 13}
RAM_SCORE = {"left": 13, "right": 14}

OBS_DIM = 11


def rom_folder() -> str:
    """The folder holding ``pong.bin``: the installed ale-py package (never downloaded)."""
    try:
        import ale_py
    except ImportError as exc:  # pragma: no cover - install problem
        raise RuntimeError(
            "ale-py is not installed, so the Pong ROM is missing; run 'make test' or "
            "'pip install ale-py' in the project's .venv"
        ) from exc
    folder = os.path.dirname(ale_py.__file__)
    if not os.path.exists(os.path.join(folder, "roms", "pong.bin")):
        raise RuntimeError(f"no roms/pong.bin inside {folder}; reinstall ale-py")
    return folder


def _raw_coordinates(ram: np.ndarray) -> tuple[float, float, float, float, bool]:
    """Ball centre (x, y) and paddle centres (left y, right y) in screen-frame play pixels."""
    in_play = int(ram[RAM_BALL_Y]) != 0
    bx = float(ram[RAM_BALL_X]) - 49 + BALL_W / 2 if in_play else SCREEN_WIDTH / 2
    by = float(ram[RAM_BALL_Y]) - 14 - PLAY_TOP + BALL_H / 2 if in_play else HOME_Y
    ly = float(ram[RAM_PADDLE["left"]]) - PADDLE_OFFSET["left"] - PLAY_TOP + PADDLE_HEIGHT / 2
    ry = float(ram[RAM_PADDLE["right"]]) - PADDLE_OFFSET["right"] - PLAY_TOP + PADDLE_HEIGHT / 2
    return bx, by, ly, ry, in_play


def ego_state(ram: np.ndarray, prev_ram: np.ndarray | None, side: Side) -> np.ndarray:
    """The ego state (``STATE_FIELDS``) of ``side`` from this frame's and last frame's RAM."""
    bx, by, ly, ry, in_play = _raw_coordinates(ram)
    dx = dy = 0.0
    if prev_ram is not None and in_play:
        pbx, pby, _, _, prev_in_play = _raw_coordinates(prev_ram)
        if prev_in_play:
            dx, dy = bx - pbx, by - pby
    state = np.array([bx, by, dx, dy, ly, ry, float(in_play)], dtype=np.float32)
    return state if side == "left" else mirror_state(state)


def mirror_state(state: np.ndarray) -> np.ndarray:
    """Swap the point of view between the two paddles (an involution)."""
    out = np.array(state, dtype=np.float32, copy=True)
    out[..., 0] = SCREEN_WIDTH - out[..., 0]
    out[..., 2] = -out[..., 2]
    out[..., 4], out[..., 5] = state[..., 5], state[..., 4]
    return out


def observation(
    state: np.ndarray, prev: np.ndarray | None = None, prev2: np.ndarray | None = None
) -> np.ndarray:
    """Normalised policy features of an ego state, with relative terms and the own paddle's motion.

    ``[ball_x, ball_y, ball_dx, ball_dy, own_y, opp_y, in_play, ball_y - own_y,
    ball_y - opp_y, own_dy, own_dy_before]``, each scaled to about [-1, 1]. The last two
    are the own paddle's moves over the last frame and the frame before (``prev`` and
    ``prev2`` are the ego states one and two frames earlier; zero when not given): the
    paddle coasts after a key is let go, so steering needs its motion, which no single
    frame shows. One definition for every learner.
    """
    s = np.asarray(state, dtype=np.float32)
    p1 = s if prev is None else np.asarray(prev, dtype=np.float32)
    p2 = p1 if prev2 is None else np.asarray(prev2, dtype=np.float32)
    h = PLAY_HEIGHT / 2
    return np.stack(
        [
            (s[..., 0] - SCREEN_WIDTH / 2) / (SCREEN_WIDTH / 2),
            (s[..., 1] - h) / h,
            s[..., 2] / 4.0,
            s[..., 3] / 4.0,
            (s[..., 4] - h) / h,
            (s[..., 5] - h) / h,
            s[..., 6],
            (s[..., 1] - s[..., 4]) / h,
            (s[..., 1] - s[..., 5]) / h,
            (s[..., 4] - p1[..., 4]) / 4.0,
            (p1[..., 4] - p2[..., 4]) / 4.0,
        ],
        axis=-1,
    ).astype(np.float32)


@dataclass(frozen=True, slots=True)
class StepResult:
    """What one emulator frame gave: per-side rewards, the scores and whether it ended."""

    reward_left: float
    reward_right: float
    score_left: int
    score_right: int
    game_over: bool


class PongGame:
    """The real two-player Pong, one emulator frame per ``step``.

    Built with ``pong_v3.parallel_env`` (RAM observations, ROM from ale-py) and
    stepped through its underlying ``ParallelAtariEnv``, which is the same parallel
    API without the AEC round trip that the wrapper adds (twice the frame rate).
    """

    def __init__(self, *, seed: int | None = None, render: bool = False) -> None:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            from pettingzoo.atari import pong_v3

            wrapped = pong_v3.parallel_env(
                obs_type="ram",
                auto_rom_install_path=rom_folder(),
                render_mode="rgb_array" if render else None,
                max_cycles=10**9,
            )
        self.env = wrapped.unwrapped
        self.seed = seed
        self.ram = np.zeros(128, dtype=np.uint8)
        self.prev_ram: np.ndarray | None = None
        self._left: np.ndarray | None = None
        self.frame = 0

    def reset(self, seed: int | None = None) -> None:
        """Start a new game (scores 0-0)."""
        obs, _ = self.env.reset(seed=self.seed if seed is None else seed)
        self.ram = np.array(obs["first_0"], dtype=np.uint8)
        self.prev_ram = None
        self.frame = 0
        self._left = None

    def step(self, left: int, right: int) -> StepResult:
        """Advance one frame with each side's ``Action``."""
        if not (0 <= left < 4 and 0 <= right < 4):
            raise ValueError(f"actions must be 0..3 (NOOP, FIRE, UP, DOWN), got {left}, {right}")
        obs, rewards, terms, _, _ = self.env.step(
            {AGENT_OF_SIDE["left"]: int(left), AGENT_OF_SIDE["right"]: int(right)}
        )
        self.prev_ram = self.ram
        self.ram = np.array(obs["first_0"], dtype=np.uint8)
        self._left = None
        self.frame += 1
        return StepResult(
            reward_left=float(rewards.get(AGENT_OF_SIDE["left"], 0)),
            reward_right=float(rewards.get(AGENT_OF_SIDE["right"], 0)),
            score_left=int(self.ram[RAM_SCORE["left"]]),
            score_right=int(self.ram[RAM_SCORE["right"]]),
            game_over=bool(any(terms.values())),
        )

    def state(self, side: Side) -> np.ndarray:
        """The current ego state of ``side`` (computed once per frame, mirrored for the right)."""
        if self._left is None:
            self._left = ego_state(self.ram, self.prev_ram, "left")
        return self._left.copy() if side == "left" else mirror_state(self._left)

    @property
    def in_play(self) -> bool:
        """Whether a ball is on the field (False while a serve is awaited)."""
        return int(self.ram[RAM_BALL_Y]) != 0

    @property
    def scores(self) -> tuple[int, int]:
        """(left, right) points as the game counts them."""
        return int(self.ram[RAM_SCORE["left"]]), int(self.ram[RAM_SCORE["right"]])

    def rgb(self) -> np.ndarray:
        """The current 210x160 RGB frame."""
        return np.asarray(self.env.ale.getScreenRGB())

    def close(self) -> None:
        self.env.close()
