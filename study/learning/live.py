"""Live teaching's learner: GAILHF from a session's rounds and labels as they are stored.

``run_learner`` runs in its own process beside the game loop (``study.session.teaching``
starts it). It waits for the session's first finished teach round, warm-starts the policy
from it by behaviour cloning (or, on resume, from the newest stored version), then loops:
learn ``chunk`` steps, save the policy as the next model version (zip and sidecar, then
the store's ``models`` row, so a version in the store is always a whole file), read the
rounds and labels stored since, and go on. Training keeps pace with the data: each
finished teach round grants ``round_steps`` steps and each label ``label_steps``
(``budget``); with the grant spent it waits for more data, so what comes late is learned
from as much as what came early. Labels come in at once, from rounds still being played
too. Each press is credited by the one rule (``study.game.feedback``): the frames of its delay
window in the stored round, each an H sample [s', r_h] weighted by its credit
(``data.feedback_samples``). Those frames are the watched round's, not the training envs'
steps, so no raw value reaches a training step: the labels wait in H's buffer until there are
``threshold`` (200) of them, and from then on H(s') predicts the human reward of every step,
as the paper has it. It stops when asked (the session's first test round), at the cap
``steps`` if one is set, or when the session's process is gone; a stop first takes in the
data stored since the last version, fits H(s') once the threshold is reached, and saves
that as the last version. Every version records the rounds and labels it has seen. Each
learner process is one row of ``training_runs`` (its ``model_id`` the newest version).
Everything the learner knows comes from the store, so a new learner after a crash goes on
from the newest version and all that was stored.
"""

from __future__ import annotations

# The session's process imports this module (``LearnerSpec``, ``export_taught``): torch and the
# training room are imported in the functions the learner's own process runs.
import dataclasses
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from study.game.model_file import read_sidecar, sidecar_path, verify_file, write_sidecar
from study.game.pong import OBS_DIM
from study.learning.data import Demonstrations, decision_observations, feedback_samples, serve_timing
from study.learning.live_files import report_failure, save_once
from study.state import STATE_FIELDS
from study.store.db import open_db, open_existing
from study.store.files import private_dir, refuse_existing, refuse_model_folder, write_once
from study.store.model_rows import add_model_file, add_training_run, set_run_model, taught_versions
from study.store.round_rows import demonstrations, feedback_events, frames, rounds

__all__ = ["LearnerSpec", "run_learner", "export_taught", "budget"]

WARM_START_EPOCHS = 20  # behaviour cloning of the first round: version 1 within seconds (offline: 60)


@dataclass(frozen=True, slots=True)
class LearnerSpec:
    """What the learner process needs: where the data are, what to learn, where versions go."""

    db: str
    session_id: int
    participant: str
    conditions: tuple[str, ...]  # the teach conditions: their rounds are the demonstrations
    out_dir: str
    label_conditions: tuple[str, ...] = ()  # the watch conditions: their labels judged Haru's versions
    method: str = "gailhf"
    steps: int | None = None  # a cap on the steps trained (None: none)
    round_steps: int = 60_000  # steps each finished teach round grants
    label_steps: int = 200  # steps each label grants
    chunk: int = 2048
    n_envs: int = 2
    opponents: tuple[str, ...] = ("s1", "s2")
    frame_skip: int = 1
    points: int = 5
    threshold: int = 200  # labels before H(s') predicts them
    seed: int = 0
    simulated: bool = False
    command: str = ""
    extra: dict[str, Any] = field(default_factory=dict)  # recorded with each version (e.g. the protocol)

    def config(self, init: str | None = None):
        """The training config: the method's defaults (its PPO settings), this spec's envs, one process."""
        from study.learning.config import BCConfig, TrainConfig
        from study.learning.human_reward import HumanRewardConfig

        return TrainConfig.for_method(
            self.method,
            env={"opponents": self.opponents, "frame_skip": self.frame_skip, "points": self.points},
            steps=self.steps or self.chunk,  # the trainer's own budget is unused: ``budget`` rules
            seed=self.seed,
            n_envs=self.n_envs,
            subproc=False,  # one process: the game loop keeps the other core
            human=HumanRewardConfig(threshold=self.threshold),
            bc=BCConfig(epochs=WARM_START_EPOCHS, anchor_until=None),  # no end to fade by: the data rule
            eval_every=0,
            init=init,
        )


