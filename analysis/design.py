"""The study as the analysis sees it, read from the protocol (never from constants of its own).

A ``StudyDesign`` holds what the tests, tables and figures need of a protocol: its
conditions in order, the questionnaire's items in the order asked, its sections and
scales, the names they carry in the report and which items are reverse-scored. It is
read from the protocols stored with the sessions (``design_from_stored``: the database's
``protocols`` table, or the ``protocols.csv`` that ``haru export`` writes) or from a
protocol file (``design_from_file``). A label the protocol does not give is made from
the id (``self_learned`` -> ``Self learned``); nothing else is filled in.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from study.definition.protocol import Protocol, load_protocol, protocol_from_text
from study.definition.schema import SpecError

__all__ = [
    "StudyDesign",
    "design_from_protocol",
    "design_from_file",
    "design_from_stored",
    "reverse_scored",
]


def _from_id(ident: str) -> str:
    text = ident.replace("_", " ")
    return text[:1].upper() + text[1:]


@dataclass(frozen=True)
class StudyDesign:
    """A protocol's conditions, items, sections, scales, labels and reverse-scored items.

    ``labels`` and ``short`` map condition, item and scale ids to their names (full, and
    for a crowded axis); ``sections`` and ``scales`` are ``(id, item ids)`` in the
    protocol's order; ``points`` is the answer scale's top (answers are 1..points).
    """

    name: str
    conditions: tuple[str, ...]
    items: tuple[str, ...]
    sections: tuple[tuple[str, tuple[str, ...]], ...]
    scale_items: tuple[tuple[str, tuple[str, ...]], ...]
    labels: tuple[tuple[str, str], ...]
    short_labels: tuple[tuple[str, str], ...]
    reverse: frozenset[str]
    points: int
    source: str = ""

    def __eq__(self, other: object) -> bool:  # the same study whatever file it was read from
        if not isinstance(other, StudyDesign):
            return NotImplemented
        return self._key() == other._key()

    def __hash__(self) -> int:
        return hash(self._key())

    def _key(self) -> tuple:
        return (self.conditions, self.items, self.sections, self.scale_items, self.reverse, self.points)

    @property
    def scales(self) -> dict[str, tuple[str, ...]]:
        """Scale id to its items."""
        return dict(self.scale_items)

    @property
    def single_items(self) -> tuple[str, ...]:
        """The items in no scale, in the order asked (Fig 7's panels)."""
        scaled = {i for _, items in self.scale_items for i in items}
        return tuple(i for i in self.items if i not in scaled)

    def label(self, ident: str) -> str:
        """The name of a condition, item or scale in tables (its id made readable if unnamed)."""
        return dict(self.labels).get(ident) or _from_id(ident)

    def short(self, ident: str) -> str:
        """The short name of a condition or item on a figure's axis (else its label)."""
        return dict(self.short_labels).get(ident) or self.label(ident)


def design_from_protocol(protocol: Protocol, source: str = "") -> StudyDesign:
    """The analysis' view of ``protocol``; ``ValueError`` if it has no questionnaire."""
    instrument = protocol.instrument
    if instrument is None:
        raise ValueError(
            f"protocol {protocol.name} ({source or 'no file'}) has no instrument, so there is nothing "
            "to analyse; give the protocol an instrument: questionnaires/....yaml"
        )
    labels = [(c.id, c.label) for c in protocol.conditions if c.label]
    labels += [(i.id, i.label) for i in instrument.items if i.label]
    labels += [(s.id, s.label) for s in instrument.scales if s.label]
    short = [(c.id, c.short) for c in protocol.conditions if c.short]
    short += [(i.id, i.short) for i in instrument.items if i.short]
    return StudyDesign(
        name=protocol.name,
        conditions=protocol.condition_ids,
        items=instrument.item_ids,
        sections=tuple((s.id, tuple(i.id for i in s.items)) for s in instrument.sections),
        scale_items=tuple((s.id, s.items) for s in instrument.scales),
        labels=tuple(labels),
        short_labels=tuple(short),
        reverse=frozenset(i.id for i in instrument.items if i.reverse),
        points=instrument.points,
        source=source,
    )


def design_from_file(path: str | Path) -> StudyDesign:
    """The design of the protocol YAML at ``path`` (its models need not exist here)."""
    try:
        return design_from_protocol(load_protocol(path, agents=False), str(path))
    except SpecError as exc:
        raise ValueError(str(exc)) from None


def design_from_stored(protocols: pd.DataFrame, used: Iterable[object], where: str) -> StudyDesign:
    """The one design of the stored protocols ``used`` (``protocol_id`` values of the sessions analysed).

    ``protocols`` has the columns ``protocol_id, name, yaml_text`` (``study.store.protocol_rows.protocols``
    or the exported ``protocols.csv``). Sessions without a stored protocol, or protocols that
    define different studies, are refused in one line.
    """
    ids = list(used)
    missing = sum(1 for i in ids if pd.isna(i))
    if missing or not ids:
        raise ValueError(
            f"{where}: {missing or 'no'} session(s) analysed have no protocol stored with them, so the "
            "study's conditions and items are unknown; give the protocol with --protocol protocols/....yaml"
        )
    by_id = {int(r.protocol_id): r for r in protocols.itertuples(index=False)}
    designs: dict[StudyDesign, list[str]] = {}
    for pid in sorted({int(i) for i in ids}):
        row = by_id.get(pid)
        if row is None:
            raise ValueError(
                f"{where}: protocol {pid} of a session is not among the stored protocols; "
                "export the database again (protocols.csv) or give --protocol"
            )
        source = f"{where} (protocol {pid}: {row.name})"
        try:
            protocol = protocol_from_text(str(row.yaml_text), source, stored=True)
        except SpecError as exc:
            raise ValueError(f"{exc}; give the protocol with --protocol protocols/....yaml") from None
        design = design_from_protocol(protocol, source)
        designs.setdefault(design, []).append(f"{pid} ({row.name})")
    if len(designs) > 1:
        groups = "; ".join(", ".join(names) for names in designs.values())
        raise ValueError(
            f"{where}: the sessions follow protocols that define different studies ({groups}); "
            "analyse one study at a time (export its sessions, or give --protocol)"
        )
    return next(iter(designs))


def reverse_scored(responses: pd.DataFrame, design: StudyDesign) -> tuple[pd.DataFrame, tuple[str, ...]]:
    """Responses with reverse-scored items turned round (``points + 1 - score``), and a note if any were.

    Every test, scale and figure uses the turned scores, so that a higher score means the
    same direction on every item.
    """
    turned = sorted(design.reverse & set(responses["item"]))
    if not turned:
        return responses, ()
    out = responses.copy()
    mask = out["item"].isin(turned)
    out.loc[mask, "score"] = design.points + 1 - out.loc[mask, "score"]
    note = (
        f"Reverse-scored item(s) {', '.join(turned)} turned round ({design.points + 1} - answer) "
        "before every test, scale and figure."
    )
    return out, (note,)
