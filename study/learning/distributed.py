"""Batches of runs as Ray tasks: one driver, N one-core workers, bounded retries, one progress bar.

A batch is a list of ``Job``: a module-level function and its arguments, each one
independent run (a training and its evaluation). ``run_jobs`` runs them

- in this process, one after another, when ``Engine.workers`` is None or Ray is not
  installed (then with one note saying so);
- as Ray tasks (``num_cpus=1``, torch threads 1) on a local Ray that it starts and
  stops (``Engine.workers`` CPUs), or on a running cluster at ``Engine.address``.

A job that raises, or whose worker dies, is retried ``Engine.retries`` times (Ray's
``max_retries`` and ``retry_exceptions``), then given back as a failed ``Outcome`` with
its error; the others go on. The driver alone sees the results, in ``on_done`` as each
ends, so only it writes files or the store. Ctrl-C cancels what is in flight and, in a
``finally``, shuts down the local Ray, so nothing is left running.

Model files travel back as bytes (``pack_model``), so a cluster needs no shared disk.
"""

from __future__ import annotations

import contextlib
import importlib.util
import logging
import socket
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from tqdm import tqdm

from study.game.model_file import write_sidecar
from study.learning.saved import save_model
from study.store.files import private_dir, write_once

__all__ = [
    "Job",
    "Outcome",
    "Engine",
    "ClusterError",
    "ray_available",
    "run_jobs",
    "pack_model",
    "unpack_model",
]

INSTALL_HINT = "pip install -e '.[cluster]'"


class ClusterError(ValueError):
    """Ray cannot be used as asked: missing, a bad address, or a cluster out of reach."""


@dataclass(frozen=True, slots=True)
class Job:
    """One run: ``fn(*args)``, named ``key`` (unique in its batch); ``fn`` must be importable by name."""

    key: str
    fn: Callable[..., Any]
    args: tuple = ()


@dataclass(frozen=True, slots=True)
class Outcome:
    """How a job ended: its value, or its error after the retries; where it ran and for how long."""

    key: str
    ok: bool
    value: Any = None
    error: str | None = None
    node: str = "local"  # the Ray node id, or "local" for this process
    seconds: float = 0.0


@dataclass(frozen=True, slots=True)
class Engine:
    """Where a batch runs."""

    workers: int | None = None  # tasks at once; None: in this process, one after another
    address: str | None = None  # a running Ray cluster (host:port, ray://host:port or auto); None: local
    retries: int = 2  # a failed or killed job is tried again this many times

    def __post_init__(self) -> None:
        if self.workers is not None and self.workers < 1:
            raise ValueError(f"--workers {self.workers} must be at least 1")
        if self.retries < 0:
            raise ValueError(f"--retries {self.retries} must be 0 or more")

    @property
    def uses_ray(self) -> bool:
        return self.workers is not None or self.address is not None


def ray_available() -> bool:
    """Whether the ``cluster`` extra (Ray) is installed."""
    return importlib.util.find_spec("ray") is not None


def _call(fn: Callable[..., Any], args: tuple) -> tuple[Any, str, float]:
    """A job's body in a worker: one torch thread; (value, node id, seconds)."""
    torch.set_num_threads(1)
    node = "local"
    if "ray" in sys.modules:
        import ray

        if ray.is_initialized():
            node = ray.get_runtime_context().get_node_id()
    start = time.perf_counter()
    value = fn(*args)
    return value, node, time.perf_counter() - start


def _check_reachable(address: str) -> None:
    """One line instead of Ray's long retries when ``host:port`` answers nothing."""
    if address in ("auto", "local"):
        return
    hostport = address.removeprefix("ray://")
    host, sep, port = hostport.rpartition(":")
    if not sep or not host or not port.isdigit():
        raise ClusterError(
            f"--address {address!r} is not host:port (e.g. 127.0.0.1:6379, the head's 'ray start --head' "
            "port) or ray://host:10001"
        )
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=5).close()
    except OSError as exc:
        raise ClusterError(
            f"Ray cluster at {address} is unreachable ({exc.strerror or exc}); start its head with "
            "'ray start --head --port PORT' or check the address"
        ) from None


def _init_ray(engine: Engine) -> Any:
    import ray

    common = dict(include_dashboard=False, log_to_driver=False, logging_level=logging.ERROR)
    if engine.address is None:  # "local": a new Ray for this command, never one found running
        # Ray's workers run 15 nicer than its raylet by default; ours do the work, at the command's niceness.
        ray.init(address="local", num_cpus=engine.workers, _system_config={"worker_niceness": 0}, **common)
        return ray
    _check_reachable(engine.address)
    try:
        ray.init(address=engine.address, **common)
    except Exception as exc:  # Ray raises ConnectionError, RuntimeError or ValueError here
        raise ClusterError(f"cannot join the Ray cluster at {engine.address}: {exc}") from None
    return ray


