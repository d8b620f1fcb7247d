"""`haru train`: Haru learns by GAIL, GAILHF or self-learned PPO; the model is saved with its sidecar.

The command parses and calls: ``TrainConfig.for_method`` builds the config from the method's
defaults and the options given; the helpers below refuse what cannot train, load the data, and
train, save and record.
"""

from __future__ import annotations

import shlex
import sys
from pathlib import Path
from typing import Annotated

import typer

__all__ = ["train_cmd"]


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


# ``haru train``'s options, each a type with its flag and help; the defaults are in ``train_cmd``.
Method = Annotated[str, typer.Argument(help="gail, gailhf or ppo")]
Steps = Annotated[int, typer.Option("--steps", help="environment steps (policy decisions)")]
Seed = Annotated[int, typer.Option("--seed", help="seed of the env, the networks and the simulated data")]
Out = Annotated[
    Path, typer.Option("--out", help="model file to write (.zip; a .json sidecar and .csv curve go beside)")
]
Demos = Annotated[
    Path | None, typer.Option("--demos", help="a trajectory saved by 'haru play --save' (or a save_npz file)")
]
Db = Annotated[
    str | None,
    typer.Option(
        "--db",
        help="study database (a file or a postgresql:// URL): read demonstrations/feedback, store the run",
    ),
]
Participant = Annotated[
    str | None, typer.Option("--participant", help="with --db: whose rounds to learn from")
]
Condition = Annotated[
    list[str],
    typer.Option(
        "--condition", help="with --db: only rounds of this condition (repeatable), e.g. strategy_1"
    ),
]
Simulate = Annotated[
    str | None,
    typer.Option(
        "--simulate",
        help="s1, s2 or package.module:Class (a ScriptedPlayer): record 4 rounds of a simulated demonstrator",
    ),
]
Feedback = Annotated[
    str | None,
    typer.Option(
        "--feedback",
        help="s1, s2 or package.module:Class: the strategy a simulated evaluator judges style by during "
        "training (gailhf; default: --simulate's)",
    ),
]
Teacher = Annotated[
    str | None,
    typer.Option(
        "--teacher",
        help="the simulated evaluator's rule (gailhf): style (default), skill, mixed, random (null control) "
        "or package.module:Class (a TeacherRule); presses 0.3-1 s late, credited by study.game.feedback",
    ),
]
HumanWeight = Annotated[
    float | None,
    typer.Option(
        "--human-weight",
        min=0.0,
        help="weight of the human reward beside D's (r = r_D + w r_h; default 1, the paper's; the preset's)",
    ),
]
PresetName = Annotated[
    str | None,
    typer.Option(
        "--preset",
        help="gail/gailhf settings that go together (study.learning.config.PRESETS): teachable (an "
        "entropy bonus, the BC anchor on returns only, the human reward weighted 10, PPO lr 1e-3), "
        "under which feedback shaped Haru in results/feedback_shapes",
    ),
]
Opponent = Annotated[
    list[str],
    typer.Option(
        "--opponent",
        help="training opponent(s), one drawn per episode: s1, s2, s1-human, s2-human, random, MODEL",
    ),
]
NEnvs = Annotated[
    int,
    typer.Option("--n-envs", help="training envs, split over one share per core (the first in this process)"),
]
FrameSkip = Annotated[
    int,
    typer.Option(
        "--frame-skip",
        help="emulator frames per policy decision (default: the method's, study.learning.config."
        "defaults_for: 1 for gail/gailhf, which copy a person who acts every frame; 4 for ppo)",
    ),
]
Points = Annotated[int, typer.Option("--points", help="points that end a training episode")]
ObserveOpponent = Annotated[
    bool,
    typer.Option(
        "--observe-opponent",
        help="opt-in: the observation's 13th feature, the opponent paddle's offset, so a strategy that "
        "watches the opponent can be imitated (a clone then meets opponents its demonstrations never "
        "showed: models/README.md)",
    ),
]
NEpochs = Annotated[
    int | None,
    typer.Option("--n-epochs", min=1, help="PPO's passes over each rollout (default: PPOConfig's)"),
]
BatchSize = Annotated[
    int | None, typer.Option("--batch-size", min=2, help="PPO's mini-batch size (default: PPOConfig's)")
]
Init = Annotated[
    Path | None,
    typer.Option("--init", help="continue from this model's policy (made by 'haru train', same method)"),
]
EvalEvery = Annotated[
    int | None,
    typer.Option(
        "--eval-every",
        min=0,
        help="steps between the 2-round evaluations in the sidecar's metrics.evals (default: ten over "
        "the run, at least 10,000 steps apart; 0: none). They change nothing that is learned",
    ),
]
Progress = Annotated[bool, typer.Option("--progress/--no-progress", help="show a progress bar on stderr")]
Rollout = Annotated[
    str,
    typer.Option(
        "--rollout",
        help="sync: the envs step in turn with the learner (SB3's draws, bit for bit); pipelined: "
        "worker processes collect each rollout while the learner learns from the last (faster, "
        "one update behind, their own seeded draws); workers: collected in workers, no overlap",
    ),
]
Batch = Annotated[
    bool,
    typer.Option(
        "--batch",
        help="with --db: a model for every participant (or --participant) from their own rounds and "
        "labels, into the folder --out, each recorded in the store",
    ),
]
Workers = Annotated[
    int | None,
    typer.Option("--workers", help="with --batch: models at once, one-core Ray tasks on a local Ray"),
]
Address = Annotated[
    str | None,
    typer.Option("--address", help="with --batch: join this running Ray cluster (HOST:PORT of its head)"),
]
Retries = Annotated[int, typer.Option("--retries", help="with --batch: tries again a failed training")]


