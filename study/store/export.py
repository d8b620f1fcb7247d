"""Tidy exports of a study database: one CSV per table, a codebook, Parquet when pyarrow is there.

``responses.csv`` has exactly ``participant,condition,item,score``: the file R, JASP
or pandas reads for the questionnaire analysis. The store holds no names. The host name,
process id and start time of the process writing each round (``rounds.writer_host``,
``writer_pid``, ``writer_start``) are kept for crash recovery only: they stay in the
database file and are never exported. The export folder (when created) is ``0700`` and
every file written ``0600`` (``study.store.files``), never through a link. A folder that
holds any file of an earlier export is refused, unless ``force``: then every such file is
removed first, so that a folder never mixes two exports.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

from study.state import STATE_FIELDS
from study.store import model_rows, protocol_rows, round_rows, session_rows
from study.store.db import Connection, StoreError, database_errors, db_path, explain, snapshot
from study.store.files import TargetExists, private_dir, private_open, refuse_model_folder

__all__ = ["export", "CODEBOOK", "EXPORTS", "RECOVERY_ONLY", "describe", "codebook_text", "export_files"]

_STATE = {f: d for f, d in zip(STATE_FIELDS, (
    "ball centre x in play-area pixels, seen from this side (own paddle on the left)",
    "ball centre y in play-area pixels from the top of the play area",
    "ball x velocity in pixels per frame, seen from this side (negative = towards own paddle)",
    "ball y velocity in pixels per frame",
    "own paddle centre y in play-area pixels",
    "opponent paddle centre y in play-area pixels",
    "1 while a ball is on the field, 0 while waiting for a serve",
), strict=True)}  # fmt: skip

# The rounds' crash-recovery columns: they stay in the database file, never exported.
RECOVERY_ONLY = ("writer_pid", "writer_host", "writer_start")

_P = "pseudonymous participant id (SIM... for simulated participants); never a name"
_T = "ISO 8601 UTC time"

CODEBOOK: dict[str, dict[str, str]] = {
    "responses": {
        "participant": _P,
        "condition": "condition id of the protocol the answer is about (e.g. imitated, self_learned)",
        "item": "questionnaire item id (from the instrument's YAML)",
        "score": "the answer given, an integer on the item's scale",
    },
    "answers": {
        "participant": _P,
        "session_id": "session the answer was given in",
        "condition": "condition id the answer is about",
        "instrument": "questionnaire instrument id the item belongs to",
        "item": "item id within the instrument",
        "value": "the answer given, an integer on the item's scale (the last one if it was changed)",
        "answered_at": f"{_T} the answer was (last) given",
    },
    "participants": {
        "participant": _P,
        "simulated": "True for a simulated participant (not a person), else False",
        "consent_time": f"{_T} informed consent was recorded; empty if none (simulated participants)",
        "demo_<key>": "answer to the demographic question <key> the protocol asks (e.g. demo_age); "
        "only the demographics the protocol lists are ever stored",
    },
    "sessions": {
        "participant": _P,
        "session_id": "session id",
        "order": "condition ids in play order, joined by '>'",
        "status": "registered, running, paused, complete or abandoned",
        "simulated": "True when the participant is simulated",
        "seed": "counterbalancing seed the order was drawn with",
        "protocol_id": "protocol the session follows (protocols.csv)",
        "protocol": "the protocol's name",
        "created_at": f"{_T} the session was created",
        "updated_at": f"{_T} of the last status change",
        "finished_at": f"{_T} the session became complete or abandoned; empty otherwise",
    },
    "session_steps": {
        "participant": _P,
        "session_id": "session id",
        "step": "protocol step completed (the session resumes at the first step not listed); "
        "the agents registered with the session are in agents.csv",
        "seq": "1, 2, ... in the order the steps were completed",
        "done_at": f"{_T} the step was completed",
    },
    "agents": {
        "participant": _P,
        "session_id": "session the agent was registered with",
        "condition": "condition id the agent plays Haru in",
        "path": "what was loaded: a model file's path relative to the protocol's project folder "
        "(absolute in sessions an older haru stored), or a scripted strategy's name",
        "sha256": "sha256 of the model file at registration (a resumed session must load the same file); "
        "empty for a scripted strategy",
        "registered_at": f"{_T} the agent was registered",
    },
    "rounds": {
        "participant": _P,
        "session_id": "session id",
        "condition": "condition id the round was played in",
        "round": "round index within the condition, from 1 (a replayed round keeps its index)",
        "opponent": "who played the right paddle against Haru: participant (the participant, also a "
        "simulated one), or the scripted player Haru played while the participant watched and judged "
        "(a teaching session's watch rounds, e.g. s1 = Strategy 1, simulated)",
        "score_haru": "Haru's (left paddle's) points; a finished score only when status is complete, "
        "else the last committed score",
        "score_opponent": "the right paddle's points, whoever played it (see opponent)",
        "score_human": "the participant's points; empty when the participant did not play the round "
        "(opponent is not participant)",
        "winner": "haru, participant (the participant played and won), opponent (a scripted opponent "
        "won a round the participant watched) or tie, by score; empty when no score was recorded",
        "status": "complete (played to its points), interrupted (cut short: Esc, window closed, crash or "
        "kill), stalled (ended for lack of progress: no serve for 10 s after a point, or no point for "
        "3 min), capped (stopped at its frame limit; a teaching session's watch rounds end so, after "
        "their set time, as they should) or running (playing); only complete rounds are finished scores",
        "round_id": "round id (frames.csv and feedback.csv refer to it)",
        "agent": "what played Haru: a scripted strategy name or a model",
        "model_id": "model that played Haru (models.csv); empty for scripted play",
        "model_version": "the taught model's version number within its teaching session (1, 2, ...); "
        "empty for any other Haru",
        "model_sha256": "sha256 of the model file that played",
        "frames": "frames stored for the round",
        "feedback": "feedback events stored for the round",
        "started_at": f"{_T} the round began",
        "finished_at": f"{_T} the round ended (however it ended) or was found interrupted",
    },
    "frames": {
        "round_id": "round id (rounds.csv)",
        "frame": "frame index within the round, from 0 (60 frames a second)",
        "time": "seconds since the round began",
        "action_haru": "Haru's action: 0 NOOP, 1 FIRE (serve), 2 UP, 3 DOWN",
        "action_human": "the human's action, same codes",
        "reward_haru": "Haru's reward this frame: +1 point won, -1 point lost, else 0",
        "reward_human": "the human's reward this frame",
        "score_haru": "Haru's points after this frame",
        "score_human": "the human's points after this frame",
        **{f"haru_{k}": f"Haru's ego state: {v}" for k, v in _STATE.items()},
        **{f"human_{k}": f"the human's ego state: {v}" for k, v in _STATE.items()},
    },
    "feedback": {
        "participant": _P,
        "round_id": "round id (rounds.csv)",
        "press_frame": "frame index of the round at which the key was pressed (60 frames a second)",
        "credited_frame": "frame index whose state the press labels: press_frame - 39 (a person presses "
        "0.3 to 1 s after what they judge, the middle of that window), or the round's first frame (0) "
        "when the press came earlier; empty for labels stored before haru recorded it (schema 6)",
        "value": "evaluative feedback on Haru: +0.1 good, -0.1 bad",
        "simulated": "True when a simulated evaluator gave it",
        "given_at": f"{_T} the feedback was given",
        **{
            f"haru_{k}": f"Haru's ego state at credited_frame (not at the press): {v}"
            for k, v in _STATE.items()
        },
    },
    "serves": {
        "participant": _P,
        "round_id": "round id (rounds.csv)",
        "frame": "frame index of the first frame with the ball back in play after a point",
        "side": "who served: left (Haru) or right (the human); the side that won the point serves",
        "delay_frames": "frames from the point to the ball in play (60 frames a second)",
        "source": "how the serve was decided: demonstrations (a delay drawn from them), rule (a fixed "
        "delay), retry (FIRE pressed again after a planned serve that did not take), scripted, human, "
        "or player when the player does not say",
    },
    "models": {
        "model_id": "model id",
        "kind": "scripted, ppo, gail or gailhf",
        "path": "model file path as recorded when it was made (a session's models: relative to the "
        "protocol's project folder)",
        "sha256": "sha256 of the model file",
        "config": "JSON: the training configuration",
        "data": "JSON: the data the model was trained from (participants, rounds)",
        "metrics": "JSON: evaluation metrics",
        "created_at": f"{_T} the model was recorded",
    },
    "training_runs": {
        "run_id": "training run id",
        "model_id": "model the run produced (models.csv); empty if none",
        "method": "learning method (e.g. ppo, gail, gailhf)",
        "strategy": "scripted strategy trained against or imitated; empty if none",
        "seed": "random seed of the run",
        "config": "JSON: the run's hyperparameters",
        "created_at": f"{_T} the run was recorded",
    },
    "curves": {
        "method": "learning method of the run",
        "strategy": "strategy of the run; empty if none",
        "seed": "seed of the run",
        "step": "environment steps trained so far",
        "episode_reward": "mean episode reward at that step",
        "run_id": "training run id (training_runs.csv)",
        "model_id": "model the run produced; empty if none",
    },
    "learner_failures": {
        "participant": _P,
        "session_id": "session whose live learner failed",
        "message": "what failed, one line (the traceback is in learner.log beside the taught versions); "
        "watch and test rounds without a taught version have agent taught and an empty model_id",
        "created_at": f"{_T} the failure was recorded",
    },
    "protocols": {
        "protocol_id": "protocol id",
        "name": "protocol name",
        "sha256": "sha256 of the YAML text",
        "yaml_text": "the protocol's full YAML text as run",
        "created_at": f"{_T} the protocol was first stored",
    },
}


EXPORTS: dict[str, Callable] = {
    "responses": session_rows.responses,
    "answers": session_rows.answers,
    "participants": session_rows.participants,
    "sessions": session_rows.sessions,
    "session_steps": session_rows.steps_table,
    "agents": session_rows.agents,
    "rounds": round_rows.rounds,
    "frames": round_rows.frames,
    "feedback": round_rows.feedback_events,
    "serves": round_rows.serves,
    "models": model_rows.models,
    "training_runs": model_rows.training_runs,
    "curves": model_rows.curves,
    "learner_failures": session_rows.learner_failures,
    "protocols": protocol_rows.protocols,
}


def describe(table: str, column: str) -> str | None:
    """The codebook's description of ``column`` in ``table``, or None if it has none."""
    entries = CODEBOOK.get(table, {})
    if column in entries:
        return entries[column]
    for key, text in entries.items():
        if key.endswith("<key>") and column.startswith(key[: -len("<key>")]):
            return text.replace("<key>", column[len(key) - len("<key>") :])
    return None


