"""Counterbalancing: balanced at 18, reproducible from its seed, abandoned orders given back."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

from study.definition.protocol import load_protocol
from study.session.counterbalance import assign, slot_order
from study.session.registration import register, taken_orders
from study.session.simulate import SimulatedParticipant
from study.store import session_rows
from study.store.db import open_db

CONDS = ("imitated", "self_learned")


def sequence(seed: int, n: int) -> list[tuple[str, ...]]:
    taken: list[tuple[str, ...]] = []
    for _ in range(n):
        taken.append(assign(CONDS, seed=seed, taken=taken).order)
    return taken


def test_eighteen_participants_are_nine_per_order_and_every_block_is_balanced():
    orders = sequence(20240501, 18)
    assert Counter(orders) == {("imitated", "self_learned"): 9, ("self_learned", "imitated"): 9}
    for k in range(0, 18, 2):
        assert set(orders[k : k + 2]) == {CONDS, CONDS[::-1]}


def test_the_sequence_is_reproducible_from_its_seed_and_differs_between_seeds():
    assert sequence(7, 18) == sequence(7, 18)
    assert sequence(7, 18) == [slot_order(CONDS, 7, k) for k in range(18)]
    assert any(sequence(s, 18) != sequence(7, 18) for s in (8, 9, 10))
    three = ("a", "b", "c")
    orders = [slot_order(three, 1, k) for k in range(12)]
    assert Counter(orders) == dict.fromkeys(Counter(orders), 2) and len(set(orders)) == 6


def test_an_abandoned_session_gives_its_order_back(tmp_path: Path, protocol_file: Path):
    protocol = load_protocol(protocol_file)
    conn = open_db(tmp_path / "cb.db")
    sessions = []
    for n in range(1, 19):
        person = SimulatedParticipant(protocol, seed=n)
        sessions.append(register(conn, protocol, person, f"SIM{n:02d}", seed=n))
    for session in sessions:
        session_rows.set_session_status(conn, session.id, "complete")
    df = session_rows.sessions(conn)
    assert df["order"].value_counts().to_dict() == {"imitated>self_learned": 9, "self_learned>imitated": 9}
    assert [s.order for s in sessions] == sequence(protocol.counterbalance.seed, 18)
    # SIM19 takes the next slot; when SIM19 withdraws, SIM20 gets the same order (it was given back).
    s19 = register(conn, protocol, SimulatedParticipant(protocol, 19), "SIM19", seed=19)
    session_rows.set_session_status(conn, s19.id, "abandoned")
    s20 = register(conn, protocol, SimulatedParticipant(protocol, 20), "SIM20", seed=20)
    assert s20.order == s19.order
    # One still in progress holds its order: the next one gets the other order of the block.
    s21 = register(conn, protocol, SimulatedParticipant(protocol, 21), "SIM21", seed=21)
    assert s21.order != s20.order
    assert Counter(taken_orders(conn, protocol.name)) == {CONDS: 10, CONDS[::-1]: 10}
    steps = session_rows.session_steps(conn, s20.id)
    assert steps[0].startswith("registered:slot=")
