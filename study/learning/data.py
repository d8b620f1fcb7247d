"""Demonstrations and feedback as arrays: from trajectories, ``.npz`` files or the study store.

Demonstrations are recorded per frame at 60 Hz; the policy decides every
``frame_skip`` frames and holds its action. ``decision_pairs`` cuts each recorded
round into the same windows: the state at a window's first frame and the action the
demonstrator held most in that window (a FIRE anywhere in the window counts as the
window's action, since a serve is one frame long and would otherwise be lost).
Presses in opposite directions cancel (``window_action``).

Serving is learned apart from steering (``serve_timing``): the delays, after each point,
of the demonstrator's FIREs that put the ball in play (see ``players.ServeTiming``).
"""

from __future__ import annotations

import io
import zipfile
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from study.game.feedback import CreditWindow
from study.game.match import Trajectory
from study.game.pong import STATE_DIM, Action, observation
from study.game.serve import SERVE_LIMIT_FRAMES, ServeTiming
from study.store.db import open_db
from study.store.files import write_once
from study.store.round_rows import demonstrations, feedback, rounds
from study.store.session_rows import sessions

__all__ = [
    "LabelSamples",
    "feedback_samples",
    "Demonstrations",
    "Feedback",
    "decision_pairs",
    "decision_observations",
    "decision_next_observations",
    "window_action",
    "serve_timing",
    "from_trajectories",
    "feedback_from_trajectories",
    "load_npz",
    "save_npz",
    "from_store",
]


@dataclass(frozen=True)
class Demonstrations:
    """Per-frame demonstrated (ego state, action) pairs, split into rounds."""

    states: np.ndarray  # (n, STATE_DIM)
    actions: np.ndarray  # (n,)
    round_starts: np.ndarray  # index of each round's first frame
    simulated: bool = False
    source: str = ""

    def __post_init__(self) -> None:
        if self.states.ndim != 2 or self.states.shape[1] != STATE_DIM:
            raise ValueError(f"demonstration states must be (n, {STATE_DIM}), got {self.states.shape}")
        if len(self.states) != len(self.actions):
            raise ValueError(f"{len(self.states)} demonstration states but {len(self.actions)} actions")
        if len(self.states) == 0:
            raise ValueError("no demonstrations: record rounds first (haru play) or give a file")


@dataclass(frozen=True)
class Feedback:
    """Evaluative feedback samples [s', r_h]: Haru's ego state and +0.1/-0.1."""

    states: np.ndarray
    values: np.ndarray
    simulated: bool = False


def window_action(window: np.ndarray) -> int:
    """One action for a window of per-frame actions: FIRE if served, else the net direction.

    UP and DOWN presses cancel (a paddle tapped up and down stays put), and the
    window's action is the direction pressed in more than a quarter of its frames
    beyond the other, else NOOP.
    """
    w = np.asarray(window, dtype=int)
    if (w == Action.FIRE).any():
        return int(Action.FIRE)
    net = int((w == Action.DOWN).sum()) - int((w == Action.UP).sum())
    if abs(net) * 4 > len(w):
        return int(Action.DOWN if net > 0 else Action.UP)
    return int(Action.NOOP)


