"""``haru train --db``: learn from rounds recorded in a real study database, store the model and run."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from study.cli import app
from study.game.match import MatchConfig, play_match
from study.game.model_file import file_sha256
from study.game.players import ScriptedConfig, Strategy1, make_player
from study.learning.data import decision_pairs, from_store
from study.learning.simulated import EvaluatorConfig, SimulatedEvaluator
from study.store import model_rows, round_rows
from study.store.db import open_db
from study.store.recorder import RoundRecorder
from study.store.round_rows import start_round
from study.store.session_rows import add_participant, start_session


@pytest.fixture(scope="module")
def study_db(tmp_path_factory):
    """SIM001 demonstrates Strategy 1 for two short recorded rounds, giving simulated feedback."""
    path = tmp_path_factory.mktemp("store") / "study.db"
    conn = open_db(path)
    add_participant(conn, participant="SIM001", demographics={"age": 30}, consent_time=None, simulated=True)
    sid = start_session(
        conn, participant="SIM001", protocol_id=None, order=["strategy_1"], seed=3, simulated=True
    )
    for i in range(2):
        rid = start_round(
            conn,
            session_id=sid,
            condition="strategy_1",
            round_index=i,
            model_id=None,
            model_sha256=None,
            agent="random",
        )
        play_match(
            make_player("random", seed=i),
            Strategy1(ScriptedConfig(seed=20 + i)),
            config=MatchConfig(points=2, seed=i, max_frames=1500),
            listeners=(RoundRecorder(conn, rid),),
            feedback_sources=(SimulatedEvaluator(EvaluatorConfig(strategy="s1", rate=0.05, seed=i)),),
        )
    conn.close()
    return path


def test_store_rounds_stay_separate_rounds(study_db):
    demos, fb = from_store(study_db, participant="SIM001")
    conn = open_db(study_db, create=False)
    table = round_rows.rounds(conn)
    conn.close()
    lengths = list(table["frames"])
    assert len(lengths) == 2 and min(lengths) > 100
    np.testing.assert_array_equal(demos.round_starts, [0, lengths[0]])
    assert demos.simulated and fb.simulated and len(fb.values) == int(table["feedback"].sum()) > 0
    # no decision window straddles the two rounds
    states, _ = decision_pairs(demos, 4)
    assert len(states) == lengths[0] // 4 + lengths[1] // 4
    with pytest.raises(ValueError, match="no recorded rounds"):
        from_store(study_db, participant="SIM999")


@pytest.mark.slow
def test_train_from_the_store_records_model_run_and_curve(study_db, tmp_path):
    out = tmp_path / "haru_gailhf_sim001.zip"
    args = ["train", "gailhf", "--db", str(study_db), "--participant", "SIM001", "--condition", "strategy_1"]
    args += ["--steps", "384", "--n-envs", "1", "--points", "1", "--out", str(out), "--no-progress"]
    refused = CliRunner().invoke(app, args)  # a few stored labels and no evaluator: never a silent GAIL
    assert refused.exit_code != 0 and "needs 200 labels for H(s')" in str(refused.exception or refused.output)
    assert not out.exists()
    run = CliRunner().invoke(app, [*args, "--feedback", "s1"])
    assert run.exit_code == 0, (run.output, run.exception)
    conn = open_db(study_db, create=False)
    models, runs, curves = model_rows.models(conn), model_rows.training_runs(conn), model_rows.curves(conn)
    conn.close()
    assert len(models) == 1 and len(runs) == 1
    model = models.iloc[0]
    assert model["kind"] == "gailhf" and model["path"] == str(out) and model["sha256"] == file_sha256(out)
    data = json.loads(model["data"])
    assert data["participant"] == "SIM001" and data["rounds"] == 2 and data["simulated"] is True
    assert data["feedback_samples"] > 0 and data["conditions"] == ["strategy_1"]
    assert json.loads(model["config"])["steps"] == 384
    metrics = json.loads(model["metrics"])
    assert metrics["bc_accuracy"] is not None
    assert f"with {data['feedback_samples']} stored labels in H's buffer" in metrics["human_reward_rule"]
    run_row = runs.iloc[0]
    assert run_row["model_id"] == model["model_id"] and run_row["method"] == "gailhf"
    assert run_row["seed"] == 0
    # strategy is the strategy imitated (none simulated here); the participant goes into the run's config
    assert run_row["strategy"] is None and json.loads(run_row["config"])["participant"] == "SIM001"
    csv = out.with_suffix(".csv").read_text().splitlines()[1:]
    assert len(curves) == len(csv) > 0
    stored = list(zip(curves["step"], curves["episode_reward"], strict=True))
    from_csv = [(int(line.split(",")[3]), float(line.split(",")[4])) for line in csv]
    assert stored == from_csv
