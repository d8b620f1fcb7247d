"""The preliminary study, simulated: GAIL vs GAILHF vs the demonstrations (the paper's Fig. 6, Table I).

Players (all simulated, labelled so): ``S1`` and ``S2`` demonstrate Strategy 1 and 2
at a good skill; ``P1``..``P5`` are naive players of rising skill (slower reactions,
more noise and more feedback mistakes for the lower numbers). For each player we
record ``demo_rounds`` rounds against the house opponent (Strategy 1, 4-frame
reaction, 5% noise), train GAIL and GAILHF (GAILHF with a simulated evaluator of the
player's strategy giving ``feedback_labels`` labels online, judging by ``teacher``:
``style``, ``skill``, ``mixed``, ``random`` or a plug-in, see ``teachers``) over
``seeds`` seeds, and test each model for ``test_rounds`` rounds against the same house
opponent. A player may also be given as ``NAME=SPEC`` with SPEC a strategy (``s2`` or
a plug-in ``package.module:Class``), played at S1's skill.

Every run trains with its method's defaults (``TrainConfig.for_method``, as ``haru train``
does), so at the methods' one frame skip (``study_frame_skip``). A researcher's behaviour
``measures`` (``measures.Measure``, ``package.module:function``) are applied to each complete
test round.

``summary.json`` holds ``frame_skip``, ``steps``, ``seeds``, the whole budget (``config``),
``teacher``, per player (``players``, keyed by name) the mean scores, fidelity, reward
diagnostics (``diagnostics``, see ``train.reward_diagnostics``) and measures, and
``gailhf_vs_gail``: the paired t-test over players of their mean GAILHF and GAIL scores
(``paired_test``, through ``study.ttest``), ``gailhf_vs_demonstrations`` the
same test of GAILHF against the demonstrators' own scores, ``means`` the means over players
(``demonstrations``, ``gail``, ``gailhf`` and each method's style fidelity); ``measures`` holds per measure
the mean over players of each method's per-player means (``gail``, ``gailhf``) and the same
paired test of them (``mean_diff``, ``t``, ``p``, ``n_players``).

Outputs in ``out``: ``scores.csv`` and ``curves.csv`` (their contract: ``study.tables``),
``summary.json``, the models under ``models/`` and one record per finished run under ``runs/``
(what ``resume`` reads). Each (player, method, seed) run is one job of ``distributed.run_jobs``
(``run_one``: demonstrations, training, evaluation), in this process or as a Ray task;
``summary["runs"]`` gives each one's status, node and error.

This module runs the study. Its definition (players, budget, the plan of runs) is
``experiment_config``; its tables and summary are ``experiment_outputs``.
"""

from __future__ import annotations

import json
import os
import shutil
import time
from collections.abc import Callable
from pathlib import Path

from study.game.model_file import sidecar_path
from study.game.players import PolicyActor
from study.learning.config import TrainConfig
from study.learning.data import from_trajectories
from study.learning.distributed import Engine, Job, Outcome, pack_model, run_jobs, unpack_model
from study.learning.evaluate import EvalConfig, evaluate
from study.learning.experiment_config import (
    METHODS,
    PLAYERS,
    ExperimentConfig,
    SimPlayer,
    plan,
    recorded_budget,
    resolve_players,
    run_key,
    study_frame_skip,
)
from study.learning.experiment_outputs import brief, paired_test, summarise, write_tables
from study.learning.measures import apply_measure, load_measure, measure_name
from study.learning.simulated import record_demonstrations
from study.learning.train import train

__all__ = [
    "SimPlayer",
    "PLAYERS",
    "METHODS",
    "ExperimentConfig",
    "study_frame_skip",
    "run_preliminary",
    "run_one",
    "demonstrations",
    "train_config",
    "run_key",
    "resolve_players",
    "paired_test",
]


def demonstrations(config: ExperimentConfig, name: str) -> list:
    """Player ``name``'s recorded demonstration rounds (the same for every method and seed)."""
    players = resolve_players(config.players)
    player = players[name]
    return record_demonstrations(
        player.strategy,
        rounds=config.demo_rounds,
        seed=1 + list(players).index(name),
        player_config=player.scripted(),
        points=config.points,
        max_frames=config.max_frames,
    )


