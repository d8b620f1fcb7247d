"""The one rule for simulated participants' ids, read by the session, the store and the analysis."""

from __future__ import annotations

__all__ = ["SIMULATED_PREFIX", "is_simulated_id"]

SIMULATED_PREFIX = "SIM"


def is_simulated_id(participant: str) -> bool:
    """True for a simulated participant's id: it starts with SIM, in any case (SIM01, sim01)."""
    return str(participant)[: len(SIMULATED_PREFIX)].upper() == SIMULATED_PREFIX