def codebook_text(columns: dict[str, list[str]], *, parquet: bool) -> str:
    """The codebook (Markdown) for the files written, one table of columns per file."""
    lines = [
        "# Codebook",
        "",
        "One CSV per table of the study database"
        + (", each also as Parquet (same columns)." if parquet else "."),
        "Empty cells are missing values. True/False are booleans. Left paddle = Haru; right = its opponent:",
        "the participant, or in a teaching session's watch rounds a scripted player (rounds.opponent).",
        "No names or contact details are stored or exported: participants are pseudonymous ids;",
        "consent times and the demographics the protocol asks for are the only personal data.",
        "The database file also keeps, for crash recovery only, the host name, process id and start",
        "time of the process that wrote each round (rounds.writer_host, writer_pid, writer_start);",
        "they stay in the database file and are not in these files. Keep the database file private.",
        "",
    ]
    for table, cols in columns.items():
        lines += [f"## {table}.csv", "", "| column | meaning |", "|---|---|"]
        lines += [f"| `{c}` | {describe(table, c)} |" for c in cols]
        lines.append("")
    return "\n".join(lines)


def _snapshot(conn: Connection) -> dict:
    """Every table read in one read transaction: consistent even while a session writes."""
    with snapshot(conn):
        return {name: fn(conn) for name, fn in EXPORTS.items()}


