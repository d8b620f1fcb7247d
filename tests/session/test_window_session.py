"""The session's game window: it waits for Space to start, and takes feedback only if the protocol does.

``Console.play_round`` turns the window's start prompt on and passes the protocol's
``feedback`` switch (``haru session run``/``resume`` build the console with it). With
``feedback: false`` the window shows no feedback keys, takes none and no feedback row is
stored; with ``feedback: true`` P and N are stored. Esc at the start prompt is an
interrupted round of no frames, offered again like any cut round.
"""

from __future__ import annotations

import io
import sys
from pathlib import Path

import pexpect
import pygame
import pytest
from session_helpers import ROOT, write_protocol

import study.game.window as window_module
from study.definition.protocol import load_protocol
from study.game.match import _Columns
from study.game.window import GameWindow
from study.session.console import Console
from study.session.contract import RoundRequest
from study.session.manager import SessionPaused, SessionRunner
from study.session.registration import load_agents, register
from study.session.simulate import SimulatedParticipant
from study.store import round_rows
from study.store.db import open_db

DRIVER = Path(__file__).resolve().with_name("window_driver.py")


@pytest.mark.parametrize("feedback", [False, True])
def test_the_console_opens_the_window_with_the_start_prompt_and_the_feedback_switch(monkeypatch, feedback):
    calls: list[dict] = []

    def fake(haru, right="human", **kwargs):
        calls.append(kwargs)
        return _Columns(1).trajectory(status="interrupted")

    monkeypatch.setattr(window_module, "play_in_window", fake)
    console = Console(io.StringIO(), io.StringIO(), feedback=feedback)
    request = RoundRequest(None, config=None, listeners=(), caption="c", condition=None, round_index=1)
    console.play_round(request)
    assert calls[0]["start_prompt"] is True and calls[0]["feedback"] is feedback
    assert Console(io.StringIO(), io.StringIO()).feedback is False  # as a protocol's default


class Keys(io.StringIO):
    """Lines typed at the console, one per prompt."""

    def __init__(self, lines: list[str]) -> None:
        super().__init__()
        self.lines = list(lines)

    def readline(self, *args) -> str:
        return self.lines.pop(0) + "\n" if self.lines else ""


def test_esc_at_the_start_prompt_is_an_interrupted_round_of_no_frames_offered_again(tmp_path, monkeypatch):
    real_init = GameWindow.__init__

    def init(self, *args, **kwargs):
        real_init(self, *args, **kwargs)
        pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=pygame.K_ESCAPE, mod=0))

    monkeypatch.setattr(GameWindow, "__init__", init)
    protocol = load_protocol(write_protocol(tmp_path))
    agents = load_agents(protocol)
    conn = open_db(tmp_path / "study.db")
    session = register(conn, protocol, SimulatedParticipant(protocol, 1), "SIM01", seed=1, agents=agents)
    out = io.StringIO()
    # Briefing, Haru A's introduction, ready; Esc in the window; then [p] at the replay prompt.
    console = Console(Keys(["", "", "", "p"]), out)
    with pytest.raises(SessionPaused, match="the round was cut"):
        SessionRunner(conn, session, protocol, console, agents).run()
    assert "round 1 of 1 with Haru A was cut before the end" in out.getvalue()
    rounds = round_rows.rounds(conn)
    assert rounds["status"].tolist() == ["interrupted"] and rounds["frames"].tolist() == [0]
    assert (rounds["score_haru"].tolist(), rounds["score_human"].tolist()) == ([0], [0])


@pytest.mark.slow
@pytest.mark.parametrize("feedback", [False, True])
def test_a_session_stores_feedback_only_when_its_protocol_takes_it(tmp_path: Path, env: dict, feedback: bool):
    protocol = write_protocol(tmp_path, rounds=1, points=1)
    text = protocol.read_text()
    assert "\nfeedback: false\n" in text
    protocol.write_text(text.replace("\nfeedback: false\n", f"\nfeedback: {str(feedback).lower()}\n"))
    db = tmp_path / "study.db"
    log = io.StringIO()
    args = ["session", "run", "--protocol", str(protocol), "--participant", "P05", "--db", str(db)]
    child = pexpect.spawn(
        sys.executable,
        [str(DRIVER), *args],
        env={**env, "DRIVER_KEYS": "p@30,n@60,p@90"},
        cwd=str(ROOT),
        encoding="utf-8",
        timeout=60,
        dimensions=(40, 120),
    )
    child.logfile_read = log
    try:
        child.expect(r"given consent\? \[y/n\]")
        child.sendline("y")
        for prompt, value in (("Age in years: ", "30"), ("Gender: ", "1"), ("background: ", "2")):
            child.expect(prompt)
            child.sendline(value)
        child.expect("video games\\?: ")
        child.sendline("never")
        for _ in range(2):  # briefing, Haru A's introduction
            child.expect("Press Enter to continue")
            child.sendline("")
        child.expect("round 1 of 1: press Enter when the participant is ready")
        child.send("\r")
        child.expect(f"\\[driver\\] window: feedback={'on' if feedback else 'off'}")
        child.expect("round 1 of 1 finished: Haru", timeout=120)
        child.expect("your answer: ")
        child.sendcontrol("c")
        child.expect(r"\[p\] pause")
        child.sendline("p")
        child.expect(pexpect.EOF)
    finally:
        child.close(force=True)
    assert child.exitstatus == 3, log.getvalue()[-2000:]
    conn = open_db(db)
    rounds = round_rows.rounds(conn)
    assert rounds["status"].tolist() == ["complete"] and rounds["frames"].iloc[0] > 90
    values = [row[0] for row in conn.execute("SELECT value FROM feedback ORDER BY frame")]
    assert values == ([0.1, -0.1, 0.1] if feedback else []), log.getvalue()[-2000:]
