"""The schema as a list of migrations: version ``i + 1`` is ``MIGRATIONS[i]`` (SQLite) and
``PG_MIGRATIONS[i]`` (PostgreSQL: the same tables in its types).

Never edit a migration that has shipped; add a new one at the end. A migration is SQL
statements, or a function of the connection for a step SQL alone cannot do. Times are ISO 8601
UTC text. Ego states (``study.game.pong.STATE_FIELDS``) are stored as 7 little-endian
float32 values in one BLOB (28 bytes). Identifying data is never stored: participants
are pseudonymous ids, and no names are asked for.
"""

from __future__ import annotations

import re

import yaml

__all__ = [
    "MIGRATIONS",
    "REBUILDS",
    "PG_MIGRATIONS",
    "SESSION_STATUSES",
    "ROUND_STATUSES",
    "MODEL_KINDS",
    "WINNERS",
    "PARTICIPANT",
    "winner_case",
    "mark_watch_rounds",
]

SESSION_STATUSES = ("registered", "running", "paused", "complete", "abandoned")
_ROUND_STATUSES_V1 = ("running", "complete", "interrupted")  # as versions 1 and 2 shipped them
_ROUND_STATUSES_V3 = (*_ROUND_STATUSES_V1, "stalled", "capped")
# ``running`` while played, then how it ended (``study.game.match.ROUND_ENDS``).
ROUND_STATUSES = _ROUND_STATUSES_V3
MODEL_KINDS = ("scripted", "ppo", "gail", "gailhf")
# Who played the right paddle against Haru: the participant, or a scripted opponent by name.
PARTICIPANT = "participant"
# Version 6 on: who won a round, never to be misread. ``participant`` only when the participant
# played the right paddle; ``opponent`` when a scripted opponent did (a teaching session's watch
# rounds). Versions 1 to 5 said ``human`` for the right paddle, whoever played it.
WINNERS = ("haru", PARTICIPANT, "opponent", "tie")


def _in(values: tuple[str, ...]) -> str:
    return "(" + ", ".join(f"'{v}'" for v in values) + ")"


_OLD_WINNERS = ("haru", "human", "tie")  # versions 1 to 5
_WRITER_COLUMNS = ("writer_pid INTEGER", "writer_host TEXT", "writer_start TEXT")  # version 2 on


def _rounds_table(name: str, winners: tuple[str, ...], statuses: tuple[str, ...], *more: str) -> str:
    """The ``rounds`` table's CREATE as a version made it: its CHECKs' values and its later columns."""
    columns = (
        "id INTEGER PRIMARY KEY",
        "session_id INTEGER NOT NULL REFERENCES sessions(id)",
        "condition TEXT NOT NULL",
        "round_index INTEGER NOT NULL",
        "agent TEXT NOT NULL",
        "model_id INTEGER REFERENCES models(id)",
        "model_sha256 TEXT",
        "score_left INTEGER",
        "score_right INTEGER",
        f"winner TEXT CHECK (winner IN {_in(winners)})",
        f"status TEXT NOT NULL CHECK (status IN {_in(statuses)})",
        "started_at TEXT NOT NULL",
        "finished_at TEXT",
        *more,
    )
    return f"CREATE TABLE {name} (\n        " + ",\n        ".join(columns) + "\n    )"


