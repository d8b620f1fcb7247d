"""The session manager: a protocol as a page sequence, each step stored the moment it is done.

``plan(protocol, order)`` lays the pages of ``PAGE_SEQUENCE`` out into a session's steps
(briefing; per condition its introduction, its rounds and its questionnaire sections;
debriefing), each page deciding when it shows (``study.session.pages``).
``registration.register`` confirms consent, asks the demographics and starts a session with
an order from the counterbalancing. ``SessionRunner.run`` runs the page of every step not
yet stored, so resuming is just running again: a questionnaire goes on at its first
unanswered item (answers are committed one by one), and a round that was cut is played again
(the cut one stays ``interrupted``); one that stalled (no progress) stays ``stalled`` and is
played again or left behind (``study.session.rounds``). Who sits in front of it is a
``Frontend``: the terminal console for a person, a simulated participant for
``haru simulate``; both go through this code.

A new kind of step is a ``pages.Page`` subclass put into ``PAGE_SEQUENCE``; what a
condition's role means is its row of ``study.definition.roles.ROLES``. The session's names
(``Step``, ``Session``, ``Agent``, ``Frontend``, ``RoundOptions``, the exceptions) are named
here too, from their homes.
"""

from __future__ import annotations

import contextlib
import shlex
import sqlite3
from typing import Any

from study.definition.protocol import TAUGHT, Protocol
from study.game.model_file import check_sha256
from study.session.contract import (
    PLAIN_ROUND,
    RESTORE,
    STALLED,
    Agent,
    Frontend,
    RoundOptions,
    Session,
    SessionAbandoned,
    SessionPaused,
)
from study.session.pages import Briefing, Context, Debriefing, Intro, PageSequence, QuestionnairePart, Step
from study.session.rounds import LabelCounter, Round, label_status, stall_description, watch_opponent
from study.session.teaching import LiveTeaching
from study.store import session_rows
from study.store.db import StoreError, busy_timeout, db_path
from study.store.round_rows import round_models

__all__ = [
    "Step",
    "Session",
    "Agent",
    "Frontend",
    "RoundOptions",
    "PLAIN_ROUND",
    "SessionPaused",
    "SessionAbandoned",
    "PAGE_SEQUENCE",
    "plan",
    "SessionRunner",
    "agent_records",
    "registered_agents",
    "STALLED",
    "RESTORE",
    "LabelCounter",
    "stall_description",
    "label_status",
    "watch_opponent",
]


def agent_records(agents: dict[str, Agent]) -> dict[str, dict[str, str | None]]:
    """What the store keeps of each condition's loaded agent at registration: its path and sha256."""
    return {cid: {"path": a.path or a.spec, "sha256": a.sha256} for cid, a in sorted(agents.items())}


def registered_agents(conn: sqlite3.Connection, session_id: int) -> dict[str, dict[str, Any]] | None:
    """``{condition: {"path", "sha256"}}`` stored when the session was registered; None if not stored."""
    return session_rows.agents_for(conn, session_id)


PAGE_SEQUENCE = PageSequence(
    start=(Briefing(),),
    per_condition=(Intro(), Round(), QuestionnairePart()),
    end=(Debriefing(),),
)


def plan(protocol: Protocol, order: tuple[str, ...] | list[str]) -> list[Step]:
    """All steps of a session with this condition order (``PAGE_SEQUENCE.plan``)."""
    return PAGE_SEQUENCE.plan(protocol, order)


class SessionRunner:
    """Runs the steps of one session that are not stored yet.

    ``pages`` is the session's page sequence (``PAGE_SEQUENCE`` unless a study adds its own).
    """

    def __init__(
        self,
        conn: sqlite3.Connection,
        session: Session,
        protocol: Protocol,
        frontend: Frontend,
        agents: dict[str, Agent],
        *,
        pages: PageSequence = PAGE_SEQUENCE,
    ) -> None:
        missing = [c for c in session.order if c not in agents]
        if missing:
            raise ValueError(f"no agent loaded for condition(s) {missing}")
        self.conn = conn
        self.session = session
        self.protocol = protocol
        self.frontend = frontend
        self.agents = agents
        self.steps = pages.plan(protocol, session.order)
        self.teaching = LiveTeaching(conn, session, protocol, db_path(conn)) if protocol.teaches else None
        self.context = Context(conn, session, protocol, frontend, agents, self.teaching)
        self._check_models()

    def _check_models(self) -> None:
        """Refuse agents whose sha256 is not the one registered, or the one the session's rounds played."""
        for cid, stored in (registered_agents(self.conn, self.session.id) or {}).items():
            agent = self.agents.get(cid)
            if agent is not None and agent.spec != TAUGHT:
                name = f"condition '{cid}': the agent {agent.path or agent.spec}"
                check_sha256(
                    name, agent.sha256, stored.get("sha256"), since="the session was registered", fix=RESTORE
                )
        for condition, played in round_models(self.conn, self.session.id):
            agent = self.agents.get(condition)
            if agent is not None and agent.spec != TAUGHT:  # taught rounds play each newest version
                name = f"the model {agent.spec}"
                check_sha256(name, agent.sha256, played, since="this session began", fix=RESTORE)

    def remaining(self) -> list[Step]:
        """The steps not yet done, in order."""
        done = set(session_rows.session_steps(self.conn, self.session.id))
        return [s for s in self.steps if s.key not in done]

    def run(self) -> None:
        """Do every remaining step; the session ends ``complete``, ``paused`` or ``abandoned``."""
        step: Step | None = None
        who = self.session.participant
        resume = f"haru session resume {who} --db {shlex.quote(db_path(self.conn))}"
        try:
            session_rows.set_session_status(self.conn, self.session.id, "running")
            if self.teaching is not None:  # its imports are done by the time the first round ends
                self.teaching.prepare(self.remaining())
            for step in self.remaining():
                self._do(step)
            session_rows.set_session_status(self.conn, self.session.id, "complete")
        except SessionAbandoned:
            session_rows.set_session_status(self.conn, self.session.id, "abandoned")
            raise
        except (SessionPaused, KeyboardInterrupt, EOFError) as exc:
            session_rows.set_session_status(self.conn, self.session.id, "paused")
            where = step.describe(self.protocol) if step is not None else "the start"
            why = str(exc) if isinstance(exc, SessionPaused) and str(exc) else "paused"
            raise SessionPaused(
                f"{why}: {who}'s session stopped at {where}; everything so far is saved. "
                f"Continue with: {resume}"
            ) from None
        except StoreError as exc:  # the store refused a write (locked, disk full, read-only)
            # A lock was waited for once already; that write may be refused too (resume needs no mark).
            with busy_timeout(self.conn, 1.0), contextlib.suppress(StoreError):
                session_rows.set_session_status(self.conn, self.session.id, "paused")
            where = step.describe(self.protocol) if step is not None else "the start"
            raise SessionPaused(
                f"{exc}; {who}'s session is paused at {where}; nothing acknowledged was lost; "
                f"continue it with: {resume}"
            ) from exc
        except BaseException:
            try:
                session_rows.set_session_status(self.conn, self.session.id, "paused")
            finally:
                raise
        finally:
            if self.teaching is not None:
                self.teaching.close()

    def _do(self, step: Step) -> None:
        """Run the step's page, then store the step as done."""
        step.page.run(self.context, step)
        session_rows.log_step(self.conn, self.session.id, step.key)
