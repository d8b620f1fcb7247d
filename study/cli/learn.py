"""`haru train` (its own room, ``study.cli.train``), `haru evaluate`, `haru experiment preliminary`
and `haru experiment vs-null`."""

from __future__ import annotations

import functools
import json
from pathlib import Path

import typer

from study.cli._help import HaruCommand, HaruGroup
from study.cli.train import train_cmd

__all__ = ["register"]

experiment_app = typer.Typer(
    cls=HaruGroup, help="Run the paper's experiments with simulated players.", no_args_is_help=True
)


def evaluate_cmd(
    model: Path = typer.Argument(..., help="a model .zip made by haru train"),
    opponent: str = typer.Option(
        "s1", "--opponent", help="s1, s2, s1-human, s2-human, random or another MODEL"
    ),
    rounds: int = typer.Option(10, "--rounds", help="test rounds to play"),
    points: int = typer.Option(
        5, "--points", help="points that end a round (rounds are also capped at 18000 frames)"
    ),
    seed: int = typer.Option(0, "--seed", help="seed of the test rounds (round r uses seed*100003 + r)"),
    as_json: bool = typer.Option(
        False,
        "--json",
        help="write one JSON object to stdout (null where nothing was measured), text to stderr",
    ),
) -> None:
    """Play test rounds and print per-round scores (Haru minus opponent), mean and sd."""
    from study.game.players import PolicyPlayer
    from study.learning.evaluate import EvalConfig, evaluate

    config = EvalConfig(rounds=rounds, points=points, seed=seed)
    haru = PolicyPlayer(model)
    result = evaluate(haru, opponent, config)
    say = functools.partial(typer.echo, err=as_json)  # with --json, stdout holds the JSON alone
    for i, (status, (own, other), label) in enumerate(
        zip(result.statuses, result.points, result.labels, strict=True)
    ):
        outcome = f"score {own - other:+d}" if status == "complete" else f"{status.upper()}, no score"
        say(f"round {i + 1}: {own}-{other} {outcome} ({label})")
    fr = ", ".join(f"{k} {v:.2f}" for k, v in result.strategy_fractions().items())
    k = result.skill()
    left_out = len(result.statuses) - len(result.scores)
    mean = f"mean {result.mean_score:+.2f} sd {result.sd:.2f}" if result.scores else "no mean"
    say(
        f"{mean} over {len(result.scores)} complete rounds"
        + (f" ({left_out} capped or stalled, left out)" if left_out else "")
        + f"; strategies: {fr}"
    )
    if k["points_won"] != k["points_won"]:  # nan: no complete round
        per_round = "no complete round"
    else:
        per_round = f"{k['points_won']:.2f} won / {k['points_lost']:.2f} lost per round"
    share = k["returned_share"]
    returned = "no ball returned or lost" if share != share else f"{share:.0%} of balls returned"
    serves = (
        f"{k['serves']} serves (mean {k['serve_delay_s']:.2f} s, {k['serves_within_2s']:.0%} within 2 s)"
        if k["serves"]
        else "no serves"
    )
    say(f"skill: {per_round}, {returned}, {serves}")
    if as_json:
        typer.echo(json.dumps({"model": str(model), "opponent": opponent, **result.summary()}))


