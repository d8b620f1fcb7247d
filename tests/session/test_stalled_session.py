"""A round that stalls is stored ``stalled``, offered again with a one-line reason; the session goes on."""

from __future__ import annotations

import dataclasses
import io
from pathlib import Path

import numpy as np
import pytest
from session_helpers import write_protocol

from study.definition.protocol import load_protocol
from study.game.match import Serve, Trajectory, play_match
from study.session.console import Console
from study.session.manager import SessionPaused, SessionRunner, stall_description
from study.session.registration import load_agents, register
from study.session.simulate import STALL_REPLAYS, SimulatedParticipant
from study.session.status import stalled_total, study_status
from study.store import round_rows, session_rows
from study.store.check import check_db
from study.store.db import open_db

PROTOCOLS = Path(__file__).resolve().parents[2] / "protocols"

STALLED_AT = "Haru A - round 1 of 2"


class Never:
    """A human that never moves and never serves."""

    name = "never"
    simulated = True

    def reset(self) -> None: ...

    def act(self, state) -> int:
        return 0  # NOOP


class Staller(SimulatedParticipant):
    """A simulated participant whose first round (every time it is played) makes no progress."""

    def __init__(self, protocol, seed: int) -> None:
        super().__init__(protocol, seed)
        self.asked: list[str] = []

    def play_round(self, request):
        if request.caption != STALLED_AT:
            return super().play_round(request)
        # No point within 120 frames (2 s): the match runner ends the round stalled.
        short = dataclasses.replace(
            request.config, paced=False, serve_stall_frames=120, point_stall_frames=120
        )
        return play_match(request.haru, Never(), config=short, listeners=request.listeners)

    def replay_interrupted(self, description: str) -> bool:
        self.asked.append(description)
        return super().replay_interrupted(description)


@pytest.mark.slow
def test_a_stalled_round_is_stored_stalled_replayed_a_bounded_number_of_times_and_the_session_goes_on(
    tmp_path: Path,
):
    protocol = load_protocol(write_protocol(tmp_path, rounds=2, points=1))
    conn = open_db(tmp_path / "study.db")
    agents = load_agents(protocol)
    person = Staller(protocol, 3)
    session = register(conn, protocol, person, "SIM01", seed=3, agents=agents)
    SessionRunner(conn, session, protocol, person, agents).run()  # returns: never loops on the stall

    assert session_rows.session_for(conn, "SIM01")["status"] == "complete"
    first, second = session.order
    assert person.asked == ["round 1 of 2 with Haru A stalled: no point for 2 s"] * (STALL_REPLAYS + 1)
    rounds = round_rows.rounds(conn)
    assert rounds[["condition", "round", "status"]].values.tolist() == [
        *[[first, 1, "stalled"]] * (STALL_REPLAYS + 1),
        [first, 2, "complete"],
        [second, 1, "complete"],
        [second, 2, "complete"],
    ]
    stalled = rounds.loc[rounds["status"] == "stalled"]
    assert (stalled["frames"] == 120).all()
    assert f"1:{first}:round:1" in session_rows.session_steps(
        conn, session.id
    )  # the step is done, left stalled

    report = check_db(conn)
    assert report.stalled == stalled["round_id"].tolist() and not report.problems
    n = len(report.stalled)
    named = f"round{'s' if n > 1 else ''} {', '.join(str(i) for i in report.stalled)}"
    assert f"stalled rounds: {n} ({named})" in report.lines()

    status = study_status(conn)
    row = next(r for r in status if r.order == tuple(session.order))
    assert row.complete == 1 and row.stalled == STALL_REPLAYS + 1
    assert row.participants == (f"SIM01 ({STALL_REPLAYS + 1} stalled rounds)",)
    assert sum(r.stalled for r in status if r is not row) == 0 and stalled_total(status) == STALL_REPLAYS + 1
    conn.close()


def test_a_simulated_participant_replays_a_stalled_round_at_most_twice_and_a_cut_one_always(tmp_path):
    person = SimulatedParticipant(load_protocol(write_protocol(tmp_path)), 1)
    stall = "round 1 of 1 with Haru A stalled: no serve for 10 s"
    assert [person.replay_interrupted(stall) for _ in range(4)] == [True, True, False, False]
    assert person.replay_interrupted("round 1 of 1 with Haru B stalled: no point for 3 min")
    assert all(person.replay_interrupted("round 1 of 1 with Haru A") for _ in range(5))


def _trajectory(n: int, points: tuple[int, ...] = (), serves: tuple[int, ...] = ()) -> Trajectory:
    score = np.zeros(n, dtype=np.int16)
    for frame in points:
        score[frame:] += 1
    z, s = np.zeros(n), np.zeros((n, 7), dtype=np.float32)
    return Trajectory(
        z, s, s, z.astype(np.int8), z.astype(np.int8), z, z, score, np.zeros(n, dtype=np.int16),
        status="stalled", serves=[Serve(f, "left", 30, "rule") for f in serves],
    )  # fmt: skip


def test_the_stall_description_says_what_made_no_progress_in_one_line():
    where = "round 2 of 2 with Haru A"
    assert stall_description(where, _trajectory(900, points=(300,))) == f"{where} stalled: no serve for 10 s"
    assert stall_description(where, _trajectory(300 + 10_800, (300,), (400,))) == (
        f"{where} stalled: no point for 3 min"
    )
    assert stall_description(where, _trajectory(120)) == f"{where} stalled: no point for 2 s"


def _console(text: str) -> tuple[Console, io.StringIO]:
    out = io.StringIO()
    return Console(stdin=io.StringIO(text), stdout=out), out


def test_the_console_offers_to_replay_go_on_or_pause_after_a_stalled_round():
    stall = "round 1 of 2 with Haru A stalled: no serve for 10 s"
    console, out = _console("x\ng\n")
    assert console.replay_interrupted(stall) is False  # go on without it
    text = out.getvalue()
    assert f"The {stall} (it stays marked stalled in the data)." in text
    assert "[r] play the round again now  [g] go on without it  [p] pause the session: " in text
    assert "'x': type r, g or p and press Enter" in text
    assert _console("r\n")[0].replay_interrupted(stall) is True
    with pytest.raises(SessionPaused, match="paused by the experimenter"):
        _console("p\n")[0].replay_interrupted(stall)
    cut, out = _console("g\np\n")
    assert cut.replay_interrupted("round 1 of 2 with Haru A") is False  # a cut round: p pauses
    assert "was cut before the end (it stays marked interrupted in the data)" in out.getvalue()
    assert "'g': type r or p" in out.getvalue() and "[g]" not in out.getvalue()


def test_a_simulated_participant_plays_a_replayed_round_as_a_new_game():
    person = SimulatedParticipant(load_protocol(PROTOCOLS / "user_study.yaml"), seed=3)
    first, again, third = (person.round_seed("imitated", 1, 99) for _ in range(3))
    assert len({first, again, third}) == 3  # each replay a new game, not the stall again
    other = SimulatedParticipant(load_protocol(PROTOCOLS / "user_study.yaml"), seed=3)
    assert other.round_seed("imitated", 1, 99) == first  # the first play stays what it was
