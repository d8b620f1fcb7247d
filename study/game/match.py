"""Runs a match between two players, paced at 60 Hz or headless, on one code path.

The runner knows nothing of databases, faces or windows: it emits events to
listeners (``MatchListener``) and asks feedback sources for evaluative feedback on
Haru (the left paddle) each frame. A feedback value a source gives at a frame is
credited to Haru's state ``config.credit`` says (``study.game.feedback``: by default
the state 39 frames, 0.65 s, before the press), and that state is the event's. It
returns a ``Trajectory``.
"""

from __future__ import annotations

import gc
import io
import time
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from study.game.feedback import CreditWindow, StateHistory
from study.game.players import Player
from study.game.pong import STATE_DIM, PongGame
from study.store.files import write_once

__all__ = [
    "MatchConfig",
    "Frame",
    "Serve",
    "ROUND_ENDS",
    "FeedbackEvent",
    "Listener",
    "Trajectory",
    "MatchListener",
    "FeedbackSource",
    "play_match",
    "FEEDBACK_VALUES",
]

FEEDBACK_VALUES = (0.1, -0.1)
# How a round ended: at its points limit, cut by a listener (Esc, a closed window, an
# error), ``stalled`` (no progress, see ``MatchConfig``) or ``capped`` at ``max_frames``.
ROUND_ENDS = ("complete", "interrupted", "stalled", "capped")


@dataclass(frozen=True, slots=True)
class MatchConfig:
    """How a match is played."""

    points: int = 21  # points to win (the ROM itself stops at 21)
    paced: bool = False  # True: real time at ``fps``; False: as fast as possible
    fps: float = 60.0
    seed: int | None = None
    max_frames: int | None = None  # stop (``capped``) after this many frames
    serve_stall_frames: int | None = 600  # ``stalled``: no ball in play this long after a point (10 s)
    point_stall_frames: int | None = 10_800  # ``stalled``: no point for this long (3 min)
    credit: CreditWindow = field(default_factory=CreditWindow)  # which state a feedback press labels
    # True: no points limit; when the ROM ends a game (21 points) a new one starts and the score
    # carries on, until ``max_frames`` (a watch round that lasts its set time however Haru plays)
    play_on: bool = False

    def __post_init__(self) -> None:
        if not 1 <= self.points <= 21:
            raise ValueError(f"points={self.points}: points to win must be 1..21")
        if self.play_on and self.max_frames is None:
            raise ValueError("play_on=True plays until max_frames: give max_frames (e.g. 90 s = 5400 frames)")
        for name in ("serve_stall_frames", "point_stall_frames"):
            value = getattr(self, name)
            if value is not None and value < 120:
                raise ValueError(f"{name}={value} must be at least 120 frames (the game's serve limit)")


@dataclass(frozen=True, slots=True)
class Frame:
    """One recorded frame."""

    index: int
    time: float  # seconds since the match began
    state_left: np.ndarray
    state_right: np.ndarray
    action_left: int
    action_right: int
    reward_left: float
    reward_right: float
    score_left: int
    score_right: int


@dataclass(frozen=True, slots=True)
class Serve:
    """A ball put in play after a point: by whom, how long after the point, and how it was decided.

    ``source`` is the serving player's ``serve_source`` after the serve (for example
    ``demonstrations`` for a serve delay learned from them, ``rule`` for a fixed rule,
    ``scripted``, ``human``), or ``player`` when it does not say.
    """

    frame: int  # the first frame with the ball in play
    side: str  # "left" (Haru) or "right": the side that won the last point serves
    delay_frames: int  # frames from the point to the ball in play
    source: str


@dataclass(frozen=True, slots=True)
class FeedbackEvent:
    """Evaluative feedback on Haru: +0.1 or -0.1 pressed at a frame, with the ego state it labels.

    ``state`` is Haru's state at the frame the credit rule picks (``study.game.feedback``),
    the paper's s' of the sample [s', r_h]; ``frame`` is the frame of the press and
    ``credited_frame`` the frame whose state it labels (None where that was not recorded).
    """

    frame: int
    value: float
    state: np.ndarray
    simulated: bool = False
    credited_frame: int | None = None


