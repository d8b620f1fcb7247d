"""The questionnaire as the participant answers it at the terminal, key by key.

``QuestionnairePrompt`` is the part of ``console.Console`` that asks a section's items:
the keys 1-7 and Enter, or the arrow keys and Enter, in a terminal put in cbreak mode
(when stdin is not a terminal, whole lines are read instead). Whatever else is typed
(nothing, 0, 8, letters, 4.5, a long paste, Ctrl-D) gives a clear message and the
question again; ``b`` and Enter goes back to the previous item, and after the last
item of a section every answer can be changed before the section is submitted. Every
answer is handed to ``commit`` (stored at once) the moment it is given.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Callable, Iterator
from typing import TextIO

from study.session.instrument import Instrument, Item, Section, parse_answer
from study.session.manager import SessionPaused

__all__ = ["QuestionnairePrompt", "PASTE_CHARS", "split_keys"]

PASTE_CHARS = 8  # a chunk of more characters than this arriving at once is a paste
ARROWS = {"\x1b[A": "up", "\x1b[B": "down", "\x1b[C": "right", "\x1b[D": "left"}
ARROWS |= {"\x1bOA": "up", "\x1bOB": "down", "\x1bOC": "right", "\x1bOD": "left"}


class QuestionnairePrompt:
    """Asks a questionnaire section at the terminal; mixed into ``console.Console``.

    Uses the console's ``stdin``, ``out``, ``tty`` and its ``say``, ``warn``, ``line``,
    ``clear`` and ``interrupt_menu`` (Ctrl-C: continue, pause or abandon).
    """

    stdin: TextIO
    out: TextIO
    tty: bool

    def answer_section(
        self,
        instrument: Instrument,
        section: Section,
        *,
        label: str,
        condition: str,
        answers: dict[str, int],
        commit: Callable[[str, int], None],
    ) -> None:
        given = dict(answers)
        items = section.items
        self.clear()
        self.say(
            f"=== {instrument.title.replace('{haru}', label)} - {section.title.replace('{haru}', label)} ==="
        )
        if section.intro:
            self.say(section.intro.replace("{haru}", label))
        self.say(
            f"Answer with a number from 1 to {instrument.points} and Enter (or the arrow keys and Enter)."
        )
        self.say("Type b and Enter to go back to the previous question.")
        index = next((i for i, item in enumerate(items) if item.id not in given), len(items))
        while True:
            while index < len(items):
                item = items[index]
                value = self._ask_item(instrument, item, label, index, len(items), given.get(item.id))
                if value is None:
                    if index == 0:
                        self.warn("this is the first question of this part")
                    index = max(0, index - 1)
                    continue
                commit(item.id, value)
                given[item.id] = value
                index = next((i for i, it in enumerate(items) if it.id not in given), len(items))
            change = self._review(items, label, given)
            if change is None:
                return
            index = change

    def _review(self, items: tuple[Item, ...], label: str, given: dict[str, int]) -> int | None:
        """Show the section's answers; None to submit, or the index of the item to change."""
        self.say()
        self.say("Your answers in this part:")
        for n, item in enumerate(items, 1):
            self.say(f"  {n}. {item.prompt(label)}  ->  {given[item.id]}")
        while True:
            text = self.line(
                f"Press Enter to submit them, or type a question's number (1-{len(items)}) to change it: "
            )
            if not text.strip():
                return None
            if text.strip().isdigit() and 1 <= int(text.strip()) <= len(items):
                return int(text.strip()) - 1
            self.warn(
                f"{text.strip()[:20]!r} is not a question number; "
                f"press Enter to submit or type 1-{len(items)}"
            )

    def _ask_item(
        self, instrument: Instrument, item: Item, label: str, index: int, total: int, current: int | None
    ) -> int | None:
        """The answer to one item, or None to go back."""
        self.say()
        self.say(f"Question {index + 1} of {total}: {item.prompt(label)}")
        self.say(f"    1 = {item.low}    {instrument.points} = {item.high}")
        if current is not None:
            self.say(f"    (your answer so far: {current}; Enter keeps it)")
        if self.tty:
            return self._ask_item_keys(instrument.points, current)
        while True:
            text = self.line(f"  your answer (1-{instrument.points}): ")
            if text.strip().lower() in ("b", "back"):
                return None
            if not text.strip() and current is not None:
                return current
            try:
                return parse_answer(text, instrument.points)
            except ValueError as exc:
                self.warn(str(exc))

    def _ask_item_keys(self, points: int, current: int | None) -> int | None:
        """Key by key in cbreak mode: digits and Enter, or arrows and Enter."""
        selected, buffer = current, ""
        hint = f"type a number from 1 to {points} and press Enter (or use the arrow keys)"

        def draw() -> None:
            shown = int(buffer) if buffer.isdigit() and 1 <= int(buffer) <= points else selected
            scale = " ".join(f"[{n}]" if n == shown else f" {n} " for n in range(1, points + 1))
            self.out.write(f"\r\x1b[K  {scale}    your answer: {buffer}")
            self.out.flush()

        def message(text: str) -> None:
            self.out.write(f"\r\x1b[K  ! {text}\n")

        with self._cbreak():
            draw()
            for kind, value in self._keys():
                if kind == "char":
                    buffer += value
                    if len(buffer) > 12:
                        message(f"that is too long; {hint}")
                        buffer = ""
                elif kind == "backspace":
                    buffer = buffer[:-1]
                elif kind in ("up", "right", "down", "left"):
                    step = 1 if kind in ("up", "right") else -1
                    start = selected if selected is not None else (points + 1) // 2 - step
                    selected, buffer = min(points, max(1, start + step)), ""
                elif kind == "paste":
                    message(f"that looked like a paste ({len(value)} characters); {hint}")
                    buffer = ""
                elif kind == "eof":
                    message(f"Ctrl-D does not skip a question; {hint}")
                elif kind == "interrupt":
                    self.out.write("\n")
                    with self._cooked():
                        self.interrupt_menu()
                elif kind == "enter":
                    if buffer.strip().lower() in ("b", "back"):
                        self.out.write("\n")
                        return None
                    if buffer or selected is None:
                        try:
                            value_given = parse_answer(buffer, points)
                        except ValueError as exc:
                            message(str(exc))
                            buffer = ""
                            draw()
                            continue
                    else:
                        value_given = selected
                    self.out.write(f"\r\x1b[K  answer: {value_given}\n")
                    self.out.flush()
                    return value_given
                draw()
        raise SessionPaused("the terminal closed")

    # -- terminal modes and keys -----------------------------------------------------

    @contextlib.contextmanager
    def _cbreak(self) -> Iterator[None]:
        import termios
        import tty

        fd = self.stdin.fileno()
        saved = termios.tcgetattr(fd)
        try:
            tty.setcbreak(fd)
            yield
        finally:
            termios.tcsetattr(fd, termios.TCSADRAIN, saved)

    @contextlib.contextmanager
    def _cooked(self) -> Iterator[None]:
        import termios

        fd = self.stdin.fileno()
        current = termios.tcgetattr(fd)
        attrs = termios.tcgetattr(fd)
        attrs[3] |= termios.ICANON | termios.ECHO
        try:
            termios.tcsetattr(fd, termios.TCSADRAIN, attrs)
            yield
        finally:
            termios.tcsetattr(fd, termios.TCSADRAIN, current)

    def _keys(self) -> Iterator[tuple[str, str]]:
        """(kind, text) per key: char, enter, backspace, up/down/left/right, paste, eof, interrupt."""
        fd = self.stdin.fileno()
        while True:
            try:
                chunk = os.read(fd, 1024).decode("utf-8", errors="replace")
            except KeyboardInterrupt:
                yield "interrupt", ""
                continue
            if not chunk:
                return
            yield from split_keys(chunk)


def split_keys(chunk: str) -> Iterator[tuple[str, str]]:
    """The keys in one chunk read from the terminal (a long printable chunk is one paste)."""
    printable = "".join(c for c in chunk if c.isprintable())
    if len(printable) > PASTE_CHARS and not chunk.startswith("\x1b"):
        yield "paste", chunk
        return
    i = 0
    while i < len(chunk):
        three = chunk[i : i + 3]
        if three in ARROWS:
            yield ARROWS[three], three
            i += 3
            continue
        c = chunk[i]
        i += 1
        if c in "\r\n":
            yield "enter", c
        elif c in "\x7f\x08":
            yield "backspace", c
        elif c == "\x04":
            yield "eof", c
        elif c == "\x03":
            yield "interrupt", c
        elif c == "\x1b":
            continue
        elif c.isprintable():
            yield "char", c