_V1 = [
    """CREATE TABLE schema_migrations (
        version INTEGER PRIMARY KEY,
        name TEXT NOT NULL,
        applied_at TEXT NOT NULL
    )""",
    """CREATE TABLE protocols (
        id INTEGER PRIMARY KEY,
        name TEXT NOT NULL,
        sha256 TEXT NOT NULL UNIQUE,
        yaml_text TEXT NOT NULL,
        created_at TEXT NOT NULL
    )""",
    """CREATE TABLE participants (
        participant TEXT PRIMARY KEY,
        demographics TEXT NOT NULL DEFAULT '{}',
        consent_time TEXT,
        simulated INTEGER NOT NULL CHECK (simulated IN (0, 1)),
        created_at TEXT NOT NULL
    )""",
    f"""CREATE TABLE sessions (
        id INTEGER PRIMARY KEY,
        participant TEXT NOT NULL REFERENCES participants(participant),
        protocol_id INTEGER REFERENCES protocols(id),
        condition_order TEXT NOT NULL,
        seed INTEGER NOT NULL,
        status TEXT NOT NULL CHECK (status IN {_in(SESSION_STATUSES)}),
        simulated INTEGER NOT NULL CHECK (simulated IN (0, 1)),
        created_at TEXT NOT NULL,
        updated_at TEXT NOT NULL,
        finished_at TEXT
    )""",
    "CREATE INDEX sessions_participant ON sessions(participant)",
    """CREATE TABLE session_steps (
        session_id INTEGER NOT NULL REFERENCES sessions(id),
        step TEXT NOT NULL,
        seq INTEGER NOT NULL,
        done_at TEXT NOT NULL,
        PRIMARY KEY (session_id, step)
    )""",
    f"""CREATE TABLE models (
        id INTEGER PRIMARY KEY,
        kind TEXT NOT NULL CHECK (kind IN {_in(MODEL_KINDS)}),
        path TEXT NOT NULL,
        sha256 TEXT NOT NULL,
        config TEXT NOT NULL DEFAULT '{{}}',
        data TEXT NOT NULL DEFAULT '{{}}',
        metrics TEXT NOT NULL DEFAULT '{{}}',
        created_at TEXT NOT NULL
    )""",
    _rounds_table("rounds", _OLD_WINNERS, _ROUND_STATUSES_V1),
    "CREATE INDEX rounds_session ON rounds(session_id)",
    """CREATE TABLE frames (
        round_id INTEGER NOT NULL REFERENCES rounds(id),
        idx INTEGER NOT NULL,
        t REAL NOT NULL,
        state_left BLOB NOT NULL,
        state_right BLOB NOT NULL,
        action_left INTEGER NOT NULL,
        action_right INTEGER NOT NULL,
        reward_left REAL NOT NULL,
        reward_right REAL NOT NULL,
        score_left INTEGER NOT NULL,
        score_right INTEGER NOT NULL,
        PRIMARY KEY (round_id, idx)
    ) WITHOUT ROWID""",
    """CREATE TABLE feedback (
        id INTEGER PRIMARY KEY,
        round_id INTEGER NOT NULL REFERENCES rounds(id),
        frame INTEGER NOT NULL,
        value REAL NOT NULL,
        state BLOB NOT NULL,
        simulated INTEGER NOT NULL CHECK (simulated IN (0, 1)),
        given_at TEXT NOT NULL
    )""",
    "CREATE INDEX feedback_round ON feedback(round_id)",
    """CREATE TABLE answers (
        session_id INTEGER NOT NULL REFERENCES sessions(id),
        condition TEXT NOT NULL,
        instrument TEXT NOT NULL,
        item TEXT NOT NULL,
        value INTEGER NOT NULL,
        answered_at TEXT NOT NULL,
        PRIMARY KEY (session_id, condition, instrument, item)
    )""",
    """CREATE TABLE training_runs (
        id INTEGER PRIMARY KEY,
        model_id INTEGER REFERENCES models(id),
        method TEXT NOT NULL,
        strategy TEXT,
        seed INTEGER NOT NULL,
        config TEXT NOT NULL DEFAULT '{}',
        created_at TEXT NOT NULL
    )""",
    """CREATE TABLE curve_points (
        run_id INTEGER NOT NULL REFERENCES training_runs(id),
        step INTEGER NOT NULL,
        episode_reward REAL NOT NULL,
        PRIMARY KEY (run_id, step)
    ) WITHOUT ROWID""",
]

# Version 2: who is writing a round (pid, host, process start), so that a round left
# 'running' by a process that died can be told apart from one still being played.
_V2 = [
    "ALTER TABLE rounds ADD COLUMN writer_pid INTEGER",
    "ALTER TABLE rounds ADD COLUMN writer_host TEXT",
    "ALTER TABLE rounds ADD COLUMN writer_start TEXT",
    "CREATE INDEX rounds_status ON rounds(status)",
]

# Version 3: rounds may also end ``stalled`` (no progress) or ``capped`` (frame limit), and
# each serve of a round is kept. SQLite cannot alter a CHECK, so ``rounds`` is rebuilt the
# documented way (new table, copy, drop, rename, indexes) with foreign keys off.
_ROUND_COLUMNS = (
    "id, session_id, condition, round_index, agent, model_id, model_sha256, score_left, score_right, "
    "winner, status, started_at, finished_at, writer_pid, writer_host, writer_start"
)
_V3 = [
    _rounds_table("rounds_v3", _OLD_WINNERS, _ROUND_STATUSES_V3, *_WRITER_COLUMNS),
    f"INSERT INTO rounds_v3 ({_ROUND_COLUMNS}) SELECT {_ROUND_COLUMNS} FROM rounds",
    "DROP TABLE rounds",
    "ALTER TABLE rounds_v3 RENAME TO rounds",
    "CREATE INDEX rounds_session ON rounds(session_id)",
    "CREATE INDEX rounds_status ON rounds(status)",
    """CREATE TABLE serves (
        round_id INTEGER NOT NULL REFERENCES rounds(id),
        frame INTEGER NOT NULL,
        side TEXT NOT NULL CHECK (side IN ('left', 'right')),
        delay_frames INTEGER NOT NULL,
        source TEXT NOT NULL,
        PRIMARY KEY (round_id, frame)
    ) WITHOUT ROWID""",
]

