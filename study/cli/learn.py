"""`haru train`, `haru evaluate` and `haru experiment preliminary`: Haru learns and is tested."""

from __future__ import annotations

import functools
import json
import shlex
import sys
from pathlib import Path

import typer

from study.cli._help import HaruCommand, HaruGroup

__all__ = ["register"]

experiment_app = typer.Typer(
    cls=HaruGroup, help="Run the paper's experiments with simulated players.", no_args_is_help=True
)


def _load_data(
    demos: Path | None,
    db: str | None,
    participant: str | None,
    conditions: list[str] | None,
    simulate: str | None,
    seed: int,
):
    """Demonstrations and feedback from a file, the store, or a simulated demonstrator; plus a data note."""
    from study.learning import data as d

    if demos is not None:
        demo, fb = d.load_npz(demos)
        note = {"demonstrations": str(demos), "frames": len(demo.states), "feedback_samples": len(fb.values)}
        return demo, fb, {**note, "simulated": demo.simulated or fb.simulated}
    if db is not None:
        demo, fb = d.from_store(db, participant=participant, conditions=conditions)
        note = {
            "db": str(db),
            "participant": participant,
            "conditions": conditions or None,
            "rounds": len(demo.round_starts),
            "source": demo.source,
            "frames": len(demo.states),
            "feedback_samples": len(fb.values),
            "simulated": demo.simulated,
        }
        return demo, fb, note
    if simulate is not None:
        from study.learning.simulated import record_demonstrations

        trajs = record_demonstrations(simulate, rounds=4, seed=seed)
        demo = d.from_trajectories(trajs, source=f"simulated {simulate}")
        note = {"demonstrator": simulate, "rounds": 4, "points_per_round": 5, "simulated": True}
        return demo, None, note
    return None, None, {}


