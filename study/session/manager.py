"""The session manager: a protocol as a list of steps, each stored the moment it is done.

``plan(protocol, order)`` lists the steps (briefing; per condition its introduction,
its rounds and its questionnaire sections; debriefing). ``registration.register`` confirms consent,
asks the demographics and starts a session with an order from the counterbalancing.
``SessionRunner.run`` does every step not yet stored, so resuming is just running
again: a questionnaire goes on at its first unanswered item (answers are committed
one by one), and a round that was cut is played again (the cut one stays
``interrupted``); one that stalled (no progress) stays ``stalled`` and is played again
or left behind. Who sits in front of it is a ``Frontend``: the terminal console for
a person, a simulated participant for ``haru simulate``; both go through this code.
"""

from __future__ import annotations

import contextlib
import shlex
import sqlite3
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any, Literal
from typing import Protocol as TypingProtocol

from study.definition.instrument import Instrument, Section
from study.definition.protocol import (
    TAUGHT,
    Condition,
    Demographic,
    Protocol,
)
from study.store.schema import MODEL_KINDS as _MODEL_KINDS
from study.store.schema import PARTICIPANT

__all__ = [
    "Step",
    "Session",
    "Agent",
    "Frontend",
    "SessionPaused",
    "SessionAbandoned",
    "plan",
    "SessionRunner",
    "agent_records",
    "registered_agents",
    "STALLED",
    "RESTORE",
    "stall_description",
    "label_status",
    "watch_opponent",
]

RESTORE = "restore the file the session started with"
STALLED = " stalled: "  # marks the description ``replay_interrupted`` gets for a stalled round


class SessionPaused(ValueError):
    """The session stopped on purpose (or its input closed); it can be resumed."""


class SessionAbandoned(ValueError):
    """The participant withdrew; the session's order goes back to the counterbalancing."""


@dataclass(frozen=True, slots=True)
class Step:
    """One stored step of a session; ``key`` is what the store keeps."""

    key: str
    kind: Literal["briefing", "intro", "round", "questionnaire", "debriefing"]
    position: int = -1  # index of the condition in the session's order
    condition: str = ""
    round_index: int = 0  # 1-based within the condition
    section: str = ""

    def describe(self, protocol: Protocol) -> str:
        """A neutral description for the console (never the condition id)."""
        label = protocol.label(self.position) if self.position >= 0 else ""
        if self.kind == "round":
            return f"round {self.round_index} of {protocol.rounds(self.condition)} with {label}"
        if self.kind == "questionnaire":
            return f"questionnaire part '{self.section}' for {label}"
        if self.kind == "intro":
            return f"introduction of {label}"
        return self.kind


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


def agent_records(agents: dict[str, Agent]) -> dict[str, dict[str, str | None]]:
    """What the store keeps of each condition's loaded agent at registration: its path and sha256."""
    return {cid: {"path": a.path or a.spec, "sha256": a.sha256} for cid, a in sorted(agents.items())}


def registered_agents(conn: sqlite3.Connection, session_id: int) -> dict[str, dict[str, Any]] | None:
    """``{condition: {"path", "sha256"}}`` stored when the session was registered; None if not stored."""
    from study.store import read

    return read.agents_for(conn, session_id)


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

    def play_round(
        self,
        haru: Any,
        *,
        config: Any,
        listeners: tuple,
        caption: str,
        condition: Condition,
        round_index: int,
    ) -> Any:
        """Play one round against ``haru`` at once; the trajectory, or None if it was cut.

        In a teaching session it also gets ``status`` (a callable giving the line the window
        shows of where the participant is: labels given, round), ``feedback`` (whether P/N
        label this round) and, for a watch round, ``opponent``: the player of the right paddle,
        whom Haru plays while the person watches.
        """

    def replay_interrupted(self, description: str) -> bool:
        """A round was cut: True to play it again now, False to pause (a stalled round: to go on)."""

    def answer_section(
        self,
        instrument: Instrument,
        section: Section,
        *,
        label: str,
        condition: str,
        answers: dict[str, int],
        commit: Callable[[str, int], None],
    ) -> None:
        """Answer a section's items, calling ``commit(item, value)`` for every answer given."""


class LabelCounter:
    """A match listener counting the P/N labels of a round, on top of those stored before it."""

    def __init__(self, before: int = 0) -> None:
        self.count = int(before)

    def on_frame(self, frame: Any) -> None:
        pass

    def on_point(self, scorer: str, score_left: int, score_right: int) -> None:
        pass

    def on_feedback(self, event: Any) -> None:
        self.count += 1

    def on_end(self, trajectory: Any) -> None:
        pass


