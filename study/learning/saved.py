"""A trained model's outputs: the zip and its sidecar, its rows in the study's store, its curve as CSV.

``save_model`` writes both files privately and atomically (``study.store.files``), the sidecar
through ``model_file.write_sidecar``; ``record_run`` stores the model, its training run and
its learning curve; ``write_curve_csv`` writes the curve beside the model.
"""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from study.game.model_file import file_sha256, sidecar_path, write_sidecar
from study.learning.config import to_dict
from study.store.db import open_db
from study.store.files import private_dir, private_temp_dir, publish, write_once
from study.store.model_rows import add_curve_points, add_model_file, add_training_run

if TYPE_CHECKING:
    from study.learning.train import TrainResult

__all__ = ["save_model", "record_run", "write_curve_csv"]


def save_model(
    result: TrainResult,
    path: str | Path,
    *,
    name: str,
    data: dict,
    metrics: dict | None = None,
    command: str = "",
) -> dict:
    """Write the model zip and its sidecar ``<path>.json``; the sidecar as a dict.

    Both are ``0600``, written in a fresh private folder beside ``path`` and renamed into
    place, so nothing is written through a link there (``study.store.files``).
    """
    final = Path(path)
    if final.suffix != ".zip":
        raise ValueError(f"--out {final} must end in .zip")
    tmp = private_temp_dir(private_dir(final.parent))
    try:
        meta = _save_files(result, tmp / final.name, name=name, data=data, metrics=metrics, command=command)
        publish(tmp / sidecar_path(final).name, sidecar_path(final), replace=True)
        publish(tmp / final.name, final, replace=True)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return meta


def _save_files(
    result: TrainResult, path: Path, *, name: str, data: dict, metrics: dict | None, command: str
) -> dict:
    result.model.save(
        path,
        exclude=[
            "env",
            "_last_obs",
            "_last_original_obs",
            "_last_episode_starts",
            "ep_info_buffer",
            "ep_success_buffer",
            "rollout_buffer",
        ],
    )
    meta = {
        "name": name,
        "kind": result.config.method,
        "sha256": file_sha256(path),
        "frame_skip": result.config.env.frame_skip,
        "serve": result.config.env.serve.to_json(),
        "config": to_dict(result.config),
        "data": data,
        "metrics": {
            "train_seconds": round(result.seconds, 2),
            "bc_seconds": round(result.bc_seconds, 2),
            "steps_per_s": round(result.steps_per_s, 1),
            "bc_accuracy": result.bc_accuracy,
            "feedback_labels": result.feedback_labels,
            **({"human_reward_rule": result.human_reward_rule} if result.human_reward_rule else {}),
            "evals": result.evals,
            **({"diagnostics": result.diagnostics} if result.diagnostics else {}),
            **(metrics or {}),
        },
        "command": command,
    }
    write_sidecar(path, meta)
    return meta


def record_run(
    db: str | Path,
    meta: dict,
    path: str | Path,
    curve: list[tuple[int, float]],
    *,
    strategy: str | None,
    seed: int,
    participant: str | None = None,
) -> tuple[int, int]:
    """Store the model, its training run and learning curve in the study database; (model id, run id).

    ``strategy`` is the strategy imitated (a simulated demonstrator's, or None); whose
    recorded rounds were learned from goes into the run's config as ``participant``.
    """
    conn = open_db(db)
    try:
        model_id = add_model_file(conn, str(path), meta)
        run_config = {**meta["config"], "participant": participant} if participant else meta["config"]
        run_id = add_training_run(
            conn, model_id=model_id, method=meta["kind"], strategy=strategy, seed=seed, config=run_config
        )
        add_curve_points(conn, run_id, _one_point_per_step(curve))
    finally:
        conn.close()
    return model_id, run_id


def _one_point_per_step(curve: list[tuple[int, float]]) -> list[tuple[int, float]]:
    """One curve point per step: parallel envs' episodes ending on one step are averaged (the store's key)."""
    by_step: dict[int, list[float]] = {}
    for step, reward in curve:
        by_step.setdefault(int(step), []).append(float(reward))
    return [(s, float(np.mean(r))) for s, r in sorted(by_step.items())]


def write_curve_csv(
    path: str | Path, curve: list[tuple[int, float]], *, method: str, strategy: str, seed: int
) -> None:
    """The learning curve as CSV: ``method,strategy,seed,step,episode_reward``."""
    lines = ["method,strategy,seed,step,episode_reward"]
    lines += [f"{method},{strategy},{seed},{s},{r:g}" for s, r in curve]
    write_once(path, ("\n".join(lines) + "\n").encode("utf-8"), replace=True)
