"""``haru session run|resume|abandon``, ``haru study status`` and ``haru simulate``.

Exit status: 0 done, 2 a user error (one line on stderr), 3 the session was paused
(resume it later), 1 the session was abandoned or consent was not given.
"""

from __future__ import annotations

import shlex
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

import typer

from study.cli._help import HaruCommand, HaruGroup

if TYPE_CHECKING:
    from study.definition.protocol import Protocol

__all__ = ["register"]

session_app = typer.Typer(
    cls=HaruGroup, help="Run a study session with a participant, or resume one.", no_args_is_help=True
)
study_app = typer.Typer(
    cls=HaruGroup, help="The state of a study: participants per condition order.", no_args_is_help=True
)

DB_HELP = "The study database: a SQLite file, or postgresql://user@host:port/dbname (password in ~/.pgpass)."


def _stopped(exc: Exception) -> None:
    from study.session.manager import SessionPaused

    code = 3 if isinstance(exc, SessionPaused) else 1
    print(f"haru: {'paused' if code == 3 else 'stopped'}: {exc}", file=sys.stderr)
    raise typer.Exit(code)


def _check_display(spec: Protocol, *, unchanged: str = "nothing was stored") -> None:
    """Refuse in one line (``ValueError``, exit 2) a session whose rounds need a window nobody sees.

    ``study.game.window.check_display``'s rule; checked before the consent screen (and before a
    person's session resumes), so a station without a screen stores nothing.
    """
    from study.session.manager import plan

    if not any(step.kind == "round" for step in plan(spec, spec.condition_ids)):
        return
    from study.game.window import NO_DISPLAY, check_display

    try:
        check_display()
    except ValueError as exc:
        detail = str(exc).removeprefix(NO_DISPLAY)
        raise ValueError(
            "no display: the session opens the game window for every round; run it at the station's "
            f"screen (DISPLAY or WAYLAND_DISPLAY set){detail}; {unchanged}"
        ) from None


def _existing(participant: str, status: str, db: str) -> str:
    """``registration.existing_message`` with the ``--db`` its resume hint needs."""
    from study.session.registration import existing_message

    text = existing_message(participant, status)
    return f"{text} --db {shlex.quote(db)}" if text.endswith(f"session resume {participant}") else text


@session_app.command("run", cls=HaruCommand)
def run(
    protocol: str = typer.Option(..., help="The protocol file, e.g. protocols/user_study.yaml."),
    participant: str = typer.Option(..., help="The participant's pseudonymous id, e.g. P07 (never a name)."),
    db: str = typer.Option("study.db", help=DB_HELP),
    points: int | None = typer.Option(
        None, min=1, max=21, help="Override the protocol's points to win (pilots)."
    ),
    fullscreen: bool = typer.Option(False, help="Open the game window full screen."),
) -> None:
    """Register a participant and run their whole session: consent, rounds, questionnaires."""
    from study.definition.ids import check_participant_id
    from study.definition.protocol import load_protocol, search_roots
    from study.session.console import Console
    from study.session.manager import SessionAbandoned, SessionPaused, SessionRunner
    from study.session.registration import ParticipantExists, load_agents
    from study.store import session_rows
    from study.store.db import open_db

    spec = load_protocol(protocol)
    if points is not None:
        spec = spec.model_copy(update={"points": points})
    # The id by the protocol's own pattern, a display for the game window, then every model loaded
    # in full: each refused in one line before the database is opened or consent is asked.
    check_participant_id(participant, simulated=False, pattern=spec.participant_id_pattern)
    _check_display(spec)
    agents = load_agents(spec, search_roots(protocol), protocol)
    conn = open_db(db)
    existing = session_rows.session_for(conn, participant)
    if existing is not None:
        raise ValueError(_existing(participant, existing["status"], db))
    console = Console(fullscreen=fullscreen, feedback=spec.feedback)
    console.say(f"haru session: protocol {spec.name}, participant {participant}, database {db}")
    try:
        from study.session.registration import register as register_session

        try:
            session = register_session(conn, spec, console, participant, agents=agents)
        except ParticipantExists:  # registered from another station meanwhile
            status = session_rows.session_for(conn, participant)["status"]
            raise ValueError(_existing(participant, status, db)) from None
        except SessionPaused as exc:  # consent and demographics are stored only once all are given
            print(
                f"haru: paused before registration was complete ({exc}): nothing was stored; "
                f"register {participant} again with: haru session run --protocol {shlex.quote(protocol)} "
                f"--participant {participant} --db {shlex.quote(db)}",
                file=sys.stderr,
            )
            raise typer.Exit(3) from None
        SessionRunner(conn, session, spec, console, agents).run()
    except (SessionPaused, SessionAbandoned) as exc:
        _stopped(exc)
    console.say(f"Session of {participant} complete and saved in {db}.")


