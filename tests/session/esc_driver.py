"""``haru`` with Esc pressed in the game window during the first round (for the cut-round test).

    python esc_driver.py session run --protocol ... --participant ... --db ...
Runs the real CLI; the first round played in the real pygame window (SDL's dummy video
driver) gets a KEYDOWN Esc event posted to the window's event queue at frame 20, as if
the experimenter had pressed Esc. Later rounds play untouched. Every window's start prompt
gets a Space press as it opens (``window_driver.press_space_at_start``).
"""

from __future__ import annotations

import sys

import pygame
from window_driver import press_space_at_start

import study.game.window as window
from study.cli import main

ESC_AT_FRAME = 20
_real_play = window.play_in_window
_rounds = 0


class PressEsc:
    """A match listener that posts an Esc key press to pygame's queue at one frame."""

    def on_frame(self, frame) -> None:
        if frame.index == ESC_AT_FRAME:
            pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=pygame.K_ESCAPE, mod=0, unicode="\x1b"))

    def on_point(self, *args) -> None: ...
    def on_feedback(self, event) -> None: ...
    def on_end(self, trajectory) -> None: ...


def play_with_esc(haru, right="human", *, listeners=(), **kwargs):
    global _rounds
    _rounds += 1
    if _rounds == 1:
        listeners = (*listeners, PressEsc())
    return _real_play(haru, right, listeners=listeners, **kwargs)


window.play_in_window = play_with_esc
press_space_at_start()

if __name__ == "__main__":
    sys.argv[0] = "haru"
    main()
