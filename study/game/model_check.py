"""The one rule for a model file's integrity: its sha256 must be the one recorded for it.

It is recorded in three places, each checked through ``check_sha256``: the sidecar that
``haru train`` writes (``PolicyPlayer``), the session's ``agents`` at registration
(``registration.load_agents`` and ``SessionRunner`` on resume), and each round a session
played. This module hashes bytes only: it imports no torch, so a check never waits for one
(``policy_file``, the model reader, takes seconds to import).
"""

from __future__ import annotations

from pathlib import Path

from study.game.players import ModelFileError, file_sha256

__all__ = ["check_sha256", "verify_file"]


def check_sha256(
    name: str | Path,
    actual: str | None,
    recorded: str | None,
    *,
    since: str,
    fix: str,
    recorded_in: str = "",
) -> None:
    """Refuse with ``ModelFileError`` (one line) a model whose sha256 ``actual`` is not ``recorded``.

    ``name`` is the file as the user knows it, ``since`` when the hash was recorded (e.g.
    "it was made"), ``recorded_in`` where (e.g. the sidecar's name), ``fix`` what to do.
    Two scripted players (no file, both None) agree.
    """
    if actual != recorded:
        where = f" in {recorded_in}" if recorded_in else ""
        raise ModelFileError(
            f"{name} changed since {since} (sha256 {str(actual)[:12]} != {str(recorded)[:12]}{where}); {fix}"
        )


def verify_file(
    path: str | Path, recorded: str | None, *, since: str, fix: str, recorded_in: str = ""
) -> str:
    """The sha256 of the file at ``path``, refused by ``check_sha256`` unless it is ``recorded``."""
    actual = file_sha256(path)
    check_sha256(path, actual, recorded, since=since, fix=fix, recorded_in=recorded_in)
    return actual