@experiment_app.command("preliminary", cls=HaruCommand)
def preliminary_cmd(
    out: Path = typer.Option(..., "--out", help="folder for scores.csv, curves.csv and models"),
    quick: bool = typer.Option(False, "--quick", help="a tiny budget (for tests)"),
    steps: int | None = typer.Option(None, "--steps", help="env steps per training run"),
    seeds: int | None = typer.Option(None, "--seeds", help="training seeds per player and method (3)"),
    rounds: int | None = typer.Option(None, "--rounds", help="test rounds per model"),
    players: str | None = typer.Option(
        None,
        "--players",
        help="comma-separated subset, e.g. S1,S2,P1; NAME=STRATEGY adds a player (e.g. X=mylab.players:Mine)",
    ),
    teacher: str = typer.Option(
        "style",
        "--teacher",
        help="the simulated evaluator's rule: style, skill, mixed, random (null control) or pkg.module:Class",
    ),
    preset: str | None = typer.Option(
        None, "--preset", help="gail/gailhf settings that go together, e.g. teachable (haru train --help)"
    ),
    measure: list[str] = typer.Option(
        None,
        "--measure",
        help="a behaviour measure of each test round, package.module:function (repeatable; e.g. "
        "study.learning.measures:waits_high; the contract: study.learning.measures.Measure)",
    ),
    workers: int | None = typer.Option(
        None,
        "--workers",
        help="runs at once, each a one-core Ray task on a local Ray started for this command "
        "(needs the cluster extra; default: one after another, no Ray)",
    ),
    address: str | None = typer.Option(
        None, "--address", help="join this running Ray cluster (HOST:PORT of its head) instead"
    ),
    retries: int = typer.Option(2, "--retries", help="tries again a run that fails or whose worker dies"),
    resume: bool = typer.Option(False, "--resume", help="keep the finished runs in OUT; do the rest"),
    gail_from: Path | None = typer.Option(
        None,
        "--gail-from",
        help="take the GAIL runs of this earlier study (the same options but --teacher and --seeds)",
    ),
    rollout: str = typer.Option(
        "sync",
        "--rollout",
        help="sync, or pipelined: each run's rollouts collected in a worker process while it learns "
        "(faster for one run, little gain where --workers already fills the cores; haru train --help)",
    ),
    progress: bool = typer.Option(True, "--progress/--no-progress", help="show a progress bar on stderr"),
) -> None:
    """The preliminary study with simulated players (S1, S2, P1..P5): GAIL vs GAILHF vs demonstrations.

    Writes OUT/summary.json (the budget, per-player scores, diagnostics and measures, the paired
    t-tests over players, each run's node and status), scores.csv (a column per --measure),
    curves.csv, runs/ (one record per finished run) and the models."""
    from study.learning.distributed import Engine
    from study.learning.experiment import ExperimentConfig, run_preliminary

    base = ExperimentConfig.quick() if quick else ExperimentConfig()
    chosen = tuple(p.strip() for p in players.split(",")) if players else None
    given = {"steps": steps, "seeds": seeds, "test_rounds": rounds, "players": chosen, "teacher": teacher}
    given["measures"] = tuple(measure) if measure else None
    given["preset"], given["rollout"] = preset, rollout
    overrides = {k: v for k, v in given.items() if v is not None}
    config = ExperimentConfig(**{**base.as_kwargs(), **overrides})
    engine = Engine(workers=workers, address=address, retries=retries)
    summary = run_preliminary(
        config, out, engine=engine, resume=resume, gail_from=gail_from, progress=progress, log=typer.echo
    )
    _echo_summary(summary, out)


@experiment_app.command("vs-null", cls=HaruCommand)
def vs_null_cmd(
    study: Path = typer.Argument(..., help="the --out folder of a preliminary study with a teacher"),
    null: Path = typer.Option(
        ..., "--null", help="the --out folder of the same study taught by the random teacher"
    ),
    out: Path | None = typer.Option(None, "--out", help="also write the test to this .json file"),
) -> None:
    """GAILHF with the study's teacher against GAILHF with the random null teacher, paired over
    players on the seeds both ran (SIMULATED): what the teacher's verdicts add beyond feedback
    of the same rate and size. The null study may take the GAIL runs (--gail-from)."""
    from study.learning.experiment_outputs import teacher_vs_null

    test = teacher_vs_null(study, null)
    if out is not None:
        out.write_text(json.dumps(test, indent=2) + "\n")
    diff = "-" if test["mean_diff"] is None else f"{test['mean_diff']:+.2f}"
    t, p = ("-" if v is None else f"{v:.3f}" for v in (test["t"], test["p"]))
    typer.echo(
        f"(SIMULATED) GAILHF taught by {test['teacher']} - GAILHF taught by random = {diff} over "
        f"{test['n_players']} players on seeds {test['seeds']}, t = {t}, p = {p}"
    )


def _echo_summary(summary: dict, out: Path) -> None:
    """The study's test and measures in a few lines; exit 1 where runs failed."""
    test = summary["gailhf_vs_gail"]
    mean_diff = "-" if test["mean_diff"] is None else f"{test['mean_diff']:+.2f}"
    typer.echo(
        f"{out / 'summary.json'} (SIMULATED): teacher {summary['teacher']}, GAILHF - GAIL = "
        f"{mean_diff} over {test['n_players']} players, t = {test['t']}, p = {test['p']}"
    )
    for name, m in summary["measures"].items():
        diff = "-" if m["mean_diff"] is None else f"{m['mean_diff']:+.3f}"
        typer.echo(f"measure {name}: GAILHF - GAIL = {diff}, t = {m['t']}, p = {m['p']}")
    if summary["failed"]:
        typer.echo(
            f"{len(summary['failed'])} runs failed ({', '.join(summary['failed'])}; errors in summary.json); "
            "rerun with --resume to do them again",
            err=True,
        )
        raise typer.Exit(1)


def register(app: typer.Typer) -> None:
    """Add this module's commands to ``app``."""
    app.command("train", cls=HaruCommand)(train_cmd)
    app.command("evaluate", cls=HaruCommand)(evaluate_cmd)
    app.add_typer(experiment_app, name="experiment")