def _decisions(demos: Demonstrations, frame_skip: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Frame index of each decision window, its action, and its round's first frame."""
    index, actions, firsts = [], [], []
    bounds = list(demos.round_starts) + [len(demos.states)]
    for start, end in zip(bounds[:-1], bounds[1:], strict=True):
        for i in range(int(start), int(end) - frame_skip + 1, frame_skip):
            index.append(i)
            actions.append(window_action(demos.actions[i : i + frame_skip].astype(int)))
            firsts.append(int(start))
    if not index:
        raise ValueError(f"demonstrations shorter than one frame_skip window ({frame_skip} frames)")
    return np.asarray(index), np.asarray(actions, dtype=np.int64), np.asarray(firsts)


def decision_pairs(demos: Demonstrations, frame_skip: int) -> tuple[np.ndarray, np.ndarray]:
    """(states, actions) at the generator's decision frames: one pair per ``frame_skip`` window."""
    index, actions, _ = _decisions(demos, frame_skip)
    return demos.states[index].astype(np.float32), actions


def decision_observations(
    demos: Demonstrations, frame_skip: int, *, opponent: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """Policy observations (with the two frames before; ``opponent``: with the opponent's offset,
    ``pong.observation``) and actions at the decision frames."""
    index, actions, firsts = _decisions(demos, frame_skip)
    prev, prev2 = np.maximum(index - 1, firsts), np.maximum(index - 2, firsts)
    states = demos.states
    return observation(states[index], states[prev], states[prev2], opponent=opponent), actions


def decision_next_observations(
    demos: Demonstrations, frame_skip: int, *, opponent: bool = False
) -> np.ndarray:
    """The observation each decision led to (``frame_skip`` frames on, at most the round's last
    frame), aligned with ``decision_observations``: H's s' of the demonstrated pairs."""
    index, _, firsts = _decisions(demos, frame_skip)
    starts = np.asarray(demos.round_starts)
    ends = np.append(starts[1:], len(demos.states))[np.searchsorted(starts, firsts, side="right") - 1]
    nxt = np.minimum(index + frame_skip, ends - 1)
    prev, prev2 = np.maximum(nxt - 1, firsts), np.maximum(nxt - 2, firsts)
    return observation(demos.states[nxt], demos.states[prev], demos.states[prev2], opponent=opponent)


def serve_timing(demos: Demonstrations) -> ServeTiming:
    """The demonstrator's serve delays: frames from the ball leaving play to the FIRE that served.

    Only waits after a point count (the game serves the first ball itself), and only
    those the demonstrator ended by its own FIRE (the frame or two before the ball
    appears). With no such serve in the data, the rule timing (``source="rule"``).
    """
    delays = []
    bounds = list(demos.round_starts) + [len(demos.states)]
    for start, end in zip(bounds[:-1], bounds[1:], strict=True):
        in_play = demos.states[int(start) : int(end), 6] >= 0.5
        fire = demos.actions[int(start) : int(end)] == Action.FIRE
        gone = np.flatnonzero(in_play[:-1] & ~in_play[1:]) + 1  # first frames without a ball
        back = np.flatnonzero(~in_play[:-1] & in_play[1:]) + 1  # first frames with the ball again
        for out in gone:
            later = back[back > out]
            if not len(later):
                continue
            presses = np.flatnonzero(fire[max(out, later[0] - 2) : later[0]])
            if len(presses):
                delay = int(max(out, later[0] - 2) + presses[-1] - out + 1)
                if delay < SERVE_LIMIT_FRAMES:
                    delays.append(delay)
    if not delays:
        return ServeTiming()
    return ServeTiming(tuple(sorted(delays)), source="demonstrations")


def from_trajectories(
    trajectories: Iterable[Trajectory], *, side: str = "right", source: str = ""
) -> Demonstrations:
    """The human's (right side's) ego pairs of recorded rounds; simulated if any round's right side was."""
    states, actions, starts, n = [], [], [], 0
    simulated = False
    for traj in trajectories:
        simulated = simulated or side != "right" or bool(traj.right_simulated)
        s, a = traj.demonstrations(side)
        starts.append(n)
        n += len(s)
        states.append(s)
        actions.append(a)
    if not states:
        raise ValueError("no recorded rounds given")
    return Demonstrations(
        np.concatenate(states).astype(np.float32),
        np.concatenate(actions).astype(np.int64),
        np.asarray(starts),
        simulated=simulated,
        source=source,
    )


def feedback_from_trajectories(trajectories: Iterable[Trajectory]) -> Feedback:
    """All feedback events of recorded rounds as arrays."""
    events = [e for t in trajectories for e in t.feedback]
    if not events:
        return Feedback(np.zeros((0, STATE_DIM), np.float32), np.zeros(0, np.float32))
    return Feedback(
        np.stack([e.state for e in events]).astype(np.float32),
        np.asarray([e.value for e in events], np.float32),
        simulated=any(e.simulated for e in events),
    )


@dataclass(frozen=True, slots=True)
class LabelSamples:
    """H's samples of one press judged on a recorded round (``feedback_samples``)."""

    inputs: np.ndarray  # (k, width): H's input at each credited frame
    value: float
    weights: np.ndarray  # (k,): each frame's credit (``CreditWindow.weights``)


def feedback_samples(
    states: np.ndarray,
    actions: np.ndarray,
    presses: Iterable[tuple[int, float]],
    window: CreditWindow,
    human_inputs,
    *,
    opponent: bool = False,
) -> list[LabelSamples]:
    """H's samples of presses on one recorded round, by the rule training uses: each press
    ``(frame, value)`` credits the frames of its delay window (every frame a step); a frame's
    H input is ``human_inputs(obs, actions, next_obs)`` (``HumanReward.features``) with ``obs``
    the observation Haru acted on at that frame and ``next_obs`` that of the frame after, each
    with the paddle's motion over the frames before it (``opponent``: and the opponent's offset).
    Presses whose window holds no recorded frame are left out."""
    s = np.asarray(states, np.float32).reshape(-1, STATE_DIM)
    if not len(s):
        return []
    prev = np.concatenate([s[:1], s[:-1]])
    obs = observation(s, prev, np.concatenate([prev[:1], prev[:-1]]), opponent=opponent)
    nxt = np.concatenate([s[1:], s[-1:]])  # the last frame's s' is itself (the round ended there)
    next_obs = observation(nxt, s, prev, opponent=opponent)
    inputs = human_inputs(obs, np.asarray(actions, np.int64), next_obs)
    frames = np.arange(len(s))
    out = []
    for frame, value in presses:
        w = window.weights(int(frame), frames, frames + 1)
        hit = np.flatnonzero(w > 0)
        if len(hit):
            out.append(LabelSamples(inputs[hit], float(value), w[hit]))
    return out


def save_npz(path: str | Path, demos: Demonstrations, feedback: Feedback | None = None) -> None:
    """Write demonstrations (and feedback) to one ``.npz`` file, ``0600``, never through a link."""

    fb = feedback or Feedback(np.zeros((0, STATE_DIM), np.float32), np.zeros(0, np.float32))
    buf = io.BytesIO()
    np.savez_compressed(
        buf,
        states=demos.states,
        actions=demos.actions,
        round_starts=demos.round_starts,
        simulated=np.array(demos.simulated or fb.simulated),
        feedback_states=fb.states,
        feedback_values=fb.values,
    )
    name = str(path) if str(path).endswith(".npz") else f"{path}.npz"  # as numpy names it
    write_once(name, buf.getvalue(), replace=True)


def load_npz(path: str | Path) -> tuple[Demonstrations, Feedback]:
    """Read a trajectory saved by ``haru play --save`` or a file written by ``save_npz``.

    Arrays only; nothing pickled is loaded. Any other file is refused with one line
    naming it and what it should hold.
    """
    p = Path(path)
    if not p.is_file():
        raise ValueError(f"no demonstration file {p}; record one with 'haru play --save' or give --db")
    expected = (
        "expected a trajectory saved by 'haru play --save' (state_right, action_right, ...) "
        "or demonstrations written by save_npz (states, actions)"
    )
    try:
        z = np.load(p, allow_pickle=False)
    except (OSError, ValueError, EOFError, zipfile.BadZipFile):
        raise ValueError(f"{p} is not an .npz file numpy can read without pickle; {expected}") from None
    if not hasattr(z, "files"):
        raise ValueError(f"{p} holds one array, not an .npz archive; {expected}")
    with z:
        keys = set(z.files)
        if {"state_right", "action_right"} <= keys:
            kind = "trajectory"
        elif {"states", "actions"} <= keys:
            kind = "demonstrations"
            simulated = bool(z["simulated"]) if "simulated" in z else False
            demos = Demonstrations(
                z["states"].astype(np.float32),
                z["actions"].astype(np.int64),
                z["round_starts"] if "round_starts" in z else np.array([0]),
                simulated=simulated,
                source=str(p),
            )
            fb = Feedback(
                z["feedback_states"].astype(np.float32)
                if "feedback_states" in z
                else np.zeros((0, STATE_DIM), np.float32),
                z["feedback_values"].astype(np.float32)
                if "feedback_values" in z
                else np.zeros(0, np.float32),
                simulated=simulated,
            )
        else:
            held = ", ".join(sorted(keys)) or "nothing"
            raise ValueError(f"{p} is not a demonstration file: it holds {held}; {expected}")
    if kind == "trajectory":
        traj = Trajectory.load(p)
        demos = from_trajectories([traj], source=str(p))
        fb = feedback_from_trajectories([traj])
    return demos, fb


def from_store(
    db: str | Path, *, participant: str | None = None, conditions: list[str] | None = None
) -> tuple[Demonstrations, Feedback]:
    """Demonstrations (split into their recorded rounds) and feedback of a participant from the store.

    Only rounds of ``conditions`` are used when given; rounds still ``running`` are left out.
    """

    conn = open_db(db, create=False)
    try:
        table = rounds(conn)
        if participant is not None:
            table = table[table["participant"] == participant]
        if conditions:
            table = table[table["condition"].isin(list(conditions))]
        table = table[(table["status"] != "running") & (table["frames"] > 0)]
        ids = [int(i) for i in table["round_id"]]
        parts = [demonstrations(conn, round_ids=[i]) for i in ids]
        fstates, values = feedback(conn, round_ids=ids)
        flags = sessions(conn).set_index("session_id")["simulated"]
        simulated = bool(ids) and all(bool(flags[int(sid)]) for sid in table["session_id"])
    finally:
        conn.close()
    if not parts:
        who = f"participant {participant!r}" if participant else "any participant"
        raise ValueError(f"no recorded rounds of {who} in {db}; record rounds first (haru session run)")
    starts = np.cumsum([0] + [len(a) for _, a in parts[:-1]])
    demos = Demonstrations(
        np.concatenate([s for s, _ in parts]).astype(np.float32),
        np.concatenate([a for _, a in parts]).astype(np.int64),
        starts,
        simulated=simulated,
        source=f"{db} rounds {ids}",
    )
    fstates = np.asarray(fstates, np.float32).reshape(-1, STATE_DIM)
    return demos, Feedback(fstates, np.asarray(values, np.float32), simulated=simulated)
