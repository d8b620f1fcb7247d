"""Haru's agents as a protocol names them, and where a protocol's files are found.

An agent is a scripted player (``SCRIPTED_AGENTS``), ``TAUGHT`` (the version taught in the
session) or a model .zip path. Relative paths in a protocol (models, the instrument) are
looked up in ``search_roots``: the project folder above a ``protocols/`` file, the working
folder and the package's root.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["SCRIPTED_AGENTS", "TAUGHT", "search_roots", "find_file", "resolve_agent", "portable_agent"]

SCRIPTED_AGENTS = ("s1", "s2", "random")
# The agent of a teaching session's rounds: Haru's newest version taught in this session.
TAUGHT = "taught"


def search_roots(protocol_file: str | Path | None) -> list[Path]:
    """Where relative paths in a protocol are looked up: the repo root above it, cwd, the package's root."""
    roots: list[Path] = []
    if protocol_file is not None:
        here = Path(protocol_file).resolve().parent
        roots += [here.parent, here] if here.name == "protocols" else [here, here.parent]
    roots += [Path.cwd(), Path(__file__).resolve().parents[2]]
    unique: list[Path] = []
    for root in roots:
        if root not in unique:
            unique.append(root)
    return unique


def find_file(relative: str, roots: list[Path]) -> Path | None:
    """``relative`` under the first of ``roots`` that holds it (an absolute path as it is), or None."""
    path = Path(relative)
    if path.is_absolute():
        return path if path.is_file() else None
    for root in roots:
        if (root / path).is_file():
            return root / path
    return None


def resolve_agent(spec: str, roots: list[Path]) -> str:
    """A player spec, a model path made absolute; ``ValueError`` if the model or its sidecar is missing."""
    if spec in (*SCRIPTED_AGENTS, TAUGHT):
        return spec
    path = find_file(spec, roots)
    if path is None:
        where = ", ".join(str(r) for r in roots)
        raise ValueError(
            f"model file {spec} not found (looked in {where}); train it (haru train) or fix the agent's path"
        )
    if not path.with_suffix(".json").is_file():
        raise ValueError(
            f"model {path} has no sidecar {path.with_suffix('.json').name}; only models from haru train load"
        )
    return str(path)


def portable_agent(spec: str, resolved: str, roots: list[Path]) -> str:
    """The model path to store with a session: relative, so that it names no home folder.

    ``resolved`` (``resolve_agent``'s absolute path) is made relative to the first of ``roots``
    that holds it: for a protocol in ``protocols/`` that is the project folder above it, the
    folder its ``models/...`` paths are written from. A file under none of them is stored as
    the protocol names it (the protocol's own text is stored with the session anyway); a
    scripted player keeps its name. ``resolve_agent`` finds the stored path again from the
    same roots (``haru session resume``: the working folder, then the package's root).
    """
    if spec in (*SCRIPTED_AGENTS, TAUGHT):
        return spec
    path = Path(resolved)
    for root in roots:
        if path.is_relative_to(root):
            return path.relative_to(root).as_posix()
    return spec
