"""The ``haru`` command: parse, call, print.

Each room registers its commands from its own module here. Library errors a user can fix
(``ValueError`` and the domain errors) become one line on stderr and exit status 2.

Imports sit at the top of a module, with these exceptions only, where import time matters:

- the commands import their rooms (torch, stable-baselines3, Ray, pygame, matplotlib) inside
  the command, so ``haru --help`` answers at once;
- the optional extras (Ray, psycopg, pyarrow) and the Unix-only ``termios`` where they are used;
- a light module that needs a heavy library on one path only imports it there: torch through
  ``policy_file`` (``players``), in ``env.make`` and ``live_files.save_once``; the emulator in
  ``pong.PongGame``; pygame in ``console``; scikit-learn in ``fidelity.fit_classifier``; and the
  session's learning room in ``teaching`` and ``simulate`` (a session without teaching never
  loads it).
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