def train_cmd(
    method: Method,
    steps: Steps = 30_000,
    seed: Seed = 0,
    out: Out = ...,  # required
    demos: Demos = None,
    db: Db = None,
    participant: Participant = None,
    condition: Condition = None,
    simulate: Simulate = None,
    feedback: Feedback = None,
    teacher: Teacher = None,
    human_weight: HumanWeight = None,
    preset: PresetName = None,
    opponent: Opponent = None,
    n_envs: NEnvs = 2,
    frame_skip: FrameSkip = None,
    points: Points = 5,
    observe_opponent: ObserveOpponent = False,
    n_epochs: NEpochs = None,
    batch_size: BatchSize = None,
    init: Init = None,
    eval_every: EvalEvery = None,
    rollout: Rollout = "sync",
    progress: Progress = True,
    batch: Batch = False,
    workers: Workers = None,
    address: Address = None,
    retries: Retries = 2,
) -> None:
    """Train Haru by GAIL, GAILHF or self-learned PPO and save the model with its sidecar.

    GAILHF's human reward: raw feedback (+0.1/-0.1) exists only live, from a simulated
    evaluator (--feedback/--simulate); stored labels (--db/--demos) reach training through
    H(s'), which needs 200 of them. Fewer stored labels and no evaluator is refused, never a
    silent GAIL. The sidecar's metrics.human_reward_rule says which applied.
    """
    from study.learning.config import TrainConfig
    from study.learning.human_reward import HumanRewardConfig
    from study.store.files import refuse_model_folder

    refuse_model_folder(out, "--out")
    _check_options(method, steps, simulate, feedback, teacher)
    conditions = list(condition or [])

    def config(**fields) -> TrainConfig:
        return TrainConfig.for_method(
            method,
            env={
                "opponents": tuple(opponent) if opponent else None,
                "frame_skip": frame_skip,
                "points": points,
                "observe_opponent": observe_opponent or None,
            },
            ppo={"n_epochs": n_epochs, "batch_size": batch_size},
            steps=steps,
            seed=seed,
            n_envs=n_envs,
            preset=preset,
            **({} if human_weight is None else {"human": HumanRewardConfig(weight=human_weight)}),
            eval_every=eval_every,
            rollout=rollout,
            **fields,
        )

    if batch:
        _refuse_batch_sources(db, {"--demos": demos, "--simulate": simulate, "--feedback": feedback,
                                   "--teacher": teacher, "--init": init})  # fmt: skip
        return _train_batch(config(), db, out, participant, conditions, workers, address, retries, progress)
    demo, fb, note = _load_data(
        demos, db if method != "ppo" else None, participant, conditions, simulate, seed
    )
    strategy = _feedback_strategy(method, demo, simulate, feedback, teacher)
    trained = config(
        feedback_strategy=strategy if method == "gailhf" else None,
        teacher=teacher or "style",
        init=str(init) if init is not None else None,
    )
    _refuse_no_feedback(method, strategy, fb)
    _train_and_save(trained, demo, fb, note, out, db, participant, simulate, strategy, init, progress)


