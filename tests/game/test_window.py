"""The real pygame window (SDL dummy driver): feedback keys, keyboard player, Esc, face."""

import numpy as np
import pygame
import pytest

from study.game.match import MatchConfig, play_match
from study.game.players import make_player
from study.game.pong import Action, PongGame
from study.game.window import GameWindow, KeyboardPlayer, draw_face, play_in_window
from study.robot.robot import Emotion


class Injector:
    """Posts key events into pygame's queue at given frames (as a person pressing keys)."""

    def __init__(self, script):
        self.script = script  # frame -> list of (event type, key)

    def on_frame(self, frame):
        for kind, key in self.script.get(frame.index, []):
            pygame.event.post(pygame.event.Event(kind, key=key))

    def on_point(self, *args):
        pass

    def on_feedback(self, event):
        pass

    def on_end(self, trajectory):
        pass


@pytest.fixture
def window():
    game = PongGame(seed=0, render=True)
    win = GameWindow(game)
    yield win
    win.close()
    game.close()


def test_feedback_keys_land_on_the_frame_after_the_press_with_harus_state(window):
    presses = {
        40: [(pygame.KEYDOWN, pygame.K_p)],
        90: [(pygame.KEYDOWN, pygame.K_n)],
        91: [(pygame.KEYDOWN, pygame.K_p)],
    }
    t = play_match(
        make_player("s1", seed=1),
        make_player("s2", seed=2),
        game=window.game,
        config=MatchConfig(points=21, max_frames=120, seed=0),
        listeners=(Injector(presses), window),
        feedback_sources=(window,),
    )
    got = [(e.frame, e.value) for e in t.feedback]
    assert got == [(41, 0.1), (91, -0.1), (92, 0.1)]
    delay = MatchConfig().credit.delay  # the credit rule (study.game.feedback): the state before the press
    for event in t.feedback:
        np.testing.assert_array_equal(event.state, t.state_left[max(0, event.frame - delay)])
        assert not event.simulated
    assert window.ack == (0.1, 92)  # the last press is acknowledged on screen


def test_keyboard_player_moves_the_right_paddle_and_serves(window):
    human = KeyboardPlayer(window)
    script = {
        10: [(pygame.KEYDOWN, pygame.K_UP)],
        30: [(pygame.KEYUP, pygame.K_UP)],
        40: [(pygame.KEYDOWN, pygame.K_s)],
        60: [(pygame.KEYUP, pygame.K_s)],
        70: [(pygame.KEYDOWN, pygame.K_SPACE)],
        72: [(pygame.KEYUP, pygame.K_SPACE)],
    }
    t = play_match(
        make_player("s2"),
        human,
        game=window.game,
        config=MatchConfig(max_frames=80, seed=0),
        listeners=(Injector(script), window),
    )
    a = t.action_right
    assert set(a[12:31]) == {Action.UP} and set(a[42:61]) == {Action.DOWN}
    assert Action.FIRE in set(a[71:73]) and set(a[:11]) == {Action.NOOP}


def test_escape_ends_the_round_marked_interrupted(window):
    t = play_match(
        make_player("s1"),
        make_player("s2"),
        game=window.game,
        config=MatchConfig(max_frames=500, seed=0),
        listeners=(Injector({20: [(pygame.KEYDOWN, pygame.K_ESCAPE)]}), window),
    )
    assert t.interrupted and len(t) == 21


@pytest.mark.parametrize("emotion", list(Emotion))
def test_faces_differ_by_emotion(emotion):
    pygame.display.init()
    surfaces = {}
    for e in (Emotion.NEUTRAL, emotion):
        s = pygame.Surface((200, 200))
        draw_face(s, s.get_rect(), e)
        surfaces[e] = pygame.surfarray.array3d(s)
    if emotion is not Emotion.NEUTRAL:
        assert (surfaces[emotion] != surfaces[Emotion.NEUTRAL]).any()


def test_every_emotion_has_its_own_face():
    pygame.display.init()
    faces = []
    for e in Emotion:
        s = pygame.Surface((200, 200))
        draw_face(s, s.get_rect(), e)
        faces.append(pygame.surfarray.array3d(s).tobytes())
    assert len(set(faces)) == len(Emotion)


def test_play_in_window_runs_a_paced_round_with_harus_reactions():
    t = play_in_window(
        make_player("s1", seed=3), "s2", config=MatchConfig(points=1, paced=True, seed=3, max_frames=120)
    )
    assert len(t) > 0