def train_config(
    config: ExperimentConfig, player: SimPlayer, method: str, seed: int, one_core: bool = False
) -> TrainConfig:
    """The training settings of one (player, method, seed) run: the method's defaults, the study's budget."""
    return TrainConfig.for_method(
        method,
        env={"points": config.points, "max_frames": config.max_frames},
        steps=config.steps,
        seed=seed,
        n_envs=config.n_envs,
        subproc=config.subproc and not one_core,
        workers=1 if one_core else None,  # a one-core task: its rollouts in one worker process
        rollout=config.rollout,
        preset=config.preset,
        feedback_strategy=player.strategy if method == "gailhf" else None,
        teacher=config.teacher,
        feedback_rate=config.feedback_rate,
        feedback_mistakes=player.mistake_rate,
        feedback_budget=config.feedback_labels,
        eval_every=0,
    )


def run_one(config: ExperimentConfig, name: str, method: str, seed: int, one_core: bool = False) -> dict:
    """One (player, method, seed) run: demonstrations, training, evaluation; its results as plain data.

    Writes nothing: the model comes back as bytes (``model``, ``sidecar``), so a worker on
    any node can run it. ``one_core`` trains in this process (a worker's one core).
    """
    player = resolve_players(config.players)[name]
    trajs = demonstrations(config, name)
    demos = from_trajectories(trajs, source=f"simulated {name}")
    tc = train_config(config, player, method, seed, one_core)
    result = train(tc, demos)
    key = run_key(name, method, seed)
    model, sidecar = pack_model(
        result,
        name=key,
        data={
            "player": name,
            "simulated": True,
            "demo_rounds": config.demo_rounds,
            "teacher": config.teacher if method == "gailhf" else None,
        },
    )
    res = evaluate(
        PolicyActor(result.model, tc.env.frame_skip, serve=result.config.env.serve),
        "s1",
        EvalConfig(
            rounds=config.test_rounds, seed=1000 + seed, points=config.points, max_frames=config.max_frames
        ),
        keep_trajectories=bool(config.measures),
    )
    complete = [t for t in res.trajectories if t.status == "complete"]  # the rounds ``scores`` lists
    fns = {spec: load_measure(spec) for spec in config.measures}  # imported again in a Ray worker
    measures = {measure_name(s): [apply_measure(fn, s, t) for t in complete] for s, fn in fns.items()}
    return {
        "player": name,
        "method": method,
        "seed": seed,
        "demo_scores": [int(t.final_score[1] - t.final_score[0]) for t in trajs],
        "scores": [int(s) for s in res.scores],
        "measures": measures,  # per measure, one value (None for NaN) per score
        "curve": [[int(step), float(r)] for step, r in result.curve],
        "fidelity": float(res.strategy_fractions().get(player.strategy, float("nan"))),
        "diagnostics": brief(result.diagnostics),
        "mean_score": float(res.mean_score),
        "steps_per_s": float(result.steps_per_s),
        "model": model,
        "sidecar": sidecar,
    }


def _kept_runs(config: ExperimentConfig, out: Path) -> dict[str, dict]:
    """The finished runs of this same budget already in ``out/runs`` (what ``resume`` keeps)."""
    wanted = json.loads(json.dumps(config.as_kwargs()))
    kept: dict[str, dict] = {}
    for name, method, seed in plan(config):
        key = run_key(name, method, seed)
        record = out / "runs" / f"{key}.json"
        if not record.exists() or not (out / "models" / f"{key}.zip").exists():
            continue
        run = json.loads(record.read_text())
        if recorded_budget(run) != wanted:
            raise ValueError(
                f"--resume: {record} was run with another budget ({run.get('config')}); "
                "give the same options or a new --out"
            )
        kept[key] = run
    return kept


def _reuse_gail(config: ExperimentConfig, out: Path, source: Path, have: dict) -> dict[str, dict]:
    """The GAIL runs of the study in ``source`` that this budget would run again, copied into ``out``.

    GAIL learns no feedback, so a study that differs only in its ``teacher`` (or in how many
    ``seeds`` it ran: a run is its seed's whatever the count) trained the same GAIL models: their
    records and models are copied (the record notes ``reused_from``) instead of trained again; the
    runs in ``have`` are left as they are. A record of another budget is refused in one line.
    """
    wanted = json.loads(json.dumps(config.as_kwargs()))
    kept: dict[str, dict] = {}
    for name, method, seed in plan(config):
        key = run_key(name, method, seed)
        record, model = source / "runs" / f"{key}.json", source / "models" / f"{key}.zip"
        if method != "gail" or key in have or not record.exists() or not model.exists():
            continue
        run = json.loads(record.read_text())
        free = ("teacher", "seeds")
        theirs = {k: v for k, v in recorded_budget(run).items() if k not in free}
        if theirs != {k: v for k, v in wanted.items() if k not in free}:
            raise ValueError(
                f"--gail-from: {record} was run with another budget ({run.get('config')}); "
                "name a study of the same options but the teacher and the seeds"
            )
        for src in (model, sidecar_path(model)):
            if src.exists():
                shutil.copyfile(src, out / "models" / src.name)
        run.update(config=wanted, reused_from=str(source))
        (out / "runs" / f"{key}.json").write_text(json.dumps(run) + "\n")
        kept[key] = run
    return kept