def plan(protocol: Protocol, order: tuple[str, ...] | list[str]) -> list[Step]:
    """All steps of a session with this condition order.

    A watch condition's rounds take turns with those of the teach condition before it (its
    introduction comes after the teach condition's): teach 1, watch 1, teach 2, watch 2, ...
    """
    steps = [Step("briefing", "briefing")]
    for k, cid in enumerate(order):
        stem = f"{k + 1}:{cid}"
        intro = Step(f"{stem}:intro", "intro", k, cid)
        rounds = [Step(f"{stem}:round:{r}", "round", k, cid, r) for r in range(1, protocol.rounds(cid) + 1)]
        if protocol.condition(cid).role == "watch":  # take turns with the teach condition before it
            teach = [s for s in steps if s.position == k - 1]
            steps.insert(steps.index(teach[0]) + 1, intro)
            for taught, watched in zip([s for s in teach if s.kind == "round"], rounds, strict=True):
                steps.insert(steps.index(taught) + 1, watched)
        else:
            steps += [intro, *rounds]
        if protocol.instrument is not None:
            for section in protocol.instrument.sections:
                steps.append(
                    Step(f"{stem}:questionnaire:{section.id}", "questionnaire", k, cid, 0, section.id)
                )
    steps.append(Step("debriefing", "debriefing"))
    return steps


def label_status(given: int, need: int) -> str:
    """The status lines' label count and what it counts towards (H(s') trains at ``need``)."""
    if given < need:
        return f"your labels: {given} | ({need} teach Haru how you judge)"
    return f"your labels: {given} | (Haru has learned how you judge)"


def watch_opponent(spec: str, seed: int) -> Any:
    """The scripted player Haru plays in a watch round, its own game from ``seed``: every watch
    round has its own serve timing, slips and aim, so two rounds are never one replayed rally."""
    import numpy as np

    from study.game.players import ScriptedConfig, make_player

    rng = np.random.default_rng([seed, 30])
    config = ScriptedConfig(
        seed=seed, serve_frames=int(rng.integers(15, 61)), aim_sd=float(rng.uniform(1, 4))
    )
    return make_player(spec, seed=seed, config=config)


def stall_description(where: str, trajectory: Any, fps: float = 60.0) -> str:
    """One line on why a round stalled, e.g. 'round 2 of 2 with Haru B stalled: no serve for 10 s'."""
    import numpy as np

    scores = np.stack([trajectory.score_left, trajectory.score_right])
    points = np.flatnonzero((np.diff(scores, axis=1) != 0).any(axis=0)) + 1
    last = int(points[-1]) if len(points) else 0
    served = any(s.frame > last for s in getattr(trajectory, "serves", ()))
    what = "serve" if len(points) and not served else "point"
    seconds = round((len(trajectory) - last) / fps)
    span = f"{seconds // 60} min" if seconds >= 60 and seconds % 60 == 0 else f"{seconds} s"
    return f"{where}{STALLED}no {what} for {span}"


