"""Shared test setup: headless SDL and matplotlib, the repository root, and the parallel run's plan.

``make test`` runs the tests not marked ``slow`` on every core with pytest-xdist (``-n auto
--dist loadgroup``), ``make test-slow`` the slow ones, ``make test-all`` both; plain ``pytest``
still runs the whole suite in one process. A test is marked ``slow`` when it takes over about
4 s on 2 cores (``pytest --durations``). Under xdist each worker is its own process
with its own temporary folders and its own PostgreSQL server (tests/pg_server.py), so the
tests share nothing but the machine. Two rules keep the parallel run cheap:

* the tests of a module that defines a module-scoped fixture run on one worker, so the
  fixture is made once (the Ray cluster, a simulated study, a recorded reference session);
  the tests that use the PostgreSQL server run on one worker, so one server is started;
* the longest tests are sent first (``SLOW_FIRST``, from ``pytest --durations``), so no worker
  is left with a long test at the end while the other idles; but the Ray tests last
  (``LAST``): they use both cores themselves (two nodes, two runs at once), and run beside
  them, the demo and the resume tests ran past their timeouts of 300 s and 120 s on a
  loaded machine (load 7-9, this run at nice 10).
"""

import os
from pathlib import Path

import pytest

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")
os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")

ROOT = Path(__file__).resolve().parents[1]

from pg_server import pg_url, postgres_server  # noqa: E402,F401  (the tests' PostgreSQL server)

# The longest tests or modules, longest first (``pytest --durations=40``, measured on one 2-core
# machine). Only the order in which xdist hands them out: no result depends on it, so on another
# machine it is at worst a less even split; a name that no longer exists is ignored.
SLOW_FIRST = (
    "tests/session/test_resume.py",
    "tests/test_demo.py",
    "tests/store/test_kill.py",
    "tests/learning/test_training.py",
    "tests/session/test_simulated.py",
    "tests/session/test_teaching.py",
    "tests/analysis/test_example_study.py",
    "tests/game/test_policy_file.py",
    "tests/analysis/test_analysis_report.py",
)
LAST = ("tests/learning/test_experiment_ray.py",)


def _group(item: pytest.Item) -> str | None:
    """The xdist group of a test: its module's if the module defines a module-scoped fixture it uses."""
    module = item.getparent(pytest.Module)
    info = getattr(item, "_fixtureinfo", None)
    for defs in info.name2fixturedefs.values() if info and module else ():
        if any(f.scope == "module" and f.baseid == module.nodeid for f in defs):
            return module.nodeid.removesuffix(".py").replace("/", ".")
    callspec = getattr(item, "callspec", None)  # test_backends asks for the server by a parameter
    if "postgres_server" in item.fixturenames or (callspec and "postgresql" in callspec.params.values()):
        return "postgresql"
    return None


@pytest.hookimpl(tryfirst=True)  # before xdist reads the xdist_group marks
def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if not hasattr(config, "workerinput"):  # not an xdist worker: the usual order, no groups
        return
    for item in items:
        if not any(item.iter_markers("xdist_group")) and (name := _group(item)):
            item.add_marker(pytest.mark.xdist_group(name))

    def rank(item: pytest.Item) -> int:
        for i, prefix in enumerate(SLOW_FIRST):
            if item.nodeid.startswith(prefix):
                return i
        return len(SLOW_FIRST) + item.nodeid.startswith(LAST)

    items.sort(key=rank)  # stable: within a rank, the collection order
