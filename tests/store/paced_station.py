"""Child process of the PostgreSQL durability tests: a station playing one simulated session.

    python paced_station.py DB PROTOCOL SEED
Registers SIM01 (or, when it is registered already, reopens its session as ``haru session
resume`` does) and runs it through ``SessionRunner``. The rounds of the second condition are
played in real time (60 fps, as a person plays them), the others headless. It prints, flushed
at once, ``P <condition>`` when a real-time round starts, ``F <index>`` after each of its frames
was handed to the recorder, ``E <frames> <status>`` when it ended, and ``A <condition> <item> <value>``
after each answer was committed, so the parent knows what the store acknowledged before it
kills the station or takes its server away. A paused session prints the line ``haru session``
prints (``haru: paused: ...``) on stderr and exits 3.
"""

from __future__ import annotations

import dataclasses
import sys

from study.definition.protocol import load_protocol
from study.session.manager import SessionPaused, SessionRunner
from study.session.registration import load_agents, open_session, register
from study.session.simulate import SimulatedParticipant
from study.store import session_rows
from study.store.db import open_db


def say(line: str) -> None:
    sys.stdout.write(line + "\n")
    sys.stdout.flush()


class Progress:
    """Prints what the recorder (the listener before this one) has been handed."""

    def on_frame(self, frame) -> None:
        say(f"F {frame.index}")

    def on_point(self, *args) -> None: ...
    def on_feedback(self, event) -> None: ...

    def on_end(self, trajectory) -> None:
        say(f"E {len(trajectory)} {trajectory.status}")


class PacedParticipant(SimulatedParticipant):
    """A simulated participant who plays the second condition's rounds in real time."""

    def play_round(self, request):
        condition, config = request.condition, request.config
        if condition.id != self.paced:
            return super().play_round(request)
        from study.game.match import play_match
        from study.game.players import make_player

        say(f"P {condition.id}")
        seed = self.round_seed(condition.id, request.round_index, config.seed or 0)
        skill = dataclasses.replace(self.skill, seed=seed)
        human = make_player(condition.strategy or self.strategy, config=skill)
        return play_match(request.haru, human, config=config, listeners=(*request.listeners, Progress()))

    def answer_section(self, request):
        def acknowledged(item: str, value: int) -> None:
            request.commit(item, value)
            say(f"A {request.condition} {item} {value}")

        super().answer_section(dataclasses.replace(request, commit=acknowledged))


def main() -> None:
    db, protocol_path, seed = sys.argv[1], sys.argv[2], int(sys.argv[3])
    protocol = load_protocol(protocol_path)
    conn = open_db(db)
    agents = load_agents(protocol)
    if session_rows.session_for(conn, "SIM01") is None:
        person = PacedParticipant(protocol, seed)
        session = register(conn, protocol, person, "SIM01", seed=seed, agents=agents)
    else:
        session, protocol = open_session(conn, "SIM01")  # marks the dead station's round interrupted
        person = PacedParticipant(protocol, session.seed)
    person.paced = session.order[1]
    try:
        SessionRunner(conn, session, protocol, person, agents).run()
    except SessionPaused as exc:
        print(f"haru: paused: {exc}", file=sys.stderr)
        sys.exit(3)
    say("done")


if __name__ == "__main__":
    main()