# Version 4: each session's registered agents (the model path and sha256 per condition) get
# their own table; before, one ``agents={json}`` step of ``session_steps`` held them. Those
# steps move into the table (their time kept as ``registered_at``) and leave ``session_steps``.
_OLD_AGENTS = "substr(t.step, 1, 7) = 'agents=' AND json_valid(substr(t.step, 8))"
_MOVABLE = (
    f"{_OLD_AGENTS} AND json_type(substr(t.step, 8)) = 'object' AND NOT EXISTS (SELECT 1 FROM "
    "json_each(substr(t.step, 8)) e WHERE json_type(e.value, '$.path') IS NOT 'text')"
)
_V4 = [
    """CREATE TABLE agents (
        session_id INTEGER NOT NULL REFERENCES sessions(id),
        condition TEXT NOT NULL,
        path TEXT NOT NULL,
        sha256 TEXT,
        registered_at TEXT NOT NULL,
        PRIMARY KEY (session_id, condition)
    )""",
    "INSERT INTO agents (session_id, condition, path, sha256, registered_at) "
    "SELECT t.session_id, j.key, json_extract(j.value, '$.path'), json_extract(j.value, '$.sha256'), "
    f"t.done_at FROM session_steps t, json_each(substr(t.step, 8)) j WHERE {_MOVABLE}",
    f"DELETE FROM session_steps AS t WHERE {_MOVABLE}",
]

# Version 5: the study's own identity (a random id made once, with the study: each study's
# taught models have their own folder, ``teaching.models_dir``), and the live learner's
# failures, one line each, kept with the session they broke (``haru db check`` shows them).
_V5_STUDY = "CREATE TABLE study (id TEXT PRIMARY KEY, created_at TEXT NOT NULL)"
_V5_ERRORS = """CREATE TABLE learner_errors (
        id INTEGER PRIMARY KEY,
        session_id INTEGER NOT NULL REFERENCES sessions(id),
        message TEXT NOT NULL,
        created_at TEXT NOT NULL
    )"""
_V5 = [
    _V5_STUDY,
    "INSERT INTO study (id, created_at) "
    "VALUES (lower(hex(randomblob(16))), strftime('%Y-%m-%dT%H:%M:%fZ', 'now'))",
    _V5_ERRORS,
]


def winner_case(left: str = "score_left", right: str = "score_right", opponent: str = "opponent") -> str:
    """SQL for a round's ``winner`` from its scores and its ``opponent`` column (NULL without a score)."""
    return (
        f"CASE WHEN {left} IS NULL OR {right} IS NULL THEN NULL WHEN {left} > {right} THEN 'haru' "
        f"WHEN {left} = {right} THEN 'tie' WHEN {opponent} = '{PARTICIPANT}' THEN '{PARTICIPANT}' "
        "ELSE 'opponent' END"
    )


# Version 6: a round records who played the right paddle (``opponent``: the participant, or the
# scripted player of a teaching session's watch round), ``winner`` says ``participant`` or
# ``opponent`` instead of ``human``, and a feedback row records the frame its press credits
# (``credited_frame``; NULL for rows stored before: the rule was not recorded with them). The
# watch rounds stored before are found from their session's protocol (``mark_watch_rounds``).
_V6_ROUNDS = _rounds_table(
    "rounds_v6",
    WINNERS,
    _ROUND_STATUSES_V3,
    *_WRITER_COLUMNS,
    f"opponent TEXT NOT NULL DEFAULT '{PARTICIPANT}'",
)
_V6_OLD_WINNER = f"CASE winner WHEN 'human' THEN '{PARTICIPANT}' ELSE winner END"
_V6_FEEDBACK = "ALTER TABLE feedback ADD COLUMN credited_frame INTEGER"


def mark_watch_rounds(conn) -> None:
    """Record the rounds of watch conditions stored before version 6 as what they were.

    A watch condition's right paddle was its protocol's ``opponent`` (``role: watch``), never
    the participant: the rounds of those conditions get that opponent and a winner to match.
    """
    for protocol_id, text in conn.execute("SELECT id, yaml_text FROM protocols").fetchall():
        try:
            conditions = (yaml.safe_load(text) or {}).get("conditions") or ()
        except yaml.YAMLError:
            continue
        for cond in conditions:
            if not isinstance(cond, dict) or cond.get("role") != "watch" or not cond.get("opponent"):
                continue
            conn.execute(
                f"UPDATE rounds SET opponent = ?, winner = {winner_case(opponent='?')} WHERE condition = ? "
                "AND session_id IN (SELECT id FROM sessions WHERE protocol_id = ?)",
                (str(cond["opponent"]), str(cond["opponent"]), str(cond["id"]), int(protocol_id)),
            )