class SessionRunner:
    """Runs the steps of one session that are not stored yet."""

    def __init__(
        self,
        conn: sqlite3.Connection,
        session: Session,
        protocol: Protocol,
        frontend: Frontend,
        agents: dict[str, Agent],
    ) -> None:
        missing = [c for c in session.order if c not in agents]
        if missing:
            raise ValueError(f"no agent loaded for condition(s) {missing}")
        self.conn = conn
        self.session = session
        self.protocol = protocol
        self.frontend = frontend
        self.agents = agents
        self.steps = plan(protocol, session.order)
        self.teaching = None
        if protocol.teaches:
            from study.session.teaching import LiveTeaching
            from study.store.db import db_path

            self.teaching = LiveTeaching(conn, session, protocol, db_path(conn))
        self._check_models()

    def _check_models(self) -> None:
        """Refuse agents whose sha256 is not the one registered, or the one the session's rounds played."""
        from study.game.model_file import check_sha256
        from study.store.lookups import round_models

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
        from study.store import read

        done = set(read.session_steps(self.conn, self.session.id))
        return [s for s in self.steps if s.key not in done]

    def run(self) -> None:
        """Do every remaining step; the session ends ``complete``, ``paused`` or ``abandoned``."""
        from study.store import records
        from study.store.db import StoreError, busy_timeout, db_path

        step: Step | None = None
        who = self.session.participant
        resume = f"haru session resume {who} --db {shlex.quote(db_path(self.conn))}"
        try:
            records.set_session_status(self.conn, self.session.id, "running")
            if self.teaching is not None:  # its imports are done by the time the first round ends
                self.teaching.prepare(self.remaining())
            for step in self.remaining():
                self._do(step)
            records.set_session_status(self.conn, self.session.id, "complete")
        except SessionAbandoned:
            records.set_session_status(self.conn, self.session.id, "abandoned")
            raise
        except (SessionPaused, KeyboardInterrupt, EOFError) as exc:
            records.set_session_status(self.conn, self.session.id, "paused")
            where = step.describe(self.protocol) if step is not None else "the start"
            why = str(exc) if isinstance(exc, SessionPaused) and str(exc) else "paused"
            raise SessionPaused(
                f"{why}: {who}'s session stopped at {where}; everything so far is saved. "
                f"Continue with: {resume}"
            ) from None
        except StoreError as exc:  # the store refused a write (locked, disk full, read-only)
            # A lock was waited for once already; that write may be refused too (resume needs no mark).
            with busy_timeout(self.conn, 1.0), contextlib.suppress(StoreError):
                records.set_session_status(self.conn, self.session.id, "paused")
            where = step.describe(self.protocol) if step is not None else "the start"
            raise SessionPaused(
                f"{exc}; {who}'s session is paused at {where}; nothing acknowledged was lost; "
                f"continue it with: {resume}"
            ) from exc
        except BaseException:
            try:
                records.set_session_status(self.conn, self.session.id, "paused")
            finally:
                raise
        finally:
            if self.teaching is not None:
                self.teaching.close()

    def _do(self, step: Step) -> None:
        from study.store import records

        p = self.protocol
        if step.kind == "briefing":
            self.frontend.show("Welcome", p.fill(p.briefing))
        elif step.kind == "debriefing":
            self.frontend.show("Thank you", p.fill(p.debriefing))
        elif step.kind == "intro":
            self.frontend.show(p.label(step.position), self._intro(step))
        elif step.kind == "round":
            self._round(step)
        else:
            self._questionnaire(step)
        records.log_step(self.conn, self.session.id, step.key)

    def _intro(self, step: Step) -> str:
        """A condition's introduction; a watch condition's says the person watches and judges.

        Before a test condition the teaching ends (the learner saves its last version), and the
        introduction ends with what Haru learned from: the labels, and whether H(s') was trained.
        """
        p = self.protocol
        cond = p.condition(step.condition)
        label, rounds = p.label(step.position), p.rounds(step.condition)
        briefing = p.watch_briefing if cond.role == "watch" else p.condition_briefing
        text = p.fill(briefing, label=label, rounds=rounds, seconds=cond.seconds)
        if cond.instruction:
            text = p.fill(cond.instruction, label=label, rounds=rounds).rstrip() + "\n\n" + text
        if cond.role == "test" and self.teaching is not None:
            text = text.rstrip() + "\n\n" + self.teaching.finish_summary()
        return text

    def _round_seed(self, step: Step) -> int:
        return (self.session.seed * 7919 + step.position * 101 + step.round_index) % (2**31)

    def _round(self, step: Step) -> None:
        from study.game.match import MatchConfig
        from study.store import records

        condition = self.protocol.condition(step.condition)
        config = MatchConfig(points=self.protocol.points, paced=True, seed=self._round_seed(step))
        timed = condition.role == "watch" and condition.seconds is not None
        if timed:  # Haru plays for the set time, game after game if the ROM ends one at 21 points
            config = replace(config, max_frames=int(condition.seconds * config.fps), play_on=True)
        label = self.protocol.label(step.position)
        caption = f"{label} - round {step.round_index} of {self.protocol.rounds(step.condition)}"
        while True:
            # Readiness is asked before the round is stored: pausing at that prompt leaves no
            # empty interrupted round behind.
            self.frontend.ready(caption)
            agent, extra = self.agents[step.condition], {}
            if self.teaching is not None and condition.role != "play":
                agent, extra = self._taught(condition, step)
            round_id = records.start_round(
                self.conn,
                session_id=self.session.id,
                condition=step.condition,
                round_index=step.round_index,
                model_id=self._model_id(agent),
                model_sha256=agent.sha256,
                agent=agent.spec,
                opponent=condition.opponent or PARTICIPANT,
            )
            # Headless simulated rounds run far faster than real time: commit in larger batches.
            batch = 600 if self.frontend.simulated else 30
            recorder = records.RoundRecorder(self.conn, round_id, flush_frames=batch)
            trajectory = None
            try:
                trajectory = self.frontend.play_round(
                    agent.player,
                    config=config,
                    listeners=(recorder, *extra.pop("listeners", ())),
                    caption=caption,
                    condition=condition,
                    round_index=step.round_index,
                    **extra,
                )
            finally:
                stored = self._close_round(round_id, recorder)
            if trajectory is not None and (
                not trajectory.interrupted or (timed and trajectory.status == "capped")
            ):
                return
            if stored == "stalled" and trajectory is not None:
                where = stall_description(step.describe(self.protocol), trajectory, config.fps)
                if not self.frontend.replay_interrupted(where):
                    return  # go on: the round stays stalled
            elif not self.frontend.replay_interrupted(step.describe(self.protocol)):
                raise SessionPaused("the round was cut")

    def _taught(self, condition: Condition, step: Step) -> tuple[Agent, dict[str, Any]]:
        """Haru and the round's teaching extras for a teach, watch or test round.

        Teach: the condition's own agent, the person demonstrates (no labels), the learner runs.
        Watch: the newest taught version plays ``condition.opponent`` (seeded by the round); the
        person labels it. Test: the learner's last version, learning stopped, no labels. The
        window's status line says where the teaching is (labels given and what they count
        towards, round, version).
        """
        assert self.teaching is not None
        rounds = self.protocol.rounds(step.condition)
        if condition.role == "teach":
            self.teaching.start()
            agent = self.agents[step.condition]
        else:
            player, sha256, path = self.teaching.haru(condition.role)
            agent = Agent(player, TAUGHT, sha256, path)
        stand_in = condition.role != "teach" and agent.sha256 is None  # said on screen, flagged by db check
        warning = "NO TAUGHT VERSION: Haru plays at random | " if stand_in else ""

        def failed() -> str:
            return "LEARNER FAILED (see the console) | " if self.teaching.error() else ""

        if condition.role == "test":
            said = {"status": lambda: (failed() + warning).removesuffix(" | ")} if stand_in else {}
            return agent, {"feedback": False, **said}
        counter = LabelCounter(self.teaching.labels())
        need = self.teaching.teaching.threshold
        version = self.teaching.version_of(agent.sha256) if condition.role == "watch" else None

        def status() -> str:
            return (
                failed()
                + warning
                + label_status(counter.count, need)
                + f" | round {step.round_index} of {rounds}"
                + (f" | Haru version {version}" if version is not None else " | you show Haru how")
            )

        extra: dict[str, Any] = {"status": status, "feedback": condition.role == "watch"}
        if condition.role == "watch":
            assert condition.opponent is not None  # the protocol's rule
            extra.update(
                opponent=watch_opponent(condition.opponent, self._round_seed(step)), listeners=(counter,)
            )
        return agent, extra

    def _close_round(self, round_id: int, recorder: Any) -> str:
        """Mark a round that did not end properly interrupted, never left running; its stored status."""
        from study.store import records
        from study.store.lookups import round_state

        row = round_state(self.conn, round_id)
        assert row is not None  # the round was stored by ``_round`` just before
        if row["status"] == "running":
            close = getattr(recorder, "close", None)  # a recorder whose match never ran: stop its writer
            if close is not None:
                close()
            records.finish_round(
                self.conn,
                round_id,
                score_left=row["score_left"] or 0,
                score_right=row["score_right"] or 0,
                status="interrupted",
            )
            return "interrupted"
        return str(row["status"])

    def _model_id(self, agent: Agent) -> int | None:
        """The store's id of the agent's model file (recorded on first use); None for scripted agents."""
        if agent.sha256 is None:
            return None
        from study.store import records
        from study.store.lookups import model_id_for

        known = model_id_for(self.conn, agent.sha256)
        if known is not None:
            return known
        meta = dict(getattr(agent.player, "meta", {}) or {})
        kind = next((str(meta[k]) for k in ("kind", "method") if str(meta.get(k, "")) in _MODEL_KINDS), "ppo")
        return records.add_model(
            self.conn,
            kind=kind,
            path=agent.path or agent.spec,  # relative, as stored with the session
            sha256=agent.sha256,
            config=meta.get("config", {}),
            data=meta.get("data", {}),
            metrics=meta.get("metrics", {}),
        )

    def _questionnaire(self, step: Step) -> None:
        from study.store import read, records

        instrument = self.protocol.instrument
        assert instrument is not None  # plan() only makes questionnaire steps when there is one
        section = next(s for s in instrument.sections if s.id == step.section)
        ids = {i.id for i in section.items}

        def stored() -> dict[str, int]:
            return {
                item: value
                for (cond, item), value in read.answers_for(self.conn, self.session.id).items()
                if cond == step.condition and item in ids
            }

        def commit(item: str, value: int) -> None:
            if item not in ids:
                raise ValueError(f"item {item!r} is not in section {section.id}")
            if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= instrument.points:
                raise ValueError(f"answer {value!r} to {item} is not a whole number 1..{instrument.points}")
            records.record_answer(
                self.conn,
                session_id=self.session.id,
                condition=step.condition,
                instrument=instrument.id,
                item=item,
                value=value,
            )

        self.frontend.answer_section(
            instrument,
            section,
            label=self.protocol.label(step.position),
            condition=step.condition,
            answers=stored(),
            commit=commit,
        )
        missing = [i.id for i in section.items if i.id not in stored()]
        if missing:
            raise SessionPaused(f"items {missing} of part '{section.id}' are unanswered")
