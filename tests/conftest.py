"""Shared test setup: headless SDL and matplotlib, and the repository root."""

import os
from pathlib import Path

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")
os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")

ROOT = Path(__file__).resolve().parents[1]

from pg_server import pg_url, postgres_server  # noqa: E402,F401  (the tests' PostgreSQL server)
