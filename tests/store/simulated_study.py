"""A small simulated study on disk (imported as ``simulated_study`` by the store tests)."""

from __future__ import annotations

import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def scripted_protocol(folder: Path) -> Path:
    """The user study protocol with scripted agents, one round per condition, 1-point rounds."""
    text = (ROOT / "protocols" / "user_study.yaml").read_text()
    text = text.replace("agent: models/haru_gailhf_s1.zip", "agent: s1")
    text = text.replace("agent: models/haru_ppo.zip", "agent: s2")
    text = text.replace("rounds_per_condition: 2", "rounds_per_condition: 1")
    text = text.replace("points: 21", "points: 1")
    text = text.replace(
        "instrument: questionnaires/haru_experience.yaml",
        f"instrument: {ROOT / 'questionnaires' / 'haru_experience.yaml'}",
    )
    path = folder / "user_study.yaml"
    path.write_text(text)
    return path


def simulated_db(folder: Path, participants: int = 2) -> Path:
    """``haru simulate --participants 2 --points 1`` through the library: a closed, healthy database."""
    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    os.environ.setdefault("SDL_AUDIODRIVER", "dummy")
    from study.definition.protocol import load_protocol, search_roots
    from study.session.registration import load_agents
    from study.session.simulate import simulate_study
    from study.store.db import open_db

    protocol_file = scripted_protocol(folder)
    spec = load_protocol(protocol_file)
    agents = load_agents(spec, search_roots(str(protocol_file)), str(protocol_file))
    path = folder / "study.db"
    conn = open_db(path)
    try:
        simulate_study(conn, spec, agents, participants=participants, seed=7, progress=False)
    finally:
        conn.close()
    return path


def haru(monkeypatch, capsys, *args: str) -> tuple[int, str, str]:
    """Run the ``haru`` command in this process as ``main()`` does: (exit code, stdout, stderr)."""
    from study.cli import main

    monkeypatch.setattr(sys, "argv", ["haru", *args])
    capsys.readouterr()
    try:
        main()
        code = 0
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    out = capsys.readouterr()
    return code, out.out, out.err
