"""The window's start prompt, its feedback switch and the display check (SDL dummy driver).

Key presses are real events in pygame's queue, posted as the window opens (the start prompt)
or at given frames (during the match).
"""

from __future__ import annotations

import re

import pygame
import pytest

import study.game.window as window_module
from study.game.match import MatchConfig, play_match
from study.game.players import make_player
from study.game.pong import PongGame
from study.game.window import NO_DISPLAY, START_PROMPT, GameWindow, check_display, play_in_window


def key(kind: int, code: int) -> pygame.event.Event:
    return pygame.event.Event(kind, key=code, mod=0)


class Injector:
    """Posts key events at given frames; hears everything the match tells its listeners."""

    def __init__(self, script=None):
        self.script = script or {}
        self.frames = 0
        self.feedback = []
        self.ended = []

    def on_frame(self, frame):
        self.frames += 1
        for kind, code in self.script.get(frame.index, []):
            pygame.event.post(key(kind, code))

    def on_point(self, *args):
        pass

    def on_feedback(self, event):
        self.feedback.append(event)

    def on_end(self, trajectory):
        self.ended.append(trajectory)


@pytest.fixture
def keys_at_open(monkeypatch):
    """Events to find in the queue of every window as it opens (as if pressed then)."""
    events: list[pygame.event.Event] = []
    opened: list[GameWindow] = []
    real_init = GameWindow.__init__

    def init(self, *args, **kwargs):
        real_init(self, *args, **kwargs)
        opened.append(self)
        for event in events:
            pygame.event.post(event)

    monkeypatch.setattr(GameWindow, "__init__", init)
    return events, opened


def texts_drawn(window: GameWindow) -> set[str]:
    return {text for text, _, _ in window._texts}


@pytest.fixture
def window():
    game = PongGame(seed=0, render=True)
    game.reset(0)
    win = GameWindow(game, caption="Haru A - round 1 of 2")
    yield win
    win.close()
    game.close()


def test_the_start_prompt_shows_the_caption_and_waits_for_space(window):
    for code in (pygame.K_p, pygame.K_n, pygame.K_UP, pygame.K_a):
        pygame.event.post(key(pygame.KEYDOWN, code))
    pygame.event.post(key(pygame.KEYDOWN, pygame.K_SPACE))
    assert window.wait_for_start() is True
    assert {START_PROMPT, "Haru A - round 1 of 2"} <= texts_drawn(window)
    assert window.pending == [] and not window.wants_stop  # P and N before the start are no feedback
    assert pygame.K_SPACE not in window.pressed and pygame.K_UP in window.pressed
    assert window.notice is None and window.heading is None  # the match's screen has no prompt


@pytest.mark.parametrize("event", [key(pygame.KEYDOWN, pygame.K_ESCAPE), pygame.event.Event(pygame.QUIT)])
def test_esc_or_closing_the_window_at_the_start_prompt_cancels(window, event):
    pygame.event.post(event)
    assert window.wait_for_start() is False
    assert window.wants_stop


def test_play_in_window_with_the_start_prompt_begins_the_match_at_space(keys_at_open):
    events, opened = keys_at_open
    events += [key(pygame.KEYDOWN, pygame.K_SPACE), key(pygame.KEYUP, pygame.K_SPACE)]
    seen = Injector()
    cfg = MatchConfig(points=1, paced=False, seed=3, max_frames=90)
    t = play_in_window(make_player("s1", seed=3), "s2", config=cfg, listeners=(seen,), start_prompt=True)
    assert len(t) == 90 and t.status == "capped" and seen.frames == 90
    assert START_PROMPT in texts_drawn(opened[0])


def test_esc_at_the_start_prompt_is_an_interrupted_round_with_no_frames(keys_at_open):
    events, _ = keys_at_open
    events.append(key(pygame.KEYDOWN, pygame.K_ESCAPE))
    seen = Injector()
    cfg = MatchConfig(points=1, paced=False, seed=3, max_frames=90)
    t = play_in_window(make_player("s1", seed=3), "s2", config=cfg, listeners=(seen,), start_prompt=True)
    assert t.interrupted and t.status == "interrupted" and len(t) == 0 and t.final_score == (0, 0)
    assert seen.frames == 0 and seen.ended == [t]  # the listeners still hear the round end


def test_without_the_start_prompt_the_match_begins_at_once(keys_at_open):
    seen = Injector()
    cfg = MatchConfig(points=1, paced=False, seed=3, max_frames=30)
    t = play_in_window(make_player("s1", seed=3), "s2", config=cfg, listeners=(seen,))
    assert len(t) == 30 and START_PROMPT not in texts_drawn(keys_at_open[1][0])