def train_cmd(
    method: str = typer.Argument(..., help="gail, gailhf or ppo"),
    steps: int = typer.Option(30_000, "--steps", help="environment steps (policy decisions)"),
    seed: int = typer.Option(0, "--seed", help="seed of the env, the networks and the simulated data"),
    out: Path = typer.Option(
        ..., "--out", help="model file to write (.zip; a .json sidecar and .csv curve go beside)"
    ),
    demos: Path | None = typer.Option(
        None, "--demos", help="a trajectory saved by 'haru play --save' (or a save_npz file)"
    ),
    db: str | None = typer.Option(
        None,
        "--db",
        help="study database (a file or a postgresql:// URL): read demonstrations/feedback, store the run",
    ),
    participant: str | None = typer.Option(
        None, "--participant", help="with --db: whose rounds to learn from"
    ),
    condition: list[str] = typer.Option(
        None, "--condition", help="with --db: only rounds of this condition (repeatable), e.g. strategy_1"
    ),
    simulate: str | None = typer.Option(
        None,
        "--simulate",
        help="s1, s2 or package.module:Class (a ScriptedPlayer): record 4 rounds of a simulated demonstrator",
    ),
    feedback: str | None = typer.Option(
        None,
        "--feedback",
        help="s1, s2 or package.module:Class: the strategy a simulated evaluator judges style by during "
        "training (gailhf; default: --simulate's)",
    ),
    teacher: str | None = typer.Option(
        None,
        "--teacher",
        help="the simulated evaluator's rule (gailhf): style (default), skill, mixed, random (null control) "
        "or package.module:Class (a TeacherRule); presses 0.3-1 s late, credited by study.game.feedback",
    ),
    human_weight: float = typer.Option(
        1.0,
        "--human-weight",
        min=0.0,
        help="weight of the human reward beside D's (r = r_D + w r_h; paper: 1)",
    ),
    opponent: list[str] = typer.Option(
        None,
        "--opponent",
        help="training opponent(s), one drawn per episode: s1, s2, s1-human, s2-human, random, MODEL",
    ),
    n_envs: int = typer.Option(
        2, "--n-envs", help="training envs, split over one share per core (the first in this process)"
    ),
    frame_skip: int = typer.Option(
        None,
        "--frame-skip",
        help="emulator frames per policy decision (default: the method's, study.learning.config."
        "defaults_for: 1 for gail/gailhf, which copy a person who acts every frame; 4 for ppo)",
    ),
    points: int = typer.Option(5, "--points", help="points that end a training episode"),
    n_epochs: int | None = typer.Option(
        None, "--n-epochs", min=1, help="PPO's passes over each rollout (default: PPOConfig's)"
    ),
    batch_size: int | None = typer.Option(
        None, "--batch-size", min=2, help="PPO's mini-batch size (default: PPOConfig's)"
    ),
    init: Path | None = typer.Option(
        None, "--init", help="continue from this model's policy (made by 'haru train', same method)"
    ),
    eval_every: int | None = typer.Option(
        None,
        "--eval-every",
        min=0,
        help="steps between the 2-round evaluations in the sidecar's metrics.evals (default: ten over "
        "the run, at least 10,000 steps apart; 0: none). They change nothing that is learned",
    ),
    progress: bool = typer.Option(True, "--progress/--no-progress", help="show a progress bar on stderr"),
    batch: bool = typer.Option(
        False,
        "--batch",
        help="with --db: a model for every participant (or --participant) from their own rounds and "
        "labels, into the folder --out, each recorded in the store",
    ),
    workers: int | None = typer.Option(
        None, "--workers", help="with --batch: models at once, one-core Ray tasks on a local Ray"
    ),
    address: str | None = typer.Option(
        None, "--address", help="with --batch: join this running Ray cluster (HOST:PORT of its head)"
    ),
    retries: int = typer.Option(2, "--retries", help="with --batch: tries again a failed training"),
) -> None:
    """Train Haru by GAIL, GAILHF or self-learned PPO and save the model with its sidecar.

    GAILHF's human reward: raw feedback (+0.1/-0.1) exists only live, from a simulated
    evaluator (--feedback/--simulate); stored labels (--db/--demos) reach training through
    H(s'), which needs 200 of them. Fewer stored labels and no evaluator is refused, never a
    silent GAIL. The sidecar's metrics.human_reward_rule says which applied.
    """
    import dataclasses

    from study.learning.config import TrainConfig, defaults_for
    from study.learning.env import EnvConfig
    from study.store.files import refuse_model_folder

    refuse_model_folder(out, "--out")
    defaults = defaults_for(method)  # refuses an unknown method
    if steps < 1:
        raise ValueError(f"--steps {steps} must be a positive number of env steps")
    from study.game.players import scripted_class
    from study.learning.human_reward import HumanRewardConfig
    from study.learning.teachers import teacher_class

    for flag, spec in (("--simulate", simulate), ("--feedback", feedback)):
        if spec is not None:
            try:
                scripted_class(spec)
            except ValueError as exc:
                raise ValueError(f"{flag}: {exc}") from None
    if teacher is not None:
        if method != "gailhf":
            raise ValueError(
                f"--teacher {teacher}: only gailhf takes feedback; drop --teacher or train gailhf"
            )
        teacher_class(teacher)
    opponents = tuple(opponent) if opponent else defaults.opponents
    given_ppo = {"n_epochs": n_epochs, "batch_size": batch_size}
    ppo = dataclasses.replace(defaults.ppo, **{k: v for k, v in given_ppo.items() if v is not None})
    if frame_skip is None:
        frame_skip = defaults.frame_skip
    if batch:
        given = {"--demos": demos, "--simulate": simulate, "--feedback": feedback, "--teacher": teacher}
        given["--init"] = init
        extra = [flag for flag, value in given.items() if value is not None]
        if db is None or extra:
            raise ValueError(
                "--batch trains each participant from the store: give --db and leave out "
                + (", ".join(extra) if extra else "--demos/--simulate")
            )
        batch_config = TrainConfig(
            method=method,
            steps=steps,
            seed=seed,
            n_envs=n_envs,
            env=EnvConfig(opponents=opponents, frame_skip=frame_skip, points=points),
            human=HumanRewardConfig(weight=human_weight),
            ppo=ppo,
            eval_every=eval_every,
        )
        return _train_batch(
            batch_config, db, out, participant, list(condition or []), workers, address, retries, progress
        )
    source_db = db if method != "ppo" else None
    demo, fb, note = _load_data(demos, source_db, participant, list(condition or []), simulate, seed)
    if method != "ppo" and demo is None:
        raise ValueError(f"{method} needs demonstrations: give --demos FILE, --db DB or --simulate s1|s2")
    strategy = feedback or simulate
    if strategy is None and teacher in ("skill", "random"):
        strategy = "s1"  # these rules judge no style; the strategy is recorded but unused
    if teacher is not None and strategy is None:
        raise ValueError(
            f"--teacher {teacher} judges style by a strategy: give --feedback s1|s2 or --simulate as well"
        )
    config = TrainConfig(
        method=method,
        steps=steps,
        seed=seed,
        n_envs=n_envs,
        env=EnvConfig(opponents=opponents, frame_skip=frame_skip, points=points),
        feedback_strategy=strategy if method == "gailhf" else None,
        teacher=teacher or "style",
        human=HumanRewardConfig(weight=human_weight),
        init=str(init) if init is not None else None,
        ppo=ppo,
        eval_every=eval_every,
    )
    if method == "gailhf" and strategy is None and (fb is None or len(fb.values) == 0):
        raise ValueError(
            "gailhf needs feedback: a --demos/--db with feedback, or --feedback s1|s2 or --simulate "
            "(a simulated evaluator; --teacher skill or random needs neither)"
        )
    from tqdm import tqdm

    from study.learning.train import record_run, save_model, train, write_curve_csv

    bar = tqdm(total=steps, desc=f"haru train {method}", unit="step", disable=not progress, file=sys.stderr)
    try:
        result = train(config, demo, fb, progress=bar)
    finally:
        bar.close()
    if strategy is not None and method == "gailhf":
        who = f"simulated evaluator, teacher {config.teacher} ({strategy})"
        note = {**note, "feedback": who, "teacher": config.teacher, "simulated": True}
    note["opponents"] = list(opponents)
    if init is not None:
        from study.game.model_file import file_sha256

        note["init"] = {"model": str(init), "sha256": file_sha256(init)}
    command = "haru " + " ".join(shlex.quote(a) for a in sys.argv[1:]) if sys.argv[1:] else ""
    meta = save_model(result, out, name=out.stem, data=note, command=command)
    write_curve_csv(out.with_suffix(".csv"), result.curve, method=method, strategy=simulate or "-", seed=seed)
    if db is not None:
        model_id, run_id = record_run(
            db, meta, out, result.curve, strategy=simulate, seed=seed, participant=participant
        )
        typer.echo(f"{db}: model {model_id}, training run {run_id} with {len(result.curve)} curve points")
    typer.echo(
        f"{out}: {result.steps_per_s:.0f} steps/s, {len(result.curve)} episodes, "
        f"last evaluation {result.evals[-1] if result.evals else '-'}; sha256 {meta['sha256'][:12]}"
    )


