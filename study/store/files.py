"""Private files: what the platform writes about participants is for its owner's eyes only.

The rule, in one place: every file the store and the analysis write (the database, the
exports, the report) is created ``0600`` and every folder they create ``0700``, whatever
the umask; a folder that already exists is left as it is, a file that already exists is
made ``0600`` before anything is written into it. SQLite gives a database's ``-wal``,
``-shm`` and ``-journal`` files the mode of the database file itself, so creating the
database file ``0600`` (``create_private``) keeps them private too.
"""

from __future__ import annotations

import contextlib
import os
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
]

FILE_MODE = 0o600
DIR_MODE = 0o700


def private_dir(path: str | Path) -> Path:
    """Create the folder ``path`` and its missing parents ``0700``; an existing folder is left as it is."""
    folder = Path(path)
    missing: list[Path] = []
    here = folder
    while not here.exists() and here != here.parent:
        missing.append(here)
        here = here.parent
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


def private_open(path: str | Path, mode: str = "w", **kwargs: object) -> IO:
    """Open ``path`` for writing from empty (``mode`` ``w`` or ``wb``), the file ``0600`` before any byte."""
    if mode not in ("w", "wb"):
        raise ValueError(f"private_open mode {mode!r}: use 'w' (text) or 'wb' (bytes)")
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, FILE_MODE)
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
