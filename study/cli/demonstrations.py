"""``haru demonstrations record``: a saved multi-round demonstration file from a simulated demonstrator."""

from __future__ import annotations

from pathlib import Path

import typer

from study.cli._help import HaruCommand, HaruGroup

__all__ = ["register"]

demonstrations_app = typer.Typer(
    cls=HaruGroup,
    help="Simulated demonstrations: record a multi-round file to train from.",
    no_args_is_help=True,
)


@demonstrations_app.command("record", cls=HaruCommand)
def record_cmd(
    out: Path = typer.Option(..., "--out", help="the .npz file to write (read by 'haru train --demos')"),
    strategy: str = typer.Option(
        "s1", "--strategy", help="s1, s2 or your own package.module:Class (a ScriptedPlayer subclass)"
    ),
    rounds: int = typer.Option(4, "--rounds", min=1, max=100, help="rounds to record"),
    points: int = typer.Option(5, "--points", min=1, max=21, help="points that end a round"),
    opponent: str = typer.Option("s1", "--opponent", help="who plays Haru's side: s1, s2, random, ..."),
    reaction_frames: int = typer.Option(
        4, "--reaction-frames", min=0, help="the demonstrator's reaction delay"
    ),
    noise: float = typer.Option(0.05, "--noise", min=0.0, max=1.0, help="its chance of a slip per frame"),
    seed: int = typer.Option(0, "--seed", help="seed of the rounds and the demonstrator"),
) -> None:
    """Record ROUNDS rounds of a simulated demonstrator (right side) and save them as one file.

    The file holds the demonstrator's per-frame (ego state, action) pairs split into rounds,
    flagged simulated. A plug-in strategy is imported by name: that runs its module's code,
    which is intended (the researcher's own code); data files never run code.
    """
    from study.game.players import ScriptedConfig
    from study.learning.data import from_trajectories, save_npz
    from study.learning.simulated import record_demonstrations
    from study.store.files import refuse_model_folder

    refuse_model_folder(out, "--out")
    if out.suffix != ".npz":
        raise ValueError(f"--out {out}: give a file name ending in .npz, e.g. demos.npz")
    if not out.parent.is_dir():
        raise ValueError(f"--out {out}: the folder {out.parent} does not exist; create it first")
    skill = ScriptedConfig(reaction_frames=reaction_frames, noise=noise)
    trajs = record_demonstrations(
        strategy, rounds=rounds, seed=seed, player_config=skill, opponent=opponent, points=points
    )
    demos = from_trajectories(trajs, source=f"simulated {strategy}")
    save_npz(out, demos)
    scores = [t.final_score[1] - t.final_score[0] for t in trajs]
    capped = sum(t.interrupted for t in trajs)
    typer.echo(
        f"{out}: {rounds} simulated rounds of {strategy}, {len(demos.states)} frames; "
        f"demonstrator's scores {scores}" + (f" ({capped} capped or stalled)" if capped else "")
    )


def register(app: typer.Typer) -> None:
    """Add ``demonstrations``."""
    app.add_typer(demonstrations_app, name="demonstrations")
