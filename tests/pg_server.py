"""A throwaway PostgreSQL server for the tests: ``initdb`` + ``pg_ctl`` in a temporary folder.

The server listens on a free loopback port (and a socket in its folder), logins over TCP
need a password (scram-sha-256), and the tests' password sits in a temporary ``.pgpass``
(``PGPASSFILE``), as a lab's stations would keep theirs. It runs as the ``postgres`` user
when the tests run as root (the server refuses root), with ``fsync`` off: a client killed
mid-write still loses nothing the server acknowledged. No mock: a real server, stopped
at the end of the test session. Missing binaries fail with how to install them.
"""

from __future__ import annotations

import glob
import os
import pwd
import secrets
import shutil
import socket
import subprocess
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest

__all__ = ["PgServer", "find_bindir", "postgres_server", "pg_url"]

USER = "haru"
INSTALL = (
    "PostgreSQL server binaries (initdb, pg_ctl) not found; install them (Debian: apt-get install "
    "postgresql; .ci/run does) or put their folder on PATH"
)


def find_bindir() -> Path:
    """The folder of ``initdb`` and ``pg_ctl``: on PATH, else the newest /usr/lib/postgresql/*/bin."""
    found = shutil.which("initdb")
    if found and shutil.which("pg_ctl"):
        return Path(os.path.realpath(found)).parent
    for folder in sorted(glob.glob("/usr/lib/postgresql/*/bin"), key=lambda p: int(p.split("/")[-2])):
        if (Path(folder) / "initdb").exists():
            return Path(folder)
    pytest.fail(INSTALL, pytrace=False)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class PgServer:
    """One server: ``url(dbname)`` for the ``haru`` user, ``new_database()``, ``stop()``/``start()``.

    ``fsync=True`` keeps the server's default durability (the load benchmark); the tests need none.
    """

    def __init__(self, *, fsync: bool = False) -> None:
        self.fsync = fsync
        self.bindir = find_bindir()
        self.root = Path(tempfile.mkdtemp(prefix="haru-pg-"))
        self.data = self.root / "data"
        self.port = _free_port()
        self.password = secrets.token_hex(12)
        self._prefix: list[str] = []
        if os.geteuid() == 0:
            try:
                owner = pwd.getpwnam("postgres")
            except KeyError:
                pytest.fail("tests run as root need the 'postgres' user (apt-get install postgresql)")
            os.chown(self.root, owner.pw_uid, owner.pw_gid)
            runuser = shutil.which("runuser") or next(
                (p for p in ("/usr/sbin/runuser", "/sbin/runuser") if os.path.exists(p)), None
            )  # sbin folders are often off a CI's PATH
            if runuser is None:
                pytest.fail("tests run as root need runuser (util-linux) to start the server as 'postgres'")
            self._prefix = [runuser, "-u", "postgres", "--"]
        self._count = 0
        self.pgpass = self.root / "pgpass"
        try:
            self._initdb()
            self._first_start()
            self.admin(f"CREATE ROLE {USER} LOGIN CREATEDB PASSWORD '{self.password}'")  # hex: no quoting
            self.pgpass.write_text(f"127.0.0.1:{self.port}:*:{USER}:{self.password}\n")
            self.pgpass.chmod(0o600)
        except BaseException:  # never leave a half-made server running
            self.close()
            raise

    def _run(self, *args: str, check: bool = True) -> bool:
        done = subprocess.run([*self._prefix, *args], capture_output=True, text=True, timeout=120)
        if done.returncode != 0 and check:
            log = self._log()[-2000:]
            pytest.fail(f"{' '.join(args[:2])} failed: {done.stderr.strip()} {log}", pytrace=False)
        return done.returncode == 0

    def _log(self) -> str:
        return (self.root / "log").read_text() if (self.root / "log").exists() else ""

    def _first_start(self, tries: int = 5) -> None:
        """Start on the free port; if another process took it meanwhile (parallel test workers), another."""
        for _ in range(tries - 1):
            if self._start(check=False):
                return
            if "already in use" not in self._log():
                break
            (self.root / "log").unlink()
            self.port = _free_port()
        self.start()

    def _initdb(self) -> None:
        self._run(
            str(self.bindir / "initdb"),
            "-D",
            str(self.data),
            "-U",
            "postgres",
            "--auth-local=trust",
            "--auth-host=scram-sha-256",
            "--no-locale",
            "-E",
            "UTF8",
            "--no-sync",
        )

    def start(self) -> None:
        """Start (or start again) the server and wait until it accepts connections."""
        self._start(check=True)

    def _start(self, *, check: bool) -> bool:
        options = f"-p {self.port} -k {self.root} -c listen_addresses=127.0.0.1 -c max_connections=60" + (
            "" if self.fsync else " -c fsync=off -c full_page_writes=off"
        )
        return self._run(str(self.bindir / "pg_ctl"), "-D", str(self.data), "-l", str(self.root / "log"),
                         "-w", "-o", options, "start", check=check)  # fmt: skip

    def stop(self, mode: str = "fast") -> None:
        """Stop the server (``fast``: its clients are disconnected)."""
        self._run(str(self.bindir / "pg_ctl"), "-D", str(self.data), "-m", mode, "-w", "stop")

    def admin(self, statement: str, params: tuple = (), dbname: str = "postgres") -> None:
        """Run one statement as the superuser in ``dbname``, over the socket."""
        import psycopg

        with psycopg.connect(host=str(self.root), port=self.port, user="postgres", dbname=dbname,
                             autocommit=True) as conn:  # fmt: skip
            conn.execute(statement, params)

    def url(self, dbname: str) -> str:
        """The ``--db`` URL of a database, as a station gives it (no password)."""
        return f"postgresql://{USER}@127.0.0.1:{self.port}/{dbname}"

    def new_database(self) -> str:
        """A new empty database owned by ``haru``; its URL."""
        self._count += 1
        name = f"study{self._count}"
        self.admin(f"CREATE DATABASE {name} OWNER {USER}")
        return self.url(name)

    def drop(self, url: str) -> None:
        """Drop a database made by ``new_database``, disconnecting whoever is still in it."""
        self.admin(f"DROP DATABASE IF EXISTS {url.rsplit('/', 1)[1]} WITH (FORCE)")

    def close(self) -> None:
        """Stop the server for good (when it runs) and remove its folder."""
        try:
            if (self.data / "postmaster.pid").exists():
                self.stop("immediate")
        finally:
            shutil.rmtree(self.root, ignore_errors=True)


@pytest.fixture(scope="session")
def postgres_server() -> Iterator[PgServer]:
    """The tests' PostgreSQL server (started on first use, stopped at the end of the session)."""
    try:
        import psycopg  # noqa: F401
    except ImportError:
        pytest.fail("the PostgreSQL tests need psycopg: pip install -e '.[dev]'", pytrace=False)
    server = PgServer()
    saved = os.environ.get("PGPASSFILE")
    os.environ["PGPASSFILE"] = str(server.pgpass)
    try:
        yield server
    finally:
        if saved is None:
            os.environ.pop("PGPASSFILE", None)
        else:
            os.environ["PGPASSFILE"] = saved
        server.close()


@pytest.fixture
def pg_url(postgres_server: PgServer) -> Iterator[str]:
    """The URL of a fresh, empty PostgreSQL database for one test."""
    url = postgres_server.new_database()
    yield url
    postgres_server.drop(url)