def budget(spec: LearnerSpec, rounds: int, labels: int) -> int:
    """The steps the data stored so far grant: ``round_steps`` per teach round, ``label_steps``
    per label, at most the cap ``steps`` when one is set."""
    granted = spec.round_steps * int(rounds) + spec.label_steps * int(labels)
    return granted if spec.steps is None else min(granted, spec.steps)


def _warm_imports() -> None:
    """Import what building the learner needs (seconds: torch, SB3, the emulator) before it is needed.

    The first optimizer imports torch's compiler stack (seconds of its own), so one is made and dropped.
    """
    import stable_baselines3  # noqa: F401
    import torch
    from pettingzoo.atari import pong_v3  # noqa: F401
    from stable_baselines3.common import monitor, vec_env  # noqa: F401

    import study.learning.rollout  # noqa: F401
    import study.learning.train  # noqa: F401
    import study.learning.vec  # noqa: F401

    torch.optim.Adam(torch.nn.Linear(1, 1).parameters())


def _stop_callback(should_stop):
    """An SB3 callback that ends ``learn`` as soon as the learner should stop."""
    from stable_baselines3.common.callbacks import BaseCallback

    class Stop(BaseCallback):
        def _on_step(self) -> bool:
            return not should_stop()

    return Stop()


def _data(spec: LearnerSpec):
    """(demonstrations of the finished teach rounds or None, their round ids, the presses
    ``(round id, press frame, value)`` in order, the ids of the rounds the labels came from).

    Labels are read from every round of the label conditions, those still being played too.
    """

    conn = open_db(spec.db, create=False)
    try:
        table = rounds(conn)
        table = table[table["session_id"] == spec.session_id]
        teach = table[table["condition"].isin(list(spec.conditions))]
        done = teach[(teach["status"] != "running") & (teach["frames"] > 0)]
        ids = [int(i) for i in done["round_id"]]
        parts = [demonstrations(conn, round_ids=[i]) for i in ids]
        judged = table[table["condition"].isin(list(spec.label_conditions))]
        events = feedback_events(conn)
        events = events[events["round_id"].isin([int(i) for i in judged["round_id"]])]
        presses = [
            (int(r), int(f), float(v)) for r, f, v in events[["round_id", "press_frame", "value"]].values
        ]
        labelled = [int(i) for i in judged.loc[judged["feedback"] > 0, "round_id"]]
    finally:
        conn.close()
    demos = None
    if parts:
        starts = np.cumsum([0] + [len(a) for _, a in parts[:-1]])
        demos = Demonstrations(
            np.concatenate([s for s, _ in parts]).astype(np.float32),
            np.concatenate([a for _, a in parts]).astype(np.int64),
            starts,
            simulated=spec.simulated,
            source=f"{spec.db} session {spec.session_id} rounds {ids}",
        )
    return demos, ids, presses, labelled


def _newest(spec: LearnerSpec) -> dict | None:

    conn = open_db(spec.db, create=False)
    try:
        versions = taught_versions(conn, session_id=spec.session_id)
    finally:
        conn.close()
    return versions[-1] if versions else None


def run_learner(spec: LearnerSpec, stop=None, parent_pid: int | None = None, poll_s: float = 0.5) -> int:
    """Teach until stopped (``stop.is_set()``) or ``parent_pid`` is gone, as the data's grant allows.

    The warm start is saved as version 1 as soon as it is made, so Haru plays what it has
    learned from the first round within seconds. An error is one line on stderr, in the
    store (``learner_errors``, which the session shows) and in ``learner.log`` beside the
    versions (with the traceback); the session goes on with the newest stored version.
    Returns the number of versions this call saved.
    """
    try:
        return _teach(spec, stop, parent_pid, poll_s)
    except Exception as exc:
        report_failure(spec, exc)
        return 0


