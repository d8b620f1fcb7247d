"""What a session is made of and who takes part in it: the records and the ``Frontend`` contract.

``Session`` and ``Agent`` are what the runner works on; ``Frontend`` is whoever sits in
front of it (``study.session.console.Console`` for a person,
``study.session.simulate.SimulatedParticipant`` for ``haru simulate``), and
``RoundOptions`` is what a round asks of the frontend beyond playing. A frontend raises
``SessionPaused`` or ``SessionAbandoned`` to stop the session.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any
from typing import Protocol as TypingProtocol

from study.definition.instrument import Instrument, Section
from study.definition.protocol import Condition, Demographic

__all__ = [
    "Session",
    "Agent",
    "RoundOptions",
    "PLAIN_ROUND",
    "RoundRequest",
    "SectionRequest",
    "Frontend",
    "SessionPaused",
    "SessionAbandoned",
    "STALLED",
    "RESTORE",
]

RESTORE = "restore the file the session started with"
STALLED = " stalled: "  # marks the description ``replay_interrupted`` gets for a stalled round


class SessionPaused(ValueError):
    """The session stopped on purpose (or its input closed); it can be resumed."""


class SessionAbandoned(ValueError):
    """The participant withdrew; the session's order goes back to the counterbalancing."""


@dataclass(frozen=True, slots=True)
class Session:
    """A stored session."""

    id: int
    participant: str
    order: tuple[str, ...]
    seed: int
    simulated: bool
    protocol_id: int | None


@dataclass(frozen=True, slots=True)
class Agent:
    """Haru's player for one condition, with what identifies it in the data.

    ``spec`` is the protocol's agent as written (kept in the rounds' data); ``path`` is what
    was loaded, as stored with the session: the model file's path relative to the folder the
    protocol names its models from (``protocol.portable_agent``), or the scripted player's name.
    """

    player: Any
    spec: str
    sha256: str | None
    path: str = ""


@dataclass(frozen=True, slots=True)
class RoundOptions:
    """What a round asks of the frontend beyond playing Haru (a teaching session's rounds).

    ``status``: a callable giving the line the window shows of where the participant is
    (labels given, round), or None for no line. ``feedback``: whether P/N label this round
    (None: the protocol's ``feedback``). ``opponent``: in a watch round, the player of the
    right paddle, whom Haru plays while the person watches (None: the person plays).
    """

    status: Callable[[], str] | None = None
    feedback: bool | None = None
    opponent: Any = None


PLAIN_ROUND = RoundOptions()  # a round of a session without teaching


@dataclass(frozen=True, slots=True)
class RoundRequest:
    """One round for a frontend to play against ``haru``: the match ``config``, the ``listeners``
    that get its events (the first one records the round), the window's ``caption``, where it
    stands in the session (``condition``, ``round_index``) and its ``options``."""

    haru: Any
    config: Any
    listeners: tuple
    caption: str
    condition: Condition
    round_index: int
    options: RoundOptions = PLAIN_ROUND


@dataclass(frozen=True, slots=True)
class SectionRequest:
    """One questionnaire section to answer: ``label`` names Haru in its text, ``answers`` are those
    already stored (a resumed session), and ``commit(item, value)`` stores each answer given."""

    instrument: Instrument
    section: Section
    label: str
    condition: str
    answers: dict[str, int]
    commit: Callable[[str, int], None]


class Frontend(TypingProtocol):
    """Whoever takes part: the terminal console (a person) or a simulated participant."""

    simulated: bool

    def show(self, title: str, text: str) -> None:
        """Show a participant-facing screen and wait until it has been read."""

    def consent(self, text: str) -> bool:
        """Show the consent text; True when consent is given."""

    def demographics(self, fields: tuple[Demographic, ...]) -> dict[str, Any]:
        """Answers to the protocol's demographic questions."""

    def ready(self, caption: str) -> None:
        """Wait until the participant is ready for the round ``caption`` (before anything is stored)."""

    def play_round(self, request: RoundRequest) -> Any:
        """Play the round at once, as its options say; the trajectory, or None if it was cut."""

    def replay_interrupted(self, description: str) -> bool:
        """A round was cut: True to play it again now, False to pause (a stalled round: to go on)."""

    def answer_section(self, request: SectionRequest) -> None:
        """Answer the section's items, calling ``request.commit(item, value)`` for every answer given."""
