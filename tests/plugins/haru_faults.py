"""Simulated players that fail on purpose, for the Ray engine's fault tests (loaded by name in workers).

Both read the folder ``HARU_FAULTS_DIR`` (an environment variable, inherited by Ray's
workers): ``KilledOnce`` kills its own process the first time any of them plays (it
makes ``killed`` there atomically, so exactly one worker dies), then plays Strategy 1;
``Broken`` raises on every frame until a file ``fixed`` is there.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from study.game.players import Strategy1

__all__ = ["KilledOnce", "Broken"]


def _dir() -> Path:
    return Path(os.environ["HARU_FAULTS_DIR"])


class KilledOnce(Strategy1):
    """Strategy 1, but the first worker to play it dies (``os._exit``), as a killed worker would."""

    name = "killed-once"

    def target(self, state: np.ndarray) -> float | None:
        try:
            os.close(os.open(_dir() / "killed", os.O_CREAT | os.O_EXCL | os.O_WRONLY))
        except FileExistsError:
            return super().target(state)
        os._exit(17)


class Broken(Strategy1):
    """Strategy 1 that raises until ``HARU_FAULTS_DIR/fixed`` exists."""

    name = "broken"

    def target(self, state: np.ndarray) -> float | None:
        if not (_dir() / "fixed").exists():
            raise RuntimeError("broken on purpose (tests/plugins/haru_faults.py)")
        return super().target(state)
