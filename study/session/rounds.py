"""The rounds page: one round of a condition, played until it ends, stored frame by frame.

``Round.run`` asks the frontend whether the participant is ready (before anything is
stored), stores the round, lets the frontend play it with a recorder listening, and
closes it: a round that was cut stays ``interrupted`` and is played again, or the session
pauses; one that stalled (no progress) stays ``stalled`` and is played again or left
behind. The condition's role (``Condition.rules``) says who Haru is and what the round
asks of the frontend (``RoundOptions``): a fixed agent, or in a teaching session the
learner's newest or last version, a scripted opponent to watch and P/N labels.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from study.definition.protocol import TAUGHT, Condition, Protocol
from study.game.match import MatchConfig
from study.game.players import ScriptedConfig, make_player
from study.session.contract import PLAIN_ROUND, STALLED, Agent, RoundOptions, RoundRequest, SessionPaused
from study.session.pages import Context, Page, Step, stem
from study.store import model_rows, round_rows
from study.store.model_rows import model_id_for
from study.store.recorder import RoundRecorder
from study.store.round_rows import round_state
from study.store.schema import MODEL_KINDS, PARTICIPANT

__all__ = [
    "Round",
    "RoundSetup",
    "LabelCounter",
    "label_status",
    "watch_opponent",
    "stall_description",
    "round_seed",
]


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


def label_status(given: int, need: int) -> str:
    """The status lines' label count and what it counts towards (H(s') trains at ``need``)."""
    if given < need:
        return f"your labels: {given} | ({need} teach Haru how you judge)"
    return f"your labels: {given} | (Haru has learned how you judge)"


def watch_opponent(spec: str, seed: int) -> Any:
    """The scripted player Haru plays in a watch round, its own game from ``seed``: every watch
    round has its own serve timing, slips and aim, so two rounds are never one replayed rally."""
    rng = np.random.default_rng([seed, 30])
    config = ScriptedConfig(
        seed=seed, serve_frames=int(rng.integers(15, 61)), aim_sd=float(rng.uniform(1, 4))
    )
    return make_player(spec, seed=seed, config=config)


def stall_description(where: str, trajectory: Any, fps: float = 60.0) -> str:
    """One line on why a round stalled, e.g. 'round 2 of 2 with Haru B stalled: no serve for 10 s'."""
    scores = np.stack([trajectory.score_left, trajectory.score_right])
    points = np.flatnonzero((np.diff(scores, axis=1) != 0).any(axis=0)) + 1
    last = int(points[-1]) if len(points) else 0
    served = any(s.frame > last for s in getattr(trajectory, "serves", ()))
    what = "serve" if len(points) and not served else "point"
    seconds = round((len(trajectory) - last) / fps)
    span = f"{seconds // 60} min" if seconds >= 60 and seconds % 60 == 0 else f"{seconds} s"
    return f"{where}{STALLED}no {what} for {span}"


def round_seed(session_seed: int, step: Step) -> int:
    """The match seed of a round: from the session's seed, the condition's position and the round."""
    return (session_seed * 7919 + step.position * 101 + step.round_index) % (2**31)


class Round(Page):
    """A condition's rounds, one step each; a watch role's take turns with the teach rounds."""

    kind = "round"
    takes_turns = True

    def steps(self, protocol: Protocol, position: int = -1, condition: str = "") -> list[Step]:
        key = f"{stem(position, condition)}:round"
        return [
            self.step(f"{key}:{r}", position, condition, r) for r in range(1, protocol.rounds(condition) + 1)
        ]

    def describe(self, step: Step, protocol: Protocol) -> str:
        rounds, label = protocol.rounds(step.condition), protocol.label(step.position)
        return f"round {step.round_index} of {rounds} with {label}"

    def run(self, context: Context, step: Step) -> None:
        protocol, frontend = context.protocol, context.frontend
        condition = protocol.condition(step.condition)
        config = MatchConfig(points=protocol.points, paced=True, seed=round_seed(context.session.seed, step))
        timed = condition.rules.timed and condition.seconds is not None
        if timed:  # Haru plays for the set time, game after game if the ROM ends one at 21 points
            config = replace(config, max_frames=int(condition.seconds * config.fps), play_on=True)
        caption = (
            f"{protocol.label(step.position)} - round {step.round_index} of {protocol.rounds(step.condition)}"
        )
        while True:
            # Readiness is asked before the round is stored: pausing at that prompt leaves no
            # empty interrupted round behind.
            frontend.ready(caption)
            setup = setup_for(context, step, condition)
            trajectory, stored = play(context, step, condition, setup, config=config, caption=caption)
            if trajectory is not None and (
                not trajectory.interrupted or (timed and trajectory.status == "capped")
            ):
                return
            if stored == "stalled" and trajectory is not None:
                where = stall_description(self.describe(step, protocol), trajectory, config.fps)
                if not frontend.replay_interrupted(where):
                    return  # go on: the round stays stalled
            elif not frontend.replay_interrupted(self.describe(step, protocol)):
                raise SessionPaused("the round was cut")


@dataclass(frozen=True, slots=True)
class RoundSetup:
    """Who Haru is in a round, what the round asks of the frontend, and who else listens to it."""

    agent: Agent
    options: RoundOptions = PLAIN_ROUND
    listeners: tuple = ()


def setup_for(context: Context, step: Step, condition: Condition) -> RoundSetup:
    """A round's setup: the condition's own agent, plainly, unless the role is live in a
    teaching session (``taught_setup``)."""
    if context.teaching is None or not condition.rules.live:
        return RoundSetup(context.agents[step.condition])
    return taught_setup(context, step, condition)


def taught_setup(context: Context, step: Step, condition: Condition) -> RoundSetup:
    """The setup of a round of a live role (teach, watch, test).

    Demonstrating (teach): the condition's own agent, the learner runs, no labels. Taught:
    Haru's newest version (watch), or the learner's last one with learning stopped (frozen:
    test, no labels, no status line but a stand-in's warning). Labelling (watch): Haru plays
    ``condition.opponent`` (seeded by the round), and a counter counts the labels. The
    status line says where the teaching is (labels given and what they count towards,
    round, version).
    """
    teaching, rules = context.teaching, condition.rules
    assert teaching is not None
    if rules.taught:
        player, sha256, path = teaching.haru(rules)
        agent = Agent(player, TAUGHT, sha256, path)
    else:
        if rules.demonstrates:
            teaching.start()
        agent = context.agents[step.condition]
    stand_in = rules.taught and agent.sha256 is None  # said on screen, flagged by db check
    warning = "NO TAUGHT VERSION: Haru plays at random | " if stand_in else ""

    def failed() -> str:
        return "LEARNER FAILED (see the console) | " if teaching.error() else ""

    if rules.frozen:
        warned = (lambda: (failed() + warning).removesuffix(" | ")) if stand_in else None
        return RoundSetup(agent, RoundOptions(status=warned, feedback=False))
    counter = LabelCounter(teaching.labels())
    need, rounds = teaching.teaching.threshold, context.protocol.rounds(step.condition)
    version = teaching.version_of(agent.sha256) if rules.taught else None

    def status() -> str:
        return (
            failed()
            + warning
            + label_status(counter.count, need)
            + f" | round {step.round_index} of {rounds}"
            + (f" | Haru version {version}" if version is not None else " | you show Haru how")
        )

    opponent = None
    if rules.opponent:
        assert condition.opponent is not None  # the protocol's rule
        opponent = watch_opponent(condition.opponent, round_seed(context.session.seed, step))
    options = RoundOptions(status=status, feedback=rules.labels, opponent=opponent)
    return RoundSetup(agent, options, (counter,) if rules.labels else ())


def play(
    context: Context,
    step: Step,
    condition: Condition,
    setup: RoundSetup,
    *,
    config: MatchConfig,
    caption: str,
) -> tuple[Any, str]:
    """Store the round, let the frontend play it as ``setup`` says, a recorder listening; close it.

    Returns the trajectory (None if the round was cut) and the round's stored status.
    """
    conn, frontend, agent = context.conn, context.frontend, setup.agent
    round_id = round_rows.start_round(
        conn,
        session_id=context.session.id,
        condition=step.condition,
        round_index=step.round_index,
        model_id=model_id(conn, agent),
        model_sha256=agent.sha256,
        agent=agent.spec,
        opponent=condition.opponent or PARTICIPANT,
    )
    # Headless simulated rounds run far faster than real time: commit in larger batches.
    batch = 600 if frontend.simulated else 30
    recorder = RoundRecorder(conn, round_id, flush_frames=batch)
    trajectory = None
    try:
        trajectory = frontend.play_round(
            RoundRequest(
                agent.player,
                config=config,
                listeners=(recorder, *setup.listeners),
                caption=caption,
                condition=condition,
                round_index=step.round_index,
                options=setup.options,
            )
        )
    finally:
        stored = close_round(conn, round_id, recorder)
    return trajectory, stored


def close_round(conn: Any, round_id: int, recorder: Any) -> str:
    """Mark a round that did not end properly interrupted, never left running; its stored status."""
    row = round_state(conn, round_id)
    assert row is not None  # the round was stored by ``play`` just before
    if row["status"] == "running":
        close = getattr(recorder, "close", None)  # a recorder whose match never ran: stop its writer
        if close is not None:
            close()
        round_rows.finish_round(
            conn,
            round_id,
            score_left=row["score_left"] or 0,
            score_right=row["score_right"] or 0,
            status="interrupted",
        )
        return "interrupted"
    return str(row["status"])


def model_id(conn: Any, agent: Agent) -> int | None:
    """The store's id of the agent's model file (recorded on first use); None for scripted agents."""
    if agent.sha256 is None:
        return None
    known = model_id_for(conn, agent.sha256)
    if known is not None:
        return known
    meta = dict(getattr(agent.player, "meta", {}) or {})
    kind = next((str(meta[k]) for k in ("kind", "method") if str(meta.get(k, "")) in MODEL_KINDS), "ppo")
    return model_rows.add_model(
        conn,
        kind=kind,
        path=agent.path or agent.spec,  # relative, as stored with the session
        sha256=agent.sha256,
        config=meta.get("config", {}),
        data=meta.get("data", {}),
        metrics=meta.get("metrics", {}),
    )