def _bar(total: int, progress: bool) -> Any:
    return tqdm(total=total, desc="runs", unit="run", disable=not progress, file=sys.stderr)


def _show(bar: Any, done: int, failed: int, running: int) -> None:
    bar.set_postfix_str(f"done {done}, failed {failed}, running {running}", refresh=True)


def run_jobs(
    jobs: Sequence[Job],
    engine: Engine,
    *,
    on_done: Callable[[Outcome], str | None] = lambda outcome: None,
    progress: bool = True,
    log: Callable[[str], None] = print,
) -> list[Outcome]:
    """Run ``jobs``; call ``on_done`` in the driver as each ends (a returned line is logged); the outcomes.

    Raises ``ClusterError`` for an ``address`` without Ray, a bad or unreachable address.
    """
    keys = [job.key for job in jobs]
    assert len(set(keys)) == len(keys), "job keys must be unique"
    if engine.uses_ray and not ray_available():
        if engine.address is not None:
            raise ClusterError(f"--address needs Ray, which is not installed: {INSTALL_HINT}")
        log(f"note: Ray is not installed ({INSTALL_HINT}); running the {len(jobs)} runs one after another")
        engine = Engine(workers=None, retries=engine.retries)
    bar = _bar(len(jobs), progress)
    outcomes: list[Outcome] = []

    def finish(outcome: Outcome) -> None:
        outcomes.append(outcome)
        line = on_done(outcome)
        if line:
            with bar.external_write_mode():
                log(line)
        bar.update(1)

    try:
        if engine.uses_ray:
            _on_ray(jobs, engine, bar, finish, outcomes)
        else:
            for job in jobs:
                _show(bar, sum(o.ok for o in outcomes), sum(not o.ok for o in outcomes), 1)
                finish(_serial(job, engine.retries))
        _show(bar, sum(o.ok for o in outcomes), sum(not o.ok for o in outcomes), 0)
    finally:
        bar.close()
    return outcomes


def _serial(job: Job, retries: int) -> Outcome:
    error = ""
    for _ in range(retries + 1):
        start = time.perf_counter()
        try:
            value, node, seconds = _call(job.fn, job.args)
            return Outcome(job.key, True, value, None, node, seconds)
        except Exception as exc:  # a run's failure is recorded, not fatal to the batch
            error = f"{type(exc).__name__}: {exc}"
            seconds = time.perf_counter() - start
    return Outcome(job.key, False, None, error, "local", seconds)


def _on_ray(jobs: Sequence[Job], engine: Engine, bar: Any, finish: Callable, outcomes: list) -> None:
    ray = _init_ray(engine)
    pending: dict[Any, tuple[Job, float]] = {}
    try:
        task = ray.remote(num_cpus=1, max_retries=engine.retries, retry_exceptions=True)(_call)
        window = engine.workers or max(1, int(ray.cluster_resources().get("CPU", 1)))
        queue = list(jobs)
        while queue or pending:
            while queue and len(pending) < window:
                job = queue.pop(0)
                pending[task.remote(job.fn, job.args)] = (job, time.perf_counter())
            _show(bar, sum(o.ok for o in outcomes), sum(not o.ok for o in outcomes), len(pending))
            ready, _ = ray.wait(list(pending), num_returns=1, timeout=1.0)
            for ref in ready:
                job, start = pending.pop(ref)
                try:
                    value, node, seconds = ray.get(ref)
                    finish(Outcome(job.key, True, value, None, node, seconds))
                except ray.exceptions.RayTaskError as exc:  # the job raised, on every try
                    cause = exc.cause if exc.cause is not None else exc
                    error = f"{type(cause).__name__}: {cause}".splitlines()[0]
                    finish(Outcome(job.key, False, None, error, "-", time.perf_counter() - start))
                except ray.exceptions.RayError as exc:  # its worker or node died, on every try
                    error = f"{type(exc).__name__}: {str(exc).strip().splitlines()[0]}"
                    finish(Outcome(job.key, False, None, error, "-", time.perf_counter() - start))
    finally:
        for ref in pending:  # Ctrl-C reaches a local Ray's own processes too: they may be gone already
            with contextlib.suppress(Exception):
                ray.cancel(ref, force=True)
        ray.shutdown()


def pack_model(result: Any, *, name: str, data: dict, command: str = "") -> tuple[bytes, dict]:
    """A trained model as bytes and its sidecar, made in a worker (``saved.save_model`` in a temp dir)."""
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"{name}.zip"
        meta = save_model(result, path, name=name, data=data, command=command)
        return path.read_bytes(), meta


def unpack_model(path: str | Path, blob: bytes, meta: dict) -> None:
    """Write a packed model and its sidecar at ``path`` (the driver's side of ``pack_model``)."""
    path = Path(path)
    private_dir(path.parent)
    write_sidecar(path, meta)
    write_once(path, blob, replace=True)
