"""Two stations registering participants on one database at the same moment still get balanced orders.

Taking the next order and storing the session are one write transaction, so each
registration takes its own slot of the seeded permuted-block sequence.
"""

from __future__ import annotations

import subprocess
import sys
from collections import Counter
from pathlib import Path

from session_helpers import ROOT

from study.definition.protocol import load_protocol
from study.session.counterbalance import slot_order
from study.store import session_rows
from study.store.db import open_db

DRIVER = Path(__file__).resolve().with_name("register_driver.py")
PER_PROCESS = 12


def test_three_processes_registering_at_once_never_share_a_slot(
    tmp_path: Path, protocol_file: Path, env: dict
):
    db = tmp_path / "study.db"
    open_db(db).close()
    go = tmp_path / "go"
    children = [
        subprocess.Popen(
            [sys.executable, str(DRIVER), str(db), str(protocol_file), prefix, str(PER_PROCESS), str(go)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            cwd=str(ROOT),
            env=env,
        )
        for prefix in ("A", "B", "C")
    ]
    try:
        for child in children:  # both have imported everything and opened the database
            assert child.stdout.readline().strip() == "ready", child.stderr.read()
        for n in range(1, PER_PROCESS + 1):  # each registers its n-th participant at the same moment
            Path(f"{go}-{n}").touch()
            for child in children:
                assert child.stdout.readline().strip(), child.stderr.read()
        outputs = [child.communicate(timeout=60) for child in children]
    finally:
        for child in children:
            if child.poll() is None:
                child.kill()
    for child, (_out, err) in zip(children, outputs, strict=True):
        assert child.returncode == 0, err
    conn = open_db(db)
    sessions = session_rows.sessions(conn)
    assert len(sessions) == 3 * PER_PROCESS
    slots = sorted(
        int(step.split("=")[1])
        for sid in sessions["session_id"]
        for step in session_rows.session_steps(conn, int(sid))
        if step.startswith("registered:slot=")
    )
    assert slots == list(range(3 * PER_PROCESS)), f"slots handed out twice or skipped: {slots}"
    protocol = load_protocol(protocol_file)
    orders = Counter(sessions["order"])
    assert sorted(orders.values()) == [3 * PER_PROCESS // 2] * 2, orders
    # In the order of registration, session k holds slot k of the seeded sequence.
    by_id = sessions.sort_values("session_id")["order"].tolist()
    expected = [">".join(slot_order(protocol.condition_ids, protocol.counterbalance.seed, k)) for k in slots]
    assert by_id == expected
