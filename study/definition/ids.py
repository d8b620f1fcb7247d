"""The one rule for participant ids, real and simulated, read by the session, the store and the analysis.

A real participant's id is a pseudonymous code matching the protocol's
``participant_id_pattern`` in full (``PARTICIPANT_ID_PATTERN`` by default, e.g. ``P07``).
A simulated participant's id starts with ``SIM`` in any case (``SIM01``, ``sim07``) and
only theirs does; ``haru simulate`` makes them as ``simulated_id(n)``. Whatever a protocol's
pattern says, every id is first limited to ``SAFE_ID`` (letters, digits, ``_`` and ``-``, at
most 64), so that no id can name a path (``..``, ``/``) where folders are derived from it.
"""

from __future__ import annotations

import re

__all__ = [
    "SIMULATED_PREFIX",
    "PARTICIPANT_ID_PATTERN",
    "is_simulated_id",
    "simulated_id",
    "simulated_number",
    "check_participant_id",
    "SAFE_ID",
    "check_safe_id",
]

SIMULATED_PREFIX = "SIM"
PARTICIPANT_ID_PATTERN = r"[A-Z]{1,4}[0-9]{1,4}"
SAFE_ID = r"[A-Za-z0-9_-]{1,64}"


def check_safe_id(participant: str) -> None:
    """Refuse (``ValueError``, one line) an id that is not 1 to 64 letters, digits, ``_`` or ``-``."""
    if not isinstance(participant, str) or not re.fullmatch(SAFE_ID, participant):
        raise ValueError(
            f"participant id {str(participant)[:40]!r} may hold only letters, digits, _ and - "
            "(1 to 64 of them), whatever the protocol's pattern allows; use a code such as P07"
        )


def is_simulated_id(participant: str) -> bool:
    """True for a simulated participant's id: it starts with SIM, in any case (SIM01, sim01)."""
    return str(participant)[: len(SIMULATED_PREFIX)].upper() == SIMULATED_PREFIX


def simulated_id(number: int, width: int = 2) -> str:
    """The simulated participant id numbered ``number``, zero-padded to ``width`` digits (SIM01)."""
    return f"{SIMULATED_PREFIX}{int(number):0{width}d}"


def simulated_number(participant: str) -> int | None:
    """The number of a simulated id (``SIM07`` and ``sim07`` give 7); None for any other id."""
    rest = str(participant)[len(SIMULATED_PREFIX) :]
    return int(rest) if is_simulated_id(participant) and rest.isascii() and rest.isdigit() else None


def check_participant_id(participant: str, *, simulated: bool, pattern: str | None = None) -> None:
    """Refuse an id that is empty, not a pseudonymous code, or claims the wrong simulated flag.

    A real participant's id must match ``pattern`` (the protocol's ``participant_id_pattern``)
    in full; without one (the store, or before the protocol is loaded) only the simulated rule
    is checked. Raises ``ValueError`` with one line saying what to use instead.
    """
    if not isinstance(participant, str) or not participant.strip():
        raise ValueError(f"participant id {participant!r} must be a non-empty text id such as P07")
    safe = re.fullmatch(SAFE_ID, participant) is not None
    if pattern is not None and not simulated and not (safe and re.fullmatch(pattern, participant)):
        rule = (
            "1 to 4 capital letters then 1 to 4 digits, e.g. P07"
            if pattern == PARTICIPANT_ID_PATTERN
            else f"an id matching the protocol's participant_id_pattern {pattern}"
        )
        only = "" if safe else " of letters, digits, _ and - only"
        raise ValueError(
            f"participant id {participant[:40]!r} is not a pseudonymous code; use {rule}{only} (never a name)"
        )
    check_safe_id(participant)
    if is_simulated_id(participant) != simulated:
        which = "start with SIM" if simulated else "must not start with SIM (kept for simulated participants)"
        raise ValueError(
            f"participant id {participant[:40]!r}: ids of {'simulated' if simulated else 'real'} "
            f"participants {which}"
        )