def _refuse_no_feedback(method: str, strategy: str | None, fb) -> None:
    """gailhf with no evaluator and no stored labels is refused, never a silent GAIL."""
    if method == "gailhf" and strategy is None and (fb is None or len(fb.values) == 0):
        raise ValueError(
            "gailhf needs feedback: a --demos/--db with feedback, or --feedback s1|s2 or --simulate "
            "(a simulated evaluator; --teacher skill or random needs neither)"
        )


def _command() -> str:
    """The ``haru`` command line this process runs, recorded with what it makes."""
    return "haru " + " ".join(shlex.quote(a) for a in sys.argv[1:]) if sys.argv[1:] else ""


def _check_options(
    method: str, steps: int, simulate: str | None, feedback: str | None, teacher: str | None
) -> None:
    """Refuse an unknown method, no steps, an unknown player or teacher, and a teacher without gailhf."""
    from study.game.players import scripted_class
    from study.learning.config import defaults_for
    from study.learning.teachers import teacher_class

    defaults_for(method)  # refuses an unknown method
    if steps < 1:
        raise ValueError(f"--steps {steps} must be a positive number of env steps")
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


def _refuse_batch_sources(db: str | None, given: dict[str, object]) -> None:
    """``--batch`` reads each participant from the store: refuse no ``--db`` or another source."""
    extra = [flag for flag, value in given.items() if value is not None]
    if db is None or extra:
        raise ValueError(
            "--batch trains each participant from the store: give --db and leave out "
            + (", ".join(extra) if extra else "--demos/--simulate")
        )


def _feedback_strategy(
    method: str, demo, simulate: str | None, feedback: str | None, teacher: str | None
) -> str | None:
    """The strategy the simulated evaluator judges style by (None: none); refuses missing demonstrations."""
    if method != "ppo" and demo is None:
        raise ValueError(f"{method} needs demonstrations: give --demos FILE, --db DB or --simulate s1|s2")
    strategy = feedback or simulate
    if strategy is None and teacher in ("skill", "random"):
        strategy = "s1"  # these rules judge no style; the strategy is recorded but unused
    if teacher is not None and strategy is None:
        raise ValueError(
            f"--teacher {teacher} judges style by a strategy: give --feedback s1|s2 or --simulate as well"
        )
    return strategy


def _train_and_save(
    config,
    demo,
    fb,
    note: dict,
    out: Path,
    db: str | None,
    participant: str | None,
    simulate: str | None,
    strategy: str | None,
    init: Path | None,
    progress: bool,
) -> None:
    """Train with a progress bar, save the model, sidecar and curve, record the run in ``db``; print."""
    from tqdm import tqdm

    from study.learning.saved import record_run, save_model, write_curve_csv
    from study.learning.train import train

    method, steps, seed = config.method, config.steps, config.seed
    bar = tqdm(total=steps, desc=f"haru train {method}", unit="step", disable=not progress, file=sys.stderr)
    try:
        result = train(config, demo, fb, progress=bar)
    finally:
        bar.close()
    if strategy is not None and method == "gailhf":
        who = f"simulated evaluator, teacher {config.teacher} ({strategy})"
        note = {**note, "feedback": who, "teacher": config.teacher, "simulated": True}
    note["opponents"] = list(config.env.opponents)
    if init is not None:
        from study.game.model_file import file_sha256

        note["init"] = {"model": str(init), "sha256": file_sha256(init)}
    meta = save_model(result, out, name=out.stem, data=note, command=_command())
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

    runs = train_participants(
        config,
        db,
        out,
        participants=[participant] if participant else None,
        conditions=conditions or None,
        engine=Engine(workers=workers, address=address, retries=retries),
        progress=progress,
        command=_command(),
        log=typer.echo,
    )
    failed = [r for r in runs if r.error]
    typer.echo(f"{db}: {len(runs) - len(failed)} of {len(runs)} participants' models trained into {out}")
    if failed:
        typer.echo("; ".join(f"{r.participant}: {r.error}" for r in failed), err=True)
        raise typer.Exit(1)
