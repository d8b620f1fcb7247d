"""``haru play``: a person (or a scripted player) against Haru."""

from __future__ import annotations

import os
from pathlib import Path

import typer

from study.cli._help import HaruCommand

__all__ = ["register"]


def play(
    left: str = typer.Option("s1", help="Haru's (left) player: s1, s2, random or a model .zip."),
    right: str = typer.Option(
        "human", help="The right player: human (keyboard, needs the window), s1, s2, random or a model."
    ),
    points: int = typer.Option(21, min=1, max=21, help="Points to win."),
    headless: bool = typer.Option(False, help="No window and no pacing: play as fast as possible."),
    seed: int | None = typer.Option(None, help="Game and scripted players' seed."),
    fullscreen: bool = typer.Option(False, help="Fill the screen with the window."),
    save: str | None = typer.Option(
        None, help="Write every frame (states, actions, rewards, feedback) to this .npz file."
    ),
    voice: bool = typer.Option(True, help="Haru speaks its lines through espeak-ng (if installed)."),
    console: bool = typer.Option(False, help="Also print Haru's expressions and lines here."),
    robot: str | None = typer.Option(
        None, help="A real robot's backend as package.module:Class (see study/robot/sdk.py)."
    ),
) -> None:
    """Play Pong against Haru (left, orange). The human is right (green).

    The window waits for Space before the match begins (Esc there cancels). Keys: Up/Down
    or W/S move, Space serves, P gives +0.1 and N gives -0.1 feedback on Haru's play, Esc
    ends the round.

    The window needs a screen; without one haru play stops at once with one line. The rule:
    SDL_VIDEODRIVER set on purpose (e.g. dummy, as the tests do) is always taken; otherwise,
    on Linux, DISPLAY or WAYLAND_DISPLAY must be set, and the display must open with a driver
    that shows a window (not SDL's dummy or offscreen fallback). --headless needs no screen.
    --save is checked before playing: an existing, writable folder and a .npz name.
    """
    from study.game.match import MatchConfig, play_match
    from study.game.players import make_player

    if headless and right == "human":
        raise ValueError("--headless has no keyboard; give --right s1, s2, random or a model")
    if save:
        _check_save(save)
    if not headless:
        from study.game.window import check_display

        check_display()
    config = MatchConfig(points=points, paced=not headless, seed=seed)
    haru = make_player(left, seed=seed)
    if headless:
        trajectory = play_match(
            haru, make_player(right, seed=None if seed is None else seed + 1), config=config
        )
    else:
        from study.game.window import play_in_window
        from study.robot.backends import ConsoleBackend, SpeechBackend
        from study.robot.sdk import load_backend

        backends = [SpeechBackend()] if voice else []
        if console:
            backends.append(ConsoleBackend())
        if robot:
            backends.append(load_backend(robot))
        trajectory = play_in_window(
            haru,
            right,
            config=config,
            fullscreen=fullscreen,
            robot_backends=tuple(backends),
            start_prompt=True,
        )
        if not len(trajectory):
            print("round cancelled before it started (Esc or window closed); nothing was played or saved")
            return
        if trajectory.interrupted:
            print("round ended early (Esc or window closed)")
    if save:
        trajectory.save(save)
        print(f"saved {len(trajectory)} frames to {save}")
    score_left, score_right = trajectory.final_score
    print(f"left {score_left} - {score_right} right")
    if trajectory.feedback:
        print(f"feedback given: {len(trajectory.feedback)}")


def _check_save(save: str) -> None:
    """Refuse a --save path that could not be written, before anything is played (one line)."""
    from study.store.files import refuse_model_folder

    path = Path(save)
    refuse_model_folder(path, "--save")
    if path.suffix != ".npz":
        raise ValueError(f"--save {save}: give a file name ending in .npz, e.g. me.npz")
    folder = path.parent
    if folder.exists() and not folder.is_dir():
        raise ValueError(f"--save {save}: {folder} is not a folder; save elsewhere")
    if not folder.is_dir():
        raise ValueError(f"--save {save}: the folder {folder} does not exist; create it or save elsewhere")
    if path.is_dir():
        raise ValueError(f"--save {save} is a folder; give a file name ending in .npz")
    if not os.access(folder, os.W_OK | os.X_OK) or (path.exists() and not os.access(path, os.W_OK)):
        raise ValueError(f"--save {save}: cannot write there (no permission); save elsewhere")


def register(app: typer.Typer) -> None:
    """Add ``play``."""
    app.command(cls=HaruCommand)(play)
