"""Run records written before a budget field existed stay usable by --resume and --gail-from."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from study.learning.experiment import ExperimentConfig, _kept_runs, plan, recorded_budget, run_key


def _write_record(out, config: ExperimentConfig, drop: str) -> str:
    name, method, seed = plan(config)[0]
    key = run_key(name, method, seed)
    (out / "runs").mkdir()
    (out / "models").mkdir()
    budget = json.loads(json.dumps(config.as_kwargs()))
    del budget[drop]
    (out / "runs" / f"{key}.json").write_text(json.dumps({"config": budget, "status": "ok"}))
    (out / "models" / f"{key}.zip").write_bytes(b"not read here")
    return key


def test_a_record_from_before_the_rollout_field_ran_the_synchronous_rollout(tmp_path):
    config = ExperimentConfig.quick()
    key = _write_record(tmp_path, config, drop="rollout")
    assert key in _kept_runs(config, tmp_path)
    with pytest.raises(ValueError, match="was run with another budget"):
        _kept_runs(dataclasses.replace(config, rollout="pipelined"), tmp_path)


def test_only_the_added_fields_are_filled_in():
    """A record missing any other field still differs from the budget: nothing else is assumed."""
    budget = json.loads(json.dumps(ExperimentConfig.quick().as_kwargs()))
    del budget["steps"]
    assert "steps" not in recorded_budget({"config": budget})
    assert recorded_budget({"config": budget})["rollout"] == "sync"


def _study(folder, teacher: str, seeds: int, scores: dict[str, list[float]], **budget) -> None:
    """A finished study's files as ``teacher_vs_null`` reads them: summary.json and GAILHF records."""
    config = dataclasses.replace(
        ExperimentConfig.quick(), players=tuple(scores), seeds=seeds, teacher="style"
    )
    stored = {**json.loads(json.dumps(config.as_kwargs())), "teacher": teacher, **budget}
    (folder / "runs").mkdir(parents=True)
    (folder / "summary.json").write_text(json.dumps({"teacher": teacher, "config": stored}))
    for name, per_seed in scores.items():
        for seed, score in enumerate(per_seed):
            record = {"player": name, "method": "gailhf", "seed": seed, "mean_score": score}
            (folder / "runs" / f"{run_key(name, 'gailhf', seed)}.json").write_text(json.dumps(record))


def test_teacher_vs_null_pairs_players_on_the_seeds_both_ran(tmp_path):
    """The teacher's study ran 2 seeds, the null 1: seed 0 alone is compared; a seed with no
    complete test round (NaN) leaves its player out; the test is scipy's paired t-test."""
    from scipy import stats

    from study.learning.experiment_outputs import teacher_vs_null

    _study(
        tmp_path / "skill",
        "skill",
        2,
        {"S1": [2.0, 9.0], "P1": [-1.0, 9.0], "P2": [0.5, 9.0], "P3": [float("nan"), 1.0]},
    )
    _study(tmp_path / "null", "random", 1, {"S1": [1.0], "P1": [-3.0], "P2": [0.0], "P3": [0.0]})
    test = teacher_vs_null(tmp_path / "skill", tmp_path / "null")
    assert test["seeds"] == [0] and list(test["players"]) == ["S1", "P1", "P2"]
    expected = stats.ttest_rel([2.0, -1.0, 0.5], [1.0, -3.0, 0.0])
    assert test["mean_diff"] == pytest.approx(np.mean([1.0, 2.0, 0.5]))
    assert test["t"] == pytest.approx(expected.statistic) and test["p"] == pytest.approx(expected.pvalue)


def test_teacher_vs_null_refuses_another_teacher_or_budget(tmp_path):
    from study.learning.experiment_outputs import teacher_vs_null

    _study(tmp_path / "skill", "skill", 1, {"S1": [1.0], "P1": [2.0]})
    _study(tmp_path / "style", "style", 1, {"S1": [1.0], "P1": [2.0]})
    _study(tmp_path / "longer", "random", 1, {"S1": [1.0], "P1": [2.0]}, steps=99_999)
    with pytest.raises(ValueError, match="was taught by 'style'; give a study of the random teacher"):
        teacher_vs_null(tmp_path / "skill", tmp_path / "style")
    with pytest.raises(ValueError, match="was run with another budget"):
        teacher_vs_null(tmp_path / "skill", tmp_path / "longer")
    with pytest.raises(ValueError, match="no .*summary.json"):
        teacher_vs_null(tmp_path / "skill", tmp_path / "absent")
