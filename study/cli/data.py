"""``haru export``, ``haru db check`` and ``haru db copy``: the study database's exports, health and moves."""

from __future__ import annotations

from pathlib import Path

import typer

from study.cli._help import HaruCommand, HaruGroup

__all__ = ["register", "export", "check", "copy"]

DB_HELP = "The study database: a SQLite file, or postgresql://user@host:port/dbname (password in ~/.pgpass)."

db_app = typer.Typer(
    cls=HaruGroup, help="The study database: check its health, copy it to another.", no_args_is_help=True
)


def export(
    db: str = typer.Option("study.db", "--db", help=DB_HELP),
    out: Path = typer.Option(
        Path("export"), "--out", help="Folder to write the CSV files and codebook.md into."
    ),
    parquet: bool | None = typer.Option(
        None, "--parquet/--no-parquet", help="Also write Parquet (default: when pyarrow is installed)."
    ),
    simulated: bool = typer.Option(
        True, "--simulated/--no-simulated", help="Include simulated participants."
    ),
    force: bool = typer.Option(
        False, "--force", help="Replace an earlier export in --out (all its files go first)."
    ),
) -> None:
    """Write every table as tidy CSV (responses.csv, sessions.csv, rounds.csv, ...) plus codebook.md.

    A folder that holds an earlier export is refused unless --force.
    """
    from study.store.db import open_existing
    from study.store.export import export as run_export

    conn, _ = open_existing(db)
    try:
        written = run_export(conn, out, parquet=parquet, simulated=simulated, force=force)
    finally:
        conn.close()
    csvs = [p for p in written if p.suffix == ".csv"]
    extra = " and Parquet" if any(p.suffix == ".parquet" for p in written) else ""
    print(f"exported {len(csvs)} tables as CSV{extra} with codebook.md to {out}")


def check(
    db: str = typer.Option("study.db", "--db", help=DB_HELP),
    strict: bool = typer.Option(
        False, help="Also fail on interrupted, stalled or capped rounds and on unfinished sessions."
    ),
    recover: bool = typer.Option(
        True, "--recover/--no-recover", help="Mark rounds left running by a dead process as interrupted."
    ),
    other_hosts: bool = typer.Option(
        False, help="Also mark rounds left running on other hosts (only when no other station is playing)."
    ),
) -> None:
    """Integrity, rows per table, interrupted rounds and unfinished sessions; exit 1 on a problem."""
    from study.store.check import check_db
    from study.store.db import open_existing

    conn, writable = open_existing(db)
    try:
        report = check_db(conn, recover=recover and writable, strict=strict, other_hosts=other_hosts)
    finally:
        conn.close()
    for line in report.lines():
        print(line)
    if not writable:
        print("note: the database is read-only here, so nothing was recovered or migrated")
    if report.problems:
        raise typer.Exit(1)


def copy(
    source: str = typer.Option(..., "--from", help="The study to copy: study.db or a postgresql:// URL."),
    target: str = typer.Option(
        ..., "--to", help="An empty database to copy it into: a new .db file or a postgresql:// URL."
    ),
) -> None:
    """Copy a whole study between SQLite and PostgreSQL (either way), checking every table's rows."""
    from study.store.copy import copy_study
    from study.store.db import open_db, open_existing

    conn, _ = open_existing(source)
    try:
        into = open_db(target)
        try:
            report = copy_study(conn, into)
        finally:
            into.close()
    finally:
        conn.close()
    for line in report.lines():
        print(line)


def register(app: typer.Typer) -> None:
    """Add ``export`` and the ``db`` group (``db check``, ``db copy``)."""
    app.command(cls=HaruCommand)(export)
    db_app.command("check", cls=HaruCommand)(check)
    db_app.command("copy", cls=HaruCommand)(copy)
    app.add_typer(db_app, name="db")
