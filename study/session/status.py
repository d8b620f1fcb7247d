"""The state of a study's counterbalancing: sessions per protocol and condition order.

Stalled rounds (ended for lack of progress, never a finished score) are counted per
order and named beside their participant, e.g. ``P07 (1 stalled round)``.
"""

from __future__ import annotations

import sqlite3
from dataclasses import dataclass

import yaml

from study.session.counterbalance import all_orders
from study.store.protocol_rows import protocol_texts
from study.store.session_rows import session_outcomes

__all__ = ["OrderStatus", "study_status", "stalled_total"]


@dataclass(frozen=True, slots=True)
class OrderStatus:
    """How many sessions of one protocol have one condition order, by outcome."""

    protocol: str
    order: tuple[str, ...]
    complete: int
    in_progress: int
    abandoned: int
    participants: tuple[str, ...]
    stalled: int = 0  # stalled rounds in these sessions


def _orders(yaml_text: str) -> list[tuple[str, ...]]:
    """The condition orders a stored protocol can give: its one order under ``scheme: fixed``
    (a teaching session's too), every order under permuted blocks; none if it cannot be read."""
    try:
        data = yaml.safe_load(yaml_text) or {}
        conditions = tuple(str(c["id"]) for c in data.get("conditions", ()))
        scheme = (data.get("counterbalance") or {}).get("scheme", "permuted_blocks")
    except (yaml.YAMLError, TypeError, KeyError, AttributeError):
        return []
    if not conditions:
        return []
    return [conditions] if scheme == "fixed" else all_orders(conditions)


def study_status(conn: sqlite3.Connection) -> list[OrderStatus]:
    """One row per (protocol, order), every order the protocol can give listed, counts of sessions
    by outcome (an order a session has though its protocol cannot give it is listed too)."""
    counts: dict[tuple[str, tuple[str, ...]], dict[str, list[str]]] = {}
    for name, yaml_text in protocol_texts(conn):
        for order in _orders(yaml_text):
            counts.setdefault((name, order), {"complete": [], "in_progress": [], "abandoned": []})
    stalled: dict[tuple[str, tuple[str, ...]], int] = {}
    for row in session_outcomes(conn):
        key = (row["protocol"], row["order"])
        bucket = counts.setdefault(key, {"complete": [], "in_progress": [], "abandoned": []})
        kind = row["status"] if row["status"] in ("complete", "abandoned") else "in_progress"
        notes = ["abandoned"] if kind == "abandoned" else []
        if row["stalled"]:
            notes.append(f"{row['stalled']} stalled round{'s' if row['stalled'] > 1 else ''}")
        bucket[kind].append(row["participant"] + (f" ({', '.join(notes)})" if notes else ""))
        stalled[key] = stalled.get(key, 0) + int(row["stalled"])
    return [
        OrderStatus(
            protocol,
            order,
            len(b["complete"]),
            len(b["in_progress"]),
            len(b["abandoned"]),
            tuple(b["complete"] + b["in_progress"] + b["abandoned"]),
            stalled.get((protocol, order), 0),
        )
        for (protocol, order), b in sorted(counts.items())
    ]


def stalled_total(rows: list[OrderStatus]) -> int:
    """Stalled rounds over the whole study."""
    return sum(r.stalled for r in rows)
