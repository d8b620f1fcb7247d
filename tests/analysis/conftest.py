"""Synthetic tidy data for the analysis tests (fixed seeds; every participant is simulated)."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

from analysis.design import StudyDesign, design_from_file

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = ROOT / "protocols" / "user_study.yaml"
DESIGN = design_from_file(SHIPPED)  # the shipped study, read from its protocol
ITEMS = list(DESIGN.items)


def make_responses(n: int = 18, *, seed: int = 7, effect: float = 1.0, prefix: str = "SIM") -> pd.DataFrame:
    """Tidy 7-point responses where imitated scores sit ``effect`` points above self-learned."""
    rng = np.random.default_rng(seed)
    rows = []
    for k in range(n):
        person = rng.normal(0, 0.8)
        for item in ITEMS:
            base = 4 + person + rng.normal(0, 0.6)
            for cond, shift in (("imitated", effect / 2), ("self_learned", -effect / 2)):
                score = int(np.clip(np.rint(base + shift + rng.normal(0, 0.8)), 1, 7))
                rows.append((f"{prefix}{k + 1:03d}", cond, item, score))
    return pd.DataFrame(rows, columns=["participant", "condition", "item", "score"])


def make_sessions(responses: pd.DataFrame, *, simulated: bool = True) -> pd.DataFrame:
    ids = sorted(set(responses["participant"]))
    orders = ["imitated>self_learned", "self_learned>imitated"]
    return pd.DataFrame(
        {
            "participant": ids,
            "order": [orders[i % 2] for i in range(len(ids))],
            "status": "complete",
            "simulated": simulated,
        }
    )


def make_scores(seed: int = 3) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    rows = []
    for player, level in (
        ("S1", -6),
        ("S2", -9),
        ("P1", -18),
        ("P2", -15),
        ("P3", -11),
        ("P4", -4),
        ("P5", 3),
    ):
        for method, shift, n_rounds in (("demonstrations", 0, 4), ("gail", 1, 50), ("gailhf", 7, 50)):
            for r in range(n_rounds):
                rows.append(
                    (player, method, r + 1, float(np.clip(level + shift + rng.normal(0, 2), -21, 21)))
                )
    return pd.DataFrame(rows, columns=["player", "method", "round", "score"])


def make_curves(seed: int = 4) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    rows = []
    for strategy in ("S1", "S2"):
        for method, top in (("gail", 5), ("gailhf", 12)):
            for s in range(3):
                for step in range(0, 10_000, 500):
                    mean = -21 + (top + 21) * (1 - np.exp(-step / 3000))
                    rows.append((method, strategy, s, step, mean + rng.normal(0, 2)))
    return pd.DataFrame(rows, columns=["method", "strategy", "seed", "step", "episode_reward"])


@pytest.fixture(scope="session")
def design() -> StudyDesign:
    """The shipped user study's design, from protocols/user_study.yaml."""
    return DESIGN


@pytest.fixture
def responses() -> pd.DataFrame:
    return make_responses()


@pytest.fixture
def sessions(responses: pd.DataFrame) -> pd.DataFrame:
    return make_sessions(responses)


@pytest.fixture(scope="session")
def synth() -> SimpleNamespace:
    """The synthetic-data makers of this file, for tests that need other sizes or seeds (pure functions)."""
    return SimpleNamespace(
        responses=make_responses, sessions=make_sessions, scores=make_scores, curves=make_curves
    )
