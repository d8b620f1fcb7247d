"""``haru`` with someone at the game window: Space at every start prompt, and keys during rounds.

    python window_driver.py session run --protocol ... --participant ... --db ...
Runs the real CLI. Every game window (SDL's dummy video driver) gets a real Space key press
and release in its event queue as it opens, so its start prompt ("Press Space to start")
begins the round, and prints one line ``[driver] window: feedback=<on/off>`` naming its
feedback switch. ``DRIVER_KEYS`` (e.g. ``p@30,n@60``) presses those keys at those frames of
every round. ``esc_driver.py`` imports ``press_space_at_start`` from here.
"""

from __future__ import annotations

import os
import sys

import pygame

import study.game.window as window
from study.cli import main

_real_init = window.GameWindow.__init__
_real_play = window.play_in_window


def press_space_at_start() -> None:
    """Make every ``GameWindow`` find a Space press (and release) in its queue as it opens."""

    def init(self, *args, **kwargs) -> None:
        _real_init(self, *args, **kwargs)
        print(f"[driver] window: feedback={'on' if self.feedback else 'off'}", flush=True)
        pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=pygame.K_SPACE, mod=0, unicode=" "))
        pygame.event.post(pygame.event.Event(pygame.KEYUP, key=pygame.K_SPACE, mod=0, unicode=" "))

    window.GameWindow.__init__ = init


class PressKeys:
    """A match listener that posts key presses (down, then up a frame later) at given frames."""

    def __init__(self, spec: str) -> None:
        self.keys: dict[int, int] = {}
        for part in filter(None, spec.split(",")):
            name, frame = part.split("@")
            self.keys[int(frame)] = pygame.key.key_code(name)

    def on_frame(self, frame) -> None:
        if frame.index in self.keys:
            pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=self.keys[frame.index], mod=0))
        if frame.index - 1 in self.keys:
            pygame.event.post(pygame.event.Event(pygame.KEYUP, key=self.keys[frame.index - 1], mod=0))

    def on_point(self, *args) -> None: ...
    def on_feedback(self, event) -> None: ...
    def on_end(self, trajectory) -> None: ...


def play_with_keys(haru, right="human", *, listeners=(), **kwargs):
    spec = os.environ.get("DRIVER_KEYS", "")
    if spec:
        listeners = (*listeners, PressKeys(spec))
    return _real_play(haru, right, listeners=listeners, **kwargs)


if __name__ == "__main__":
    press_space_at_start()
    window.play_in_window = play_with_keys
    sys.argv[0] = "haru"
    main()
