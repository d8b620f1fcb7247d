"""A model per participant: every participant of a study database trained from their own rounds.

``train_participants`` is the driver of ``haru train METHOD --batch``: it reads each
participant's recorded rounds and labels from the store (``data.from_store``), hands
them to one job each (``train_one``, run by ``distributed.run_jobs``: in this process or
as Ray tasks), and, as each model comes back, writes ``OUT/<participant>_<method>_seed<seed>.zip``
with its sidecar and curve CSV and records the model, its training run and curve in the
store (``saved.record_run``, with the participant in the run's config). Only this
driver touches the store, reading and writing; the workers get data and give bytes back.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from study.learning.config import TrainConfig
from study.learning.data import Demonstrations, Feedback, from_store
from study.learning.distributed import Engine, Job, Outcome, pack_model, run_jobs, unpack_model
from study.learning.saved import record_run, write_curve_csv
from study.learning.train import train
from study.store.db import open_db
from study.store.round_rows import rounds

__all__ = ["BatchRun", "stored_participants", "train_one", "train_participants"]


@dataclass(frozen=True, slots=True)
class BatchRun:
    """One participant's model: where it went and its store ids, or why there is none."""

    participant: str
    path: Path | None = None
    model_id: int | None = None
    run_id: int | None = None
    node: str | None = None
    error: str | None = None


def stored_participants(db: str | Path, conditions: list[str] | None = None) -> list[str]:
    """Participants with at least one finished recorded round (of ``conditions``, when given), sorted."""
    conn = open_db(db, create=False)
    try:
        table = rounds(conn)
    finally:
        conn.close()
    if conditions:
        table = table[table["condition"].isin(list(conditions))]
    table = table[(table["status"] != "running") & (table["frames"] > 0)]
    return sorted({str(p) for p in table["participant"]})


def train_one(config: TrainConfig, demos: Demonstrations, feedback: Feedback, name: str, data: dict) -> dict:
    """Train one participant's model (a job's body); the model as bytes, its sidecar and curve."""
    result = train(config, demos, feedback)
    model, sidecar = pack_model(result, name=name, data=data)
    return {
        "model": model,
        "sidecar": sidecar,
        "curve": [(int(s), float(r)) for s, r in result.curve],
        "steps_per_s": float(result.steps_per_s),
    }


def train_participants(
    config: TrainConfig,
    db: str | Path,
    out: str | Path,
    *,
    participants: list[str] | None = None,
    conditions: list[str] | None = None,
    engine: Engine | None = None,
    progress: bool = False,
    command: str = "",
    log: Callable[[str], None] = print,
) -> list[BatchRun]:
    """Train ``config.method`` for each participant (default: all with rounds); a ``BatchRun`` each."""
    engine = engine or Engine()
    if config.method not in ("gail", "gailhf"):
        raise ValueError(f"--batch learns from participants' rounds: use gail or gailhf, not {config.method}")
    out = Path(out)
    if out.suffix == ".zip":
        raise ValueError(f"--out {out}: with --batch give a folder for the participants' models")
    who = participants or stored_participants(db, conditions)
    if not who:
        raise ValueError(f"no participant of {db} has finished recorded rounds; record rounds first")
    job_config = dataclasses.replace(config, subproc=config.subproc and not engine.uses_ray)
    jobs, runs = [], {}
    for participant in who:
        demos, fb = from_store(db, participant=participant, conditions=conditions)
        if config.method == "gailhf" and len(fb.values) == 0:
            runs[participant] = BatchRun(participant, error="no feedback labels stored; gailhf needs some")
            log(f"{participant}: skipped, no feedback labels stored (gailhf needs some)")
            continue
        name = f"{participant}_{config.method}_seed{config.seed}"
        data = {
            "db": str(db),
            "participant": participant,
            "conditions": conditions or None,
            "rounds": len(demos.round_starts),
            "source": demos.source,
            "frames": len(demos.states),
            "feedback_samples": len(fb.values),
            "simulated": demos.simulated,
        }
        jobs.append(Job(participant, train_one, (job_config, demos, fb, name, data)))

    def done(outcome: Outcome) -> str:
        if not outcome.ok:
            runs[outcome.key] = BatchRun(outcome.key, node=outcome.node, error=outcome.error)
            return f"{outcome.key}: FAILED after {engine.retries} retries: {outcome.error}"
        value = outcome.value
        meta = {**value["sidecar"], "command": command}
        meta["data"] = {**meta["data"], "node": outcome.node}
        path = out / f"{meta['name']}.zip"
        unpack_model(path, value["model"], meta)
        write_curve_csv(
            path.with_suffix(".csv"), value["curve"], method=config.method, strategy="-", seed=config.seed
        )
        model_id, run_id = record_run(
            db, meta, path, value["curve"], strategy=None, seed=config.seed, participant=outcome.key
        )
        runs[outcome.key] = BatchRun(outcome.key, path, model_id, run_id, outcome.node)
        return (
            f"{outcome.key}: {path}, model {model_id}, training run {run_id}, "
            f"{value['steps_per_s']:.0f} steps/s, {outcome.seconds:.0f} s"
        )

    run_jobs(jobs, engine, on_done=done, progress=progress, log=log)
    return [runs[p] for p in who]
