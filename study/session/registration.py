"""Registration and reopening of sessions: consent, demographics, the counterbalanced order, resume checks.

``register`` confirms consent, asks the demographics and starts a session with the
next order of the counterbalancing (all stored); ``open_session`` finds a
participant's unfinished session and its stored protocol for resuming; and
``load_agents`` loads each condition's Haru before anyone sits down.
"""

from __future__ import annotations

import secrets
import sqlite3
from pathlib import Path

from study.definition.ids import check_participant_id
from study.definition.protocol import (
    SCRIPTED_AGENTS,
    TAUGHT,
    Protocol,
    check_agents,
    portable_agent,
    protocol_from_text,
    search_roots,
)
from study.game.model_file import ModelFileError, verify_file
from study.game.players import PolicyPlayer, make_player
from study.session.counterbalance import TAKING_STATUSES, assign
from study.session.manager import (
    RESTORE,
    Agent,
    Frontend,
    Session,
    SessionAbandoned,
    agent_records,
    registered_agents,
)
from study.store import protocol_rows, round_rows, session_rows
from study.store.db import db_path, now, write
from study.store.recovery import process_alive
from study.store.round_rows import recover_interrupted

__all__ = [
    "ParticipantExists",
    "taken_orders",
    "register",
    "existing_message",
    "open_session",
    "load_agents",
    "registered_agents",
]


class ParticipantExists(ValueError):
    """The participant id already has a session in this database."""


def taken_orders(conn: sqlite3.Connection, protocol_name: str) -> list[tuple[str, ...]]:
    """Orders held by this protocol's sessions that are complete or in progress (abandoned ones are free)."""
    return session_rows.taken_orders(conn, protocol_name, TAKING_STATUSES)


def register(
    conn: sqlite3.Connection,
    protocol: Protocol,
    frontend: Frontend,
    participant: str,
    *,
    seed: int | None = None,
    agents: dict[str, Agent] | None = None,
) -> Session:
    """Consent, demographics, then a new session with its counterbalanced order (all stored).

    With ``agents`` (from ``load_agents``), each condition's model path (relative to the
    protocol's project folder, never naming a home folder) and sha256 are stored with the
    session, so ``haru session resume`` loads those very files (found from the database's
    folder, the working folder or the package's root) and refuses one that changed.

    Taking the order and storing the session are one ``BEGIN IMMEDIATE`` transaction:
    registrations on one database from several processes at once are serialised, so
    each takes its own slot of the counterbalancing.
    """
    simulated = bool(frontend.simulated)
    check_participant_id(participant, simulated=simulated, pattern=protocol.participant_id_pattern)
    existing = session_rows.session_for(conn, participant)
    if existing is not None:
        raise ParticipantExists(existing_message(participant, existing["status"]))
    if not frontend.consent(protocol.fill(protocol.consent)):
        raise SessionAbandoned(f"{participant} did not give consent; nothing was stored")
    consent_time = now()
    demographics = frontend.demographics(protocol.demographics)
    session_seed = secrets.randbelow(2**31) if seed is None else int(seed)
    # One write transaction from reading the orders taken to storing the new session, so two
    # stations registering at the same moment never both take the same slot of the sequence.
    with write(conn, "cannot register the participant in"):
        existing = session_rows.session_for(conn, participant)
        if existing is not None:
            raise ParticipantExists(existing_message(participant, existing["status"]))
        protocol_id = protocol_rows.add_protocol(conn, name=protocol.name, yaml_text=protocol.to_yaml())
        assignment = assign(
            protocol.condition_ids,
            seed=protocol.counterbalance.seed,
            scheme=protocol.counterbalance.scheme,
            taken=taken_orders(conn, protocol.name),
        )
        session_rows.add_participant(
            conn,
            participant=participant,
            demographics=demographics,
            consent_time=consent_time,
            simulated=simulated,
        )
        session_id = session_rows.start_session(
            conn,
            participant=participant,
            protocol_id=protocol_id,
            order=list(assignment.order),
            seed=session_seed,
            simulated=simulated,
        )
        session_rows.log_step(conn, session_id, f"registered:slot={assignment.slot}")
        if agents is not None:
            session_rows.add_agents(conn, session_id, agent_records(agents))
    return Session(session_id, participant, assignment.order, session_seed, simulated, protocol_id)


