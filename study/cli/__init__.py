"""The ``haru`` command: parse, call, print.

Each room registers its commands from its own module here; heavy imports (torch,
stable-baselines3, pygame, matplotlib) happen inside the commands, so ``haru --help``
answers at once. Library errors a user can fix (``ValueError`` and the domain errors)
become one line on stderr and exit status 2.
"""

from __future__ import annotations

import sys

import typer

from study.cli import analyze, data, demo, demonstrations, learn, model, play, session
from study.cli._help import HaruGroup

__all__ = ["app", "main"]

app = typer.Typer(
    cls=HaruGroup,
    name="haru",
    help="haru-study: Haru learns Pong from your demonstrations and feedback; run and analyse the study.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

for module in (play, demo, session, data, demonstrations, learn, model, analyze):
    module.register(app)


def main() -> None:
    """Entry point: run the app, turning user errors into one clear line."""
    try:
        app()
    except (ValueError, FileNotFoundError, PermissionError, OSError) as exc:
        print(f"haru: error: {exc}", file=sys.stderr)
        sys.exit(2)
