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

import ctypes
import os
import warnings
from enum import IntEnum
from typing import Literal, NamedTuple

import gymnasium as gym
import numpy as np

from study.state import STATE_DIM, STATE_FIELDS

# ale-py and PettingZoo are imported where a game is made: they are slow to import, and code
# that reads only the coordinates and the observation needs neither.

__all__ = [
    "Action",
    "ACTIONS",
    "Side",
    "STATE_FIELDS",
    "STATE_DIM",
    "OBS_DIM",
    "obs_dim",
    "observation_space",
    "OBSERVATION_SPACE",
    "ACTION_SPACE",
    "PongGame",
    "StepResult",
    "ego_state",
    "mirror_state",
    "observation",
    "intercept_y",
    "ball_coming",
    "intercept_one",
    "PADDLE_FACE_X",
    "COAST_FRAMES",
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

OBS_DIM = 12  # ``observation``'s features; one more with the opt-in opponent's offset (``obs_dim``)


def obs_dim(opponent: bool = False) -> int:
    """The width of ``observation``: 12 features, 13 with the opponent paddle's offset."""
    return OBS_DIM + int(opponent)


def observation_space(opponent: bool = False) -> gym.spaces.Box:
    """The space of ``observation``, as policies are trained (``PongEnv``) and loaded (``policy_file``)."""
    return gym.spaces.Box(-4.0, 4.0, shape=(obs_dim(opponent),), dtype=np.float32)


OBSERVATION_SPACE = observation_space()  # the default observation's
ACTION_SPACE = gym.spaces.Discrete(len(ACTIONS))
PADDLE_FACE_X = PADDLE_X["left"] + 4.0  # ego frame: the own paddle's face
COAST_FRAMES = 2.0  # a released paddle keeps moving about this many frames' worth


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


# RAM byte to centre in play-area pixels (y from row PLAY_TOP), one subtraction each.
_BALL_X0 = 49 - BALL_W / 2
_BALL_Y0 = 14 + PLAY_TOP - BALL_H / 2
_PADDLE_Y0 = {side: PADDLE_OFFSET[side] + PLAY_TOP - PADDLE_HEIGHT / 2 for side in ("left", "right")}
_LEFT_Y0, _RIGHT_Y0 = _PADDLE_Y0["left"], _PADDLE_Y0["right"]


def _coordinates(ram) -> tuple[float, float, float, float, bool]:
    """``_raw_coordinates`` of anything that indexes to Python ints (``bytes`` of the RAM)."""
    ball_y = ram[RAM_BALL_Y]
    ly = ram[RAM_PADDLE["left"]] - _LEFT_Y0
    ry = ram[RAM_PADDLE["right"]] - _RIGHT_Y0
    if ball_y:
        return ram[RAM_BALL_X] - _BALL_X0, ball_y - _BALL_Y0, ly, ry, True
    return SCREEN_WIDTH / 2, HOME_Y, ly, ry, False


def _left_state(now, before) -> tuple[float, ...]:
    """The left ego state as a tuple, from this frame's and last frame's ``_coordinates``."""
    bx, by, ly, ry, in_play = now
    dx = dy = 0.0
    if in_play and before is not None and before[4]:
        dx, dy = bx - before[0], by - before[1]
    return bx, by, dx, dy, ly, ry, float(in_play)


def _state_array(left: tuple[float, ...], side: Side) -> np.ndarray:
    """``side``'s ego state array from the left ego state tuple (mirrored for the right)."""
    if side == "left":
        return np.array(left, dtype=np.float32)
    bx, by, dx, dy, ly, ry, in_play = left
    return np.array((SCREEN_WIDTH - bx, by, -dx, dy, ry, ly, in_play), dtype=np.float32)


def _raw_coordinates(ram: np.ndarray) -> tuple[float, float, float, float, bool]:
    """Ball centre (x, y) and paddle centres (left y, right y) in screen-frame play pixels."""
    return _coordinates(bytes(np.asarray(ram, dtype=np.uint8)))


def ego_state(ram: np.ndarray, prev_ram: np.ndarray | None, side: Side) -> np.ndarray:
    """The ego state (``STATE_FIELDS``) of ``side`` from this frame's and last frame's RAM."""
    before = None if prev_ram is None else _raw_coordinates(prev_ram)
    return _state_array(_left_state(_raw_coordinates(ram), before), side)


def mirror_state(state: np.ndarray) -> np.ndarray:
    """Swap the point of view between the two paddles (an involution)."""
    out = np.array(state, dtype=np.float32, copy=True)
    out[..., 0] = SCREEN_WIDTH - out[..., 0]
    out[..., 2] = -out[..., 2]
    out[..., 4], out[..., 5] = state[..., 5], state[..., 4]
    return out


def intercept_y(state: np.ndarray) -> np.ndarray:
    """Where (ball y) the ball will cross the own paddle's face, bouncing off the walls.

    A ball moving away (or none in play) gives its y now. Works on one state or an array
    (``intercept_one`` is the same for one state, in Python floats).
    """
    s = np.asarray(state, dtype=np.float64)
    bx, by, dx, dy = s[..., 0], s[..., 1], s[..., 2], s[..., 3]
    coming = dx < 0
    t = np.where(coming, (bx - PADDLE_FACE_X) / np.where(coming, -dx, 1.0), 0.0)
    y = np.mod(by + dy * np.maximum(t, 0.0), 2 * PLAY_HEIGHT)
    y = np.where(y > PLAY_HEIGHT, 2 * PLAY_HEIGHT - y, y)
    return np.where(coming, y, by)


def intercept_one(bx: float, by: float, dx: float, dy: float) -> float:
    """``intercept_y`` of one state's ball (x, y, dx, dy): the same float64 steps, no arrays."""
    if not dx < 0:
        return by
    y = (by + dy * max((bx - PADDLE_FACE_X) / -dx, 0.0)) % (2 * PLAY_HEIGHT)
    return 2 * PLAY_HEIGHT - y if y > PLAY_HEIGHT else y


def ball_coming(obs: np.ndarray) -> np.ndarray:
    """Which rows of ``observation`` features (shape (n, OBS_DIM)) have a ball in play coming
    towards the own paddle: the moments a return is at stake."""
    obs = np.asarray(obs)
    return (obs[..., 3] >= 0.5) & (obs[..., 1] < 0)


def observation(
    state: np.ndarray,
    prev: np.ndarray | None = None,
    prev2: np.ndarray | None = None,
    *,
    opponent: bool = False,
) -> np.ndarray:
    """The policy features of an ego state: the ball's motion and where things are *relative to
    the own paddle*, never absolute positions.

    ``[ball_x, ball_dx, ball_dy, in_play, own_dy, own_dy_before, ball - own, ball - stop,
    intercept - own, intercept - stop, home - own, home - stop]``. ``own_dy`` and
    ``own_dy_before`` are the own paddle's moves over the last frame and the frame before
    (``prev`` and ``prev2`` are the ego states one and two frames earlier; zero when not
    given). ``stop`` is where the paddle comes to rest if no key is pressed (it coasts about
    ``COAST_FRAMES`` frames' worth), ``intercept`` where the ball will cross the paddle's face
    (``intercept_y``), ``home`` the middle of the field. ``opponent=True`` appends ``opponent -
    own``, the opponent paddle's offset (opt-in, ``EnvConfig.observe_opponent``: a strategy that
    watches the opponent can be imitated, but a clone then meets opponents its demonstrations
    never showed, models/README.md). Offsets are in paddle heights,
    clipped to +-4; motions in 4-pixel units. Relative features make a cloned policy meet
    rallies its demonstrations never showed (a Strategy 1 clone scored +4.6 against
    Strategy 2 instead of +1.3 with absolute positions, 16 rounds each). One definition
    for every learner: one state (the env's and ``PolicyActor``'s case) is computed on scalars,
    bit for bit as on arrays (``tests/game/test_lean_path.py``).
    """
    s = np.asarray(state, dtype=np.float32)
    p1 = s if prev is None else np.asarray(prev, dtype=np.float32)
    p2 = p1 if prev2 is None else np.asarray(prev2, dtype=np.float32)
    if s.ndim == 1 and p1.ndim == 1 and p2.ndim == 1:
        return _observation_one(s, p1, p2, opponent)
    own = s[..., 4]
    own_dy = own - p1[..., 4]
    stop = own + COAST_FRAMES * own_dy
    in_play = s[..., 6] >= 0.5
    ball = np.where(in_play, s[..., 1], HOME_Y)
    meet = np.where(in_play, intercept_y(s), HOME_Y)
    relative = [ball - own, ball - stop, meet - own, meet - stop, HOME_Y - own, HOME_Y - stop]
    if opponent:
        relative.append(s[..., 5] - own)
    offsets = np.clip(
        np.stack(relative, -1) / PADDLE_HEIGHT,
        -4.0,
        4.0,
    )
    motion = np.stack(
        [
            (s[..., 0] - SCREEN_WIDTH / 2) / (SCREEN_WIDTH / 2),
            s[..., 2] / 4.0,
            s[..., 3] / 4.0,
            s[..., 6],
            own_dy / 4.0,
            (p1[..., 4] - p2[..., 4]) / 4.0,
        ],
        axis=-1,
    )
    return np.concatenate([motion, offsets], axis=-1).astype(np.float32)


def _observation_one(s: np.ndarray, p1: np.ndarray, p2: np.ndarray, opponent: bool) -> np.ndarray:
    """``observation`` of one state (float32 arrays) on scalars, every step in the array version's
    precision: float32 for the state's arithmetic, float64 for the crossing point and the offsets.
    The env and ``PolicyActor`` call it every decision, so it avoids the arrays' per-call overhead.
    """
    own, own_before = s[4], p1[4]  # numpy float32 scalars: float32 arithmetic, as on arrays
    own_dy = own - own_before
    stop = own + COAST_FRAMES * own_dy
    if s[6] >= 0.5:
        ball, meet = s[1], intercept_one(*s[:4].tolist())
    else:
        ball, meet = np.float32(HOME_Y), HOME_Y
    own64, stop64 = float(own), float(stop)
    features = (
        (s[0] - SCREEN_WIDTH / 2) / (SCREEN_WIDTH / 2),
        s[2] / 4.0,
        s[3] / 4.0,
        s[6],
        own_dy / 4.0,
        (own_before - p2[4]) / 4.0,
        _offset(float(ball - own)),
        _offset(float(ball - stop)),
        _offset(meet - own64),
        _offset(meet - stop64),
        _offset(float(HOME_Y - own)),
        _offset(float(HOME_Y - stop)),
    )
    if opponent:
        features += (_offset(float(s[5] - own)),)
    return np.array(features, dtype=np.float32)


def _offset(pixels: float) -> float:
    """Pixels in paddle heights, clipped to +-4 (as ``np.clip``: NaN stays NaN)."""
    x = pixels / PADDLE_HEIGHT
    return -4.0 if x < -4.0 else 4.0 if x > 4.0 else x


class StepResult(NamedTuple):
    """What one emulator frame gave: per-side rewards, the scores and whether it ended.

    A NamedTuple rather than a frozen dataclass: one is made every frame, at a third
    of the cost.
    """

    reward_left: float
    reward_right: float
    score_left: int
    score_right: int
    game_over: bool


_MAX_SEED = 2**31 - 1  # ALE's random_seed is a C int


def _checked_seed(seed: int | None) -> int | None:
    if seed is None:
        return None
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 0 <= seed <= _MAX_SEED:
        raise ValueError(f"seed={seed!r}: the emulator's seed must be a whole number 0..{_MAX_SEED}, or None")
    return int(seed)


class PongGame:
    """The real two-player Pong, one emulator frame per ``step``.

    Built with ``pong_v3.parallel_env`` (RAM observations, ROM from ale-py), whose
    ``ParallelAtariEnv`` loads the ROM, sets the two-player mode and maps the actions.
    Frames are then stepped on its ALE directly, with the same calls its ``step``
    makes (``act`` for both paddles at once, ``game_over``, the RAM) into buffers made
    once: one RAM read per frame, the ego state computed at most once per frame.

    Seeding: the emulator is seeded when it loads the ROM (ALE's ``random_seed``), and
    a load is slow (``bench/README.md``). ``PongGame(seed=s)`` loads it seeded with ``s`` as it is
    built, resets the game once and keeps a snapshot of the whole emulator
    (``cloneSystemState``, its random state included) with frame 0's RAM and screen.
    ``reset()`` and ``reset(s)`` restore that snapshot, which is byte for byte the
    state PettingZoo's ``reset(seed=s)`` leaves (ROM reloaded, game reset), without a
    reload. Only a seed other than the loaded one reloads the ROM (and
    takes a new snapshot); ``reset()`` after that goes back to the game's own seed, as
    before. So every game from the same seed starts in the same emulator state however
    many came before. With ``seed=None`` PettingZoo draws a seed as the game is built
    and every ``reset()`` goes back to it. With ``repeat_action_probability`` 0
    (PettingZoo's setting) Pong's dynamics do not depend on this seed at all
    (``tests/game/test_pong_stepping.py``): randomness in a match comes from the players.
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
                seed=_checked_seed(seed),
            )
        from multi_agent_ale_py.ale_python_interface import ale_lib

        self.env = wrapped.unwrapped
        self.seed = _checked_seed(seed)
        self.render = render
        self._lib, self._ale = ale_lib, self.env.ale.obj
        # pettingzoo_id order ("first_0", "second_0") is (right, left); codes per Action
        assert list(self.env.possible_agents) == [AGENT_OF_SIDE["right"], AGENT_OF_SIDE["left"]]
        self._codes = tuple(int(c) for c in self.env.action_mapping[: len(ACTIONS)])
        self._actions = (ctypes.c_int * 2)()
        self._rewards = (ctypes.c_int * 2)()
        self._ram_buffer = (ctypes.c_ubyte * 128)()
        self._start = None
        self._start_screen: np.ndarray | None = None
        self.env.reset()  # no seed: the game reset on the emulator as constructed, no reload
        self._loaded_seed = seed
        self._snapshot()
        self._raw_prev: bytes | None = None
        self._now = self._before = self._left = None
        self.frame = 0

    def _snapshot(self) -> None:
        """Keep the emulator's whole state as a game starts, with its RAM and screen.

        ALE's ``getRAM`` and screen are copies it refreshes after each frame, so a restored
        state shows its own only from the next frame: until then they come from here.
        """
        if self._start is not None:
            self._lib.deleteState(self._start)
        self._start = self._lib.cloneSystemState(self._ale)
        self._read_ram()
        self._start_raw = self._raw
        self._start_screen = np.asarray(self.env.ale.getScreenRGB()) if self.render else None

    def _read_ram(self) -> None:
        self._lib.getRAM(self._ale, self._ram_buffer)
        self._raw = bytes(self._ram_buffer)

    def reset(self, seed: int | None = None) -> None:
        """Start a new game (scores 0-0): the emulator as ``seed`` (default: the game's) left it."""
        seed = self.seed if seed is None else _checked_seed(seed)
        if seed is not None and seed != self._loaded_seed:
            self.env.reset(seed=seed)  # reseeds, reloads the ROM and resets (the slow path)
            self._loaded_seed = seed
            self._snapshot()
        else:
            self._lib.restoreSystemState(self._ale, self._start)
        self._raw = self._start_raw
        self._raw_prev = None
        self._now = self._before = self._left = None
        self.frame = 0

    def step(self, left: int, right: int) -> StepResult:
        """Advance one frame with each side's ``Action``."""
        if not (0 <= left < 4 and 0 <= right < 4):
            raise ValueError(f"actions must be 0..3 (NOOP, FIRE, UP, DOWN), got {left}, {right}")
        actions, rewards, lib, ale = self._actions, self._rewards, self._lib, self._ale
        actions[0] = self._codes[int(right)]
        actions[1] = self._codes[int(left)]
        lib.actMulti(ale, actions, rewards)
        self._raw_prev, self._before = self._raw, self._now
        lib.getRAM(ale, self._ram_buffer)
        raw = self._raw = bytes(self._ram_buffer)
        self._now = self._left = None
        self.frame += 1
        left_score, right_score = raw[RAM_SCORE["left"]], raw[RAM_SCORE["right"]]
        return StepResult(float(rewards[1]), float(rewards[0]), left_score, right_score, lib.game_over(ale))

    def state(self, side: Side) -> np.ndarray:
        """The current ego state of ``side``: a new array, computed once per frame, mirrored for the right."""
        left = self._left
        if left is None:
            now = self._now = _coordinates(self._raw)
            before = None
            if self._raw_prev is not None:
                before = self._before if self._before is not None else _coordinates(self._raw_prev)
            left = self._left = _left_state(now, before)
        return _state_array(left, side)

    @property
    def ram(self) -> np.ndarray:
        """This frame's 128 bytes of RAM (read-only)."""
        return np.frombuffer(self._raw, dtype=np.uint8)

    @property
    def prev_ram(self) -> np.ndarray | None:
        """Last frame's RAM (read-only), None at the start of a game."""
        return None if self._raw_prev is None else np.frombuffer(self._raw_prev, dtype=np.uint8)

    @property
    def in_play(self) -> bool:
        """Whether a ball is on the field (False while a serve is awaited)."""
        return self._raw[RAM_BALL_Y] != 0

    @property
    def scores(self) -> tuple[int, int]:
        """(left, right) points as the game counts them."""
        return self._raw[RAM_SCORE["left"]], self._raw[RAM_SCORE["right"]]

    def rgb(self) -> np.ndarray:
        """The current 210x160 RGB frame."""
        if self.frame == 0 and self._start_screen is not None:
            return self._start_screen.copy()  # the snapshot restores the emulator, not its screen
        return np.asarray(self.env.ale.getScreenRGB())

    def close(self) -> None:
        if self._start is not None:
            self._lib.deleteState(self._start)
            self._start = None
        self.env.close()
