"""Fixtures of the session tests: a fast protocol with scripted agents, child-process environment."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from session_helpers import ROOT, write_protocol

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")


@pytest.fixture
def protocol_file(tmp_path: Path) -> Path:
    return write_protocol(tmp_path)


@pytest.fixture
def env() -> dict[str, str]:
    """Environment for child processes: headless SDL, the repo importable."""
    out = dict(os.environ)
    out.update(SDL_VIDEODRIVER="dummy", SDL_AUDIODRIVER="dummy", PYTHONPATH=str(ROOT), TERM="xterm")
    return out
