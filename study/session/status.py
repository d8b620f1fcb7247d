"""The state of a study's counterbalancing: sessions per protocol and condition order."""

from __future__ import annotations

import json
import sqlite3
from dataclasses import dataclass

import yaml

from study.session.counterbalance import all_orders

__all__ = ["OrderStatus", "study_status"]


@dataclass(frozen=True, slots=True)
class OrderStatus:
    """How many sessions of one protocol have one condition order, by outcome."""

    protocol: str
    order: tuple[str, ...]
    complete: int
    in_progress: int
    abandoned: int
    participants: tuple[str, ...]


def _conditions(yaml_text: str) -> tuple[str, ...]:
    try:
        data = yaml.safe_load(yaml_text) or {}
        return tuple(str(c["id"]) for c in data.get("conditions", ()))
    except (yaml.YAMLError, TypeError, KeyError, AttributeError):
        return ()


def study_status(conn: sqlite3.Connection) -> list[OrderStatus]:
    """One row per (protocol, order), every possible order listed, counts of sessions by outcome."""
    counts: dict[tuple[str, tuple[str, ...]], dict[str, list[str]]] = {}
    for row in conn.execute("SELECT p.name, p.yaml_text FROM protocols p ORDER BY p.id"):
        conditions = _conditions(row["yaml_text"])
        if conditions:
            for order in all_orders(conditions):
                counts.setdefault((row["name"], order), {"complete": [], "in_progress": [], "abandoned": []})
    rows = conn.execute(
        "SELECT s.participant, s.condition_order, s.status, COALESCE(p.name, '?') AS name "
        "FROM sessions s LEFT JOIN protocols p ON p.id = s.protocol_id ORDER BY s.id"
    )
    for row in rows:
        key = (row["name"], tuple(json.loads(row["condition_order"])))
        bucket = counts.setdefault(key, {"complete": [], "in_progress": [], "abandoned": []})
        kind = row["status"] if row["status"] in ("complete", "abandoned") else "in_progress"
        bucket[kind].append(row["participant"])
    return [
        OrderStatus(
            protocol,
            order,
            len(b["complete"]),
            len(b["in_progress"]),
            len(b["abandoned"]),
            tuple(b["complete"] + b["in_progress"] + [f"{p} (abandoned)" for p in b["abandoned"]]),
        )
        for (protocol, order), b in sorted(counts.items())
    ]
