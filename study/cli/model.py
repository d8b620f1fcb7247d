"""``haru model export``: a taught model out of the study database, for a later session or evaluation."""

from __future__ import annotations

import typer

from study.cli._help import HaruCommand, HaruGroup

__all__ = ["register", "export"]

DB_HELP = "The study database: a SQLite file, or postgresql://user@host:port/dbname (password in ~/.pgpass)."

model_app = typer.Typer(cls=HaruGroup, help="Models taught in teaching sessions.", no_args_is_help=True)


def export(
    db: str = typer.Option("study.db", "--db", help=DB_HELP),
    participant: str = typer.Option(..., help="Whose taught model, e.g. P07."),
    out: str = typer.Option(
        ..., "--out", help="The model file to write, e.g. p07.zip (its sidecar beside it)."
    ),
    force: bool = typer.Option(False, "--force", help="Replace an existing --out file and its sidecar."),
) -> None:
    """Write the newest model taught to PARTICIPANT, with its sidecar (provenance: rounds, labels, versions).

    The file can be a condition's agent in a later protocol, or go to 'haru evaluate'.
    An existing --out is refused unless --force; the study's own model folder always is.
    """
    from study.learning.live import export_taught

    meta = export_taught(db, participant, out, force=force)
    t = meta["data"]["teaching"]
    sim = " (simulated)" if t.get("simulated") else ""
    versions = len(t["exported"]["versions"])
    print(
        f"{out}: {participant}'s taught model{sim}, version {t['version']} of {versions}, "
        f"{len(t['rounds'])} rounds, {t['labels']} labels, {t['steps']} steps"
    )


def register(app: typer.Typer) -> None:
    """Add the ``model`` group (``model export``)."""
    model_app.command("export", cls=HaruCommand)(export)
    app.add_typer(model_app, name="model")
