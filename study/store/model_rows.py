"""The models and how they were trained: ``models``, ``training_runs`` and ``curve_points``."""

from __future__ import annotations

import json

from study.store.db import Connection, StoreError, check_choice, found, write
from study.store.db import now as _now
from study.store.schema import MODEL_KINDS
from study.store.shared import json_text, listing

__all__ = [
    "add_model",
    "add_model_file",
    "add_training_run",
    "set_run_model",
    "add_curve_points",
    "model_id_for",
    "taught_versions",
    "model_files",
    "curves",
    "models",
    "training_runs",
]

curves = listing(
    "curves",
    "Learning curves: ``method, strategy, seed, step, episode_reward, run_id, model_id``.",
    "SELECT t.method, t.strategy, t.seed, c.step, c.episode_reward, t.id AS run_id, t.model_id "
    "FROM curve_points c JOIN training_runs t ON t.id = c.run_id ORDER BY t.id, c.step",
)


models = listing(
    "models",
    "Models: ``model_id, kind, path, sha256, config, data, metrics`` (JSON text), ``created_at``.",
    "SELECT id AS model_id, kind, path, sha256, config, data, metrics, created_at FROM models ORDER BY id",
)


training_runs = listing(
    "training_runs",
    "Training runs: ``run_id, model_id, method, strategy, seed, config`` (JSON text), ``created_at``.",
    "SELECT id AS run_id, model_id, method, strategy, seed, config, created_at "
    "FROM training_runs ORDER BY id",
)


def add_model(
    conn: Connection, *, kind: str, path: str, sha256: str, config: dict, data: dict, metrics: dict
) -> int:
    """Record a model file (scripted|ppo|gail|gailhf) with how it was made; its id."""
    check_choice(kind, MODEL_KINDS, "model kind")
    with write(conn):
        cur = conn.execute(
            "INSERT INTO models (kind, path, sha256, config, data, metrics, created_at) "
            "VALUES (?, ?, ?, ?, ?, ?, ?) RETURNING id",
            (
                kind,
                str(path),
                sha256,
                json_text(config, "config"),
                json_text(data, "data"),
                json_text(metrics, "metrics"),
                _now(),
            ),
        )
        return int(cur.fetchall()[0][0])  # to the end: the statement is done


def add_model_file(conn: Connection, path: str, meta: dict) -> int:
    """Record a model file from its sidecar ``meta`` (``kind``, ``sha256``, ``config``, ``data``,
    ``metrics``: ``study.game.model_file``); its id."""
    return add_model(
        conn,
        kind=meta["kind"],
        path=str(path),
        sha256=meta["sha256"],
        config=meta["config"],
        data=meta["data"],
        metrics=meta["metrics"],
    )


def add_training_run(
    conn: Connection,
    *,
    model_id: int | None,
    method: str,
    strategy: str | None,
    seed: int,
    config: dict,
) -> int:
    """Record a training run (its learning curve follows with ``add_curve_points``); its id."""
    with write(conn):
        cur = conn.execute(
            "INSERT INTO training_runs (model_id, method, strategy, seed, config, created_at) "
            "VALUES (?, ?, ?, ?, ?, ?) RETURNING id",
            (model_id, method, strategy, int(seed), json_text(config, "config"), _now()),
        )
        return int(cur.fetchall()[0][0])  # to the end: the statement is done


def set_run_model(conn: Connection, run_id: int, model_id: int) -> None:
    """Record ``model_id`` as the newest model a (live) training run has produced."""
    with write(conn):
        cur = conn.execute("UPDATE training_runs SET model_id = ? WHERE id = ?", (int(model_id), int(run_id)))
        found(cur, "training run", run_id)


def add_curve_points(conn: Connection, run_id: int, rows: list[tuple[int, float]]) -> None:
    """Add (step, episode_reward) points to a run's learning curve (a step again replaces it)."""
    data = [(int(run_id), int(step), float(reward)) for step, reward in rows]
    with write(conn):
        if conn.execute("SELECT 1 FROM training_runs WHERE id = ?", (int(run_id),)).fetchone() is None:
            raise StoreError(f"no training run {run_id} in the database; add_training_run first")
        conn.executemany(
            "INSERT INTO curve_points (run_id, step, episode_reward) VALUES (?, ?, ?) "
            "ON CONFLICT (run_id, step) DO UPDATE SET episode_reward = excluded.episode_reward",
            data,
        )


def model_id_for(conn: Connection, sha256: str) -> int | None:
    """The id of the first model recorded with this sha256, or None."""
    row = conn.execute("SELECT id FROM models WHERE sha256 = ? ORDER BY id LIMIT 1", (sha256,)).fetchone()
    return None if row is None else int(row[0])


def taught_versions(
    conn: Connection, *, session_id: int | None = None, participant: str | None = None
) -> list[dict]:
    """The model versions taught live in a session (or in any session of ``participant``), oldest first.

    Each: ``model_id``, ``path``, ``sha256``, ``created_at`` and the model's ``teaching`` data
    (session, participant, version, rounds, labels). A taught model is one whose data holds a
    ``teaching`` entry (``study.learning.live``).
    """
    rows = conn.execute("SELECT id, path, sha256, data, created_at FROM models ORDER BY id")
    out = []
    for model_id, path, sha256, data, created in rows:
        teaching = json.loads(data or "{}").get("teaching")
        if not isinstance(teaching, dict):
            continue
        if session_id is not None and teaching.get("session") != int(session_id):
            continue
        if participant is not None and teaching.get("participant") != participant:
            continue
        out.append(
            {
                "model_id": int(model_id),
                "path": str(path),
                "sha256": str(sha256),
                "created_at": created,
                "teaching": teaching,
            }
        )
    return out


def model_files(conn: Connection) -> list[tuple[int, str, str, str | None]]:
    """(id, kind, path, sha256) of every model the store records."""
    return [tuple(r) for r in conn.execute("SELECT id, kind, path, sha256 FROM models ORDER BY id")]