def _train_batch(
    config,
    db: str | Path,
    out: Path,
    participant: str | None,
    conditions: list[str],
    workers: int | None,
    address: str | None,
    retries: int,
    progress: bool,
) -> None:
    """``haru train --batch``: one model per participant, printed one line each."""
    from study.learning.batch import train_participants
    from study.learning.distributed import Engine

    command = "haru " + " ".join(shlex.quote(a) for a in sys.argv[1:]) if sys.argv[1:] else ""
    runs = train_participants(
        config,
        db,
        out,
        participants=[participant] if participant else None,
        conditions=conditions or None,
        engine=Engine(workers=workers, address=address, retries=retries),
        progress=progress,
        command=command,
        log=typer.echo,
    )
    failed = [r for r in runs if r.error]
    typer.echo(f"{db}: {len(runs) - len(failed)} of {len(runs)} participants' models trained into {out}")
    if failed:
        typer.echo("; ".join(f"{r.participant}: {r.error}" for r in failed), err=True)
        raise typer.Exit(1)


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
    progress: bool = typer.Option(True, "--progress/--no-progress", help="show a progress bar on stderr"),
) -> None:
    """The preliminary study with simulated players (S1, S2, P1..P5): GAIL vs GAILHF vs demonstrations.

    Writes OUT/summary.json (teacher, frame_skip, steps, seeds, the budget, per-player scores,
    diagnostics and measures, gailhf_vs_gail: the paired t-test over players, measures: the same
    test per --measure, and each run's node and status), scores.csv (a column per --measure),
    curves.csv, runs/ (one record per finished run) and the models.
    """
    from study.learning.distributed import Engine
    from study.learning.experiment import ExperimentConfig, run_preliminary

    base = ExperimentConfig.quick() if quick else ExperimentConfig()
    chosen = tuple(p.strip() for p in players.split(",")) if players else None
    given = {"steps": steps, "seeds": seeds, "test_rounds": rounds, "players": chosen, "teacher": teacher}
    given["measures"] = tuple(measure) if measure else None
    overrides = {k: v for k, v in given.items() if v is not None}
    config = ExperimentConfig(**{**base.as_kwargs(), **overrides})
    engine = Engine(workers=workers, address=address, retries=retries)
    summary = run_preliminary(config, out, engine=engine, resume=resume, progress=progress, log=typer.echo)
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
