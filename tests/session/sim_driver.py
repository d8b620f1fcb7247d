"""A child process for the kill tests: one simulated session that SIGKILLs itself at a chosen point.

    python sim_driver.py DB PROTOCOL SEED KILL_AT
KILL_AT: ``briefing`` (while the briefing is shown), ``round`` (frame 60 of the first
round), ``answers:N`` (after the N-th answer committed), ``debriefing``, ``never``.
"""

from __future__ import annotations

import dataclasses
import os
import signal
import sys

from study.definition.protocol import load_protocol, search_roots
from study.session.manager import SessionRunner
from study.session.registration import load_agents, register
from study.session.simulate import SimulatedParticipant
from study.store.db import open_db


def die() -> None:
    os.kill(os.getpid(), signal.SIGKILL)


class KillAt:
    """A frame listener that kills the process at frame ``frame``."""

    def __init__(self, frame: int) -> None:
        self.frame = frame

    def on_frame(self, frame) -> None:
        if frame.index == self.frame:
            die()

    def on_point(self, *args) -> None: ...
    def on_feedback(self, event) -> None: ...
    def on_end(self, trajectory) -> None: ...


class Doomed(SimulatedParticipant):
    """A simulated participant whose process is killed at ``kill_at``."""

    def __init__(self, protocol, seed: int, kill_at: str) -> None:
        super().__init__(protocol, seed)
        self.kill_at = kill_at
        self.answers_given = 0

    def show(self, title: str, text: str) -> None:
        if (self.kill_at == "briefing" and title == "Welcome") or (
            self.kill_at == "debriefing" and title == "Thank you"
        ):
            die()

    def play_round(self, request):
        if self.kill_at == "round":
            request = dataclasses.replace(request, listeners=(*request.listeners, KillAt(60)))
        return super().play_round(request)

    def answer_section(self, request):
        def counted(item: str, value: int) -> None:
            request.commit(item, value)
            self.answers_given += 1
            if self.kill_at == f"answers:{self.answers_given}":
                die()

        super().answer_section(dataclasses.replace(request, commit=counted))


def main() -> None:
    db, protocol_path, seed, kill_at = sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4]
    protocol = load_protocol(protocol_path)
    conn = open_db(db)
    person = Doomed(protocol, seed, kill_at)
    agents = load_agents(protocol, search_roots(protocol_path), protocol_path)
    session = register(conn, protocol, person, "SIM01", seed=seed, agents=agents)
    SessionRunner(conn, session, protocol, person, agents).run()


if __name__ == "__main__":
    main()