PRESSES = {
    20: [(pygame.KEYDOWN, pygame.K_p)],
    21: [(pygame.KEYUP, pygame.K_p)],
    40: [(pygame.KEYDOWN, pygame.K_n)],
    60: [(pygame.KEYDOWN, pygame.K_KP_PLUS)],
}


@pytest.mark.parametrize("feedback", [True, False])
def test_the_feedback_switch_shows_takes_and_acknowledges_the_keys_only_when_on(keys_at_open, feedback):
    seen = Injector(PRESSES)
    cfg = MatchConfig(points=1, paced=False, seed=3, max_frames=90)
    t = play_in_window(make_player("s1", seed=3), "s2", config=cfg, listeners=(seen,), feedback=feedback)
    window = keys_at_open[1][0]
    drawn = texts_drawn(window)
    if feedback:  # the window pumps its events before the injector posts: a frame later
        assert [(e.frame, e.value) for e in t.feedback] == [(22, 0.1), (42, -0.1), (62, 0.1)]
        assert len(seen.feedback) == 3 and "P +0.1   N -0.1   Esc ends" in drawn
        assert "feedback +0.1 noted" in drawn
    else:
        assert t.feedback == [] and seen.feedback == [] and window.pending == [] and window.ack is None
        assert "Esc ends" in drawn and not any("+0.1" in text for text in drawn)
        assert not any("noted" in text for text in drawn)


class AlwaysGood:
    simulated = True

    def poll(self, frame, haru_state, haru_action):
        return 0.1


def test_no_feedback_means_no_feedback_from_any_source(keys_at_open):
    cfg = MatchConfig(points=1, paced=False, seed=3, max_frames=20)
    haru = make_player("s1", seed=3)
    t = play_in_window(haru, "s2", config=cfg, feedback_sources=(AlwaysGood(),), feedback=False)
    assert t.feedback == []
    t = play_in_window(haru, "s2", config=cfg, feedback_sources=(AlwaysGood(),))
    assert len(t.feedback) == 20


def test_a_window_without_feedback_ignores_the_keys_in_its_own_match():
    game = PongGame(seed=0, render=True)
    win = GameWindow(game, feedback=False)
    try:
        t = play_match(
            make_player("s1", seed=1),
            make_player("s2", seed=2),
            game=game,
            config=MatchConfig(max_frames=60, seed=0),
            listeners=(Injector(PRESSES), win),
            feedback_sources=(win,),
        )
    finally:
        win.close()
        game.close()
    assert t.feedback == [] and win.ack is None


# -- the display check -------------------------------------------------------------------


def test_the_dummy_driver_named_on_purpose_is_taken(monkeypatch):
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    check_display()
    assert pygame.display.get_driver() == "dummy"


def test_no_display_on_linux_is_refused_in_one_line_before_sdl_is_asked(monkeypatch):
    monkeypatch.setattr(window_module.sys, "platform", "linux")
    for name in ("SDL_VIDEODRIVER", "DISPLAY", "WAYLAND_DISPLAY"):
        monkeypatch.delenv(name, raising=False)

    def init():
        raise AssertionError("SDL was asked")

    monkeypatch.setattr(pygame.display, "init", init)
    with pytest.raises(ValueError) as caught:
        check_display()
    assert str(caught.value) == NO_DISPLAY


@pytest.mark.parametrize("driver", ["dummy", "offscreen"])
def test_sdl_falling_back_to_a_driver_that_shows_nothing_is_refused(monkeypatch, driver):
    monkeypatch.delenv("SDL_VIDEODRIVER", raising=False)
    monkeypatch.setenv("DISPLAY", ":99")
    monkeypatch.setattr(pygame.display, "init", lambda: None)
    monkeypatch.setattr(pygame.display, "get_driver", lambda: driver)
    monkeypatch.setattr(pygame.display, "quit", lambda: None)
    expected = "^" + re.escape(f"{NO_DISPLAY}; SDL found only its {driver} driver")
    with pytest.raises(ValueError, match=expected):
        check_display()


def test_a_display_that_does_not_open_is_one_line(monkeypatch):
    monkeypatch.delenv("SDL_VIDEODRIVER", raising=False)
    monkeypatch.setenv("DISPLAY", ":99")

    def init():
        raise pygame.error("x11 not available\n(more)")

    monkeypatch.setattr(pygame.display, "init", init)
    with pytest.raises(ValueError) as caught:
        check_display()
    assert str(caught.value) == f"{NO_DISPLAY}; SDL: x11 not available (more)"