_V6 = [
    _V6_ROUNDS,
    f"INSERT INTO rounds_v6 ({_ROUND_COLUMNS}) SELECT "
    f"{_ROUND_COLUMNS.replace('winner', _V6_OLD_WINNER)} FROM rounds",
    "DROP TABLE rounds",
    "ALTER TABLE rounds_v6 RENAME TO rounds",
    "CREATE INDEX rounds_session ON rounds(session_id)",
    "CREATE INDEX rounds_status ON rounds(status)",
    _V6_FEEDBACK,
    mark_watch_rounds,
]

MIGRATIONS: list[tuple[str, list]] = [
    ("initial schema", _V1),
    ("rounds record their writer process", _V2),
    ("rounds may end stalled or capped; serves", _V3),
    ("registered agents in their own table", _V4),
    ("the study's identity; learner errors", _V5),
    ("rounds record their opponent; winner participant or opponent; feedback's credited frame", _V6),
]
# Versions whose migration rebuilds a table: ``db.migrate`` applies them with foreign keys
# off (they cannot be switched inside a transaction) and refuses new foreign-key violations.
REBUILDS = frozenset({3, 6})


def _pg_ddl(statement: str) -> str:
    """A SQLite ``CREATE``/``ALTER`` above in PostgreSQL's types (``TEXT`` collated ``"C"``: it sorts
    byte by byte, as in SQLite)."""
    statement = statement.replace(") WITHOUT ROWID", ")")
    identity = "BIGINT GENERATED BY DEFAULT AS IDENTITY PRIMARY KEY"
    statement = re.sub(r"\bINTEGER PRIMARY KEY\b", identity, statement)
    statement = re.sub(r"\bINTEGER\b", "BIGINT", statement)
    statement = re.sub(r"\bREAL\b", "DOUBLE PRECISION", statement)
    statement = re.sub(r"\bBLOB\b", "BYTEA", statement)
    return re.sub(r"\bTEXT\b", 'TEXT COLLATE "C"', statement)


# PostgreSQL's migrations (``study.store.postgres``): the same versions, names and resulting tables
# as ``MIGRATIONS``. Version 1, 2 and the new tables of 3 and 4 are SQLite's statements in
# PostgreSQL's types; versions 3 and 5 alter the CHECK in place (SQLite rebuilds the table).
# Version 4 moves no ``agents=`` steps: every PostgreSQL study was made by a haru that has
# version 4, so none holds such a step. No PostgreSQL migration rebuilds a table.
PG_MIGRATIONS: list[tuple[str, list]] = [
    ("initial schema", [_pg_ddl(s) for s in _V1]),
    ("rounds record their writer process", [_pg_ddl(s) for s in _V2]),
    (
        "rounds may end stalled or capped; serves",
        [
            "ALTER TABLE rounds DROP CONSTRAINT rounds_status_check",
            "ALTER TABLE rounds ADD CONSTRAINT rounds_status_check "
            f"CHECK (status IN {_in(_ROUND_STATUSES_V3)})",
            _pg_ddl(_V3[-1]),
        ],
    ),
    ("registered agents in their own table", [_pg_ddl(_V4[0])]),
    (
        "the study's identity; learner errors",
        [
            _pg_ddl(_V5_STUDY),
            "INSERT INTO study (id, created_at) VALUES (md5(random()::text || clock_timestamp()::text), "
            "to_char(clock_timestamp() AT TIME ZONE 'UTC', 'YYYY-MM-DD\"T\"HH24:MI:SS.MS\"Z\"'))",
            _pg_ddl(_V5_ERRORS),
        ],
    ),
    (
        "rounds record their opponent; winner participant or opponent; feedback's credited frame",
        [
            "ALTER TABLE rounds DROP CONSTRAINT rounds_winner_check",
            f"UPDATE rounds SET winner = {_V6_OLD_WINNER}",
            f"ALTER TABLE rounds ADD CONSTRAINT rounds_winner_check CHECK (winner IN {_in(WINNERS)})",
            _pg_ddl(f"ALTER TABLE rounds ADD COLUMN opponent TEXT NOT NULL DEFAULT '{PARTICIPANT}'"),
            _pg_ddl(_V6_FEEDBACK),
            mark_watch_rounds,
        ],
    ),
]
