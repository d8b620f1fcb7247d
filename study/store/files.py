"""Private files: what the platform writes about participants is for its owner's eyes only.

The rule, in one place: every file the store and the analysis write (the database, the
exports, the report) is created ``0600`` and every folder they create ``0700``, whatever
the umask; a folder that already exists is left as it is, a file that already exists is
made ``0600`` before anything is written into it. SQLite gives a database's ``-wal``,
``-shm`` and ``-journal`` files the mode of the database file itself, so creating the
database file ``0600`` (``create_private``) keeps them private too.

No write follows a link: ``private_open`` opens with ``O_NOFOLLOW``, and ``publish``
puts a file written under a fresh temporary name into place by a rename (``replace``) or
a hard link that refuses an existing name (write once). ``refuse_existing`` is the one
"exists: give --force" rule, and ``inside`` the rule that a folder derived from an id
stays under its base.
"""

from __future__ import annotations

import contextlib
import os
import re
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO

__all__ = [
    "FILE_MODE",
    "DIR_MODE",
    "private_dir",
    "create_private",
    "private_open",
    "make_private",
    "private_files",
    "TargetExists",
    "refuse_existing",
    "publish",
    "write_once",
    "append_private",
    "private_temp_dir",
    "inside",
    "MODELS_BASE",
    "refuse_model_folder",
]

MODELS_BASE = "taught_models"  # <base>/<study id>/<participant>/: each study's taught versions
_STUDY_ID = re.compile(r"[0-9a-f]{32}")

FILE_MODE = 0o600
DIR_MODE = 0o700


def private_dir(path: str | Path) -> Path:
    """Create the folder ``path`` and its missing parents ``0700``; an existing folder is left as it is.

    A file (or anything else) at ``path`` is refused with ``NotADirectoryError``.
    """
    folder = Path(path)
    missing: list[Path] = []
    here = folder
    while not here.exists() and here != here.parent:
        missing.append(here)
        here = here.parent
    if not missing and not folder.is_dir():
        raise NotADirectoryError(f"{folder} exists and is not a folder; move it away or choose another")
    for part in reversed(missing):
        try:
            part.mkdir(mode=DIR_MODE)
        except FileExistsError:  # made by another process meanwhile: theirs, left as it is
            continue
        os.chmod(part, DIR_MODE)  # mkdir's mode is cut by the umask
    return folder


def create_private(path: str | Path) -> bool:
    """Create the empty file ``path`` ``0600`` unless it exists; True when this call created it.

    For a database: SQLite takes an empty file for a new database. The descriptor is closed
    at once; no connection of this process can hold POSIX locks on a file just created.
    """
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, FILE_MODE)
    except FileExistsError:
        return False
    try:
        os.fchmod(fd, FILE_MODE)
    finally:
        os.close(fd)
    return True


class TargetExists(FileExistsError):
    """An output that would replace an existing file or folder: the message names it and says --force."""

    def __str__(self) -> str:
        return str(self.args[0])


def refuse_existing(paths: list[Path] | tuple[Path, ...], *, force: bool = False) -> None:
    """Refuse, unless ``force``, to write where any of ``paths`` exists (a link counts, even a broken one)."""
    if force:
        return
    for path in paths:
        if os.path.lexists(path):
            raise TargetExists(f"{path} exists; give --force to replace it, or write elsewhere")


def _no_link(path: str | Path) -> None:
    if os.path.islink(path):
        raise OSError(f"{path} is a symbolic link; haru never writes through one: remove it first")


def private_open(path: str | Path, mode: str = "w", *, exclusive: bool = False, **kwargs: object) -> IO:
    """Open ``path`` for writing from empty (``mode`` ``w`` or ``wb``), the file ``0600`` before any byte.

    A symbolic link at ``path`` is refused (``O_NOFOLLOW``); ``exclusive`` refuses an existing file.
    """
    if mode not in ("w", "wb"):
        raise ValueError(f"private_open mode {mode!r}: use 'w' (text) or 'wb' (bytes)")
    _no_link(path)
    flags = os.O_WRONLY | os.O_CREAT | os.O_NOFOLLOW | (os.O_EXCL if exclusive else os.O_TRUNC)
    fd = os.open(path, flags, FILE_MODE)
    try:
        os.fchmod(fd, FILE_MODE)  # an existing file keeps its old mode through O_TRUNC
        return os.fdopen(fd, mode, **kwargs)
    except BaseException:
        os.close(fd)
        raise


def make_private(path: str | Path) -> None:
    """Make the existing file ``path`` ``0600``."""
    os.chmod(path, FILE_MODE)


@contextlib.contextmanager
def private_files() -> Iterator[None]:
    """Files and folders created inside, by any code (pandas, matplotlib), are owner-only (umask 077).

    The umask belongs to the whole process: use this around a command's own single-threaded
    writing (``haru analyze``'s report); code that opens its files itself uses ``private_open``.
    """
    old = os.umask(0o077)
    try:
        yield
    finally:
        os.umask(old)


def publish(tmp: str | Path, path: str | Path, *, replace: bool = False) -> None:
    """Put the finished file ``tmp`` (same folder) in place as ``path``, ``0600``; ``tmp`` is gone after.

    ``replace`` renames over ``path`` (a link there is replaced, never followed); otherwise an
    existing ``path`` is refused with ``FileExistsError`` (a hard link, then unlinking ``tmp``).
    """
    os.chmod(tmp, FILE_MODE, follow_symlinks=False)
    if replace:
        os.replace(tmp, path)
        return
    try:
        os.link(tmp, path, follow_symlinks=False)
    finally:
        os.unlink(tmp)


def write_once(path: str | Path, data: bytes, *, replace: bool = False) -> None:
    """Write ``data`` to ``path`` through a fresh ``0600`` temporary file beside it and ``publish``."""
    folder = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=".haru-", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
    except BaseException:
        os.unlink(tmp)
        raise
    publish(tmp, path, replace=replace)


def append_private(path: str | Path, text: str) -> None:
    """Append ``text`` to the ``0600`` file ``path`` (created if missing), never through a link."""
    _no_link(path)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_APPEND | os.O_NOFOLLOW, FILE_MODE)
    try:
        os.fchmod(fd, FILE_MODE)
        os.write(fd, text.encode("utf-8"))
    finally:
        os.close(fd)


def private_temp_dir(folder: str | Path) -> Path:
    """A fresh ``0700`` folder inside ``folder`` for files a library writes by name; ``publish`` them out."""
    return Path(tempfile.mkdtemp(dir=folder, prefix=".haru-"))


def inside(base: str | Path, path: str | Path, what: str) -> Path:
    """``path`` resolved (links followed), refused with ``ValueError`` unless it lies under ``base``."""
    root = Path(base).resolve()
    resolved = Path(path).resolve()
    if resolved != root and root not in resolved.parents:
        raise ValueError(
            f"{what} {path} resolves to {resolved}, outside {root}; use an id of letters, digits, _ and -"
        )
    return resolved


def refuse_model_folder(path: str | Path, what: str) -> None:
    """Refuse (``ValueError``) a ``path`` inside a study's model folder: only the learner writes there."""
    resolved = Path(os.path.abspath(path))
    with contextlib.suppress(OSError):
        resolved = Path(path).resolve()
    for folder in (resolved, *resolved.parents):
        if folder.parent.name == MODELS_BASE and _STUDY_ID.fullmatch(folder.name):
            raise ValueError(f"{what} {path} is inside the study's model folder {folder}, which only the "
                             "learner writes; write elsewhere")  # fmt: skip
