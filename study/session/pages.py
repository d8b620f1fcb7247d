"""The session as a page sequence, as oTree's ``page_sequence`` is: one ``Page`` per kind of step.

A page owns when it shows (``Page.steps``: its steps in a session's plan), what it shows
and what it stores (``Page.run``), and how the console names a step of its kind
(``Page.describe``). ``study.session.manager.plan`` lays the pages of
``manager.PAGE_SEQUENCE`` out into a session's ``Step`` list, and the runner runs each step's
page, then stores the step as done. The pages here are the screens and the questionnaire;
the rounds are ``study.session.rounds.Round``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar

from study.definition.protocol import Protocol
from study.session.contract import Agent, Frontend, SectionRequest, Session, SessionPaused
from study.session.teaching import LiveTeaching
from study.store import session_rows

__all__ = [
    "Step",
    "Context",
    "Page",
    "PageSequence",
    "Briefing",
    "Intro",
    "QuestionnairePart",
    "Debriefing",
    "stem",
]


@dataclass(frozen=True, slots=True)
class Step:
    """One stored step of a session; ``key`` is what the store keeps, ``page`` what runs it.

    ``kind`` is the page's kind (briefing, intro, round, questionnaire, debriefing);
    ``position`` the index of the condition in the session's order (-1: none), ``round_index``
    1-based within the condition, ``section`` a questionnaire section's id.
    """

    key: str
    kind: str
    position: int = -1
    condition: str = ""
    round_index: int = 0
    section: str = ""
    page: Page = field(kw_only=True, compare=False, repr=False)

    def describe(self, protocol: Protocol) -> str:
        """A neutral description for the console (never the condition id)."""
        return self.page.describe(self, protocol)


@dataclass(frozen=True, slots=True)
class Context:
    """What a page works with: the store, the session, its protocol, who takes part, the agents
    loaded for its conditions and, in a teaching session, the live teaching."""

    conn: Any
    session: Session
    protocol: Protocol
    frontend: Frontend
    agents: dict[str, Agent]
    teaching: LiveTeaching | None = None


def stem(position: int, condition: str) -> str:
    """The start of the keys of a condition's steps: ``'2:watching'`` for the second condition."""
    return f"{position + 1}:{condition}"


class Page:
    """A kind of session step. Subclass it, and put an instance into ``manager.PAGE_SEQUENCE``.

    - ``kind``: the name of its steps (``Step.kind``).
    - Where it goes in ``PAGE_SEQUENCE`` (a ``PageSequence``): in ``start`` or ``end`` it shows
      once (its ``steps`` get position -1 and no condition); in ``per_condition``, in every
      condition of the order.
    - ``takes_turns``: for a condition whose role takes turns (``Role.takes_turns``), True puts
      each of its steps right after the same-kind step of the condition before it (the two
      conditions' steps alternate); False puts them after the condition's other steps.
    - ``steps(protocol, position, condition)``: when it shows: its steps, in order (none: it
      does not show). By default one step keyed by ``kind``.
    - ``describe(step, protocol)``: a neutral name of the step for the console.
    - ``run(context, step)``: what it shows and what it stores. When it returns, the runner
      stores the step as done; it raises ``SessionPaused`` to stop with the step not done.
    """

    kind: ClassVar[str]
    takes_turns: ClassVar[bool] = False

    def step(
        self, key: str, position: int = -1, condition: str = "", round_index: int = 0, section: str = ""
    ) -> Step:
        """A step of this page."""
        return Step(key, self.kind, position, condition, round_index, section, page=self)

    def steps(self, protocol: Protocol, position: int = -1, condition: str = "") -> list[Step]:
        """The page's steps in a session (in the condition at ``position`` for a per-condition page)."""
        return [self.step(self.kind)]

    def describe(self, step: Step, protocol: Protocol) -> str:
        """A neutral description of ``step`` for the console (never the condition id)."""
        return self.kind

    def run(self, context: Context, step: Step) -> None:
        """Show the step and store what it got."""
        raise NotImplementedError


