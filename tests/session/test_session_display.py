"""No display: ``haru session run`` and ``resume`` refuse in one line before anything is asked or stored.

The rule is ``study.game.window.check_display``'s: without ``SDL_VIDEODRIVER`` named on
purpose, Linux needs ``DISPLAY`` or ``WAYLAND_DISPLAY``. Before, the consent screen and the
demographics came first and the window failed at the first round, after consent was stored.
"""

from __future__ import annotations

import sqlite3
import subprocess
import sys

import pytest
from session_helpers import HARU, ROOT, write_protocol

from study.definition.protocol import load_protocol
from study.store.db import open_db
from study.store.protocol_rows import add_protocol
from study.store.session_rows import add_participant, start_session

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the DISPLAY rule is Linux's")


def no_display(env: dict[str, str]) -> dict[str, str]:
    return {k: v for k, v in env.items() if k not in {"SDL_VIDEODRIVER", "DISPLAY", "WAYLAND_DISPLAY"}}


def haru(args: list[str], env: dict[str, str]) -> subprocess.CompletedProcess:
    return subprocess.run(
        [HARU, *args], input="y\n" * 20, capture_output=True, text=True, env=env, cwd=str(ROOT), timeout=180
    )


def test_session_run_without_a_display_stops_before_consent_and_stores_nothing(tmp_path, env):
    protocol, db = write_protocol(tmp_path), tmp_path / "study.db"
    out = haru(
        ["session", "run", "--protocol", str(protocol), "--participant", "P01", "--db", str(db)],
        no_display(env),
    )
    assert out.returncode == 2, out.stdout + out.stderr
    assert out.stderr.startswith("haru: error: no display: the session opens the game window for every round")
    assert out.stderr.endswith("; nothing was stored\n") and out.stderr.count("\n") == 1
    assert out.stdout == ""  # no consent screen, no prompt
    assert not db.exists()


def test_session_resume_of_a_person_without_a_display_leaves_the_session_as_it_was(tmp_path, env):
    protocol, db = write_protocol(tmp_path), tmp_path / "study.db"
    spec = load_protocol(protocol)
    conn = open_db(db)
    pid = add_protocol(conn, name=spec.name, yaml_text=spec.to_yaml())
    add_participant(conn, participant="P01", demographics={}, consent_time=None, simulated=False)
    start_session(
        conn,
        participant="P01",
        protocol_id=pid,
        order=list(spec.condition_ids),
        seed=1,
        simulated=False,
        status="paused",
    )
    conn.close()
    before = db.read_bytes()
    out = haru(["session", "resume", "P01", "--db", str(db)], no_display(env))
    assert out.returncode == 2, out.stdout + out.stderr
    assert out.stderr.startswith("haru: error: no display: ") and out.stderr.count("\n") == 1
    assert out.stderr.endswith("; the session is unchanged\n") and "Resuming" not in out.stdout
    with sqlite3.connect(db) as check:
        assert check.execute("SELECT status FROM sessions").fetchall() == [("paused",)]
        assert check.execute("SELECT COUNT(*) FROM session_steps").fetchone() == (0,)
    assert len(db.read_bytes()) == len(before)
