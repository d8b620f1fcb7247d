"""The questionnaire as the participant answers it at the terminal, key by key.

``QuestionnairePrompt`` is the part of ``console.Console`` that asks a section's items:
the keys 1-7 and Enter, or the arrow keys and Enter, in a terminal put in cbreak mode
(when stdin is not a terminal, whole lines are read instead). The arrow keys move from
the number shown (the one typed, else the answer so far); with none shown, the first
press picks the middle of the scale (4 of 7). Numbers follow ``instrument.whole_number``
(decimal digits of any script; not ``²`` or ``①``). Whatever else is typed (nothing, 0,
8, letters, 4.5, a long paste, Ctrl-D) gives a one-line message, at most 20 characters
of it echoed, and the question again, as does "continue" after Ctrl-C; ``b`` and Enter
goes back to the previous item, and after the last item of a section every answer can
be changed before the section is submitted (typed key by key too, so a long paste is
never echoed). Every answer is handed to ``commit`` (stored at once) the moment it is given.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Callable, Iterator
from typing import TextIO, TypeVar

from study.definition.instrument import Instrument, Item, parse_answer, shown, whole_number
from study.session.contract import SectionRequest
from study.session.manager import SessionPaused

__all__ = ["QuestionnairePrompt", "PASTE_CHARS", "split_keys", "middle"]

T = TypeVar("T")
PASTE_CHARS = 8  # a chunk of more characters than this arriving at once is a paste
MAX_TYPED = 12  # keys typed before Enter; more is refused as too long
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

    def answer_section(self, request: SectionRequest) -> None:
        instrument, section, label = request.instrument, request.section, request.label
        given = dict(request.answers)
        items = section.items
        self.clear()
        self.say(
            f"=== {instrument.title.replace('{haru}', label)} - {section.title.replace('{haru}', label)} ==="
        )
        if section.intro:
            self.say(section.intro.replace("{haru}", label))
        self.say(
            f"Answer with a number from 1 to {instrument.points} and Enter, or with the arrow keys and Enter"
        )
        self.say(f"(the arrows start at {middle(instrument.points)}, the middle, or at the number shown).")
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
                request.commit(item.id, value)
                given[item.id] = value
                index = next((i for i, it in enumerate(items) if it.id not in given), len(items))
            change = self._review(items, label, given)
            if change is None:
                return
            index = change

    def _review(self, items: tuple[Item, ...], label: str, given: dict[str, int]) -> int | None:
        """Show the section's answers; None to submit, or the index of the item to change."""
        prompt = "  your choice: "
        hint = f"press Enter to submit or type 1-{len(items)}"

        def show() -> None:
            self.say()
            self.say("Your answers in this part:")
            for n, item in enumerate(items, 1):
                self.say(f"  {n}. {item.prompt(label)}  ->  {given[item.id]}")
            self.say(
                f"Press Enter to submit them, or type a question's number (1-{len(items)}) to change it."
            )

        def choose(text: str) -> int | None:
            number = whole_number(text)
            if not text.strip():
                return None
            if number is not None and 1 <= number <= len(items):
                return number - 1
            raise ValueError(f"{shown(text)!r} is not a question number; {hint}")

        show()
        if self.tty:

            def draw(buffer: str) -> None:
                self.out.write(f"\r\x1b[K{prompt}{buffer}")
                self.out.flush()

            return self._key_entry(draw, show, choose, hint, done="\n")
        while True:
            try:
                return choose(self.line(prompt))
            except ValueError as exc:
                self.warn(str(exc))

    def _ask_item(
        self, instrument: Instrument, item: Item, label: str, index: int, total: int, current: int | None
    ) -> int | None:
        """The answer to one item, or None to go back; the question is shown again after each mistake."""
        points = instrument.points

        def question() -> None:
            self.say()
            self.say(f"Question {index + 1} of {total}: {item.prompt(label)}")
            self.say(f"    1 = {item.low}    {points} = {item.high}")
            if current is not None:
                self.say(f"    (your answer so far: {current}; Enter keeps it)")

        def answer(text: str) -> int | None:
            if text.strip().lower() in ("b", "back"):
                return None
            if not text.strip() and current is not None:
                return current
            return parse_answer(text, points)

        question()
        if self.tty:
            return self._ask_item_keys(points, current, question, answer)
        while True:
            try:
                return answer(self.line(f"  your answer (1-{points}): "))
            except ValueError as exc:
                self.warn(str(exc))
                question()

    def _ask_item_keys(
        self,
        points: int,
        current: int | None,
        question: Callable[[], None],
        answer: Callable[[str], int | None],
    ) -> int | None:
        """Key by key in cbreak mode: digits and Enter, or the arrow keys and Enter.

        The arrows move from the number shown (the one typed, else the answer so far); with
        none shown, the first press picks the middle of the scale.
        """
        hint = f"type a number from 1 to {points} and press Enter (or use the arrow keys)"

        def valid(buffer: str) -> int | None:
            number = whole_number(buffer)
            return number if number is not None and 1 <= number <= points else None

        def draw(buffer: str) -> None:
            selected = valid(buffer) if buffer else current
            scale = " ".join(f"[{n}]" if n == selected else f" {n} " for n in range(1, points + 1))
            self.out.write(f"\r\x1b[K  {scale}    your answer: {buffer}")
            self.out.flush()

        def move(buffer: str, step: int) -> str:
            start = valid(buffer) if buffer else current
            return str(middle(points) if start is None else min(points, max(1, start + step)))

        def enter(buffer: str) -> int | None:
            value = answer(buffer)
            self.out.write("\n" if value is None else f"\r\x1b[K  answer: {value}\n")
            return value

        return self._key_entry(draw, question, enter, hint, move=move)

    def _key_entry(
        self,
        draw: Callable[[str], None],
        show_again: Callable[[], None],
        enter: Callable[[str], T],
        hint: str,
        *,
        move: Callable[[str, int], str] | None = None,
        done: str = "",
    ) -> T:
        """What ``enter`` makes of the text typed key by key (cbreak mode, at most ``MAX_TYPED`` keys).

        ``draw(buffer)`` redraws the input line; after every mistake (``enter`` raising
        ``ValueError``, a paste, a too long entry, Ctrl-D) and after Ctrl-C and "continue",
        the one-line message is followed by ``show_again()`` (the question) and the input line.
        ``move(buffer, step)`` is the new text for an arrow key (up/right +1, down/left -1).
        """
        buffer = ""

        def message(text: str) -> None:
            self.out.write(f"\r\x1b[K  ! {text}\n")
            show_again()

        with self._cbreak():
            draw(buffer)
            for kind, value in self._keys():
                if kind == "char":
                    buffer += value
                    if len(buffer) > MAX_TYPED:
                        message(f"that is too long; {hint}")
                        buffer = ""
                elif kind == "backspace":
                    buffer = buffer[:-1]
                elif kind in ("up", "right", "down", "left"):
                    if move is not None:
                        buffer = move(buffer, 1 if kind in ("up", "right") else -1)
                elif kind == "paste":
                    message(f"that looked like a paste ({len(value.strip())} characters); {hint}")
                    buffer = ""
                elif kind == "eof":
                    message(f"Ctrl-D does not skip a question; {hint}")
                elif kind == "interrupt":
                    self.out.write("\n")
                    with self._cooked():
                        self.interrupt_menu()
                    show_again()
                elif kind == "enter":
                    try:
                        result = enter(buffer)
                    except ValueError as exc:
                        message(str(exc))
                        buffer = ""
                    else:
                        self.out.write(done)
                        self.out.flush()
                        return result
                draw(buffer)
        raise SessionPaused("the terminal closed")

    # -- terminal modes and keys -----------------------------------------------------

    @contextlib.contextmanager
    def _cbreak(self) -> Iterator[None]:
        """Keys one by one, unechoed; Ctrl-C arrives as a key (no signal), never between two reads."""
        import termios
        import tty

        fd = self.stdin.fileno()
        saved = termios.tcgetattr(fd)
        try:
            tty.setcbreak(fd)
            attrs = termios.tcgetattr(fd)
            attrs[3] &= ~termios.ISIG
            termios.tcsetattr(fd, termios.TCSADRAIN, attrs)
            yield
        finally:
            termios.tcsetattr(fd, termios.TCSADRAIN, saved)

    @contextlib.contextmanager
    def _cooked(self) -> Iterator[None]:
        import termios

        fd = self.stdin.fileno()
        current = termios.tcgetattr(fd)
        attrs = termios.tcgetattr(fd)
        attrs[3] |= termios.ICANON | termios.ECHO | termios.ISIG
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


def middle(points: int) -> int:
    """The middle of a 1..points scale (4 of 7), where the arrow keys start when nothing is shown."""
    return (points + 1) // 2