def _teach(spec: LearnerSpec, stop, parent_pid: int | None, poll_s: float) -> int:
    import torch

    torch.set_num_threads(1)
    _warm_imports()  # while the first round is played, not after it

    def orphaned() -> bool:
        return parent_pid is not None and os.getppid() != parent_pid

    def should_stop() -> bool:
        return bool(stop is not None and stop.is_set()) or orphaned()

    while True:  # the first finished teach round
        stopping = should_stop()
        data = _data(spec)
        if data[0] is not None:
            break
        if stopping:
            return 0
        time.sleep(poll_s)
    newest = _newest(spec)
    learner = _Learner(spec, data[0], init=newest["path"] if newest else None)
    version = newest["teaching"]["version"] if newest else 0
    saved = 0
    learner.update(*data)
    if version == 0:  # the warm start (behaviour cloning of the first round) is version 1 at once
        version = saved = 1
        learner.save(1)
    seen = learner.seen()
    while not should_stop():
        left = budget(spec, len(learner.round_ids), learner.labels) - learner.steps
        capped = spec.steps is not None and learner.steps >= spec.steps
        if left > 0 and not capped:
            before = learner.steps
            learner.learn(min(spec.chunk, left), should_stop)
            if learner.steps == before:
                break
            version += 1
            learner.save(version)
            saved += 1
            seen = learner.seen()
        else:
            time.sleep(4 * poll_s)  # the grant is spent: wait for new rounds and labels (reads are not free)
        learner.update(*_data(spec))
    learner.update(*_data(spec))  # what came since the last version, then H(s') when it is due
    learner.fit_human()
    if learner.seen() != seen:
        version += 1
        learner.save(version)
        saved += 1
    return saved


class _Learner:
    """The policy, D and H of one teaching session, trained in chunks."""

    def __init__(self, spec: LearnerSpec, demos, init: str | None) -> None:
        from study.learning.env import make_vec_env
        from study.learning.train import build_trainer

        self.spec = spec
        config = spec.config(init)
        config = dataclasses.replace(config, env=dataclasses.replace(config.env, serve=serve_timing(demos)))
        pairs = decision_observations(demos, config.env.frame_skip, opponent=config.env.observe_opponent)
        self.venv = make_vec_env(config.env, n_envs=config.n_envs, seed=config.seed, subproc=False)
        self.trainer = build_trainer(self.venv, config, pairs, None)
        self.config = config
        self.base_steps = 0
        if init is not None:
            meta = read_sidecar(init)
            self.base_steps = int(meta.get("data", {}).get("teaching", {}).get("steps", 0))
        self.round_ids: list[int] = []
        self.labels = 0
        self.labelled: list[int] = []  # the rounds the labels came from
        self.demos = demos
        self.run_id = _start_run(spec, config)

    @property
    def steps(self) -> int:
        return self.base_steps + int(self.trainer.model.num_timesteps)

    def seen(self) -> tuple:
        """What a version records having seen: the teach rounds, the labels, H's state."""
        human = self.trainer.reward_env.human
        return tuple(self.round_ids), self.labels, bool(human is not None and human.predicting)

    def fit_human(self) -> None:
        """Fit H(s') now if its threshold is reached and it is not fitted yet (the last version)."""
        human = self.trainer.reward_env.human
        if human is not None and not human.predicting and len(human) >= human.config.threshold:
            human.fit(4 * human.config.steps_per_fit)  # the first fit at the switch, as in training

    def update(self, demos, ids: list[int], presses: list[tuple[int, int, float]], labelled=()) -> None:
        """Take in the rounds and labels stored since the last call."""

        if demos is not None and ids != self.round_ids:
            env = self.config.env
            pairs = decision_observations(demos, env.frame_skip, opponent=env.observe_opponent)
            self.trainer.reward_env.discriminator.set_demonstrations(*pairs)
            if self.trainer.learner.anchor is not None:
                self.trainer.learner.anchor.set_demonstrations(*pairs)
            self.round_ids, self.demos = list(ids), demos
        human = self.trainer.reward_env.human
        if human is not None and len(presses) > self.labels:
            for samples in _label_samples(self.spec, presses[self.labels :], human, self.config.credit):
                human.add_label(samples.inputs, samples.value, samples.weights)
            self.labels = len(presses)
        self.labelled = list(labelled)

    def learn(self, steps: int, should_stop) -> None:
        self.trainer.callbacks.append(_stop_callback(should_stop))
        try:
            self.trainer.learn(steps)
        finally:
            self.trainer.callbacks.pop()

    def save(self, version: int) -> None:
        """The policy as version ``version``: files first (renamed into place), then the store's row."""

        result = self.trainer.result
        config = result.config
        result.config = dataclasses.replace(
            config, env=dataclasses.replace(config.env, serve=serve_timing(self.demos))
        )
        human = self.trainer.reward_env.human
        teaching = {
            "session": self.spec.session_id,
            "participant": self.spec.participant,
            "version": version,
            "rounds": self.round_ids,
            "labels": self.labels,
            "labelled_rounds": self.labelled,
            "threshold": self.spec.threshold,
            "human_reward": "H(s')" if human is not None and human.predicting else "raw",
            "steps": self.steps,
            "granted": budget(self.spec, len(self.round_ids), self.labels),
            "seed": self.spec.seed,
            "simulated": self.spec.simulated,
        }
        result.feedback_labels = self.labels
        final = Path(self.spec.out_dir) / f"v{version:04d}.zip"
        meta = save_once(
            result,
            final,
            name=f"{self.spec.participant} taught v{version}",
            data={"teaching": teaching, **self.spec.extra},
            command=self.spec.command,
        )
        conn = open_db(self.spec.db, create=False)
        try:
            model_id = add_model_file(conn, str(final), meta)
            set_run_model(conn, self.run_id, model_id)
        finally:
            conn.close()


