"""Study protocols: YAML to a validated, frozen ``Protocol``.

A protocol names its conditions (each with Haru's agent as a player spec: ``s1``,
``s2``, ``random`` or a model .zip path relative to the repository root), the rounds
per condition, the points to win, the counterbalancing, the demographics asked, the
participant-facing texts, the questionnaire given after each condition and the
pattern of its participant ids (``participant_id_pattern``, by default 1 to 4 capital
letters then 1 to 4 digits, like P07). Texts the participant reads may use ``{haru}``
(the neutral label, "Haru A"), ``{rounds}``, ``{points}`` and, in a watch condition's
``watch_briefing``, ``{seconds}``; they are checked never to name a condition, a model or a
method. Demographics are refused on load when they are free text or ask for a name or
contact detail. A condition's ``role`` means what its row of ``study.definition.roles.ROLES``
says; the checks read its flags. The agents' names and paths are ``study.definition.agents``'s.
"""

from __future__ import annotations

import re
import warnings
from pathlib import Path
from typing import Any, Literal

import yaml
from pydantic import Field, ValidationInfo, field_validator, model_validator

from study.definition.agents import (
    SCRIPTED_AGENTS,
    TAUGHT,
    find_file,
    portable_agent,
    resolve_agent,
    search_roots,
)
from study.definition.ids import PARTICIPANT_ID_PATTERN
from study.definition.instrument import Instrument, load_instrument
from study.definition.roles import ROLES, Role, RoleName, roles_where
from study.definition.schema import SpecError, Strict, parse_yaml, read_yaml, validate

__all__ = [
    "Demographic",
    "Condition",
    "Counterbalance",
    "ResponseModel",
    "Protocol",
    "load_protocol",
    "protocol_from_text",
    "resolve_agent",
    "check_agents",
    "search_roots",
    "SCRIPTED_AGENTS",
    "TAUGHT",
    "Teaching",
    "portable_agent",
]

ID = r"^[a-z][a-z0-9_]*$"
# Prefixes that reveal a method wherever a word starts with them (imitat: imitated, imitation).
REVEALING = ("gailhf", "gail", "ppo", "imitat", "self-learn", "self learn", "self_learn", "reinforcement")
# What a participant_id_pattern must never accept: names and contact details.
NAME_LIKE_IDS = (
    "Jane", "JANE", "JohnSmith", "John_Smith", "Smith-John", "John Smith", "j.smith",
    "jane.doe@example.org", "01711234567", "+491711234567",
)  # fmt: skip
# A demographic whose id or prompt holds one of these words asks for a name or contact detail.
IDENTIFYING = re.compile(
    r"(?<![a-z])(names?|first ?name|last ?name|surname|full ?name|nick ?name|user ?name|initials"
    r"|e[- ]?mail|phone|telephone|mobile (?:number|phone)|address|reach you"
    r"|contact (?:details?|info\w*|number|data|you)"
    r"|post ?code|postal code|zip ?code|birthday|date of birth|birth ?date|dob|social security|ssn"
    r"|passport|signature)(?![a-z])"
)
CONTACT = re.compile(r"(?<![a-z])contacts?(?![a-z])")  # in ids only: "contact with robots" is a fair prompt


class Demographic(Strict):
    """One registration question; never a name or contact detail."""

    id: str = Field(pattern=ID)
    prompt: str = Field(min_length=1)
    kind: Literal["int", "choice", "text"] = "text"
    min: int | None = None
    max: int | None = None
    choices: tuple[str, ...] = ()
    optional: bool = False

    @model_validator(mode="after")
    def _consistent(self, info: ValidationInfo) -> Demographic:
        if not (info.context or {}).get("stored"):  # a stored protocol's demographics were asked already
            self._pseudonymous()
        if self.kind == "choice" and len(self.choices) < 2:
            raise ValueError(f"demographic {self.id!r} of kind choice needs at least two 'choices'")
        if self.kind != "choice" and self.choices:
            raise ValueError(f"demographic {self.id!r}: 'choices' only go with kind: choice")
        if self.min is not None and self.max is not None and self.min > self.max:
            raise ValueError(f"demographic {self.id!r}: min {self.min} is above max {self.max}")
        return self

    def _pseudonymous(self) -> None:
        """Refuse a question that asks for a name or contact detail, or takes free text."""
        words = self.id.replace("_", " ")
        found = IDENTIFYING.search(words) or CONTACT.search(words) or IDENTIFYING.search(self.prompt.lower())
        if found:
            word = found.group(0)
            raise ValueError(
                f"demographic {self.id!r} asks for a name or contact detail ({word!r}); the study stores "
                "pseudonymous data only: remove it from the protocol's demographics"
            )
        if self.kind == "text":
            raise ValueError(
                f"demographic {self.id!r} takes free text (kind: text, the default), which can identify "
                "a participant: make it kind: int (with min and max) or kind: choice (with choices)"
            )


