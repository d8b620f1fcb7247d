"""Counterbalancing: condition orders in seeded permuted blocks.

Slot ``k`` of the assignment sequence is position ``k % n`` of block ``k // n``, where a
block is all ``n`` orders (every permutation of the conditions) shuffled by a RNG
seeded with ``(seed, block)``. So the sequence is fixed by the seed alone and every
``n`` consecutive slots hold each order once. A new participant takes the first slot
whose order is not already taken: an order is taken by a completed session or by one
still in progress; an abandoned session gives its order back, and the next participant
fills that gap. With all sessions complete, ``n * b`` participants are exactly balanced.
"""

from __future__ import annotations

import itertools
import random
from collections import Counter
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

__all__ = ["Assignment", "all_orders", "block", "slot_order", "assign", "TAKING_STATUSES"]

TAKING_STATUSES = ("registered", "running", "paused", "complete")


@dataclass(frozen=True, slots=True)
class Assignment:
    """The order given to a participant and the slot of the sequence it came from."""

    order: tuple[str, ...]
    slot: int
    seed: int
    scheme: str


def all_orders(conditions: Sequence[str]) -> list[tuple[str, ...]]:
    """Every order of the conditions (AB, BA for two)."""
    if len(set(conditions)) != len(conditions) or not conditions:
        raise ValueError(f"conditions {list(conditions)} must be distinct and not empty")
    return list(itertools.permutations(conditions))


def block(conditions: Sequence[str], seed: int, index: int) -> list[tuple[str, ...]]:
    """Block ``index`` of the sequence: all orders, shuffled reproducibly from ``seed``."""
    orders = all_orders(conditions)
    random.Random(f"haru-counterbalance:{seed}:{index}").shuffle(orders)
    return orders


def slot_order(conditions: Sequence[str], seed: int, slot: int) -> tuple[str, ...]:
    """The order at position ``slot`` of the seeded sequence."""
    n = len(all_orders(conditions))
    return block(conditions, seed, slot // n)[slot % n]


def assign(
    conditions: Sequence[str],
    *,
    seed: int,
    scheme: str = "permuted_blocks",
    taken: Iterable[Sequence[str]] = (),
) -> Assignment:
    """The next participant's order, given the orders already taken (complete or in progress)."""
    conditions = tuple(conditions)
    if scheme == "fixed":
        return Assignment(conditions, sum(1 for _ in taken), seed, scheme)
    if scheme != "permuted_blocks":
        raise ValueError(f"counterbalance scheme {scheme!r} is unknown; use permuted_blocks or fixed")
    known = set(all_orders(conditions))
    left = Counter(tuple(o) for o in taken if tuple(o) in known)
    slot = 0
    while True:
        order = slot_order(conditions, seed, slot)
        if left[order] > 0:
            left[order] -= 1
            slot += 1
            continue
        return Assignment(order, slot, seed, scheme)