def run_preliminary(
    config: ExperimentConfig,
    out: str | Path,
    *,
    engine: Engine | None = None,
    resume: bool = False,
    gail_from: str | Path | None = None,
    progress: bool = False,
    log: Callable[[str], None] = print,
) -> dict:
    """Run the study; write ``scores.csv``, ``curves.csv``, ``summary.json``; the summary.

    Each run is a job of ``engine`` (default: one after another in this process); this
    driver alone writes ``out``: each finished run's record (``runs/KEY.json``) and model as
    it comes back, and the tables, always in the order of ``plan``, so they are the same
    whatever the number of workers. A run that failed after its retries is listed with its
    error in ``summary["runs"]``; ``resume`` keeps the finished runs of ``out`` and does the rest;
    ``gail_from`` takes the GAIL runs of another teacher's study of this budget (``_reuse_gail``).
    """
    engine = engine or Engine()
    out = Path(out)
    (out / "runs").mkdir(parents=True, exist_ok=True)
    (out / "models").mkdir(parents=True, exist_ok=True)
    runs = _kept_runs(config, out) if resume else {}
    status = {key: {"status": "kept", "node": run.get("node")} for key, run in runs.items()}
    if resume:
        log(f"resume: {len(runs)} of {len(plan(config))} runs kept from {out}")
    if gail_from is not None:
        reused = _reuse_gail(config, out, Path(gail_from), runs)
        runs.update(reused)
        status.update({k: {"status": "reused", "from": str(gail_from)} for k in reused})
        gail = sum(1 for _, m, _ in plan(config) if m == "gail")
        log(f"gail-from: {len(reused)} of {gail} GAIL runs reused from {gail_from}")
    stored = json.loads(json.dumps(config.as_kwargs()))
    t_start = time.perf_counter()

    def done(outcome: Outcome) -> str:
        if not outcome.ok:
            status[outcome.key] = {
                "status": "failed",
                "error": outcome.error,
                "seconds": round(outcome.seconds, 1),
            }
            write_tables(config, out, runs)
            return f"{outcome.key}: FAILED after {engine.retries} retries: {outcome.error}"
        run = dict(outcome.value)
        unpack_model(out / "models" / f"{outcome.key}.zip", run.pop("model"), run.pop("sidecar"))
        run.update(config=stored, node=outcome.node, seconds=round(outcome.seconds, 1))
        record = out / "runs" / f"{outcome.key}.json"
        partial = record.with_suffix(".json.partial")  # a record appears whole or not at all (Ctrl-C)
        partial.write_text(json.dumps(run) + "\n")
        os.replace(partial, record)
        runs[outcome.key] = run
        status[outcome.key] = {"status": "done", "node": outcome.node, "seconds": run["seconds"]}
        write_tables(config, out, runs)
        score = run["mean_score"]
        score = "no complete test round" if score != score else f"mean score {score:+.2f}"
        return (
            f"{run['player']} {run['method']} seed {run['seed']}: {score}, "
            f"fidelity {run['fidelity']:.2f}, {run['steps_per_s']:.0f} steps/s, "
            f"{time.perf_counter() - t_start:.0f} s so far"
        )

    one_core = engine.uses_ray
    jobs = [
        Job(run_key(n, m, s), run_one, (config, n, m, s, one_core))
        for n, m, s in plan(config)
        if run_key(n, m, s) not in runs
    ]
    run_jobs(jobs, engine, on_done=done, progress=progress, log=log)
    summary = summarise(config, runs)
    summary["runs"] = {run_key(*k): status.get(run_key(*k), {"status": "missing"}) for k in plan(config)}
    summary["failed"] = sorted(k for k, v in status.items() if v["status"] == "failed")
    summary["engine"] = {"workers": engine.workers, "address": engine.address, "retries": engine.retries}
    summary["seconds"] = round(time.perf_counter() - t_start, 1)
    write_tables(config, out, runs)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary
