"""Before consent: every condition's model loads in full, and the id matches the protocol's pattern.

A model whose weights do not load (here: a zip whose ``policy.pth`` holds the wrong tensors,
with a sidecar whose sha256 is right) is refused by ``load_agents`` in one line naming the
condition, so ``haru session run`` stops before the consent screen with nothing stored. A
participant id is checked against the protocol's ``participant_id_pattern`` before any model
loads or the database is opened.
"""

from __future__ import annotations

import io
import json
import subprocess
import zipfile
from pathlib import Path

import pytest
from session_helpers import HARU, ROOT, write_protocol

from study.definition.protocol import load_protocol
from study.game.model_file import file_sha256
from study.session.registration import load_agents


def broken_model(folder: Path) -> Path:
    """A model zip that passes the file, sidecar and sha256 checks but whose weights do not load."""
    import torch

    path = folder / "haru_broken.zip"
    weights = io.BytesIO()
    torch.save({"mlp_extractor.policy_net.0.weight": torch.zeros(64, 3)}, weights)
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("policy.pth", weights.getvalue())
    sidecar = {"sha256": file_sha256(path), "frame_skip": 4, "name": "broken", "kind": "ppo"}
    path.with_suffix(".json").write_text(json.dumps(sidecar))
    return path


@pytest.fixture
def broken_protocol(tmp_path: Path) -> Path:
    model = broken_model(tmp_path)
    path = write_protocol(tmp_path)
    path.write_text(path.read_text().replace("agent: s2", f"agent: {model}"))
    return path


def run_session(protocol: Path, participant: str, db: Path, env: dict) -> subprocess.CompletedProcess:
    return subprocess.run(
        [HARU, "session", "run", "--protocol", str(protocol), "--participant", participant, "--db", str(db)],
        input="y\n",
        capture_output=True,
        text=True,
        env=env,
        cwd=str(ROOT),
        timeout=180,
    )


def test_load_agents_loads_every_model_and_names_the_condition_whose_weights_do_not_load(broken_protocol):
    protocol = load_protocol(broken_protocol)
    with pytest.raises(ValueError) as caught:
        load_agents(protocol, source="p.yaml")
    message = str(caught.value)
    assert message.startswith("p.yaml: condition 'self_learned' agent: ")
    assert "haru_broken.zip could not be loaded" in message and "retrain it with 'haru train'" in message
    assert "\n" not in message


@pytest.mark.slow
def test_a_broken_model_stops_the_session_before_consent_with_nothing_stored(
    broken_protocol: Path, tmp_path: Path, env: dict
):
    db = tmp_path / "study.db"
    out = run_session(broken_protocol, "P01", db, env)
    assert out.returncode == 2, out.stdout + out.stderr
    assert "consent" not in out.stdout.lower()
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "condition 'self_learned' agent" in lines[0], out.stderr
    assert "haru_broken.zip could not be loaded" in lines[0]
    assert not db.exists()  # nothing stored: the database was never opened


@pytest.mark.parametrize(
    ("extra", "participant"),
    [("", "John Smith"), ('\nparticipant_id_pattern: "[A-Z][0-9]{3}"\n', "P07")],
)
def test_an_id_off_the_protocols_pattern_is_refused_before_any_model_loads(
    broken_protocol: Path, tmp_path: Path, env: dict, extra: str, participant: str
):
    text = broken_protocol.read_text()
    if extra:
        text = text.replace('participant_id_pattern: "[A-Z]{1,4}[0-9]{1,4}"\n', "") + extra
    broken_protocol.write_text(text)
    db = tmp_path / "study.db"
    out = run_session(broken_protocol, participant, db, env)
    assert out.returncode == 2, out.stdout + out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "is not a pseudonymous code" in lines[0], out.stderr
    assert "haru_broken" not in out.stderr  # refused before the (broken) model was loaded
    assert not db.exists()
