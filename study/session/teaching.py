"""A teaching session's learner, seen from the session: start it, ask it for Haru, stop it.

``LiveTeaching`` runs ``study.learning.live.run_learner`` in its own process (spawned, one
torch thread), so the 60 Hz game loop never waits for training; it starts with the first
teach round, whose rounds are the demonstrations, and learns from every round and label
until the test conditions. Haru's watch rounds play the newest model version stored for
the session (the random player before the first), and their labels judge it; the test
conditions first stop the learner (waiting up to ``teaching.version_wait`` seconds for its
last version, which has seen every label), then play that version.
The process ends however the session ends: ``close`` stops it, and the learner ends itself
when the session's process is gone (a ``kill -9``).

Each study owns its model folder, ``models_dir``: ``taught_models/<study id>/<participant>``
beside a SQLite file (in the working folder for PostgreSQL), refused unless it resolves under
``taught_models``. A learner's failure is stored (``learner_errors``); ``error`` reads it so
the session can say so at once, and a watch or test round without a taught version says it
plays a random stand-in. Which conditions are demonstrations, labelled or frozen is their
role's (``study.definition.roles.ROLES``).

``study.learning.live`` is imported where the learner is started, not at the top: a
session without teaching never loads the learning room (the one exception to imports at
the top in ``study.session``, with the simulated evaluator in ``simulate``).
"""

from __future__ import annotations

import multiprocessing
import os
import shlex
import sys
import time
from pathlib import Path
from typing import Any

from study.definition.ids import check_safe_id
from study.definition.protocol import Protocol
from study.definition.roles import Role
from study.game.model_file import check_sha256
from study.game.players import PolicyPlayer, make_player
from study.store import round_rows
from study.store.db import is_url
from study.store.files import MODELS_BASE, inside
from study.store.model_rows import taught_versions
from study.store.protocol_rows import study_id
from study.store.session_rows import learner_errors

__all__ = ["LiveTeaching", "models_dir", "MODELS_BASE"]

ERROR_POLL_S = 2.0  # how often the window's status line looks for a learner failure in the store


def models_dir(db: str, study: str, participant: str) -> Path:
    """The folder of ``participant``'s taught versions in the study ``study`` (its id), resolved.

    ``taught_models/<study>/<participant>`` beside a SQLite file, or in the working folder
    for a PostgreSQL study. ``ValueError`` unless it resolves under ``taught_models``.
    """
    check_safe_id(participant)
    base = Path(MODELS_BASE) if is_url(db) else Path(db).resolve().parent / MODELS_BASE
    return inside(base, base / study / participant, "the taught models' folder")