def existing_message(participant: str, status: str) -> str:
    if status == "complete":
        return f"{participant} has already completed the study; use a new participant id"
    if status == "abandoned":
        return f"{participant}'s session was abandoned; give the participant a new id to start again"
    return (
        f"{participant} already has a session ({status}); continue it with: haru session resume {participant}"
    )


def open_session(conn: sqlite3.Connection, participant: str) -> tuple[Session, Protocol]:
    """The participant's unfinished session and its stored protocol, for resuming."""
    row = session_rows.session_for(conn, participant)
    if row is None:
        known = session_rows.recent_participants(conn, 5)
        hint = f" (latest: {', '.join(known)})" if known else " (it has no sessions yet)"
        raise ValueError(
            f"no participant {participant!r} in {db_path(conn)}{hint}; check the id and --db, "
            "or start a new session with haru session run"
        )
    if row["status"] in ("complete", "abandoned"):
        raise ValueError(f"{participant}'s session is {row['status']}; there is nothing to resume")

    live = round_rows.running_writers(conn, row["id"])
    if any(pid and process_alive(int(pid), start) for pid, start in live):
        raise ValueError(
            f"{participant}'s session is being played right now by another haru process; end that first"
        )
    recover_interrupted(conn)
    stored = protocol_rows.stored_protocol(conn, row["protocol_id"])
    if stored is None:
        raise ValueError(f"{participant}'s session has no stored protocol; it cannot be resumed")
    name, yaml_text = stored
    protocol = protocol_from_text(yaml_text, f"stored protocol {name!r}", stored=True)
    session = Session(
        int(row["id"]),
        participant,
        tuple(row["order"]),
        int(row["seed"]),
        bool(row["simulated"]),
        row["protocol_id"],
    )
    return session, protocol


def load_agents(
    protocol: Protocol,
    roots: list[Path] | None = None,
    source: str = "",
    *,
    registered: dict[str, dict] | None = None,
) -> dict[str, Agent]:
    """Each condition's Haru, loaded now (so a missing or changed model stops us before anyone sits down).

    Every model is checked in full before this returns: the file, its sidecar, its sha256 and
    its weights (loaded, as the first round would), so a broken one is one line naming its
    condition before consent is asked, never an error mid-session.

    ``registered`` (``registered_agents`` of a session being resumed) gives the model paths
    and sha256 stored at registration: those files are loaded, and one whose sha256 differs
    is refused. Each agent's ``path`` is relative (``protocol.portable_agent``): what is stored
    names no home folder; ``roots`` find it again.
    """
    where = source or protocol.name
    registered = registered or {}
    lookup = protocol
    if registered:
        conditions = tuple(
            c.model_copy(update={"agent": registered[c.id]["path"]}) if c.id in registered else c
            for c in protocol.conditions
        )
        lookup = protocol.model_copy(update={"conditions": conditions})
    roots = roots or search_roots(None)
    resolved = check_agents(lookup, roots, where)
    agents: dict[str, Agent] = {}
    for cond in protocol.conditions:
        spec = resolved[cond.id]
        stored_path = portable_agent(lookup.condition(cond.id).agent, spec, roots)
        if spec == TAUGHT:  # the teaching session's newest version, chosen round by round
            agents[cond.id] = Agent(None, TAUGHT, None, TAUGHT)
            continue
        stored = registered.get(cond.id, {}).get("sha256")
        if stored is not None and spec not in SCRIPTED_AGENTS:
            try:
                verify_file(spec, stored, since="the session was registered", fix=RESTORE)
            except ModelFileError as exc:
                raise ValueError(f"{where}: condition '{cond.id}' agent: the model {exc}") from None
        try:
            player = make_player(spec, seed=0)
        except ValueError as exc:
            raise ValueError(f"{where}: condition '{cond.id}' agent: {exc}") from None
        agents[cond.id] = Agent(player, cond.agent, getattr(player, "sha256", None), stored_path)
    for cid, agent in agents.items():  # each model is loaded and checked here, before consent
        if isinstance(agent.player, PolicyPlayer):
            try:
                _ = agent.player.model
            except ModelFileError as exc:
                raise ValueError(f"{where}: condition '{cid}' agent: {exc}") from None
    return agents
