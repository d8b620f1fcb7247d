"""Issue 32's probes, kept: what the platform writes stays where it belongs.

Each test is one probe of the audit, on real files, real links and a real store (SQLite,
and the tests' PostgreSQL server where a URL is the point). Before the fix each of them did
harm: models of two studies collided, outputs were overwritten or written through a link,
files were 0644, secrets were echoed, a failing learner left a "valid" session.
"""

from __future__ import annotations

import json
import os
import stat
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pandas as pd
import pytest

from study.definition.ids import check_participant_id
from study.game.model_file import file_sha256
from study.store.check import check_db
from study.store.db import StoreError, open_db
from study.store.model_rows import add_model
from study.store.protocol_rows import add_protocol
from study.store.round_rows import finish_round, start_round
from study.store.session_rows import add_participant, start_session

ROOT = Path(__file__).resolve().parents[2]


def study_id(conn) -> str:
    from study.store.protocol_rows import study_id as stored

    return stored(conn)


SECRET = "s3cretPW"


def _mode(path: Path) -> int:
    return stat.S_IMODE(path.lstat().st_mode)


class Run(NamedTuple):
    returncode: int
    stdout: str
    stderr: str


@pytest.fixture
def haru(monkeypatch, capsys):
    """The ``haru`` command run in this process as ``main()`` runs it."""
    from simulated_study import haru as run

    return lambda *args: Run(*run(monkeypatch, capsys, *args))


@pytest.fixture(autouse=True)
def open_umask():
    """The usual umask (022): the platform must not rely on the user's."""
    old = os.umask(0o022)
    yield
    os.umask(old)


@pytest.fixture
def victim(tmp_path: Path) -> Path:
    """A file someone else owns, the target of every planted link."""
    path = tmp_path / "victim.txt"
    path.write_text("not yours\n")
    os.chmod(path, 0o644)
    return path


def _untouched(victim: Path) -> bool:
    return victim.read_text() == "not yours\n" and _mode(victim) == 0o644


def _session(conn, participant: str = "SIM01") -> int:
    protocol = add_protocol(conn, name="teach", yaml_text="name: teach\n")
    add_participant(conn, participant=participant, demographics={}, consent_time=None, simulated=True)
    return start_session(
        conn, participant=participant, protocol_id=protocol, order=["t"], seed=1, simulated=True
    )


def _taught_study(tmp_path: Path) -> tuple[Path, Path]:
    """A SQLite study with one taught version on disk as the learner writes it: (db, v0001.zip)."""
    from study.session.teaching import models_dir

    db = tmp_path / "study.db"
    conn = open_db(db)
    sid = _session(conn)
    folder = models_dir(str(db), study_id(conn), "SIM01")
    folder.mkdir(parents=True)
    model = folder / "v0001.zip"
    model.write_bytes(b"PK a model")
    teaching = {"session": sid, "participant": "SIM01", "version": 1, "rounds": [1], "labels": 0, "steps": 9}
    model.with_suffix(".json").write_text(json.dumps({"data": {"teaching": teaching}}))
    sha256 = file_sha256(model)
    add_model(
        conn,
        kind="gailhf",
        path=str(model),
        sha256=sha256,
        config={},
        data={"teaching": teaching},
        metrics={},
    )
    conn.close()
    return db, model


# 1. Each study owns its model folder; a stored version is written once; db check hashes them.


def test_two_studies_with_one_name_stem_in_one_folder_have_their_own_model_folders(
    tmp_path: Path, pg_url: str
):
    from study.session.teaching import models_dir

    folders = []
    for db in (tmp_path / "study.db", tmp_path / "study.sqlite", pg_url):
        conn = open_db(db)
        folders.append(models_dir(str(db), study_id(conn), "P07"))
        conn.close()
    assert len(set(folders)) == 3
    assert folders[0].parent.parent == folders[1].parent.parent == tmp_path / "taught_models"
    assert folders[2].parent.parent == Path("taught_models").resolve()  # a server's: the working folder's


def test_a_copied_study_keeps_its_identity(tmp_path: Path):
    from study.store.copy import copy_study

    source, target = open_db(tmp_path / "a.db"), open_db(tmp_path / "b.db")
    assert study_id(source) != study_id(target)
    copy_study(source, target)
    assert study_id(source) == study_id(target)


