"""Batches of runs on Ray: the same tables whatever the workers, faults, Ctrl-C, two nodes, train --batch.

The Ray tests share one two-node cluster on loopback (``ray start --head`` and a second
``ray start`` on this machine, one CPU each), started once for the module and stopped
whatever happens; the Ctrl-C test starts the command's own local Ray. Budgets are the
smallest that still train and end an episode at frame skip 1 (1280 steps, five PPO rollouts
past the 1200-frame episode cap; one test round). Under xdist the
whole module runs on one worker (``xdist_group``): one cluster, and no two Rays of these
tests at once on the machine's cores.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
import uuid
from collections.abc import Callable
from pathlib import Path

import pytest
from typer.testing import CliRunner

from study.cli import app
from study.learning import distributed

ROOT = Path(__file__).resolve().parents[2]
PLUGINS = ROOT / "tests" / "plugins"
NEEDS_RAY = pytest.mark.skipif(
    not distributed.ray_available(),
    reason="the cluster extra (Ray) is not installed: pip install -e '.[cluster]' (make test installs it)",
)
pytestmark = pytest.mark.xdist_group("ray")
TINY = ["--quick", "--seeds", "1", "--steps", "1280", "--rounds", "1", "--teacher", "random", "--no-progress"]
MARK = f"haru-ray-test-{uuid.uuid4().hex[:8]}"  # in the environment of every Ray process these tests start


def _cli(*args: str):
    return CliRunner().invoke(app, list(args))


def _marked_pids(mark: str = MARK) -> list[int]:
    """Processes still carrying an environment mark of these tests (Ray's, started by them)."""
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit() and int(entry.name) != os.getpid():
            try:
                if mark.encode() in (entry / "environ").read_bytes():
                    found.append(int(entry.name))
            except OSError:
                continue
    return found


def _wait_gone(seconds: float, mark: str = MARK) -> list[int]:
    deadline = time.monotonic() + seconds
    while (left := _marked_pids(mark)) and time.monotonic() < deadline:
        time.sleep(0.5)
    return left


def _env(faults: Path, mark: str = MARK) -> dict[str, str]:
    path = os.pathsep.join([str(PLUGINS), str(ROOT), os.environ.get("PYTHONPATH", "")])
    marks = {"HARU_FAULTS_DIR": str(faults), "HARU_TEST_MARK": mark, "RAY_worker_niceness": "0"}
    # On SIGTERM a `ray start --block` first drains its node for up to 30 s (a Serve feature) by
    # asking the GCS, which the same SIGTERM has stopped: the call waits out its timeout. No drain.
    marks["RAY_GRACEFUL_SHUTDOWN_DRAIN_TIMEOUT_S"] = "0"
    return {**os.environ, "PYTHONPATH": path, **marks}


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """A head and a second worker node on 127.0.0.1, one CPU each; the head's address."""
    faults = tmp_path_factory.mktemp("faults")
    ray = str(Path(sys.executable).with_name("ray"))
    common = ["--block", "--node-ip-address=127.0.0.1", "--num-cpus=1", "--disable-usage-stats"]
    nodes: list[subprocess.Popen] = []

    def start(name: str, argv: list[str], attempt: int) -> tuple[subprocess.Popen, Path]:
        log = faults / f"ray-{name}-{attempt}.log"
        with open(log, "w") as out:
            proc = subprocess.Popen(
                argv, env=_env(faults), stdout=out, stderr=subprocess.STDOUT, start_new_session=True
            )
        nodes.append(proc)
        return proc, log

    try:
        for attempt in range(3):  # a new port each try: another process may have taken the last one
            port = _free_port()
            argv = [ray, "start", "--head", f"--port={port}", "--include-dashboard=false", *common]
            head, log = start("head", argv, attempt)
            if _wait_port(port, head, 180):
                break
            with _quiet():
                os.killpg(head.pid, signal.SIGKILL)
        else:
            raise RuntimeError(f"the Ray head did not start in 3 tries: {log.read_text()[-3000:]}")
        # The worker joins as soon as the head's GCS listens, while the head starts the rest.
        # Ray gives a node's raylet 30 s to register; on a loaded machine it may miss that and exit:
        # then what it left is stopped and it is started again.
        for attempt in range(3):
            worker, log = start("worker", [ray, "start", f"--address=127.0.0.1:{port}", *common], attempt)
            if _started(worker, log, 180):
                break
            with _quiet():
                os.killpg(worker.pid, signal.SIGKILL)
        else:
            raise RuntimeError(f"the Ray worker node did not start in 3 tries: {log.read_text()[-3000:]}")
        _wait_nodes(f"127.0.0.1:{port}", 2, 180)
        yield {"address": f"127.0.0.1:{port}", "faults": faults}
    finally:
        # The worker node first, while the head's GCS is still there for its shutdown (with the
        # head gone first, its `ray start` took 25 s to exit; in this order both exit in 2-5 s).
        for proc in reversed(nodes):
            with _quiet():
                os.killpg(proc.pid, signal.SIGTERM)
            try:
                proc.wait(30)
            except subprocess.TimeoutExpired:
                with _quiet():
                    os.killpg(proc.pid, signal.SIGKILL)
        for pid in _wait_gone(20):
            with _quiet():
                os.kill(pid, signal.SIGKILL)


class _quiet:
    def __enter__(self):
        return self

    def __exit__(self, kind, value, tb):
        return kind is not None and issubclass(kind, ProcessLookupError | PermissionError)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _wait_port(port: int, proc: subprocess.Popen, seconds: float) -> bool:
    """Whether the head's GCS listens on ``port`` (True) or its ``ray start`` exited first (False)."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline and proc.poll() is None:
        try:
            socket.create_connection(("127.0.0.1", port), timeout=1).close()
            return True
        except OSError:
            time.sleep(0.5)
    if proc.poll() is not None:
        return False
    raise RuntimeError(f"the Ray head on port {port} did not start in {seconds} s")


def _started(proc: subprocess.Popen, log: Path, seconds: float) -> bool:
    """Whether a ``ray start --block`` came up (True) or exited (False); it prints when it is up."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        if "Ray runtime started." in log.read_text(errors="replace"):
            return True
        if proc.poll() is not None:
            return False
        time.sleep(0.5)
    raise RuntimeError(f"ray start neither came up nor exited in {seconds} s: {log.read_text()[-3000:]}")


def _wait_nodes(address: str, count: int, seconds: float) -> None:
    import ray

    ray.init(address=address, logging_level="ERROR", log_to_driver=False)
    try:
        deadline = time.monotonic() + seconds
        while sum(n["Alive"] for n in ray.nodes()) < count:
            if time.monotonic() > deadline:
                raise RuntimeError(f"{count} Ray nodes did not join in {seconds} s")
            time.sleep(0.5)
    finally:
        ray.shutdown()


def _s1_tables(address: str, out: Path, workers: str) -> tuple[list[str], dict]:
    """``scores.csv`` and ``curves.csv`` of player S1's two runs on the cluster, and the summary."""
    run = _cli(
        "experiment",
        "preliminary",
        *TINY,
        "--players",
        "S1",
        "--out",
        str(out),
        "--address",
        address,
        "--workers",
        workers,
    )
    assert run.exit_code == 0, (run.output, run.exception)
    summary = json.loads((out / "summary.json").read_text())
    assert [r["status"] for r in summary["runs"].values()] == ["done", "done"]
    return [(out / name).read_text() for name in ("scores.csv", "curves.csv")], summary


@pytest.fixture(scope="module")
def s1_tables(cluster, tmp_path_factory) -> tuple[list[str], dict]:
    """S1's tables of an uninterrupted ``--workers 2`` batch (made once: two tests compare with them)."""
    return _s1_tables(cluster["address"], tmp_path_factory.mktemp("s1") / "w2", "2")


@pytest.mark.slow
@NEEDS_RAY
def test_same_tables_whatever_the_workers_and_both_nodes_used(cluster, s1_tables, tmp_path, monkeypatch):
    tables = {"1": _s1_tables(cluster["address"], tmp_path / "w1", "1")[0]}
    tables["2"], summary = s1_tables
    assert tables["1"] == tables["2"]
    assert len(tables["2"][1].splitlines()) > 1  # it trained: curve points came back
    nodes = {r["node"] for r in summary["runs"].values()}
    assert len(nodes) == 2, f"both runs of --workers 2 ran on one node: {nodes}"
    # Without Ray, --workers runs them one after another in this process: one note, the same tables.
    monkeypatch.setattr(distributed, "ray_available", lambda: False)
    out = tmp_path / "serial"
    run = _cli("experiment", "preliminary", *TINY, "--players", "S1", "--out", str(out), "--workers", "2")
    assert run.exit_code == 0, (run.output, run.exception)
    assert run.output.count("Ray is not installed") == 1
    assert [(out / n).read_text() for n in ("scores.csv", "curves.csv")] == tables["2"]


@pytest.mark.slow
@NEEDS_RAY
def test_a_failing_run_is_retried_recorded_and_resumed(cluster, tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(PLUGINS))
    faults, out = cluster["faults"], tmp_path / "out"
    players = "K=haru_faults:KilledOnce,B=haru_faults:Broken"
    args = ["experiment", "preliminary", *TINY, "--players", players, "--out", str(out)]
    args += ["--address", cluster["address"], "--workers", "2", "--retries", "1"]
    run = _cli(*args)
    assert isinstance(run.exception, SystemExit) and run.exit_code == 1, (run.output, repr(run.exception))
    summary = json.loads((out / "summary.json").read_text())
    assert (faults / "killed").exists(), summary["runs"]  # one K worker died; its run was tried again
    runs = summary["runs"]
    assert runs["K_gail_seed0"]["status"] == runs["K_gailhf_seed0"]["status"] == "done"
    assert summary["failed"] == ["B_gail_seed0", "B_gailhf_seed0"]
    assert "broken on purpose" in runs["B_gail_seed0"]["error"]
    assert {line.split(",")[0] for line in (out / "scores.csv").read_text().splitlines()[1:]} == {"K"}
    kept = {p.name: p.stat().st_mtime_ns for p in (out / "runs").iterdir()}
    (faults / "fixed").touch()
    run = _cli(*args, "--resume")
    assert run.exit_code == 0, (run.output, run.exception)
    assert "resume: 2 of 4 runs kept" in run.output
    summary = json.loads((out / "summary.json").read_text())
    assert summary["failed"] == [] and summary["runs"]["K_gail_seed0"]["status"] == "kept"
    assert {p.name: p.stat().st_mtime_ns for p in (out / "runs").iterdir() if p.name in kept} == kept


@pytest.mark.slow
@NEEDS_RAY
def test_train_batch_a_model_per_participant_recorded_in_the_store(cluster, tmp_path):
    from study.game.match import MatchConfig, play_match
    from study.game.players import ScriptedConfig, Strategy1, make_player
    from study.store import model_rows
    from study.store.db import open_db
    from study.store.recorder import RoundRecorder
    from study.store.round_rows import start_round
    from study.store.session_rows import add_participant, start_session

    db = tmp_path / "study.db"
    conn = open_db(db)
    for i, who in enumerate(("SIM001", "SIM002")):
        add_participant(conn, participant=who, demographics={}, consent_time=None, simulated=True)
        sid = start_session(
            conn, participant=who, protocol_id=None, order=["strategy_1"], seed=i, simulated=True
        )
        rid = start_round(
            conn,
            session_id=sid,
            condition="strategy_1",
            round_index=0,
            model_id=None,
            model_sha256=None,
            agent="random",
        )
        play_match(
            make_player("random", seed=i),
            Strategy1(ScriptedConfig(seed=i)),
            config=MatchConfig(points=1, seed=i, max_frames=900),
            listeners=(RoundRecorder(conn, rid),),
        )
    conn.close()
    out = tmp_path / "models"
    run = _cli(
        "train",
        "gail",
        "--batch",
        "--db",
        str(db),
        "--out",
        str(out),
        "--steps",
        "256",
        "--n-envs",
        "1",
        "--points",
        "1",
        "--address",
        cluster["address"],
        "--workers",
        "2",
        "--no-progress",
    )
    assert run.exit_code == 0, (run.output, run.exception)
    assert "2 of 2 participants' models trained" in run.output
    conn = open_db(db, create=False)
    runs, models = model_rows.training_runs(conn), model_rows.models(conn)
    conn.close()
    assert len(runs) == len(models) == 2
    for who in ("SIM001", "SIM002"):
        sidecar = json.loads((out / f"{who}_gail_seed0.json").read_text())
        assert sidecar["data"]["participant"] == who and sidecar["data"]["rounds"] == 1
        assert sidecar["data"]["node"] not in (None, "local")  # where it was trained
    assert sorted(json.loads(c)["participant"] for c in runs["config"]) == ["SIM001", "SIM002"]


def test_bad_engine_inputs_are_one_line(monkeypatch, tmp_path):
    out = str(tmp_path)
    cases = [
        (["--workers", "0"], "--workers 0 must be at least 1"),
        (["--address", "nohost"], "is not host:port"),
        (["--address", "127.0.0.1:1"], "unreachable"),
    ]
    for extra, message in cases:
        if not distributed.ray_available() and "--address" in extra:
            continue
        run = _cli("experiment", "preliminary", *TINY, "--players", "S1", "--out", out, *extra)
        assert run.exit_code != 0 and message in str(run.exception), (extra, run.output, run.exception)
    monkeypatch.setattr(distributed, "ray_available", lambda: False)
    run = _cli("experiment", "preliminary", *TINY, "--out", out, "--address", "127.0.0.1:6379")
    assert "--address needs Ray, which is not installed" in str(run.exception)
    run = _cli("train", "gail", "--batch", "--out", out, "--simulate", "s1")
    assert "--batch trains each participant from the store" in str(run.exception)


@pytest.mark.slow
@NEEDS_RAY
def test_ctrl_c_stops_the_workers_and_leaves_nothing_running(tmp_path):
    out = tmp_path / "out"
    mark = MARK + "-ctrl-c"
    env = _env(tmp_path, mark)
    argv = [
        sys.executable,
        "-m",
        "study.cli",
        "experiment",
        "preliminary",
        *TINY,
        "--players",
        "S1,S2",
        "--out",
        str(out),
        "--workers",
        "2",
    ]
    _ctrl_c(argv, env, mark, lambda: _task_running(mark))
    assert not (out / "summary.json").exists()


def _ctrl_c(argv: list[str], env: dict, mark: str, ready: Callable[[], bool]) -> None:
    """Run ``argv``, send Ctrl-C's SIGINT to its process group once ``ready()``, and check that it
    failed and left no Ray process of ``mark`` behind."""
    proc = subprocess.Popen(
        argv,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        start_new_session=True,
        # as in a terminal: a runner that started these tests in the background (bash's ``&``)
        # passes SIGINT on as ignored, and Python then never raises KeyboardInterrupt
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    try:
        deadline = time.monotonic() + 300
        while not ready() and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.2)
        assert proc.poll() is None, proc.communicate()[0]  # still running when interrupted
        os.killpg(proc.pid, signal.SIGINT)  # what Ctrl-C sends: the whole foreground group
        output = proc.communicate(timeout=120)[0].decode(errors="replace")
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode != 0, output
    assert _wait_gone(30, mark) == [], f"Ray processes left running after Ctrl-C: {output[-2000:]}"


def _task_running(mark: str) -> bool:
    """Whether a Ray worker of these tests runs a task (its process title is ``ray::_call``)."""
    for pid in _marked_pids(mark):
        try:
            if Path(f"/proc/{pid}/cmdline").read_bytes().startswith(b"ray::_call"):
                return True
        except OSError:
            continue
    return False


@pytest.mark.slow
@NEEDS_RAY
def test_a_batch_stopped_by_ctrl_c_resumes_to_the_same_tables(s1_tables, tmp_path):
    # One run at a time: once the first run's record is written the second is surely in flight.
    out = tmp_path / "out"
    mark = MARK + "-resume"
    env = _env(tmp_path, mark)
    argv = [sys.executable, "-m", "study.cli", "experiment", "preliminary", *TINY, "--players", "S1",
            "--out", str(out), "--workers", "1"]  # fmt: skip
    # Ready once the first run's record is written and the second run's task is in flight.
    _ctrl_c(argv, env, mark, lambda: bool(_records(out)) and _task_running(mark))
    assert not (out / "summary.json").exists()
    kept = _records(out)
    assert len(kept) == 1, kept
    stamps = {p.name: p.stat().st_mtime_ns for p in (out / "runs").iterdir()}

    resumed = subprocess.run([*argv, "--resume"], env=env, capture_output=True, text=True, timeout=300)
    assert resumed.returncode == 0, resumed.stdout + resumed.stderr
    assert "resume: 1 of 2 runs kept" in resumed.stdout
    assert _wait_gone(30, mark) == []
    summary = json.loads((out / "summary.json").read_text())
    assert sorted(r["status"] for r in summary["runs"].values()) == ["done", "kept"]
    assert {p.name: p.stat().st_mtime_ns for p in (out / "runs").iterdir() if p.name in stamps} == stamps
    assert [(out / name).read_text() for name in ("scores.csv", "curves.csv")] == s1_tables[0]


def _records(out: Path) -> list[str]:
    """The runs whose record in ``out/runs`` is complete (it parses)."""
    done = []
    for record in sorted((out / "runs").glob("*.json")) if (out / "runs").exists() else ():
        try:
            json.loads(record.read_text())
        except ValueError:
            continue
        done.append(record.stem)
    return done
