"""Simulated participants: they go through the session manager exactly as a person does.

A ``SimulatedParticipant`` is a ``contract.Frontend``: it consents, answers the
demographics, plays every round headless as a scripted human (Strategy 1 or 2, with
its own reaction delay, noise and aim drawn from its seed) against the real agents,
and answers the questionnaire from the protocol's response model (base + own offset
+ per-condition, per-item effect + noise, rounded and clipped to the scale). Its
answers go through the same ``commit`` as keyboard answers. Everything it makes is
labelled simulated: ids ``SIM01``..., ``simulated=True`` on participant and session.
Everything is drawn from the session's seed, so a resumed simulated session goes on
as the same participant.
"""

from __future__ import annotations

import dataclasses
import sqlite3
import zlib
from collections.abc import Callable
from typing import Any

import numpy as np
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from study.definition.ids import simulated_id, simulated_number
from study.definition.instrument import Instrument
from study.definition.protocol import Demographic, Protocol
from study.game.match import play_match
from study.game.players import ScriptedConfig, make_player
from study.session.contract import STALLED, Agent, RoundRequest, SectionRequest
from study.session.manager import SessionRunner
from study.session.registration import ParticipantExists, register
from study.store.session_rows import participant_ids

__all__ = ["SimulatedParticipant", "simulate_study", "next_sim_ids", "session_seed", "STALL_REPLAYS"]

STALL_REPLAYS = 2  # a stalled round is played again at most this often, then left stalled
# A simulated evaluator's chance of pressing at a frame its rule has an opinion on: in a teaching
# session's watch rounds a person's pace, about one press every 1 to 2 s of watching
# (bench/teaching.py prints the pace it gives); in every other labelled round ``PRESS_RATE``.
TEACHING_PRESS_RATE = 0.016
PRESS_RATE = 0.02


def _rng(*keys: int | str) -> np.random.Generator:
    return np.random.default_rng([k if isinstance(k, int) else zlib.crc32(k.encode()) for k in keys])


def session_seed(study_seed: int, index: int) -> int:
    """The seed of the ``index``-th simulated session of a study seeded with ``study_seed``."""
    return int(_rng(study_seed, index, "session").integers(0, 2**31))