def export_files(folder: Path) -> list[Path]:
    """The files (or links) of an earlier export in ``folder``: any table's CSV or Parquet, the codebook."""
    names = ["codebook.md"] + [f"{t}.{ext}" for t in EXPORTS for ext in ("csv", "parquet")]
    return [folder / n for n in names if os.path.lexists(folder / n)]


def _parquet(wanted: bool | None) -> bool:
    """Whether to write Parquet: as ``wanted``, or (None) if pyarrow is installed; True needs pyarrow."""
    if wanted is None:
        try:
            import pyarrow  # noqa: F401

            return True
        except ImportError:
            return False
    if wanted:
        try:
            import pyarrow  # noqa: F401
        except ImportError as exc:
            raise StoreError(
                "Parquet needs pyarrow: pip install pyarrow, or export without --parquet"
            ) from exc
    return wanted


def _leave_out_simulated(tables: dict) -> None:
    """Drop the simulated participants' rows (ids ``SIM...``) from every table, their rounds' frames too."""
    sim = set(tables["participants"].loc[tables["participants"]["simulated"], "participant"])
    rounds_sim = set(tables["rounds"].loc[tables["rounds"]["participant"].isin(sim), "round_id"])
    for name, df in tables.items():
        if "participant" in df.columns:
            tables[name] = df[~df["participant"].isin(sim)]
        elif name == "frames":
            tables[name] = df[~df["round_id"].isin(rounds_sim)]