def test_a_stored_version_is_never_replaced(tmp_path: Path):
    from study.learning.live_files import save_once
    from study.store.files import publish

    final = tmp_path / "v0001.zip"
    final.write_bytes(b"the first study's version")
    with pytest.raises(FileExistsError, match="already exists; a stored version is never replaced"):
        save_once(None, final, name="x", data={}, command="")  # refused before anything is trained or written
    tmp = tmp_path / ".new"
    tmp.write_bytes(b"another version")
    with pytest.raises(FileExistsError):
        publish(tmp, final)  # the write-once rename: a hard link, which refuses an existing name
    assert final.read_bytes() == b"the first study's version" and not tmp.exists()


def test_db_check_hashes_every_model_file(tmp_path: Path):
    db, model = _taught_study(tmp_path)
    conn = open_db(db)
    assert check_db(conn).problems == []
    model.write_bytes(b"PK another study's model")
    (changed,) = check_db(conn).problems
    assert (
        f"model 1 file {model} changed since it was stored" in changed
        and "restore it from a backup" in changed
    )
    model.unlink()
    sha256 = conn.execute("SELECT sha256 FROM models").fetchone()[0]
    assert check_db(conn).problems == [
        f"model 1 file {model} is missing; restore it from a backup (sha256 {sha256[:12]})"
    ]
    conn.close()


# 2. Nothing is silently overwritten; nothing but the learner writes in a study's model folder.


def test_model_export_refuses_an_existing_file_and_the_study_s_own_folder(tmp_path: Path, haru):
    db, model = _taught_study(tmp_path)
    out = tmp_path / "p.zip"
    export = ("model", "export", "--db", str(db), "--participant", "SIM01", "--out")
    assert haru(*export, str(out)).returncode == 0
    again = haru(*export, str(out))
    assert (
        again.returncode == 2
        and again.stderr == f"haru: error: {out} exists; give --force to replace it, or write elsewhere\n"
    )
    assert haru(*export, str(out), "--force").returncode == 0
    own = haru(*export, str(model), "--force")
    assert own.returncode == 2 and "inside the study's model folder" in own.stderr
    assert model.read_bytes() == b"PK a model"
    inside = model.parent / "exports"
    for args in (("export", "--db", str(db), "--out", str(inside)),
                 ("demonstrations", "record", "--rounds", "1", "--out", str(inside / "d.npz")),
                 ("train", "ppo", "--steps", "64", "--out", str(model.parent.parent / "m.zip"))):  # fmt: skip
        refused = haru(*args)
        assert refused.returncode == 2 and "which only the learner writes" in refused.stderr, args
    assert not inside.exists() and sorted(p.name for p in model.parent.iterdir()) == [
        "v0001.json",
        "v0001.zip",
    ]
    assert haru("db", "check", "--db", str(db)).returncode == 0


def test_export_refuses_a_folder_with_an_earlier_export_and_force_replaces_it_whole(tmp_path: Path, haru):
    db, _ = _taught_study(tmp_path)
    out = tmp_path / "exp"
    assert haru("export", "--db", str(db), "--out", str(out), "--parquet").returncode == 0
    again = haru("export", "--db", str(db), "--out", str(out), "--no-parquet")
    assert again.returncode == 2 and "holds an earlier export" in again.stderr and "--force" in again.stderr
    assert len(again.stderr.splitlines()) == 1
    assert haru("export", "--db", str(db), "--out", str(out), "--no-parquet", "--force").returncode == 0
    assert not list(out.glob("*.parquet"))  # no file of the earlier export is left beside the new one


# 3. Learner failures are part of the record.


def test_a_failing_learner_leaves_one_line_in_the_store_and_the_log(tmp_path: Path, capsys, victim: Path):
    from study.learning.live import LearnerSpec
    from study.learning.live_files import report_failure
    from study.store.session_rows import learner_errors

    db = tmp_path / "study.db"
    conn = open_db(db)
    sid = _session(conn)
    blocked = tmp_path / "blocked"
    blocked.write_text("a file where the model folder should be")
    spec = LearnerSpec(
        db=str(db), session_id=sid, participant="SIM01", conditions=("t",), out_dir=str(blocked / "x")
    )
    report_failure(spec, FileExistsError("v0001.zip\nexists"))  # the handler itself must not fail
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("haru learner: error: FileExistsError: v0001.zip exists")
    assert [m for _, _, m, _ in learner_errors(conn)][0].startswith("FileExistsError: v0001.zip exists")
    folder = tmp_path / "models"
    report_failure(LearnerSpec(db=str(db), session_id=sid, participant="SIM01", conditions=("t",),
                                out_dir=str(folder)), ValueError("no"))  # fmt: skip
    assert _mode(folder) == 0o700 and _mode(folder / "learner.log") == 0o600
    assert (folder / "learner.log").read_text().splitlines()[0].endswith(f"session {sid}: ValueError: no")
    linked = tmp_path / "linked"
    linked.mkdir()
    (linked / "learner.log").symlink_to(victim)  # a planted log: the error still goes out, never through it
    capsys.readouterr()
    report_failure(LearnerSpec(db=str(db), session_id=sid, participant="SIM01", conditions=("t",),
                                out_dir=str(linked)), ValueError("again"))  # fmt: skip
    assert _untouched(victim) and "no learner.log:" in capsys.readouterr().err
    assert len(learner_errors(conn)) == 3
    from study.store.session_rows import learner_failures  # what haru export writes as learner_failures.csv

    assert list(learner_failures(conn)["participant"]) == ["SIM01"] * 3
    conn.close()


