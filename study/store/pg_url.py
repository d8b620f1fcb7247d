"""What ``--db`` names: a SQLite file, or a PostgreSQL database by URL, and how a URL is shown.

``postgresql://user@host:port/dbname`` (or ``postgres://``) names a PostgreSQL database; the
parts left out come from libpq's environment. A URL that holds a password or another secret
parameter is refused (``check_url``): command lines and logs would show it. A libpq
``key=value`` string is refused too, in one line that never shows its values. ``mask`` hides
the secrets of a URL for a message.
"""

from __future__ import annotations

import os
import re
from urllib.parse import parse_qs, urlsplit

from study.store.errors import StoreError

__all__ = [
    "SCHEMES",
    "URL_FORM",
    "SECRET_PARAMS",
    "is_url",
    "check_url",
    "mask",
    "is_conninfo",
    "check_conninfo",
]

SCHEMES = ("postgresql", "postgres")
URL_FORM = "give --db as postgresql://user@host:port/dbname"


def is_url(target: object) -> bool:
    """Whether ``--db`` names a PostgreSQL database rather than a SQLite file."""
    return isinstance(target, str) and target.split("://", 1)[0].lower() in SCHEMES and "://" in target


# libpq's parameters that carry a secret or name a file of secrets: never in --db.
SECRET_PARAMS = frozenset({"password", "sslpassword", "passfile", "sslkey"})
# libpq's key=value parameters: a --db made of these is a connection string, not a file name.
CONNINFO_KEYS = frozenset(
    {"host", "hostaddr", "port", "dbname", "user", "password", "passfile", "sslmode", "sslpassword",
     "service", "options", "connect_timeout", "application_name", "sslkey", "sslcert", "sslrootcert"}
)  # fmt: skip


def mask(url: str) -> str:
    """``url`` with any password (``user:secret@``) and every secret parameter's value as ``***``."""
    shown = re.sub(r"(://[^/?#@]*?:)[^/?#@]*@", r"\1***@", str(url))
    keys = "|".join(sorted(SECRET_PARAMS))
    return re.sub(rf"([?&](?:{keys})=)[^&#]*", r"\1***", shown, flags=re.IGNORECASE)


def is_conninfo(target: object) -> bool:
    """Whether ``--db`` is a libpq ``key=value`` connection string (``host=... dbname=...``)."""
    if not isinstance(target, str) or "://" in target:
        return False
    words = target.split()
    return bool(words) and any(w.split("=", 1)[0].lower() in CONNINFO_KEYS and "=" in w for w in words)


def check_conninfo(target: str) -> None:
    """Refuse a libpq ``key=value`` string with one line that never shows its values."""
    keys = [w.split("=", 1)[0] for w in target.split() if "=" in w]
    raise StoreError(
        f"--db looks like a libpq connection string ({', '.join(k + '=...' for k in keys)}), which haru "
        f"does not take; {URL_FORM} (password in ~/.pgpass)"
    )


def check_url(url: str) -> str:
    """Refuse a malformed URL or one holding a secret; the URL to show (its secrets masked)."""
    shown = mask(url)
    try:
        parts = urlsplit(url)
        password = parts.password
        port = parts.port
    except ValueError as exc:
        raise StoreError(f"--db {shown}: {mask(str(exc))}; {URL_FORM}") from None
    query = {k.lower() for k in parse_qs(parts.query, keep_blank_values=True)}
    secrets = sorted(query & SECRET_PARAMS)
    if password is not None or secrets:
        what = "a password" if password is not None else f"the secret parameter {secrets[0]}"
        raise StoreError(
            f"--db {shown} holds {what}: never put it in --db (command lines and logs show it); "
            "put the password in ~/.pgpass (host:port:dbname:user:password, chmod 600) or PGPASSWORD, "
            "and a client key in PGSSLKEY or ~/.postgresql/postgresql.key"
        )
    if not parts.path.strip("/") and "dbname" not in query and not os.environ.get("PGDATABASE"):
        raise StoreError(f"--db {shown} names no database; {URL_FORM} (or set PGDATABASE)")
    if port is not None and not 0 < port < 65536:
        raise StoreError(f"--db {shown}: port {port} is out of range; {URL_FORM}")
    return shown