class LiveTeaching:
    """The learner process of one teaching session and Haru's newest taught version."""

    def __init__(self, conn: Any, session: Any, protocol: Protocol, db: str) -> None:
        assert protocol.teaching is not None
        self.conn = conn
        self.session = session
        self.protocol = protocol
        self.teaching = protocol.teaching
        self.db = db
        self.process: multiprocessing.process.BaseProcess | None = None
        self.stop = None
        self.frozen: Any = None  # the version the test rounds play, once the learner has stopped
        self._error: tuple[float, str | None] = (float("-inf"), None)  # (when read, last failure)
        self._told: set[int] = set()  # learner failures already shown on the console

    def spec(self):
        """What the learner process starts with: the session, its teach and labelled rounds, the teaching."""
        from study.learning.live import LearnerSpec

        t = self.teaching
        teach = tuple(c.id for c in self.protocol.conditions if c.rules.demonstrates)
        watch = tuple(c.id for c in self.protocol.conditions if c.rules.labels)
        who = self.session.participant
        return LearnerSpec(
            db=self.db,
            session_id=self.session.id,
            participant=who,
            conditions=teach,
            label_conditions=watch,
            out_dir=str(self.folder()),
            **t.model_dump(exclude={"version_wait"}),  # the rest of the teaching block is the learner's
            seed=self.session.seed % (2**31),
            simulated=self.session.simulated,
            command=f"haru session run --protocol {self.protocol.name} --participant {who} "
            f"--db {shlex.quote(self.db)}",
            extra={"protocol": self.protocol.name, "protocol_version": self.protocol.version},
        )

    def folder(self) -> Path:
        """This session's folder of taught versions (``models_dir``)."""
        return models_dir(self.db, study_id(self.conn), self.session.participant)

    def error(self) -> str | None:
        """The learner's last stored failure in this session (read at most every 2 s), or None.

        A failure not yet told is printed on the console, once.
        """
        read_at, last = self._error
        if time.monotonic() - read_at < ERROR_POLL_S:
            return last
        errors = learner_errors(self.conn, session_id=self.session.id)
        for ident, _, message, _ in errors:
            if ident not in self._told:
                self._told.add(ident)
                print(f"haru session: the learner failed: {message}", file=sys.stderr, flush=True)
        last = errors[-1][2] if errors else None
        self._error = (time.monotonic(), last)
        return last

    def start(self) -> None:
        """Start the learner process (once; again after it ended only if not stopped on purpose)."""
        if self.stop is not None and self.stop.is_set():
            return
        if self.process is not None and self.process.is_alive():
            return
        from study.learning.live import run_learner

        ctx = multiprocessing.get_context("spawn")
        self.stop = ctx.Event()
        self.process = ctx.Process(
            target=run_learner, args=(self.spec(), self.stop, os.getpid()), name="haru-learner", daemon=True
        )
        self.process.start()

    def _learning(self) -> bool:
        """Whether a version may still come: the learner runs (a failed one has ended)."""
        return self.process is not None and self.process.is_alive()

    def prepare(self, steps: list) -> None:
        """Start the learner ahead of a round to come that it learns during (teach, watch); it waits
        for the first round."""
        roles = [self.protocol.condition(s.condition).rules for s in steps if s.kind == "round"]
        if any(role.learning for role in roles):
            self.start()

    def versions(self) -> list[dict]:
        """The session's taught versions stored so far, oldest first."""
        return taught_versions(self.conn, session_id=self.session.id)

    def version_of(self, sha256: str | None) -> int:
        """The version number of the model with this sha256 (0: the random player before the first)."""
        return next((v["teaching"]["version"] for v in self.versions() if v["sha256"] == sha256), 0)

    def labels(self) -> int:
        """Labels stored so far in the session's labelled (watch) rounds."""
        table = round_rows.rounds(self.conn)
        labelled = [c.id for c in self.protocol.conditions if c.rules.labels]
        table = table[(table["session_id"] == self.session.id) & table["condition"].isin(labelled)]
        return int(table["feedback"].sum())

    def haru(self, role: Role) -> tuple[Any, str | None, str]:
        """(player, sha256, path) of Haru for a round of a taught ``role``: the newest version (the
        learner's last one for a frozen role, learning stopped), or random before one."""
        if role.frozen:
            if self.frozen is None:
                self.finish()
                versions = self.versions()
                self.frozen = versions[-1] if versions else None
            newest = self.frozen
        else:
            self.start()
            versions = self.versions()
            waited = time.monotonic() + self.teaching.version_wait
            while not versions and self._learning() and time.monotonic() < waited:
                time.sleep(0.25)  # the first version comes soon after the first demonstration round
                versions = self.versions()
            newest = versions[-1] if versions else None
        if newest is None:
            self._error = (float("-inf"), None)
            why = self.error()
            print(
                f"haru session: no taught version for this {role.name} round: Haru plays a random stand-in"
                + (f" (the learner failed: {why})" if why else " (the learner has stored none yet)")
                + "; haru db check flags the round",
                file=sys.stderr,
                flush=True,
            )
            return make_player("random", seed=self.session.seed), None, "random"
        player = PolicyPlayer(newest["path"])
        name = f"taught version {newest['teaching']['version']} ({newest['path']})"
        check_sha256(
            name, player.sha256, newest["sha256"], since="the learner stored it", fix="resume the session"
        )
        return player, newest["sha256"], newest["path"]

    def finish_summary(self) -> str:
        """Stop the learner (its last version saved) and say in one line what Haru learned from."""
        self.finish()
        versions = self.versions()
        if not versions:
            return "Teaching has ended before Haru learned anything: no version was saved."
        t = versions[-1]["teaching"]
        need, labels = self.teaching.threshold, int(t.get("labels", 0))
        rounds = len(t.get("rounds", []))
        head = f"Teaching has ended: Haru learned from {rounds} of your rounds and {labels} labels"
        if t.get("human_reward") == "H(s')":
            return f"{head}; its reward network H(s') was trained on them."
        return f"{head}, fewer than the {need} that train its reward network H(s'): they were raw rewards."

    def finish(self) -> None:
        """Ask the learner to save its last version and stop; wait up to ``version_wait`` seconds."""
        if self.stop is not None:
            self.stop.set()
        if self.process is not None:
            self.process.join(self.teaching.version_wait)
        self.close()

    def close(self) -> None:
        """Stop the learner process now, if it still runs (whatever ends the session)."""
        if self.stop is not None:
            self.stop.set()
        process, self.process = self.process, None
        if process is None:
            return
        if process.is_alive():
            process.join(2.0)
        if process.is_alive():
            process.terminate()
            process.join(5.0)
        if process.is_alive():
            process.kill()
            process.join()