@dataclass
class Trajectory:
    """A match as columns: per-frame arrays plus the feedback events."""

    time: np.ndarray
    state_left: np.ndarray  # (n, STATE_DIM), Haru's ego states
    state_right: np.ndarray  # (n, STATE_DIM), the human's ego states
    action_left: np.ndarray
    action_right: np.ndarray
    reward_left: np.ndarray
    reward_right: np.ndarray
    score_left: np.ndarray
    score_right: np.ndarray
    feedback: list[FeedbackEvent] = field(default_factory=list)
    left_name: str = ""
    right_name: str = ""
    status: str = "complete"  # one of ``ROUND_ENDS``
    late_frames: int = 0  # paced mode: frames that started after their slot ended
    right_simulated: bool = True  # False when a person played the right (demonstrating) side
    serves: list[Serve] = field(default_factory=list)

    def __post_init__(self) -> None:
        if self.status not in ROUND_ENDS:
            raise ValueError(f"round status {self.status!r} unknown; one of {', '.join(ROUND_ENDS)}")

    def __len__(self) -> int:
        return len(self.time)

    @property
    def interrupted(self) -> bool:
        """True unless the round ended at its points limit (cut, stalled or capped)."""
        return self.status != "complete"

    @property
    def final_score(self) -> tuple[int, int]:
        if not len(self):
            return 0, 0
        return int(self.score_left[-1]), int(self.score_right[-1])

    def save(self, path) -> None:
        """Write the trajectory to a compressed ``.npz`` file ``0600``, no link followed."""
        fb = self.feedback
        buf = io.BytesIO()
        np.savez_compressed(
            buf,
            **{name: getattr(self, name) for name in _COLUMNS},
            feedback_frame=np.array([e.frame for e in fb], dtype=np.int64),
            feedback_value=np.array([e.value for e in fb], dtype=np.float32),
            feedback_state=np.array([e.state for e in fb], dtype=np.float32).reshape(len(fb), STATE_DIM),
            feedback_simulated=np.array([e.simulated for e in fb], dtype=bool),
            serve_ints=np.array([(v.frame, v.delay_frames) for v in self.serves], dtype=np.int64).reshape(
                len(self.serves), 2
            ),
            serve_text=np.array([(v.side, v.source) for v in self.serves], dtype=str).reshape(
                len(self.serves), 2
            ),
            meta=np.array([self.left_name, self.right_name, self.status, str(int(self.right_simulated))]),
        )
        path = str(path) if str(path).endswith(".npz") else f"{path}.npz"  # as numpy names it
        write_once(path, buf.getvalue(), replace=True)

    @classmethod
    def load(cls, path) -> Trajectory:
        """Read a trajectory written by ``save``."""
        try:
            data = np.load(path, allow_pickle=False)
        except (OSError, ValueError) as exc:
            raise ValueError(f"{path} is not a trajectory file written by haru ({exc})") from exc
        with data:
            missing = [name for name in _COLUMNS if name not in data]
            if missing:
                raise ValueError(f"{path} lacks {', '.join(missing)}: not a haru trajectory file")
            feedback = [
                FeedbackEvent(int(f), float(v), s, bool(sim))
                for f, v, s, sim in zip(
                    data["feedback_frame"],
                    data["feedback_value"],
                    data["feedback_state"],
                    data["feedback_simulated"],
                    strict=True,
                )
            ]
            meta = [str(x) for x in data["meta"]] + ["1"]  # older files: right side simulated
            status = {"0": "complete", "1": "interrupted"}.get(meta[2], meta[2])  # older files: a flag
            serves = []
            if "serve_ints" in data:
                serves = [
                    Serve(int(f), str(side), int(d), str(src))
                    for (f, d), (side, src) in zip(data["serve_ints"], data["serve_text"], strict=True)
                ]
            return cls(
                **{name: data[name] for name in _COLUMNS},
                feedback=feedback,
                left_name=meta[0],
                right_name=meta[1],
                status=status,
                right_simulated=meta[3] == "1",
                serves=serves,
            )

    def demonstrations(self, side: str = "right") -> tuple[np.ndarray, np.ndarray]:
        """(ego states, actions) of one side: the right side's are Haru's demonstrations."""
        if side == "right":
            return self.state_right, self.action_right
        return self.state_left, self.action_left


_COLUMNS = (
    "time",
    "state_left",
    "state_right",
    "action_left",
    "action_right",
    "reward_left",
    "reward_right",
    "score_left",
    "score_right",
)


class MatchListener(Protocol):
    """Receives the match's events; ``wants_stop`` lets a window end the match."""

    def on_frame(self, frame: Frame) -> None: ...
    def on_point(self, scorer: str, score_left: int, score_right: int) -> None: ...
    def on_feedback(self, event: FeedbackEvent) -> None: ...
    def on_end(self, trajectory: Trajectory) -> None: ...


class Listener:
    """A ``MatchListener`` that ignores every event: subclass it and override the events you need."""

    def on_frame(self, frame: Frame) -> None:
        """One frame was played."""

    def on_point(self, scorer: str, score_left: int, score_right: int) -> None:
        """``scorer`` scored; the score is now ``score_left`` - ``score_right``."""

    def on_feedback(self, event: FeedbackEvent) -> None:
        """The person (or a simulated evaluator) gave feedback."""

    def on_end(self, trajectory: Trajectory) -> None:
        """The match ended."""