class Condition(Strict):
    """One experimental condition: which Haru plays. Its id stays in the data only."""

    id: str = Field(pattern=ID)
    agent: str = Field(min_length=1, description="s1, s2, random, a model .zip path, or taught")
    note: str = Field(default="", description="for the researcher; never shown to participants")
    label: str = Field(default="", description="its name in the report, never shown to participants")
    short: str = Field(default="", description="its name on a figure's axis (default: the label)")
    instruction: str = Field(default="", description="shown to the participant before this condition")
    strategy: Literal["s1", "s2"] | None = Field(
        default=None, description="what simulated participants play here (default: their own strategy)"
    )
    role: RoleName = Field(
        default="play",
        description="; ".join(f"{role.name}: {role.description}" for role in ROLES.values()),
    )
    rounds: int | None = Field(default=None, ge=1, le=20, description="default: rounds_per_condition")
    opponent: str | None = Field(
        default=None, description="watch rounds: the scripted player Haru plays (s1, s2, random)"
    )
    seconds: int | None = Field(
        default=None,
        ge=10,
        le=600,
        description="watch rounds: how long Haru plays while the person judges it; the round ends then "
        "(stored capped), not at the protocol's points (a game over at 21 points starts another)",
    )

    @property
    def rules(self) -> Role:
        """What the condition's role means (its row of ``study.definition.roles.ROLES``)."""
        return ROLES[self.role]


class Teaching(Strict):
    """How Haru learns live in a teaching session: a learner process beside the game loop.

    The learner trains by ``method`` from the session's stored teach rounds and labels, in
    chunks of ``chunk`` steps, each saved as a new model version; Haru plays the newest one.
    It keeps pace with the data: each finished teach round grants ``round_steps`` steps and
    each label ``label_steps``; with the grant spent it waits for more, and it stops at the
    first test round. ``steps``, when set, caps the training (a warning says when the cap
    would end learning before the last teach round). The training envs play ``opponents``
    (scripted players) at ``frame_skip`` and ``points`` per episode, with ``n_envs`` envs in
    one process. Labels are raw feedback until ``threshold`` of them exist, then H(s')
    predicts them.
    """

    method: Literal["gailhf", "gail"] = "gailhf"
    steps: int | None = Field(default=None, ge=256, description="a cap on the steps trained (none: no cap)")
    round_steps: int = Field(default=60_000, ge=256, description="steps each finished teach round grants")
    label_steps: int = Field(default=200, ge=0, description="steps each label grants")
    chunk: int = Field(default=2048, ge=256)
    n_envs: int = Field(default=2, ge=1, le=8)
    opponents: tuple[str, ...] = Field(default=("s1", "s2"), min_length=1)
    frame_skip: int = Field(default=1, ge=1, le=16)
    points: int = Field(default=5, ge=1, le=21)
    threshold: int = Field(
        default=200, ge=1, description="labels before H(s') predicts them (200 in the paper)"
    )
    version_wait: float = Field(
        default=10.0, ge=0, le=60, description="seconds to wait for the final version before the test rounds"
    )

    @field_validator("opponents")
    @classmethod
    def _scripted(cls, opponents: tuple[str, ...]) -> tuple[str, ...]:
        unknown = [o for o in opponents if o not in SCRIPTED_AGENTS]
        if unknown:
            raise ValueError(f"teaching.opponents {unknown}: the training envs play {SCRIPTED_AGENTS}")
        return opponents


class Counterbalance(Strict):
    """How condition orders are assigned across participants."""

    scheme: Literal["permuted_blocks", "fixed"] = "permuted_blocks"
    seed: int = Field(ge=0)


