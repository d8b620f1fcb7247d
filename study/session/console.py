"""The terminal console: the experimenter's screens and prompts, consent, demographics, rounds.

A person takes part through ``Console`` (a ``contract.Frontend``): it shows the
briefings, asks consent and the demographics, opens the game window for each round
and asks the experimenter whether to replay a cut round (or go on after a stalled
one). The questionnaire is asked by ``questionnaire_prompt.QuestionnairePrompt``,
which ``Console`` inherits. Ctrl-C asks whether to continue, pause or abandon the session.
"""

from __future__ import annotations

import sys
from typing import Any, TextIO

from study.definition.instrument import shown, whole_number
from study.definition.protocol import Demographic
from study.session.contract import STALLED, RoundRequest, SessionAbandoned, SessionPaused
from study.session.questionnaire_prompt import PASTE_CHARS, QuestionnairePrompt

__all__ = ["Console", "PASTE_CHARS"]


class Console(QuestionnairePrompt):
    """A person at the terminal (the experimenter, and the participant for the questionnaire)."""

    simulated = False

    def __init__(
        self,
        stdin: TextIO | None = None,
        stdout: TextIO | None = None,
        *,
        fullscreen: bool = False,
        feedback: bool = False,
    ):
        self.stdin = stdin or sys.stdin
        self.out = stdout or sys.stdout
        self.fullscreen = fullscreen
        self.feedback = feedback  # the protocol's feedback: P/N in the game window (off: no hint, no rows)
        try:
            self.tty = self.stdin.isatty() and self.out.isatty()
        except (AttributeError, ValueError):
            self.tty = False

    # -- plain output and line input -------------------------------------------------

    def say(self, text: str = "") -> None:
        self.out.write(text + "\n")
        self.out.flush()

    def warn(self, text: str) -> None:
        self.say(f"  ! {text}")

    def line(self, prompt: str) -> str:
        """One line typed at the prompt; Ctrl-C opens the pause menu, Ctrl-D asks again."""
        eofs = 0
        while True:
            self.out.write(prompt)
            self.out.flush()
            try:
                text = self.stdin.readline()
            except KeyboardInterrupt:
                self.say()
                self.interrupt_menu()
                continue
            if text == "":
                eofs += 1
                if not self.tty or eofs > 5:
                    raise SessionPaused("the input closed")
                self.say()
                self.warn("Ctrl-D does not skip anything here; please answer (Ctrl-C to pause)")
                continue
            return text.rstrip("\r\n")

    def interrupt_menu(self) -> None:
        """Continue, pause or abandon: returns only for continue."""
        self.say(
            "Interrupted. [c] continue  [p] pause (resume later)  [a] abandon (the participant withdraws)"
        )
        while True:
            try:
                choice = self.stdin.readline()
            except KeyboardInterrupt:
                raise SessionPaused("paused with Ctrl-C") from None
            if choice == "":
                raise SessionPaused("the input closed")
            choice = choice.strip().lower()
            if choice in ("c", "continue"):
                return
            if choice in ("p", "pause"):
                raise SessionPaused("paused by the experimenter")
            if choice in ("a", "abandon"):
                self.out.write("Type 'abandon' to confirm that the participant withdraws: ")
                self.out.flush()
                if self.stdin.readline().strip().lower() == "abandon":
                    raise SessionAbandoned(
                        "the session was abandoned; its condition order goes back to the pool"
                    )
                self.say("Not abandoned.")
            self.out.write("Type c, p or a and press Enter: ")
            self.out.flush()

    def clear(self) -> None:
        if self.tty:
            self.out.write("\x1b[2J\x1b[H")

    # -- Frontend: experimenter screens ----------------------------------------------

    def show(self, title: str, text: str) -> None:
        self.clear()
        self.say(f"=== {title} ===")
        self.say(text.rstrip())
        self.say()
        self.line("Press Enter to continue. ")

    def consent(self, text: str) -> bool:
        self.clear()
        self.say("=== Consent ===")
        self.say(text.rstrip())
        self.say()
        while True:
            answer = self.line("Has the participant read this and given consent? [y/n] ").strip().lower()
            if answer in ("y", "yes"):
                return True
            if answer in ("n", "no"):
                return False
            self.warn(f"{shown(answer)!r}: type y (consent given) or n (no consent) and press Enter")

    def demographics(self, fields: tuple[Demographic, ...]) -> dict[str, Any]:
        self.say()
        self.say("=== About you ===")
        return {field.id: self._ask_field(field) for field in fields}

    def _ask_field(self, field: Demographic) -> Any:
        if field.kind == "choice":
            for n, choice in enumerate(field.choices, 1):
                self.say(f"  {n}. {choice}")
        skip = " (Enter to skip)" if field.optional else ""
        while True:
            text = self.line(f"{field.prompt}{skip}: ").strip()
            if not text and field.optional:
                return None
            try:
                return _parse_field(field, text)
            except ValueError as exc:
                self.warn(str(exc))

    def discard_typeahead(self) -> None:
        """Drop what was typed at the terminal but not yet read (keys pressed during a round), so it
        cannot answer the next prompt; nothing off a terminal."""
        if not self.tty:
            return
        try:
            import termios  # Unix only, like the questionnaire's raw keys

            termios.tcflush(self.stdin.fileno(), termios.TCIFLUSH)
        except (ImportError, OSError, ValueError):  # pragma: no cover - not a real terminal
            pass

    def ready(self, caption: str) -> None:
        self.discard_typeahead()
        self.line(f"{caption}: press Enter when the participant is ready (the game window opens). ")

    def play_round(self, request: RoundRequest) -> Any:
        # The window brings pygame: imported when a round opens, so that a missing pygame is
        # said then, in one line.
        try:
            from study.game.window import play_in_window
        except ImportError as exc:
            raise ValueError(
                f"the game window cannot open ({exc}); install pygame (pip install -e .)"
            ) from exc
        options, caption = request.options, request.caption
        opponent = options.opponent
        try:
            trajectory = play_in_window(
                request.haru,
                "human" if opponent is None else opponent,
                config=request.config,
                listeners=request.listeners,
                caption=caption,
                fullscreen=self.fullscreen,
                feedback=self.feedback if options.feedback is None else options.feedback,
                start_prompt=True,
                status=options.status,
            )
        except KeyboardInterrupt:
            return None
        finally:
            self.discard_typeahead()  # keys typed at the terminal during the round answer nothing
        haru_score, right = trajectory.final_score
        if opponent is not None and trajectory.status in ("complete", "capped"):  # a watch round's end
            name = getattr(opponent, "name", "the opponent")
            self.say(
                f"{caption} finished: Haru {haru_score} - {right} opponent {name} (simulated; you judged)."
            )
        elif not trajectory.interrupted:
            self.say(f"{caption} finished: Haru {haru_score} - {right} you.")
        return trajectory

    def replay_interrupted(self, description: str) -> bool:
        stalled = STALLED in description  # then True plays it again and False goes on without it
        if stalled:
            self.say(f"The {description} (it stays marked stalled in the data).")
        else:
            self.say(f"The {description} was cut before the end (it stays marked interrupted in the data).")
        keys = ("r", "g", "p") if stalled else ("r", "p")
        prompt = "[r] play the round again now" + ("  [g] go on without it" if stalled else "")
        while True:
            choice = self.line(prompt + "  [p] pause the session: ").strip().lower()
            if choice == "p" and stalled:
                raise SessionPaused("paused by the experimenter")
            if choice in keys:
                return choice == "r"
            self.warn(f"{shown(choice)!r}: type {', '.join(keys[:-1])} or {keys[-1]} and press Enter")


def _parse_field(field: Demographic, text: str) -> Any:
    """A demographic answer from its typed text; ``ValueError`` saying what to type."""
    if field.kind == "int":
        lo = field.min if field.min is not None else 0
        hi = field.max if field.max is not None else 10**6
        value = whole_number(text)
        if value is None or not lo <= value <= hi:
            raise ValueError(f"{shown(text)!r}: type a whole number from {lo} to {hi}")
        return value
    if field.kind == "choice":
        number = whole_number(text)
        if number is not None and 1 <= number <= len(field.choices):
            return field.choices[number - 1]
        if text.lower() in (c.lower() for c in field.choices):
            return next(c for c in field.choices if c.lower() == text.lower())
        raise ValueError(f"{shown(text)!r}: type the number of one of the choices (1-{len(field.choices)})")
    if not text:
        raise ValueError("please type an answer")
    if len(text) > 80:
        raise ValueError("please keep the answer under 80 characters")
    return text