class FeedbackSource(Protocol):
    """Gives +0.1, -0.1 or None (no feedback) on Haru's behaviour this frame."""

    simulated: bool

    def poll(self, frame: int, haru_state: np.ndarray, haru_action: int) -> float | None: ...


class _Columns:
    """Growable per-frame columns (amortised appends, no per-frame allocation)."""

    def __init__(self, capacity: int = 4096) -> None:
        self.n = 0
        self.time = np.zeros(capacity)
        self.states = np.zeros((capacity, 2, STATE_DIM), dtype=np.float32)
        self.ints = np.zeros((capacity, 4), dtype=np.int16)  # actions, scores
        self.rewards = np.zeros((capacity, 2), dtype=np.float32)

    def append(self, t, sl, sr, al, ar, rl, rr, pl, pr) -> None:
        if self.n == len(self.time):
            grow = len(self.time)
            self.time = np.concatenate([self.time, np.zeros(grow)])
            self.states = np.concatenate([self.states, np.zeros_like(self.states[:grow])])
            self.ints = np.concatenate([self.ints, np.zeros_like(self.ints[:grow])])
            self.rewards = np.concatenate([self.rewards, np.zeros_like(self.rewards[:grow])])
        i = self.n
        self.time[i] = t
        self.states[i, 0] = sl
        self.states[i, 1] = sr
        self.ints[i] = (al, ar, pl, pr)
        self.rewards[i] = (rl, rr)
        self.n += 1

    def trajectory(self, **kw) -> Trajectory:
        n = self.n
        return Trajectory(
            time=self.time[:n].copy(),
            state_left=self.states[:n, 0].copy(),
            state_right=self.states[:n, 1].copy(),
            action_left=self.ints[:n, 0].astype(np.int8),
            action_right=self.ints[:n, 1].astype(np.int8),
            reward_left=self.rewards[:n, 0].copy(),
            reward_right=self.rewards[:n, 1].copy(),
            score_left=self.ints[:n, 2].astype(np.int16),
            score_right=self.ints[:n, 3].astype(np.int16),
            **kw,
        )


class _Round:
    """One match as it is played: the players, the score and serves, the feedback, the columns."""

    def __init__(
        self,
        left: Player,
        right: Player,
        cfg: MatchConfig,
        game: PongGame,
        listeners: tuple,
        sources: tuple,
        clock,
    ) -> None:
        self.left, self.right, self.cfg, self.game = left, right, cfg, game
        self.listeners, self.sources, self.clock = listeners, sources, clock
        self.players = {"left": left, "right": right}
        self.cols = _Columns()
        self.feedback: list[FeedbackEvent] = []
        self.history = StateHistory(cfg.credit)
        self.serves: list[Serve] = []
        self.frame = 0
        self.score = self.offset = (0, 0)  # offset: the points of the games before this one (``play_on``)
        self.point_frame = 0  # the frame of the last point (or of the start)
        self.waiting = self.gone = False  # a point was scored and the ball is not yet back in play / has left
        self.server = "left"
        self.start = clock()

    def step(self) -> str | None:
        """Play one frame; how the match ends there (one of ``ROUND_ENDS``), or None to go on."""
        cfg, game, frame = self.cfg, self.game, self.frame
        sl, sr = game.state("left"), game.state("right")
        al, ar = self.left.act(sl), self.right.act(sr)
        if self.sources:
            self._poll_feedback(frame, sl, al)
        result = game.step(al, ar)
        t = self.clock() - self.start
        new_score = (result.score_left + self.offset[0], result.score_right + self.offset[1])
        self.cols.append(t, sl, sr, al, ar, result.reward_left, result.reward_right, *new_score)
        scored = self._track_points(frame, sl, new_score)
        if self.listeners:
            rec = Frame(frame, t, sl, sr, al, ar, result.reward_left, result.reward_right, *new_score)
            for listener in self.listeners:
                listener.on_frame(rec)
            if scored:
                for listener in self.listeners:
                    listener.on_point(self.server, *new_score)
        self.frame += 1
        if cfg.play_on:
            if result.game_over:  # the ROM's game is over: a new one, the score carried on
                self.offset = new_score
                game.reset()
        elif max(new_score) >= cfg.points or result.game_over:
            return "complete"
        return self._stopped()

    def _poll_feedback(self, frame: int, state: np.ndarray, action: int) -> None:
        """Ask each source for feedback on this frame; credit a press (``StateHistory``), tell listeners."""
        self.history.push(frame, state)
        for source in self.sources:
            value = source.poll(frame, state, action)
            if value:
                labelled = self.history.credited(frame)
                credited = self.cfg.credit.credited_frame(frame, 0)  # every frame is pushed, from 0
                event = FeedbackEvent(frame, float(value), labelled, bool(source.simulated), credited)
                self.feedback.append(event)
                for listener in self.listeners:
                    listener.on_feedback(event)

    def _track_points(self, frame: int, state: np.ndarray, new_score: tuple[int, int]) -> bool:
        """Whether ``new_score`` is a new point (its scorer serves next); note each serve."""
        if self.waiting:  # after a point the ball leaves play (a frame later), then a serve brings it back
            if state[6] < 0.5:
                self.gone = True
            elif self.gone:
                self.waiting = False
                source = str(getattr(self.players[self.server], "serve_source", None) or "player")
                self.serves.append(Serve(frame, self.server, frame - self.point_frame, source))
        if new_score == self.score:
            return False
        self.server = "left" if new_score[0] > self.score[0] else "right"
        self.score, self.point_frame, self.waiting, self.gone = new_score, frame, True, False
        return True

    def _stopped(self) -> str | None:
        """``stalled``, ``capped`` or ``interrupted`` (a listener's ``wants_stop``) if the match ends here."""
        cfg, since_point = self.cfg, self.frame - self.point_frame
        if (
            self.waiting and cfg.serve_stall_frames is not None and since_point >= cfg.serve_stall_frames
        ) or (cfg.point_stall_frames is not None and since_point >= cfg.point_stall_frames):
            return "stalled"
        if cfg.max_frames is not None and self.frame >= cfg.max_frames:
            return "capped"
        if any(getattr(listener, "wants_stop", False) for listener in self.listeners):
            return "interrupted"
        return None

    def trajectory(self, status: str, late_frames: int) -> Trajectory:
        """What was played, ended with ``status``."""
        return self.cols.trajectory(
            feedback=self.feedback,
            left_name=getattr(self.left, "name", ""),
            right_name=getattr(self.right, "name", ""),
            status=status,
            late_frames=late_frames,
            right_simulated=bool(getattr(self.right, "simulated", True)),
            serves=self.serves,
        )