class ResponseModel(Strict):
    """How simulated participants answer: base + own offset + condition effect + noise, rounded, clipped."""

    base: float = 4.0
    participant_sd: float = Field(default=0.6, ge=0)
    noise_sd: float = Field(default=0.8, ge=0)
    effects: dict[str, dict[str, float]] = Field(default_factory=dict)


class Protocol(Strict):
    """A whole study session, validated."""

    name: str = Field(pattern=ID)
    title: str = Field(min_length=1)
    version: int = Field(default=1, ge=1)
    conditions: tuple[Condition, ...] = Field(min_length=1)
    labels: tuple[str, ...] = ("Haru A", "Haru B", "Haru C", "Haru D")
    rounds_per_condition: int = Field(ge=1, le=20)
    points: int = Field(default=21, ge=1, le=21)
    feedback: bool = False
    counterbalance: Counterbalance
    demographics: tuple[Demographic, ...] = ()
    consent: str = Field(min_length=1)
    briefing: str = Field(min_length=1)
    condition_briefing: str = (
        "Next you will play {rounds} round(s) with {haru}. The first to {points} points wins."
    )
    watch_briefing: str = (
        "After each of your rounds you watch {haru} play a computer player for {seconds} seconds, "
        "{rounds} times in all. You do not play these rounds: judge what Haru does, P = good, N = bad."
    )
    debriefing: str = Field(min_length=1)
    instrument: Instrument | None = None
    teaching: Teaching | None = None
    simulation: ResponseModel = ResponseModel()
    participant_id_pattern: str = Field(
        default=PARTICIPANT_ID_PATTERN,
        description="regular expression every real participant id must match in full (never a name)",
    )

    @model_validator(mode="before")
    @classmethod
    def _load_instrument(cls, data: Any, info: ValidationInfo) -> Any:
        if isinstance(data, dict) and isinstance(data.get("instrument"), str):
            roots = (info.context or {}).get("roots", search_roots(None))
            path = find_file(data["instrument"], roots)
            if path is None:
                raise ValueError(
                    f"instrument file {data['instrument']} not found "
                    f"(looked in {', '.join(map(str, roots))}); "
                    "give a questionnaires/*.yaml path"
                )
            data = {**data, "instrument": load_instrument(path)}
        return data

    @field_validator("participant_id_pattern")
    @classmethod
    def _id_pattern(cls, pattern: str) -> str:
        try:
            compiled = re.compile(pattern)
        except re.error as exc:
            raise ValueError(
                f"{pattern!r} is not a regular expression ({exc}); write one such as {PARTICIPANT_ID_PATTERN}"
            ) from None
        accepted = [sample for sample in NAME_LIKE_IDS if compiled.fullmatch(sample)]
        if accepted:
            raise ValueError(
                f"{pattern!r} accepts {accepted[0]!r}, which looks like a name or contact; "
                f"make ids short codes such as P07 ({PARTICIPANT_ID_PATTERN})"
            )
        return pattern

    @field_validator("conditions")
    @classmethod
    def _unique_conditions(cls, conditions: tuple[Condition, ...]) -> tuple[Condition, ...]:
        ids = [c.id for c in conditions]
        if len(set(ids)) != len(ids):
            raise ValueError(f"condition ids {ids} repeat; give each condition its own id")
        return conditions

    @model_validator(mode="after")
    def _consistent(self) -> Protocol:
        if len(self.labels) < len(self.conditions) or len(set(self.labels)) != len(self.labels):
            raise ValueError(
                f"'labels' needs {len(self.conditions)} distinct neutral labels such as 'Haru A'"
            )
        ids = [d.id for d in self.demographics]
        if len(set(ids)) != len(ids):
            raise ValueError(f"demographic ids {ids} repeat; give each its own id")
        self._teaching_consistent()
        known = {c.id for c in self.conditions}
        for cond, items in self.simulation.effects.items():
            if cond not in known:
                raise ValueError(
                    f"simulation.effects names condition {cond!r}; conditions are {sorted(known)}"
                )
            if self.instrument is not None:
                unknown = sorted(set(items) - set(self.instrument.item_ids))
                if unknown:
                    raise ValueError(f"simulation.effects.{cond} names unknown item(s) {unknown}")
        for name, text in self.participant_texts():
            found = self._revealing(text)
            if found:
                raise ValueError(
                    f"participant-facing text '{name}' mentions {found!r}; participants may only see the "
                    "neutral labels ({haru}), never condition ids, models or methods"
                )
        return self

    def _teaching_consistent(self) -> None:
        """Taught agents, the roles (``ROLES``) and the teaching block come together."""
        for cond in self.conditions:
            if cond.rules.taught != (cond.agent == TAUGHT):
                raise ValueError(
                    f"condition {cond.id!r}: agent {TAUGHT!r} goes with role {roles_where('taught')} and "
                    f"back; it has agent {cond.agent!r} and role {cond.role!r}"
                )
            if (cond.opponent is not None) != cond.rules.opponent:
                raise ValueError(
                    f"condition {cond.id!r}: 'opponent' goes with role {roles_where('opponent')}, and "
                    f"{roles_where('opponent')} needs one"
                )
            if cond.opponent is not None and cond.opponent not in SCRIPTED_AGENTS:
                raise ValueError(
                    f"condition {cond.id!r}: opponent {cond.opponent!r} is not one of {SCRIPTED_AGENTS}"
                )
        live = [c.role for c in self.conditions if c.rules.live]
        if self.teaching is None and live:
            raise ValueError(f"{live[0]} conditions need a 'teaching' block: how Haru learns (method, steps)")
        if self.teaching is None:
            return
        self._teaching_order()
        self._cap_warning()

    def _teaching_order(self) -> None:
        """A teaching session's conditions: demonstrations first, turns taken, labels with feedback."""
        rules = [c.rules for c in self.conditions]
        if not any(r.demonstrates for r in rules):
            raise ValueError(
                f"a 'teaching' block needs at least one condition with role: {roles_where('demonstrates')}"
            )
        if self.counterbalance.scheme != "fixed":
            raise ValueError(
                "a teaching session's conditions come in their order: counterbalance scheme: fixed"
            )
        if any(r.labels for r in rules) and not self.feedback:
            raise ValueError(f"{roles_where('labels')} rounds take P/N labels: set feedback: true")
        for k, cond in enumerate(self.conditions):
            before = self.conditions[k - 1] if k else None
            if cond.rules.takes_turns and (
                before is None
                or not before.rules.demonstrates
                or self.rounds(before.id) != self.rounds(cond.id)
            ):
                raise ValueError(
                    f"{cond.role} condition {cond.id!r} goes right after a "
                    f"{roles_where('demonstrates')} condition with as many rounds (their rounds take turns)"
                )
        first_taught = next(k for k, r in enumerate(rules) if r.demonstrates)
        if any(r.frozen for r in rules[:first_taught]):
            raise ValueError(
                f"{roles_where('frozen')} conditions come after the {roles_where('demonstrates')} "
                "conditions they test"
            )
        for cond in self.conditions:
            if cond.seconds is not None and not cond.rules.timed:
                raise ValueError(
                    f"condition {cond.id!r}: 'seconds' goes with role {roles_where('timed')} (how long "
                    "Haru plays)"
                )

    def _cap_warning(self) -> None:
        """Warn when ``teaching.steps`` would end learning before the last teach round is learned from."""
        t = self.teaching
        assert t is not None
        teach_rounds = sum(self.rounds(c.id) for c in self.conditions if c.rules.demonstrates)
        needed = t.round_steps * teach_rounds  # the grant of the teach rounds, labels not counted
        if t.steps is not None and t.steps < needed:
            warnings.warn(
                f"teaching.steps {t.steps} ends learning before the last of the {teach_rounds} teach rounds "
                f"has its grant (round_steps {t.round_steps} each, {needed} in all): remove teaching.steps "
                f"(no cap) or set it to at least {needed}",
                UserWarning,
                stacklevel=2,
            )

    @property
    def teaches(self) -> bool:
        """True for a teaching session (Haru learns live)."""
        return self.teaching is not None

    def rounds(self, condition_id: str) -> int:
        """The rounds of a condition: its own ``rounds`` or the protocol's ``rounds_per_condition``."""
        return self.condition(condition_id).rounds or self.rounds_per_condition

    def participant_texts(self) -> list[tuple[str, str]]:
        """(field, text) of everything the participant reads."""
        texts = [("consent", self.consent), ("briefing", self.briefing)]
        texts += [("condition_briefing", self.condition_briefing), ("debriefing", self.debriefing)]
        for briefing in dict.fromkeys(c.rules.briefing for c in self.conditions):
            if briefing != "condition_briefing":
                texts.append((briefing, getattr(self, briefing)))
        texts += [(f"labels[{i}]", label) for i, label in enumerate(self.labels)]
        texts += [(f"conditions[{c.id}].instruction", c.instruction) for c in self.conditions]
        if self.instrument is not None:
            texts.append(("instrument.title", self.instrument.title))
            for section in self.instrument.sections:
                texts += [("instrument section " + section.id, section.title + " " + section.intro)]
                texts += [(f"instrument item {i.id}", f"{i.text} {i.low} {i.high}") for i in section.items]
        return texts

    def _revealing(self, text: str) -> str | None:
        """The first word of ``text`` that names a method, a condition id or a model file, or None.

        Method names (``REVEALING``) count as prefixes (imitated, imitation); condition ids and
        model file names only as whole words, and not when shorter than two characters, a word
        of every neutral label or a label itself (a model ``haru.zip`` does not forbid "Haru").
        """
        lower = text.lower()
        for word in REVEALING:
            if re.search(r"(?<![a-z0-9])" + re.escape(word), lower):
                return word
        neutral = set.intersection(*(set(re.findall(r"[a-z0-9]+", label.lower())) for label in self.labels))
        neutral |= {label.lower() for label in self.labels}  # labels go by position, never by condition
        names: set[str] = set()
        for cond in self.conditions:
            names.add(cond.id)
            if cond.agent not in (*SCRIPTED_AGENTS, TAUGHT):
                names.add(Path(cond.agent).stem.lower())
        words = {
            variant for name in names for variant in (name, name.replace("_", " "), name.replace("_", "-"))
        }
        for word in sorted(words):
            if len(word) < 2 or word in neutral:
                continue
            if re.search(r"(?<![a-z0-9])" + re.escape(word) + r"(?![a-z0-9])", lower):
                return word
        return None

    @property
    def condition_ids(self) -> tuple[str, ...]:
        return tuple(c.id for c in self.conditions)

    def condition(self, condition_id: str) -> Condition:
        for cond in self.conditions:
            if cond.id == condition_id:
                return cond
        raise ValueError(
            f"protocol {self.name} has no condition {condition_id!r}; it has {self.condition_ids}"
        )

    def label(self, position: int) -> str:
        """The neutral label of the condition played in ``position`` (0-based) of a session's order."""
        return self.labels[position]

    def fill(
        self, text: str, *, label: str = "", rounds: int | None = None, seconds: int | None = None
    ) -> str:
        """A participant-facing text with its placeholders filled (``{seconds}``: a watch round's time)."""
        return (
            text.replace("{haru}", label)
            .replace("{seconds}", str(seconds) if seconds is not None else "")
            .replace("{rounds}", str(rounds or self.rounds_per_condition))
            .replace("{points}", str(self.points))
        )

    def to_yaml(self) -> str:
        """The protocol resolved (instrument inline), as stored with each session."""
        return yaml.safe_dump(self.model_dump(mode="json"), sort_keys=False, allow_unicode=True)