@session_app.command("resume", cls=HaruCommand)
def resume(
    participant: str = typer.Argument(..., help="The participant whose session stopped, e.g. P07."),
    db: str = typer.Option("study.db", help=DB_HELP),
    fullscreen: bool = typer.Option(False, help="Open the game window full screen."),
) -> None:
    """Continue a paused or crashed session at the exact step where it stopped."""
    from study.session.console import Console
    from study.session.manager import SessionAbandoned, SessionPaused, SessionRunner
    from study.session.registration import load_agents, open_session, registered_agents
    from study.store.db import open_db

    conn = open_db(db, create=False)
    session, spec = open_session(conn, participant)
    # The model files stored at registration, their paths relative to the protocol's project folder
    # (older sessions: absolute), looked up from the database's folder, the working folder and the
    # package root; the sha256 stored beside each must still match.
    from study.definition.protocol import search_roots
    from study.store.db import is_url

    roots = [*([] if is_url(db) else [Path(db).resolve().parent]), *search_roots(None)]
    agents = load_agents(
        spec, roots, f"{participant}'s session", registered=registered_agents(conn, session.id)
    )
    if not session.simulated:
        _check_display(spec, unchanged="the session is unchanged")
    if session.simulated:
        from study.session.simulate import SimulatedParticipant

        frontend = SimulatedParticipant(spec, session.seed)
    else:
        frontend = Console(fullscreen=fullscreen, feedback=spec.feedback)
    runner = SessionRunner(conn, session, spec, frontend, agents)
    remaining = runner.remaining()
    if not session.simulated:
        where = remaining[0].describe(spec) if remaining else "the end"
        frontend.say(f"Resuming {participant} at {where} ({len(remaining)} steps left).")
    try:
        runner.run()
    except (SessionPaused, SessionAbandoned) as exc:
        _stopped(exc)
    print(f"Session of {participant} complete and saved in {db}.")


@session_app.command("abandon", cls=HaruCommand)
def abandon(
    participant: str = typer.Argument(..., help="The participant who withdrew."),
    db: str = typer.Option("study.db", help=DB_HELP),
) -> None:
    """Mark an unfinished session abandoned; its condition order goes back to the counterbalancing."""
    from study.session.registration import open_session
    from study.store import session_rows
    from study.store.db import open_db

    conn = open_db(db, create=False)
    session, _ = open_session(conn, participant)
    session_rows.set_session_status(conn, session.id, "abandoned")
    print(f"{participant}'s session is abandoned (its data is kept, marked abandoned).")


@study_app.command("status", cls=HaruCommand)
def status(db: str = typer.Option("study.db", help=DB_HELP)) -> None:
    """Participants per condition order: completed, in progress, abandoned, and stalled rounds."""
    from rich.console import Console as RichConsole
    from rich.table import Table

    from study.session.status import stalled_total, study_status
    from study.store.db import open_db

    conn = open_db(db, create=False)
    rows = study_status(conn)
    if not rows:
        print(f"{db}: no sessions yet")
        return
    table = Table(title=f"Study status ({db})")
    columns = ("protocol", "order", "complete", "in progress", "abandoned", "stalled rounds", "participants")
    for column in columns:
        table.add_column(column)
    for row in rows:
        table.add_row(
            row.protocol,
            " > ".join(row.order),
            str(row.complete),
            str(row.in_progress),
            str(row.abandoned),
            str(row.stalled),
            ", ".join(row.participants),
        )
    RichConsole().print(table)
    stalled = stalled_total(rows)
    print(
        f"stalled rounds: {stalled} (no score; 'haru db check --db {db}' lists them)"
        if stalled
        else "stalled rounds: none"
    )


def simulate(
    participants: int = typer.Option(18, min=1, max=999, help="How many simulated participants."),
    seed: int = typer.Option(7, help="Seed of the whole simulated study."),
    db: str = typer.Option("sim.db", help=DB_HELP),
    protocol: str = typer.Option("protocols/user_study.yaml", help="The protocol to run."),
    points: int | None = typer.Option(None, min=1, max=21, help="Override the points to win (faster)."),
    progress: bool = typer.Option(True, help="Show a progress bar."),
) -> None:
    """Run simulated participants (ids SIM..) through the real session manager, headless.

    Rounds run as fast as the machine allows; a teaching protocol (protocols/teach.yaml) plays
    them in real time, with the learner beside them, as a person's session would.
    """
    from study.definition.protocol import load_protocol, search_roots
    from study.session.registration import load_agents
    from study.session.simulate import simulate_study
    from study.store.db import open_db

    spec = load_protocol(protocol)
    if points is not None:
        spec = spec.model_copy(update={"points": points})
    agents = load_agents(spec, search_roots(protocol), protocol)
    conn = open_db(db)
    start = time.perf_counter()
    ids = simulate_study(conn, spec, agents, participants=participants, seed=seed, progress=progress)
    print(
        f"simulated {len(ids)} participants ({ids[0]}..{ids[-1]}) of {spec.name} in {db} "
        f"in {time.perf_counter() - start:.1f} s (simulated data, labelled simulated)"
    )


def register(app: typer.Typer) -> None:
    """Add ``session``, ``study`` and ``simulate``."""
    app.add_typer(session_app, name="session")
    app.add_typer(study_app, name="study")
    app.command("simulate", cls=HaruCommand)(simulate)