class _Pacer:
    """Holds a loop to ``fps`` in real time from ``start``; counts the frames that came late."""

    def __init__(self, fps: float, start: float, clock, sleep) -> None:
        self.period, self.deadline, self.clock, self.sleep = 1.0 / fps, start, clock, sleep
        self.late = 0

    def wait(self) -> None:
        """Sleep until this frame's slot, or (late by more than a frame) start the slots again from now."""
        now = self.clock()
        if now > self.deadline + self.period:
            self.late += 1
            self.deadline = now
        elif now < self.deadline:
            self.sleep(self.deadline - now)
        self.deadline += self.period


def play_match(
    left: Player,
    right: Player,
    *,
    config: MatchConfig | None = None,
    listeners: tuple = (),
    feedback_sources: tuple = (),
    game: PongGame | None = None,
    clock=time.perf_counter,
    sleep=time.sleep,
) -> Trajectory:
    """Play until one side has ``config.points`` points (``play_on``: until ``max_frames``, game after
    game, the score carried on); Haru is ``left``.

    A listener with a true ``wants_stop`` attribute (for example a closed window)
    ends the match early, marked ``interrupted``. A round that makes no progress
    (no serve, or no point, for the config's stall limits) ends ``stalled``, and one
    that reaches ``max_frames`` ends ``capped``; neither is a finished score.
    Listeners hear ``on_point`` only when the score changes, never for the game's
    serve-timer penalties (a reward with no point).
    """
    cfg = config or MatchConfig()
    own_game = game is None
    game = game or PongGame(seed=cfg.seed)
    game.reset(cfg.seed)
    left.reset()
    right.reset()
    match = _Round(left, right, cfg, game, listeners, feedback_sources, clock)
    pacer = _Pacer(cfg.fps, match.start, clock, sleep) if cfg.paced else None
    status = "complete"
    # In real time a cyclic-garbage pass could take a frame's slot; the loop makes no cycles.
    paused_gc = cfg.paced and gc.isenabled()
    if paused_gc:
        gc.disable()
    try:
        while True:
            if pacer is not None:
                pacer.wait()
            end = match.step()
            if end is not None:
                status = end
                break
    except BaseException:
        status = "interrupted"
        raise
    finally:
        if paused_gc:
            gc.enable()
        trajectory = match.trajectory(status, pacer.late if pacer is not None else 0)
        try:
            for listener in listeners:
                listener.on_end(trajectory)
        finally:
            if own_game:
                game.close()
    return trajectory