def test_db_check_flags_every_round_a_stand_in_played_for_a_taught_version(tmp_path: Path, haru):
    db = tmp_path / "study.db"
    conn = open_db(db)
    sid = _session(conn)
    for index, agent in enumerate(("random", "taught", "taught")):  # teach partner; watch and test rounds
        rid = start_round(conn, session_id=sid, condition="c", round_index=index, model_id=None,
                          model_sha256=None, agent=agent)  # fmt: skip
        finish_round(conn, rid, score_left=0, score_right=2, status="complete")
    conn.close()
    check = haru("db", "check", "--db", str(db))
    assert check.returncode == 1
    assert "rounds 2, 3 were watch or test rounds played by a random stand-in" in check.stdout


# 4. Ids are safe whatever a protocol says.


def test_an_id_naming_a_path_is_refused_whatever_the_pattern(tmp_path: Path):
    from study.session.teaching import models_dir

    with pytest.raises(ValueError, match="letters, digits, _ and - only"):
        check_participant_id(
            "P1/../../../../../../etc/cron.d", simulated=False, pattern="P[0-9]{1,2}(/[a-z.]+)*"
        )
    with pytest.raises(ValueError, match="may hold only letters, digits, _ and -"):
        models_dir(str(tmp_path / "s.db"), "abc", "../etc")
    (tmp_path / "taught_models" / "abc").mkdir(parents=True)
    (tmp_path / "taught_models" / "abc" / "P07").symlink_to(tmp_path)  # a planted link out of the base
    with pytest.raises(ValueError, match="outside"):
        models_dir(str(tmp_path / "s.db"), "abc", "P07")


# 5./6. No write follows a link; what is written is 0600 in 0700 folders.


def test_export_and_report_never_write_through_a_link(tmp_path: Path, victim: Path, haru):
    from study.store.files import private_open

    db, _ = _taught_study(tmp_path)
    out = tmp_path / "exp1"
    out.mkdir()
    (out / "rounds.csv").symlink_to(victim)
    assert haru("export", "--db", str(db), "--out", str(out)).returncode == 2
    assert haru("export", "--db", str(db), "--out", str(out), "--force").returncode == 0
    assert _untouched(victim) and not (out / "rounds.csv").is_symlink() and _mode(out / "rounds.csv") == 0o600
    (tmp_path / "link.csv").symlink_to(victim)
    with pytest.raises(OSError, match="symbolic link"):
        private_open(tmp_path / "link.csv", "w")  # every export and report file is opened this way
    report = tmp_path / "rep"
    report.mkdir()
    (report / "report.html").symlink_to(victim)
    args = (
        "analyze",
        "--scores",
        str(ROOT / "tests/analysis/data/table2_synthetic.csv"),
        "--out",
        str(report),
    )
    refused = haru(*args)
    assert refused.returncode == 2 and f"{report} holds an earlier report" in refused.stderr
    assert _untouched(victim)


def test_taught_models_exports_and_logs_never_write_through_a_link(tmp_path: Path, victim: Path, haru):
    from study.learning.live_files import save_once
    from study.store.files import append_private

    db, model = _taught_study(tmp_path)
    planted = model.with_name("v0002.zip")
    planted.symlink_to(victim)
    with pytest.raises(FileExistsError):
        save_once(None, planted, name="x", data={}, command="")
    out = tmp_path / "out.zip"
    out.symlink_to(victim)
    assert (
        haru("model", "export", "--db", str(db), "--participant", "SIM01", "--out", str(out)).returncode == 2
    )
    done = haru("model", "export", "--db", str(db), "--participant", "SIM01", "--out", str(out), "--force")
    assert done.returncode == 0 and not out.is_symlink() and _untouched(victim)
    assert _mode(out) == _mode(out.with_suffix(".json")) == 0o600
    log = tmp_path / "learner.log"
    log.symlink_to(victim)
    with pytest.raises(OSError, match="symbolic link"):
        append_private(log, "x\n")
    assert _untouched(victim)