@dataclass(frozen=True, slots=True)
class PageSequence:
    """A session's pages in order: those shown once before the conditions, those shown in every
    condition of the order (in this order within it), and those shown once after them."""

    start: tuple[Page, ...]
    per_condition: tuple[Page, ...]
    end: tuple[Page, ...]

    def plan(self, protocol: Protocol, order: tuple[str, ...] | list[str]) -> list[Step]:
        """All steps of a session with this condition order.

        A condition whose role takes turns (watch) puts each step of a page that takes turns
        (its introduction, its rounds) right after the same-kind step of the condition before
        it (the teach condition): teach 1, watch 1, teach 2, watch 2, ...; its other steps (the
        questionnaire) come after its rounds.
        """
        steps = [s for page in self.start for s in page.steps(protocol)]
        for k, cid in enumerate(order):
            turns = protocol.condition(cid).rules.takes_turns
            for page in self.per_condition:
                mine = page.steps(protocol, k, cid)
                if not (turns and page.takes_turns):
                    steps += mine
                    continue
                before = [s for s in steps if s.position == k - 1 and s.kind == page.kind]
                for theirs, step in zip(before, mine, strict=True):
                    steps.insert(steps.index(theirs) + 1, step)
        return steps + [s for page in self.end for s in page.steps(protocol)]


class Briefing(Page):
    """The protocol's briefing, once at the start."""

    kind = "briefing"

    def run(self, context: Context, step: Step) -> None:
        p = context.protocol
        context.frontend.show("Welcome", p.fill(p.briefing))


class Debriefing(Page):
    """The protocol's debriefing, once at the end."""

    kind = "debriefing"

    def run(self, context: Context, step: Step) -> None:
        p = context.protocol
        context.frontend.show("Thank you", p.fill(p.debriefing))


class Intro(Page):
    """A condition's introduction: its instruction, then its role's briefing.

    A role with a ``frozen`` Haru (test) ends the teaching first (the learner saves its last
    version), and its introduction ends with what Haru learned from: the labels, and whether
    H(s') was trained.
    """

    kind = "intro"
    takes_turns = True

    def steps(self, protocol: Protocol, position: int = -1, condition: str = "") -> list[Step]:
        return [self.step(f"{stem(position, condition)}:intro", position, condition)]

    def describe(self, step: Step, protocol: Protocol) -> str:
        return f"introduction of {protocol.label(step.position)}"

    def run(self, context: Context, step: Step) -> None:
        context.frontend.show(context.protocol.label(step.position), self.text(context, step))

    @staticmethod
    def text(context: Context, step: Step) -> str:
        """The introduction's text."""
        p = context.protocol
        cond = p.condition(step.condition)
        label, rounds = p.label(step.position), p.rounds(step.condition)
        text = p.fill(getattr(p, cond.rules.briefing), label=label, rounds=rounds, seconds=cond.seconds)
        if cond.instruction:
            text = p.fill(cond.instruction, label=label, rounds=rounds).rstrip() + "\n\n" + text
        if cond.rules.frozen and context.teaching is not None:
            text = text.rstrip() + "\n\n" + context.teaching.finish_summary()
        return text


class QuestionnairePart(Page):
    """One section of the protocol's questionnaire after a condition; every answer stored as given.

    A part goes on at its first unanswered item; it raises ``SessionPaused`` when items are
    left unanswered.
    """

    kind = "questionnaire"

    def steps(self, protocol: Protocol, position: int = -1, condition: str = "") -> list[Step]:
        if protocol.instrument is None:
            return []
        key = f"{stem(position, condition)}:questionnaire"
        return [
            self.step(f"{key}:{s.id}", position, condition, 0, s.id) for s in protocol.instrument.sections
        ]

    def describe(self, step: Step, protocol: Protocol) -> str:
        return f"questionnaire part '{step.section}' for {protocol.label(step.position)}"

    def run(self, context: Context, step: Step) -> None:
        conn, session, instrument = context.conn, context.session, context.protocol.instrument
        assert instrument is not None  # steps() only makes questionnaire steps when there is one
        section = next(s for s in instrument.sections if s.id == step.section)
        ids = {i.id for i in section.items}

        def stored() -> dict[str, int]:
            return {
                item: value
                for (cond, item), value in session_rows.answers_for(conn, session.id).items()
                if cond == step.condition and item in ids
            }

        def commit(item: str, value: int) -> None:
            if item not in ids:
                raise ValueError(f"item {item!r} is not in section {section.id}")
            if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= instrument.points:
                raise ValueError(f"answer {value!r} to {item} is not a whole number 1..{instrument.points}")
            session_rows.record_answer(
                conn,
                session_id=session.id,
                condition=step.condition,
                instrument=instrument.id,
                item=item,
                value=value,
            )

        context.frontend.answer_section(
            SectionRequest(
                instrument,
                section,
                label=context.protocol.label(step.position),
                condition=step.condition,
                answers=stored(),
                commit=commit,
            )
        )
        missing = [i.id for i in section.items if i.id not in stored()]
        if missing:
            raise SessionPaused(f"items {missing} of part '{section.id}' are unanswered")
