"""Run records written before a budget field existed stay usable by --resume and --gail-from."""

from __future__ import annotations

import dataclasses
import json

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
