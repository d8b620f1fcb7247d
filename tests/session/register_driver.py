"""A child process for the counterbalancing race: registers simulated participants as fast as it can.

    python register_driver.py DB PROTOCOL PREFIX COUNT GO
Opens the database, prints ``ready``, then registers ``SIM<PREFIX>01``..``COUNT`` through
``registration.register`` (the code ``haru session run`` and ``haru simulate`` use),
the n-th once the file ``GO-n`` exists (so several children register each one at the
same moment), and prints each order taken.
"""

from __future__ import annotations

import os
import sys
import time

from study.definition.protocol import load_protocol
from study.session.registration import register
from study.session.simulate import SimulatedParticipant
from study.store.db import open_db


def wait_for(path: str) -> None:
    deadline = time.monotonic() + 30
    while not os.path.exists(path):
        if time.monotonic() > deadline:
            sys.exit(f"no {path} after 30 s")
        time.sleep(0.0005)


def main() -> None:
    db, protocol_path, prefix, count, go = (
        sys.argv[1],
        sys.argv[2],
        sys.argv[3],
        int(sys.argv[4]),
        sys.argv[5],
    )
    protocol = load_protocol(protocol_path)
    conn = open_db(db)
    print("ready", flush=True)
    for n in range(1, count + 1):
        wait_for(f"{go}-{n}")
        person = SimulatedParticipant(protocol, seed=n)
        session = register(conn, protocol, person, f"SIM{prefix}{n:02d}", seed=n)
        print(">".join(session.order), flush=True)


if __name__ == "__main__":
    main()
