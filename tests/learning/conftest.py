"""Shared fixtures: a few recorded rounds of simulated demonstrators (computed once)."""

from __future__ import annotations

import pytest

from study.learning.data import from_trajectories
from study.learning.simulated import record_demonstrations


@pytest.fixture(scope="session")
def s1_demos():
    """Two short rounds of a simulated Strategy 1 demonstrator."""
    return from_trajectories(record_demonstrations("s1", rounds=2, seed=3, points=2, max_frames=2500))