def _label_samples(spec: LearnerSpec, presses: list[tuple[int, int, float]], human, window) -> list:
    """H's samples of ``presses`` from the stored frames of their rounds (``data.feedback_samples``)."""

    round_ids = sorted({r for r, _, _ in presses})
    conn = open_db(spec.db, create=False)
    try:
        table = frames(conn, round_ids=round_ids)
    finally:
        conn.close()
    out = []
    for round_id in round_ids:  # presses are in round order
        rows = table[table["round_id"] == round_id].sort_values("frame")
        states = rows[[f"haru_{name}" for name in STATE_FIELDS]].to_numpy(np.float32)
        mine = [(f, v) for r, f, v in presses if r == round_id]
        actions, opponent = rows["action_haru"].to_numpy(), human.obs_dim > OBS_DIM
        out += feedback_samples(states, actions, mine, window, human.features, opponent=opponent)
    return out


def _start_run(spec: LearnerSpec, config) -> int:
    """This learner process's row of ``training_runs``: the session, its budgets, the config."""
    from study.learning.config import to_dict

    live = {"session": spec.session_id, "participant": spec.participant, "live": True, "cap": spec.steps}
    live.update(round_steps=spec.round_steps, label_steps=spec.label_steps, chunk=spec.chunk)
    conn = open_db(spec.db, create=False)
    try:
        return add_training_run(
            conn,
            model_id=None,
            method=spec.method,
            strategy=None,
            seed=spec.seed,
            config={"teaching": live, "train": to_dict(config)},
        )
    finally:
        conn.close()


def export_taught(db: str, participant: str, out: str | Path, *, force: bool = False) -> dict:
    """Copy the newest model taught to ``participant`` to ``out`` (a .zip) with its sidecar; the sidecar.

    The file must still be the one the store recorded (sha256); the sidecar gains the whole
    provenance: the database, every version's number, sha256 and labels, and the export's
    time. ``ValueError`` (one line) when the participant has no taught model. An existing ``out``
    (or its sidecar) is refused unless ``force``, and so is any ``out`` inside a study's
    model folder, which only the learner writes. The files are ``0600``, never written
    through a link.
    """

    out = Path(out)
    if out.suffix != ".zip":
        raise ValueError(f"--out {out} must end in .zip")
    conn, _ = open_existing(db)
    try:
        versions = taught_versions(conn, participant=participant)
    finally:
        conn.close()
    if not versions:
        raise ValueError(
            f"{participant} has no taught model in {db}; run a teaching session first "
            f"(haru session run --protocol protocols/teach.yaml --participant {participant})"
        )
    newest = versions[-1]
    for folder in {Path(v["path"]).resolve().parent.parent for v in versions}:
        if folder == out.resolve().parent or folder in out.resolve().parents:
            raise ValueError(
                f"--out {out} is inside the study's model folder {folder}, which only the learner "
                "writes; export elsewhere"
            )
    refuse_model_folder(out, "--out")
    refuse_existing([out, sidecar_path(out)], force=force)
    source = Path(newest["path"])
    if not source.is_file() or not sidecar_path(source).is_file():
        raise ValueError(
            f"taught model {source} (or its sidecar) is missing; restore the folder it was written to"
        )
    verify_file(source, newest["sha256"], since="the learner stored it", fix="restore it from a backup")
    meta = read_sidecar(source)
    meta["data"]["teaching"]["exported"] = {
        "db": db,
        "from": str(source),
        "at": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "versions": [
            {
                "version": v["teaching"]["version"],
                "sha256": v["sha256"],
                "labels": v["teaching"].get("labels"),
            }
            for v in versions
        ],
    }
    private_dir(out.parent)
    write_once(out, source.read_bytes(), replace=force)
    write_sidecar(out, meta)
    return meta
