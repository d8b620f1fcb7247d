"""A second connection opened in a process never drops the locks its first one holds.

Under POSIX, closing *any* file descriptor of a file drops all the process's fcntl locks
on it. If opening the database touched the file outside SQLite (an ``open``/``close`` to
test it is writable), the process's WAL read lock went with it: a reader in another
process then took itself for the last user, checkpointed and deleted the WAL and shared
memory under us, and the next connection (a round's writer) failed with
``disk I/O error`` (SQLITE_IOERR_SHORT_READ), with data at risk.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from study.store import round_rows
from study.store.db import open_db

READ_AND_CLOSE = (
    "import sqlite3, sys\n"
    "c = sqlite3.connect(sys.argv[1])\n"
    "print(c.execute('SELECT COUNT(*) FROM sessions').fetchone()[0])\n"
    "c.close()\n"
)


def test_opening_again_keeps_the_wal_of_the_first_connection(conn, db_path: Path, session_id: int):
    round_id = round_rows.start_round(
        conn,
        session_id=session_id,
        condition="imitated",
        round_index=1,
        model_id=None,
        model_sha256=None,
        agent="s1",
    )
    wal = Path(f"{db_path}-wal")
    before = wal.stat().st_ino
    assert wal.stat().st_size > 0  # the rows are in the WAL, not yet checkpointed
    second = open_db(db_path)  # what every RoundRecorder does for its writer thread
    # A plain sqlite3 reader in another process opens, reads and closes (``sqlite3 study.db`` in a terminal).
    out = subprocess.run(
        [sys.executable, "-c", READ_AND_CLOSE, str(db_path)], capture_output=True, text=True, timeout=30
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "1"
    # It was not the last connection: the WAL is ours still, and both connections read and write.
    assert wal.exists() and wal.stat().st_ino == before
    second.execute("PRAGMA page_count").fetchone()
    round_rows.finish_round(second, round_id, score_left=1, score_right=0, status="complete")
    assert round_rows.rounds(conn)["status"].tolist() == ["complete"]
    second.close()
