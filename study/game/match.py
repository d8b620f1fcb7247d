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
import time
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from study.game.feedback import CreditWindow, StateHistory
from study.game.players import Player
from study.game.pong import STATE_DIM, PongGame

__all__ = [
    "MatchConfig",
    "Frame",
    "Serve",
    "ROUND_ENDS",
    "FeedbackEvent",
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
        import io

        from study.store.files import write_once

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
    cols = _Columns()
    feedback: list[FeedbackEvent] = []
    period = 1.0 / cfg.fps
    start = clock()
    deadline = start
    late = 0
    status = "complete"
    frame = 0
    serves: list[Serve] = []
    score = offset = (0, 0)  # offset: the points of the games before this one (``play_on``)
    point_frame = 0  # the frame of the last point (or of the start)
    waiting = gone = False  # a point was scored and the ball is not yet back in play / has left
    players = {"left": left, "right": right}
    history = StateHistory(cfg.credit)
    server = "left"
    # In real time a cyclic-garbage pass could take a frame's slot; the loop makes no cycles.
    paused_gc = cfg.paced and gc.isenabled()
    if paused_gc:
        gc.disable()
    try:
        while True:
            if cfg.paced:
                now = clock()
                if now > deadline + period:
                    late += 1
                    deadline = now
                elif now < deadline:
                    sleep(deadline - now)
                deadline += period
            sl, sr = game.state("left"), game.state("right")
            al, ar = left.act(sl), right.act(sr)
            if feedback_sources:
                history.push(frame, sl)
            for source in feedback_sources:
                value = source.poll(frame, sl, al)
                if value:
                    labelled = history.credited(frame)
                    credited = cfg.credit.credited_frame(frame, 0)  # every frame is pushed, from 0
                    event = FeedbackEvent(frame, float(value), labelled, bool(source.simulated), credited)
                    feedback.append(event)
                    for listener in listeners:
                        listener.on_feedback(event)
            result = game.step(al, ar)
            t = clock() - start
            score_left, score_right = result.score_left + offset[0], result.score_right + offset[1]
            cols.append(t, sl, sr, al, ar, result.reward_left, result.reward_right, score_left, score_right)
            if waiting:  # after a point the ball leaves play (a frame later), then a serve brings it back
                if sl[6] < 0.5:
                    gone = True
                elif gone:
                    waiting = False
                    source = str(getattr(players[server], "serve_source", None) or "player")
                    serves.append(Serve(frame, server, frame - point_frame, source))
            new_score = (score_left, score_right)
            scored = new_score != score
            if scored:
                server = "left" if new_score[0] > score[0] else "right"
                score, point_frame, waiting, gone = new_score, frame, True, False
            if listeners:
                rec = Frame(frame, t, sl, sr, al, ar, result.reward_left, result.reward_right, *new_score)
                for listener in listeners:
                    listener.on_frame(rec)
                if scored:
                    for listener in listeners:
                        listener.on_point(server, *new_score)
            frame += 1
            if cfg.play_on:
                if result.game_over:  # the ROM's game is over: a new one, the score carried on
                    offset = new_score
                    game.reset()
            elif max(new_score) >= cfg.points or result.game_over:
                break
            since_point = frame - point_frame
            if (waiting and cfg.serve_stall_frames is not None and since_point >= cfg.serve_stall_frames) or (
                cfg.point_stall_frames is not None and since_point >= cfg.point_stall_frames
            ):
                status = "stalled"
                break
            if cfg.max_frames is not None and frame >= cfg.max_frames:
                status = "capped"
                break
            if any(getattr(listener, "wants_stop", False) for listener in listeners):
                status = "interrupted"
                break
    except BaseException:
        status = "interrupted"
        raise
    finally:
        if paused_gc:
            gc.enable()
        trajectory = cols.trajectory(
            feedback=feedback,
            left_name=getattr(left, "name", ""),
            right_name=getattr(right, "name", ""),
            status=status,
            late_frames=late,
            right_simulated=bool(getattr(right, "simulated", True)),
            serves=serves,
        )
        try:
            for listener in listeners:
                listener.on_end(trajectory)
        finally:
            if own_game:
                game.close()
    return trajectory