def test_demonstrations_and_play_saves_never_write_through_a_link(tmp_path: Path, victim: Path):
    from study.game.match import MatchConfig, play_match
    from study.game.players import make_player
    from study.learning.data import Demonstrations, save_npz

    demos = Demonstrations(np.zeros((3, 7), np.float32), np.zeros(3, np.int64), np.array([0]), simulated=True)
    path = tmp_path / "demos.npz"
    path.symlink_to(victim)
    save_npz(path, demos)
    assert _untouched(victim) and not path.is_symlink() and _mode(path) == 0o600
    trajectory = play_match(make_player("s1"), make_player("s2"), config=MatchConfig(points=1, seed=1))
    saved = tmp_path / "me.npz"
    saved.symlink_to(victim)
    trajectory.save(saved)
    assert _untouched(victim) and not saved.is_symlink() and _mode(saved) == 0o600


def test_a_participant_s_trained_model_is_private_and_never_written_through_a_link(
    tmp_path: Path, victim: Path
):
    from study.learning.distributed import unpack_model

    out = tmp_path / "cohort" / "P07.zip"  # haru train --batch: one model per participant, named after them
    out.parent.mkdir()
    out.symlink_to(victim)
    out.with_suffix(".json").symlink_to(victim)
    unpack_model(out, b"PK a model", {"data": {"participants": ["P07"]}})
    assert _untouched(victim) and not out.is_symlink() and out.read_bytes() == b"PK a model"
    assert _mode(out) == _mode(out.with_suffix(".json")) == 0o600


# 7. No secret in any output.


@pytest.mark.parametrize(
    "url",
    [
        f"postgresql://haru:{SECRET}@127.0.0.1:99999/study",  # malformed: the port
        f"postgresql://haru:{SECRET}@127.0.0.1:5432/study",
        f"postgresql://haru@127.0.0.1:5432/study?sslpassword={SECRET}",
        f"postgresql://haru@127.0.0.1:5432/study?password={SECRET}",
        f"postgresql://haru@127.0.0.1:5432/study?passfile=/home/x/{SECRET}",
        f"host=127.0.0.1 dbname=study password={SECRET}",  # a libpq key=value string
    ],
)
def test_a_secret_in_db_is_refused_and_never_shown(tmp_path: Path, url: str, haru, monkeypatch):
    with pytest.raises(StoreError) as caught:
        open_db(url)
    assert SECRET not in str(caught.value) and "\n" not in str(caught.value)
    monkeypatch.chdir(tmp_path)
    run = haru("db", "check", "--db", url)
    assert run.returncode == 2 and SECRET not in run.stdout + run.stderr and len(run.stderr.splitlines()) == 1
    assert list(tmp_path.iterdir()) == []  # nothing written: no file named after the string


def test_the_postgresql_url_shown_is_the_url_given_without_a_secret(pg_url: str):
    from study.store.db import db_path
    from study.store.pg_url import mask

    conn = open_db(pg_url)
    assert db_path(conn) == pg_url and mask(pg_url) == pg_url
    conn.close()
    assert (
        mask(f"postgresql://u:{SECRET}@h/d?sslpassword={SECRET}&x=1")
        == "postgresql://u:***@h/d?sslpassword=***&x=1"
    )


# 8. The Markdown report escapes user text as the HTML one does.


def test_the_markdown_report_escapes_an_item_label_s_html(tmp_path: Path):
    from analysis.render import Block, render_report

    df = pd.DataFrame({"item": ["<img src=x onerror=alert(1)>"], "p": ["<.001"]})
    render_report(
        [Block("p", "<script>alert(1)</script> & A & B"), Block("table", df=df)], tmp_path, simulated=False
    )
    md = (tmp_path / "report.md").read_text()
    assert "<script>" not in md and "<img" not in md
    assert "&lt;script>alert(1)&lt;/script> & A & B" in md and "&lt;img src=x" in md and "| <.001 |" in md