def export(
    conn: Connection,
    out: str | Path,
    *,
    parquet: bool | None = None,
    simulated: bool = True,
    force: bool = False,
) -> list[Path]:
    """Write every table as ``<out>/<table>.csv`` (and ``.parquet``) plus ``codebook.md``; the paths.

    ``parquet=None`` writes Parquet when pyarrow is installed; ``simulated=False``
    leaves simulated participants (ids ``SIM...``) out of every file. A folder holding an
    earlier export is refused (``TargetExists``) unless ``force``, which removes it first.
    """
    folder = Path(out)
    if os.path.islink(folder):
        raise StoreError(f"--out {folder} is a symbolic link; give the folder itself")
    if folder.exists() and not folder.is_dir():
        raise StoreError(f"--out {folder} is a file; give a folder to write the exports into")
    refuse_model_folder(folder, "--out")
    earlier = export_files(folder) if folder.is_dir() else []
    if earlier and not force:
        raise TargetExists(
            f"--out {folder} holds an earlier export ({earlier[0].name} and {len(earlier) - 1} more); "
            "give --force to replace it all, or export into a new folder"
        )
    parquet = _parquet(parquet)
    try:
        tables = _snapshot(conn)
    except database_errors() as exc:
        raise explain(exc, db_path(conn), "cannot read") from exc
    try:
        private_dir(folder)
    except OSError as exc:
        raise StoreError(f"cannot create the export folder {folder}: {exc.strerror}") from exc
    if not simulated:
        _leave_out_simulated(tables)
    written: list[Path] = []
    columns: dict[str, list[str]] = {}
    try:
        for path in earlier:  # --force: the whole earlier export goes (a link is removed, not followed)
            path.unlink()
        for name, df in tables.items():
            df = df.drop(columns=[c for c in RECOVERY_ONLY if c in df.columns])
            missing = [c for c in df.columns if describe(name, c) is None]
            assert not missing, f"codebook lacks {name}.{missing}"
            path = folder / f"{name}.csv"
            with private_open(path, "w", exclusive=True, encoding="utf-8", newline="") as fh:
                df.to_csv(fh, index=False)
            written.append(path)
            if parquet:
                with private_open(folder / f"{name}.parquet", "wb", exclusive=True) as fh:
                    df.to_parquet(fh, index=False)
                written.append(folder / f"{name}.parquet")
            columns[name] = list(df.columns)
        path = folder / "codebook.md"
        with private_open(path, "w", exclusive=True, encoding="utf-8") as fh:
            fh.write(codebook_text(columns, parquet=bool(parquet)))
        written.append(path)
    except OSError as exc:
        raise StoreError(
            f"cannot write the exports into {folder}: {exc.strerror or exc}; free space or fix permissions"
        ) from exc
    return written
