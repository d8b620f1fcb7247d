"""The live learner's files: each taught version written once, and a failure told in one line.

``save_once`` writes a version (model zip and sidecar) in a fresh private folder beside its
name and puts it in place by a hard link, which refuses an existing name: a stored version
is never replaced, and nothing is written through a link. ``report_failure`` tells a
failure on stderr, in the store (``learner_errors``) and in ``learner.log``, each where it
can, and never fails itself.
"""

from __future__ import annotations

import os
import shutil
import sys
import time
import traceback
from pathlib import Path
from typing import TYPE_CHECKING, Any

from study.game.model_file import sidecar_path
from study.store.db import open_db
from study.store.files import append_private, private_dir, private_temp_dir, publish
from study.store.session_rows import add_learner_error

if TYPE_CHECKING:
    from study.learning.live import LearnerSpec

__all__ = ["save_once", "report_failure"]


def report_failure(spec: LearnerSpec, exc: BaseException) -> None:
    """The learner's failure as one line: on stderr, in the store and in ``learner.log``, each if it can."""
    line = " ".join(f"{type(exc).__name__}: {exc}".split())
    log = Path(spec.out_dir) / "learner.log"
    where = []
    try:
        conn = open_db(spec.db, create=False)
        try:
            add_learner_error(conn, spec.session_id, line)
        finally:
            conn.close()
        where.append("the study database")
    except Exception as store_exc:  # the store may be what failed
        line += f" (not stored: {' '.join(str(store_exc).split())})"
    try:
        private_dir(log.parent)
        details = "".join("  " + t for t in traceback.format_exception(exc))
        stamp = time.strftime("%Y-%m-%dT%H:%M:%S%z")
        append_private(log, f"{stamp} session {spec.session_id}: {line}\n{details}")
        where.append(str(log))
    except Exception as log_exc:  # a blocked folder: the line above still goes out
        line += f" (no learner.log: {' '.join(str(log_exc).split())})"
    print(
        f"haru learner: error: {line}; Haru keeps its newest version"
        + (f" (recorded in {' and '.join(where)})" if where else ""),
        file=sys.stderr,
        flush=True,
    )


def save_once(result: Any, final: Path, **kwargs: Any) -> dict:
    """``save_model`` into a fresh private folder beside ``final``, then put both files in place.

    A stored version is written once: an existing ``final`` (or its sidecar) is refused, and
    nothing is written through a link. The folder is ``0700``, the files ``0600``.
    """
    folder = private_dir(final.parent)
    sidecar = sidecar_path(final)
    for path in (final, sidecar):
        if os.path.lexists(path):
            raise FileExistsError(
                f"taught version {path} already exists; a stored version is never replaced "
                "(another study or session wrote into this folder: move it away, then resume)"
            )
    from study.learning.saved import save_model  # torch: only once the name is known to be free

    tmp = private_temp_dir(folder)
    try:
        meta = save_model(result, tmp / final.name, **kwargs)
        publish(tmp / sidecar.name, sidecar)
        publish(tmp / final.name, final)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return meta
