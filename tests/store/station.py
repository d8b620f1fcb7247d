"""Child process of the backend tests: one lab station registering participants through the session code.

    python station.py DB PROTOCOL IDS GO
Opens the study (a SQLite file or a PostgreSQL URL), prints ``ready``, waits for the file GO,
then tries to register each id of the comma-separated IDS through ``registration.register``
(the code ``haru session run`` uses) and prints ``won ID SLOT ORDER`` or ``lost ID``.
Several stations given the same ids at once must each win every id at most once.
"""

from __future__ import annotations

import os
import sys
import time

from study.definition.protocol import load_protocol
from study.session.registration import ParticipantExists, register
from study.session.simulate import SimulatedParticipant
from study.store import session_rows
from study.store.db import open_db


def main() -> None:
    db, protocol_path, ids, go = sys.argv[1:5]
    protocol = load_protocol(protocol_path)
    conn = open_db(db)
    print("ready", flush=True)
    deadline = time.monotonic() + 60
    while not os.path.exists(go):
        if time.monotonic() > deadline:
            sys.exit(f"no {go} after 60 s")
        time.sleep(0.001)
    for n, participant in enumerate(ids.split(",")):
        try:
            session = register(conn, protocol, SimulatedParticipant(protocol, seed=n), participant, seed=n)
        except ParticipantExists:
            print(f"lost {participant}", flush=True)
            continue
        slot = [s for s in session_rows.session_steps(conn, session.id) if s.startswith("registered:slot=")][
            0
        ]
        print(f"won {participant} {slot.split('=')[1]} {'>'.join(session.order)}", flush=True)


if __name__ == "__main__":
    main()