class SimulatedParticipant:
    """A simulated person: a scripted player of drawn skill plus a questionnaire response model."""

    simulated = True

    def __init__(self, protocol: Protocol, seed: int, *, on_round: Callable[[], None] | None = None) -> None:
        self.protocol = protocol
        self.seed = int(seed)
        self.on_round = on_round
        rng = _rng(self.seed, "profile")
        self.strategy = str(rng.choice(["s1", "s2"]))
        self.skill = ScriptedConfig(
            reaction_frames=int(rng.integers(3, 9)),
            noise=float(rng.uniform(0.02, 0.12)),
            aim_sd=float(rng.uniform(1.0, 4.0)),
            serve_frames=int(rng.integers(15, 61)),
            # tires of a rally after 20-40 hits (its own stream: the other draws stay as they were);
            # a deterministic Haru and a player who never tires can return a flat ball forever
            patience=int(_rng(self.seed, "patience").integers(20, 41)),
        )
        self.offset = float(rng.normal(0.0, protocol.simulation.participant_sd))
        self.stall_replays: dict[str, int] = {}
        self.attempts: dict[tuple[str, int], int] = {}  # rounds played per (condition, round)

    def show(self, title: str, text: str) -> None:
        """A simulated participant reads at once."""

    def consent(self, text: str) -> bool:
        return True

    def demographics(self, fields: tuple[Demographic, ...]) -> dict[str, Any]:
        rng = _rng(self.seed, "demographics")
        out: dict[str, Any] = {}
        for field in fields:
            if field.kind == "int":
                lo, hi = max(field.min or 0, 20), min(field.max if field.max is not None else 99, 26)
                out[field.id] = int(rng.integers(lo, max(lo, hi) + 1))
            elif field.kind == "choice":
                out[field.id] = str(rng.choice(list(field.choices)))
            else:
                out[field.id] = "simulated"
        return out

    def ready(self, caption: str) -> None:
        """A simulated participant is always ready."""

    def play_round(self, request: RoundRequest) -> Any:
        condition, options, config = request.condition, request.options, request.config
        strategy = condition.strategy or self.strategy
        round_seed = self.round_seed(condition.id, request.round_index, config.seed or 0)
        human = make_player(strategy, config=dataclasses.replace(self.skill, seed=round_seed))
        if options.opponent is not None:  # a watch round: Haru plays the opponent, the person judges Haru
            human = options.opponent
        labels = self.protocol.feedback if options.feedback is None else options.feedback
        rate = TEACHING_PRESS_RATE if self.protocol.teaches else PRESS_RATE
        sources = self._evaluator(strategy, round_seed, rate) if labels else ()
        # A teaching session is played in real time: Haru learns while the rounds go on.
        trajectory = play_match(
            request.haru,
            human,
            config=config if self.protocol.teaches else dataclasses.replace(config, paced=False),
            listeners=request.listeners,
            feedback_sources=sources,
        )
        if self.on_round is not None:
            self.on_round()
        return trajectory

    def round_seed(self, condition: str, round_index: int, match_seed: int) -> int:
        """The person's seed for a round; a round played again (after a stall or a cut) is a new
        game for them, with a new seed (the same seed would replay the same stall)."""
        key = (condition, round_index)
        attempt = self.attempts[key] = self.attempts.get(key, -1) + 1
        tag = ("human",) if attempt == 0 else ("human", attempt)
        return int(_rng(self.seed, match_seed, *tag).integers(0, 2**31))

    @staticmethod
    def _evaluator(strategy: str, seed: int, rate: float) -> tuple:
        """The simulated evaluator pressing P/N in a labelled round; none if ``study.learning``
        cannot be imported (it is imported here only: see ``study.session.teaching``)."""
        try:
            from study.learning.simulated import EvaluatorConfig, SimulatedEvaluator
        except ImportError:
            return ()
        return (SimulatedEvaluator(EvaluatorConfig(strategy=strategy, rate=rate, seed=seed)),)

    def replay_interrupted(self, description: str) -> bool:
        """Play a cut round again; a stalled one at most ``STALL_REPLAYS`` times, then go on."""
        if STALLED not in description:
            return True
        where = description.split(STALLED)[0]
        self.stall_replays[where] = self.stall_replays.get(where, 0) + 1
        return self.stall_replays[where] <= STALL_REPLAYS

    def answer(self, instrument: Instrument, condition: str, item: str) -> int:
        """The answer this participant gives to ``item`` after ``condition`` (the same on every call)."""
        model = self.protocol.simulation
        effect = model.effects.get(condition, {}).get(item, 0.0)
        noise = float(_rng(self.seed, condition, item, "answer").normal(0.0, model.noise_sd))
        return int(np.clip(round(model.base + self.offset + effect + noise), 1, instrument.points))

    def answer_section(self, request: SectionRequest) -> None:
        for item in request.section.items:
            if item.id not in request.answers:
                request.commit(item.id, self.answer(request.instrument, request.condition, item.id))


def next_sim_ids(conn: sqlite3.Connection, count: int) -> list[str]:
    """``count`` unused simulated ids after the highest one in the database (SIM01, SIM02, ...).

    Any id the store holds as simulated counts (``sim07`` as 7): ``study.definition.ids``.
    """
    numbers = [n for n in map(simulated_number, participant_ids(conn)) if n is not None]
    start = max(numbers, default=0) + 1
    width = max(2, len(str(start + count - 1)))
    return [simulated_id(n, width) for n in range(start, start + count)]


def simulate_study(
    conn: sqlite3.Connection,
    protocol: Protocol,
    agents: dict[str, Agent],
    *,
    participants: int,
    seed: int,
    progress: bool = True,
) -> list[str]:
    """Run ``participants`` simulated sessions through the session manager; their ids."""
    if participants < 1:
        raise ValueError(f"--participants {participants}: simulate at least one participant")
    rounds = sum(protocol.rounds(c) for c in protocol.condition_ids)
    columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn())
    ids: list[str] = []
    with Progress(*columns, disable=not progress, transient=False) as bar:
        task = bar.add_task("simulated rounds", total=participants * rounds)
        while len(ids) < participants:
            # Take the next free id now, not up front: another process may be simulating into
            # the same database, and then the id it took first is skipped.
            participant = next_sim_ids(conn, 1)[0]
            sseed = session_seed(seed, (simulated_number(participant) or 1) - 1)
            person = SimulatedParticipant(protocol, sseed, on_round=lambda: bar.advance(task))
            try:
                session = register(conn, protocol, person, participant, seed=sseed, agents=agents)
            except ParticipantExists:
                continue
            bar.update(task, description=f"{participant} (simulated)")
            SessionRunner(conn, session, protocol, person, agents).run()
            ids.append(participant)
    return ids