def check_agents(protocol: Protocol, roots: list[Path], source: str) -> dict[str, str]:
    """Every condition's agent resolved (condition -> spec); one line naming the first that is missing."""
    resolved: dict[str, str] = {}
    for cond in protocol.conditions:
        try:
            resolved[cond.id] = resolve_agent(cond.agent, roots)
        except ValueError as exc:
            raise SpecError(f"{source}: condition '{cond.id}' agent: {exc}") from None
    return resolved


def protocol_from_text(
    text: str, source: str, roots: list[Path] | None = None, *, stored: bool = False
) -> Protocol:
    """A protocol from YAML text (``source`` names it in errors).

    ``stored``: the protocol a session was registered with; its demographics were asked then,
    so they are not checked again (a session registered before a check was added still resumes).
    """
    data = parse_yaml(text, source, "protocol")
    context = {"roots": roots or search_roots(None), "stored": stored}
    return validate(Protocol, data, source, context=context)


def load_protocol(path: str | Path, *, agents: bool = True) -> Protocol:
    """The protocol in a YAML file, validated; with ``agents`` every model file must exist too."""
    data, _ = read_yaml(path, "protocol")
    roots = search_roots(path)
    protocol = validate(Protocol, data, str(path), context={"roots": roots})
    if agents:
        check_agents(protocol, roots, str(path))
    return protocol
