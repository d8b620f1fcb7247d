"""The model file: a ``haru train`` zip, its JSON sidecar ``<model>.json``, and their integrity.

The one home of the model file's rules; every writer and reader of a sidecar goes through it:

- ``ModelFileError``: a model file that is missing, changed since it was made, or not a model
  (``PolicyFileError``: one whose weights do not load);
- ``file_sha256``: the one hash every model file is recorded and checked by;
- ``sidecar_path``, ``write_sidecar`` and ``read_sidecar``: the sidecar is written whole, ``0600``,
  through a fresh temporary file renamed into place (``study.store.files.write_once``), so a
  reader sees the old sidecar or the new one, never half of one;
- ``check_sha256`` and ``verify_file``: the rule that a model's sha256 must be the one recorded
  for it. It is recorded in three places, each checked here: the sidecar (``verified_sidecar``,
  for ``PolicyPlayer``), the session's ``agents`` at registration (``registration.load_agents``
  and ``SessionRunner`` on resume), and each round a session played;
- ``net_arch``: the network's layer sizes from a sidecar.

It reads bytes and JSON only and imports no torch, so a check never waits for one
(``policy_file``, which reads the weights, takes seconds to import).
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

from study.store.files import write_once

__all__ = [
    "ModelFileError",
    "PolicyFileError",
    "FIX",
    "file_sha256",
    "sidecar_path",
    "write_sidecar",
    "read_sidecar",
    "check_sha256",
    "verify_file",
    "verified_sidecar",
    "net_arch",
]

FIX = "retrain it with 'haru train' or restore it from its source"


class ModelFileError(ValueError):
    """A model file that is missing, changed since it was made, or not a model."""


class PolicyFileError(ModelFileError):
    """A model whose policy cannot be loaded; ``why`` is the message without the file's name."""

    def __init__(self, path: str | Path, why: str) -> None:
        super().__init__(f"{path} could not be loaded as a PPO model: {why}")
        self.why = why


def file_sha256(path: str | Path) -> str:
    """Hex sha256 of a file's bytes (the one hash every model file is recorded and checked by)."""
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def sidecar_path(model: str | Path) -> Path:
    """The sidecar of the model file ``model``: the same name ending in ``.json``."""
    return Path(model).with_suffix(".json")


def write_sidecar(model: str | Path, meta: dict[str, Any], *, replace: bool = True) -> Path:
    """Write ``meta`` as the sidecar of ``model`` (JSON, indent 2, ``0600``, atomic); its path.

    The one writer of sidecars. ``replace=False`` refuses an existing sidecar (``FileExistsError``).
    """
    path = sidecar_path(model)
    write_once(path, (json.dumps(meta, indent=2) + "\n").encode("utf-8"), replace=replace)
    return path


def read_sidecar(model: str | Path) -> dict[str, Any]:
    """The sidecar of ``model`` as written; ``ModelFileError`` (one line) if it is missing or not JSON."""
    path = sidecar_path(model)
    if not path.is_file():
        raise ModelFileError(f"{model} has no sidecar {path.name}; only models made by 'haru train' load")
    try:
        return json.loads(path.read_text())
    except ValueError as exc:
        raise ModelFileError(
            f"{path} is not valid JSON ({exc}); restore it from the model's source"
        ) from None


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


def verified_sidecar(path: str | Path) -> tuple[dict[str, Any], str]:
    """The sidecar and sha256 of the model file ``path``, whose sha256 must be the sidecar's.

    ``ModelFileError`` (one line) if the file or its sidecar is missing, the sidecar is not
    JSON, or the file changed since it was made. The sha256 proves the file is unchanged, not
    that it is safe: only ``policy_file.load_policy`` reads its weights.
    """
    path = Path(path)
    if not path.is_file():
        raise ModelFileError(f"model file {path} not found; train one with 'haru train'")
    meta = read_sidecar(path)
    recorded = meta.get("sha256")
    sha256 = verify_file(
        path, recorded, since="it was made", fix="retrain or restore it", recorded_in=sidecar_path(path).name
    )
    return meta, sha256


def net_arch(path: str | Path, meta: dict[str, Any]) -> list[int]:
    """The hidden layer sizes in sidecar ``meta`` of ``path`` (``config.ppo.net_arch``, default [64, 64])."""
    config = meta.get("config") if isinstance(meta, dict) else None
    ppo = config.get("ppo") if isinstance(config, dict) else None
    arch = ppo.get("net_arch", [64, 64]) if isinstance(ppo, dict) else [64, 64]
    if not (isinstance(arch, list) and all(type(n) is int and n > 0 for n in arch)):
        raise PolicyFileError(path, f"its sidecar's config.ppo.net_arch {arch!r} is not layer sizes; {FIX}")
    return arch
