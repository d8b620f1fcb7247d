"""The pygame window: the game frame scaled up, both scores, and Haru's face panel.

``GameWindow`` is at once a match listener (it draws each frame and acknowledges
feedback), a feedback source (P gives +0.1, N gives -0.1 on Haru's play; each press is
delivered on the first frame after it is seen, and ``play_match`` credits it to the state
shortly before, ``study.game.feedback``) and the keyboard of ``KeyboardPlayer``.
With ``feedback=False`` (a protocol with ``feedback: false``) the window neither shows the
feedback keys nor takes or acknowledges them. Esc or closing the window ends the round
(marked interrupted). With ``start_prompt`` (``play_in_window``; the session and ``haru
play`` turn it on) the window shows "Press Space to start" and the round's caption, and
the match begins only when Space is pressed; Esc there cancels the round (interrupted, no
frames). ``check_display`` refuses, in one line, to open a window nobody can see.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable

import numpy as np

from study.game.match import FeedbackEvent, Frame, MatchConfig, Trajectory, _Columns, play_match
from study.game.players import Player, make_player
from study.game.pong import Action, PongGame
from study.robot.backends import FaceState
from study.robot.robot import Emotion, Robot

__all__ = [
    "GameWindow",
    "KeyboardPlayer",
    "draw_face",
    "play_in_window",
    "check_display",
    "FEEDBACK_KEYS",
    "NO_DISPLAY",
]

os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
import pygame  # noqa: E402

SCALE = 3
PANEL_W = 300
TOP_BAR = 40
FEEDBACK_KEYS = {pygame.K_p: 0.1, pygame.K_n: -0.1, pygame.K_KP_PLUS: 0.1, pygame.K_KP_MINUS: -0.1}
UP_KEYS = (pygame.K_UP, pygame.K_w)
DOWN_KEYS = (pygame.K_DOWN, pygame.K_s)
ORANGE, GREEN, WHITE, INK = (213, 130, 74), (92, 186, 92), (236, 236, 236), (30, 30, 40)
ACK_FRAMES = 45
START_PROMPT = "Press Space to start"
NO_DISPLAY = "no display: haru play needs a screen (set DISPLAY, or use --headless)"
HIDDEN_DRIVERS = ("dummy", "offscreen")  # SDL video drivers that show nothing on a screen


def check_display() -> None:
    """Refuse, in one line (``ValueError``), to open a game window nobody can see.

    The rule: SDL's video driver named on purpose in ``SDL_VIDEODRIVER`` (``dummy`` in the
    tests) is always taken. Without it, on Linux one of ``DISPLAY`` or ``WAYLAND_DISPLAY``
    must be set; and anywhere, the display must open (``pygame.display.init``) with a
    driver that shows a window (SDL falling back to ``dummy`` or ``offscreen`` does not).
    """
    chosen = os.environ.get("SDL_VIDEODRIVER", "").strip().lower()
    if not chosen and sys.platform.startswith("linux"):
        if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
            raise ValueError(NO_DISPLAY)
    try:
        pygame.display.init()
    except pygame.error as exc:
        raise ValueError(f"{NO_DISPLAY}; SDL: {' '.join(str(exc).split())[:120]}") from None
    driver = str(pygame.display.get_driver()).lower()
    if driver in HIDDEN_DRIVERS and driver != chosen:
        pygame.display.quit()
        raise ValueError(f"{NO_DISPLAY}; SDL found only its {driver} driver, which shows no window")


def draw_face(surface: pygame.Surface, rect: pygame.Rect, emotion: Emotion) -> None:
    """Haru's face: two large square eyes above a mouth, shaped by ``emotion``."""
    pygame.draw.rect(surface, (245, 245, 240), rect, border_radius=24)
    cx, cy, w = rect.centerx, rect.top + rect.height * 0.38, rect.width
    eye = int(w * 0.28)
    for dx in (-1, 1):
        box = pygame.Rect(0, 0, eye, eye)
        box.center = (int(cx + dx * w * 0.22), int(cy))
        pygame.draw.rect(surface, INK, box, border_radius=10)
        pupil_h = eye // 2
        if emotion in (Emotion.HAPPY, Emotion.EXCITED):
            # smiling eyes: an upward arc
            arc = box.inflate(-eye // 4, -eye // 4)
            pygame.draw.arc(surface, WHITE, arc, 0.2, np.pi - 0.2, 6)
        else:
            pupil = pygame.Rect(0, 0, eye // 3, pupil_h)
            pupil.center = box.center
            if emotion in (Emotion.SAD, Emotion.DISAPPOINTED):
                pupil.move_ip(0, eye // 6)
                lid = pygame.Rect(box.left, box.top, box.width, box.height // 3)
                pygame.draw.rect(surface, (245, 245, 240), lid)
            pygame.draw.rect(surface, WHITE, pupil, border_radius=6)
    mouth = pygame.Rect(0, 0, int(w * 0.4), int(rect.height * 0.16))
    mouth.center = (cx, int(rect.top + rect.height * 0.72))
    if emotion in (Emotion.HAPPY, Emotion.EXCITED):
        pygame.draw.arc(surface, INK, mouth.move(0, -mouth.height // 2), np.pi, 2 * np.pi, 6)
        if emotion is Emotion.EXCITED:
            pygame.draw.ellipse(surface, INK, mouth.inflate(-mouth.width // 2, 0))
    elif emotion is Emotion.SAD:
        pygame.draw.arc(surface, INK, mouth.move(0, mouth.height // 2), 0, np.pi, 6)
    elif emotion is Emotion.DISAPPOINTED:  # a lopsided, wavering mouth
        left, right = mouth.midleft, mouth.midright
        pygame.draw.lines(surface, INK, False, [left, (mouth.centerx, mouth.centery - 6), right], 6)
    else:
        pygame.draw.line(surface, INK, mouth.midleft, mouth.midright, 6)


class GameWindow:
    """A real window for one round; see the module docstring for the keys."""

    simulated = False

    def __init__(
        self,
        game: PongGame,
        *,
        face: FaceState | None = None,
        caption: str = "Pong with Haru",
        fullscreen: bool = False,
        draw: bool = True,
        feedback: bool = True,
        status: Callable[[], str] | None = None,
        watching: bool = False,
    ) -> None:
        pygame.display.init()
        pygame.font.init()
        self.game = game
        self.face = face or FaceState()
        self.draw_enabled = draw
        self.feedback = feedback  # P/N keys give feedback (shown, taken and acknowledged)
        self.caption = caption
        self.status = status  # lines in the panel ("a | b"), e.g. a teaching session's labels so far
        self.watching = watching  # the person watches Haru play another player (and labels it)
        size = (160 * SCALE + PANEL_W, 210 * SCALE + TOP_BAR)
        flags = pygame.FULLSCREEN | pygame.SCALED if fullscreen else 0
        self.screen = pygame.display.set_mode(size, flags)
        pygame.display.set_caption(caption)
        self.font = pygame.font.Font(None, 34)
        self.small = pygame.font.Font(None, 24)
        self.pressed: set[int] = set()
        self.pending: list[float] = []
        self.ack: tuple[float, int] | None = None
        self.wants_stop = False
        self.scores = (0, 0)
        self.your_serve = False  # the person won the last point and no ball is in play
        self.last_scorer: str | None = None
        self.notice: str | None = None  # a line over the field (e.g. why a round stopped)
        self.heading: str | None = None  # a line above the notice (the round's caption at the start)
        self._texts: dict[tuple, pygame.Surface] = {}

    # keyboard -----------------------------------------------------------------
    def pump(self) -> None:
        """Read the window's events: held keys, feedback presses, quit."""
        for event in pygame.event.get():
            if event.type == pygame.QUIT:
                self.wants_stop = True
            elif event.type == pygame.KEYDOWN:
                self.pressed.add(event.key)
                if event.key == pygame.K_ESCAPE:
                    self.wants_stop = True
                elif event.key in FEEDBACK_KEYS and self.feedback:
                    self.pending.append(FEEDBACK_KEYS[event.key])
            elif event.type == pygame.KEYUP:
                self.pressed.discard(event.key)

    def poll(self, frame: int, haru_state: np.ndarray, haru_action: int) -> float | None:
        """Feedback source: the oldest key press not yet delivered."""
        return self.pending.pop(0) if self.pending else None

    # listener -----------------------------------------------------------------
    def on_frame(self, frame: Frame) -> None:
        self.scores = (frame.score_left, frame.score_right)
        self.your_serve = not self.watching and self.last_scorer == "right" and frame.state_right[6] < 0.5
        if self.ack is not None and frame.index - self.ack[1] > ACK_FRAMES:
            self.ack = None
        if self.draw_enabled:
            self.draw()
        self.pump()

    def on_point(self, scorer: str, score_left: int, score_right: int) -> None:
        self.last_scorer = scorer

    def on_feedback(self, event: FeedbackEvent) -> None:
        if self.feedback:
            self.ack = (event.value, event.frame)

    def wait_for_start(self, fps: float = 30.0) -> bool:
        """Show the start prompt until Space is pressed (True) or Esc / closing the window (False).

        Keys pressed before the start give no feedback; arrow keys still held are kept.
        """
        self.heading, self.notice = self.caption, START_PROMPT
        clock = pygame.time.Clock()
        try:
            while True:
                if self.draw_enabled:
                    self.draw()
                for event in pygame.event.get():
                    if event.type == pygame.QUIT:
                        self.wants_stop = True
                    elif event.type == pygame.KEYDOWN:
                        if event.key == pygame.K_ESCAPE:
                            self.wants_stop = True
                        elif event.key == pygame.K_SPACE:
                            return True
                        elif event.key not in FEEDBACK_KEYS:
                            self.pressed.add(event.key)
                    elif event.type == pygame.KEYUP:
                        self.pressed.discard(event.key)
                if self.wants_stop:
                    return False
                clock.tick(fps)
        finally:
            self.heading = self.notice = None

    def on_end(self, trajectory: Trajectory) -> None:
        if trajectory.status == "stalled":
            self.notice = "Round stopped: no progress. The experimenter will go on."
        if self.draw_enabled:
            self.draw()

    # drawing ------------------------------------------------------------------
    def draw(self) -> None:
        screen = self.screen
        screen.fill((20, 20, 28))
        rgb = self.game.rgb()
        frame = pygame.image.frombuffer(rgb.tobytes(), (rgb.shape[1], rgb.shape[0]), "RGB")
        screen.blit(pygame.transform.scale(frame, (160 * SCALE, 210 * SCALE)), (0, TOP_BAR))
        right = "Opponent" if self.watching else "You"
        haru, you = (
            self._text(f"Haru {self.scores[0]}", ORANGE),
            self._text(f"{right} {self.scores[1]}", GREEN),
        )
        screen.blit(haru, (16, 8))
        screen.blit(you, (160 * SCALE - you.get_width() - 16, 8))
        panel = pygame.Rect(160 * SCALE + 20, TOP_BAR + 20, PANEL_W - 40, PANEL_W - 40)
        draw_face(screen, panel, self.face.emotion)
        if self.face.caption:
            screen.blit(self._text(self.face.caption, WHITE, small=True), (panel.left, panel.bottom + 16))
        if self.ack is not None:
            value = self.ack[0]
            label = f"feedback {value:+.1f} noted"
            colour = GREEN if value > 0 else (230, 90, 80)
            screen.blit(self._text(label, colour), (panel.left, panel.bottom + 56))
        notice = self.notice or ("Your serve: press Space" if self.your_serve else None)
        if notice:
            text = self._text(notice, WHITE)
            screen.blit(text, ((160 * SCALE - text.get_width()) // 2, TOP_BAR + 105 * SCALE))
        if self.heading:
            text = self._text(self.heading, WHITE)
            screen.blit(text, ((160 * SCALE - text.get_width()) // 2, TOP_BAR + 105 * SCALE - 44))
        grey = (160, 160, 170)
        if self.status is not None:  # one line per " | " part, in the panel under the face
            for n, part in enumerate(self.status().split(" | ")):
                screen.blit(self._text(part, WHITE, small=True), (panel.left, panel.bottom + 100 + 26 * n))
        keys = "P +0.1   N -0.1   Esc ends" if self.feedback else "Esc ends"
        hints = (
            ("Watch Haru (orange)", "and judge it:", keys)
            if self.watching
            else ("Up/Down or W/S: move", "Space: serve", keys)
        )
        for n, line in enumerate(hints):
            screen.blit(self._text(line, grey, small=True), (panel.left, 210 * SCALE + TOP_BAR - 82 + 26 * n))
        pygame.display.flip()

    def _text(self, text: str, colour: tuple[int, int, int], *, small: bool = False) -> pygame.Surface:
        """Rendered text, cached: the same few labels are drawn 60 times a second."""
        key = (text, colour, small)
        if key not in self._texts:
            if len(self._texts) > 256:
                self._texts.clear()
            self._texts[key] = (self.small if small else self.font).render(text, True, colour)
        return self._texts[key]

    def close(self) -> None:
        pygame.display.quit()


class KeyboardPlayer:
    """The human at the keyboard: Up/Down or W/S move, Space serves."""

    name = "human"
    simulated = False
    serve_source = "human"

    def __init__(self, window: GameWindow) -> None:
        self.window = window

    def reset(self) -> None:
        pass

    def act(self, state: np.ndarray) -> int:
        keys = self.window.pressed
        if pygame.K_SPACE in keys:
            return int(Action.FIRE)
        if any(k in keys for k in UP_KEYS):
            return int(Action.UP)
        if any(k in keys for k in DOWN_KEYS):
            return int(Action.DOWN)
        return int(Action.NOOP)


def play_in_window(
    haru: Player,
    right: str | Player = "human",
    *,
    config: MatchConfig | None = None,
    listeners: tuple = (),
    feedback_sources: tuple = (),
    caption: str = "Pong with Haru",
    fullscreen: bool = False,
    robot_backends: tuple = (),
    feedback: bool = True,
    start_prompt: bool = False,
    status: Callable[[], str] | None = None,
) -> Trajectory:
    """Play one round in a real window, paced at 60 Hz; the window's keys give feedback.

    ``feedback=False``: no feedback at all (no key hint, no window feedback, no
    ``feedback_sources``). ``start_prompt``: wait for Space before the match begins; Esc
    there returns an interrupted round of no frames (the listeners hear only ``on_end``).
    ``status``: lines for the panel ("a | b"), asked each frame. With a ``right`` player other than
    "human" the person watches: the right side is "Opponent" and the hints say to judge Haru.
    """
    cfg = config or MatchConfig(paced=True)
    game = PongGame(seed=cfg.seed, render=True)
    window = None
    try:
        face = FaceState()
        window = GameWindow(
            game,
            face=face,
            caption=caption,
            fullscreen=fullscreen,
            feedback=feedback,
            status=status,
            watching=right != "human",
        )
        robot = Robot((face, *robot_backends))
        human = KeyboardPlayer(window) if right == "human" else right
        if isinstance(human, str):
            human = make_player(human)
        if start_prompt:
            game.reset(cfg.seed)  # the field as the match begins, under the prompt
            if not window.wait_for_start():
                cancelled = _Columns(1).trajectory(
                    status="interrupted",
                    left_name=getattr(haru, "name", ""),
                    right_name=getattr(human, "name", ""),
                    right_simulated=bool(getattr(human, "simulated", True)),
                )
                for listener in listeners:
                    listener.on_end(cancelled)
                return cancelled
        robot.react("round_start")
        return play_match(
            haru,
            human,
            config=cfg,
            game=game,
            listeners=(window, robot, *listeners),
            feedback_sources=(window, *feedback_sources) if feedback else (),
        )
    finally:
        if window is not None:
            window.close()
        game.close()
