"""Questionnaire instruments: YAML to a validated, frozen ``Instrument``.

An instrument has sections of items; every item is a ``points``-point scale (1..points)
with labelled ends. Items may be reverse-scored, and several items may be grouped into
a scale scored as the mean of its (reverse-corrected) items. Item text may hold
``{haru}``, replaced by the neutral label the participant sees ("Haru A"). Items and
scales may carry a ``label`` (and items a ``short`` one) for the researcher's tables and
figures; participants never see them.

``whole_number`` is the one rule for numbers typed at any prompt: decimal digits only,
ASCII or another script's (Arabic-Indic, full-width: Unicode category Nd), nothing else
(not superscripts like ``²`` nor circled digits like ``①``).
"""

from __future__ import annotations

from pathlib import Path

from pydantic import Field, field_validator, model_validator

from study.definition.schema import Strict, parse_yaml, read_yaml, validate

__all__ = [
    "Item",
    "Section",
    "Scale",
    "Instrument",
    "load_instrument",
    "instrument_from_text",
    "parse_answer",
    "whole_number",
    "shown",
]

ID = r"^[a-z][a-z0-9_]*$"


class Item(Strict):
    """One question answered on the instrument's scale."""

    id: str = Field(pattern=ID)
    text: str = Field(min_length=1)
    low: str = Field(min_length=1, description="label of answer 1")
    high: str = Field(min_length=1, description="label of the top answer")
    reverse: bool = False
    label: str = Field(default="", description="the item's name in tables and figures (default: from its id)")
    short: str = Field(default="", description="its abbreviation on a crowded axis (default: the label)")

    def prompt(self, label: str) -> str:
        """The question as the participant reads it, with the neutral Haru label filled in."""
        return self.text.replace("{haru}", label)


class Section(Strict):
    """Items submitted together; the participant may change any of them before submitting."""

    id: str = Field(pattern=ID)
    title: str = Field(min_length=1)
    intro: str = ""
    items: tuple[Item, ...] = Field(min_length=1)


class Scale(Strict):
    """Several items scored together as their mean."""

    id: str = Field(pattern=ID)
    items: tuple[str, ...] = Field(min_length=1)
    label: str = Field(
        default="", description="the scale's name in tables and figures (default: from its id)"
    )


class Instrument(Strict):
    """A questionnaire: sections of ``points``-point items, optional scales."""

    id: str = Field(pattern=ID)
    title: str = Field(min_length=1)
    points: int = Field(default=7, ge=2, le=11)
    sections: tuple[Section, ...] = Field(min_length=1)
    scales: tuple[Scale, ...] = ()

    @field_validator("sections")
    @classmethod
    def _unique(cls, sections: tuple[Section, ...]) -> tuple[Section, ...]:
        seen: set[str] = set()
        for section in sections:
            for item in section.items:
                if item.id in seen:
                    raise ValueError(f"item id {item.id!r} appears twice; every item id must be unique")
                seen.add(item.id)
        ids = [s.id for s in sections]
        if len(set(ids)) != len(ids):
            raise ValueError(f"section ids {ids} repeat; every section id must be unique")
        return sections

    @model_validator(mode="after")
    def _scales_known(self) -> Instrument:
        known = set(self.item_ids)
        for scale in self.scales:
            unknown = [i for i in scale.items if i not in known]
            if unknown:
                raise ValueError(
                    f"scale {scale.id!r} names unknown item(s) {unknown}; use ids of this instrument"
                )
        return self

    @property
    def items(self) -> tuple[Item, ...]:
        """All items in the order they are asked."""
        return tuple(item for section in self.sections for item in section.items)

    @property
    def item_ids(self) -> tuple[str, ...]:
        return tuple(item.id for item in self.items)

    def item(self, item_id: str) -> Item:
        for item in self.items:
            if item.id == item_id:
                return item
        raise KeyError(item_id)

    def scored(self, item_id: str, value: int) -> int:
        """An answer with reverse-scored items turned round (1 <-> points)."""
        return self.points + 1 - value if self.item(item_id).reverse else value

    def score(self, answers: dict[str, int]) -> dict[str, float]:
        """Each scale's mean of its scored items; a scale with an unanswered item is left out."""
        out: dict[str, float] = {}
        for scale in self.scales:
            if all(i in answers for i in scale.items):
                out[scale.id] = sum(self.scored(i, answers[i]) for i in scale.items) / len(scale.items)
        return out

    def parse_answer(self, text: str) -> int:
        """The answer typed as ``text``; ``ValueError`` with what to type instead."""
        return parse_answer(text, self.points)


SHOWN = 20  # at most this many characters of a wrong answer are echoed back


def whole_number(text: str) -> int | None:
    """The whole number typed as ``text`` (spaces around allowed), or None: the digit rule of every prompt.

    Only decimal digits count (``str.isdecimal``: ASCII 0-9 and other scripts' digits such as
    ``٣`` or full-width ``３``, which ``int`` reads); ``²``, ``①``, signs, ``_`` and ``4.5`` are
    not whole numbers.
    """
    stripped = text.strip()
    if not stripped.isdecimal() or len(stripped) > 9:
        return None
    return int(stripped)


def shown(text: str, limit: int = SHOWN) -> str:
    """``text`` as echoed in a message: stripped, cut to ``limit`` characters with an ellipsis."""
    stripped = text.strip()
    return stripped if len(stripped) <= limit else stripped[: limit - 3] + "..."


def parse_answer(text: str, points: int = 7) -> int:
    """One whole number 1..points typed by a participant, or a ``ValueError`` saying what to type."""
    hint = f"type one whole number from 1 to {points} and press Enter"
    if len(text) > 12:
        raise ValueError(f"that was {len(text)} characters (a paste?); {hint}")
    stripped = text.strip()
    if not stripped:
        raise ValueError(f"nothing was typed; {hint}")
    value = whole_number(text)
    if value is None:
        raise ValueError(f"{shown(stripped)!r} is not a whole number; {hint}")
    if not 1 <= value <= points:
        raise ValueError(f"{value} is outside the scale; {hint}")
    return value


def instrument_from_text(text: str, source: str) -> Instrument:
    """An instrument from YAML text (``source`` names it in errors)."""
    return validate(Instrument, parse_yaml(text, source, "questionnaire"), source)


def load_instrument(path: str | Path) -> Instrument:
    """The instrument in a YAML file, validated; ``SpecError`` names the file and field if wrong."""
    data, _ = read_yaml(path, "questionnaire")
    return validate(Instrument, data, str(path))
