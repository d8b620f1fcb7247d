"""A model zip's pickled code is never run: only ``policy.pth``'s tensors are read, and they act as before."""

from __future__ import annotations

import base64
import contextlib
import io
import json
import pathlib
import pickle
import re
import subprocess
import sys
import zipfile
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3.common.policies import ActorCriticPolicy

from study.game.match import MatchConfig, play_match
from study.game.model_file import ModelFileError, file_sha256
from study.game.players import PolicyPlayer, ScriptedConfig, Strategy1
from study.game.policy_file import load_policy
from study.game.pong import ACTION_SPACE, OBS_DIM, OBSERVATION_SPACE, observation

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = ("haru_gailhf_s1", "haru_ppo")
_bin = Path(sys.executable).with_name("haru")
HARU = [str(_bin)] if _bin.is_file() else [sys.executable, "-c", "from study.cli import main; main()"]


class Touch:
    """Unpickling this creates ``marker``: a stand-in for any code a pickle can run."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (pathlib.Path.touch, (Path(self.marker),))


OUTSIDE_WEIGHTS = ("observation_space", "policy_class", "policy.optimizer.pth", "pytorch_variables.pth")


def _poisoned(tmp_path: Path, places: tuple[str, ...]) -> tuple[Path, Path]:
    """A copy of haru_ppo.zip with a payload at each of ``places``, its sidecar's sha256 matching."""
    marker = tmp_path / "MARKER"
    payload = pickle.dumps(Touch(marker))
    out = tmp_path / "evil.zip"
    with zipfile.ZipFile(ROOT / "models" / "haru_ppo.zip") as zin, zipfile.ZipFile(out, "w") as zout:
        for item in zin.infolist():
            raw = zin.read(item.filename)
            if item.filename == "data":  # the entries SB3 cloudpickles, base64 in the JSON
                data = json.loads(raw)
                for key in set(places) & {"observation_space", "policy_class"}:
                    data[key][":serialized:"] = base64.b64encode(payload).decode()
                raw = json.dumps(data).encode()
            elif item.filename == "policy.pth" in places:  # the weights, plus one object that runs code
                buf = io.BytesIO()
                torch.save({**torch.load(io.BytesIO(raw), weights_only=True), "extra": Touch(marker)}, buf)
                raw = buf.getvalue()
            elif item.filename in places:  # the optimizer or pytorch_variables.pth: a bare pickle
                raw = payload
            zout.writestr(item, raw)
    meta = json.loads((ROOT / "models" / "haru_ppo.json").read_text())
    meta["sha256"] = file_sha256(out)
    out.with_suffix(".json").write_text(json.dumps(meta))
    assert not marker.exists()
    return out, marker


def _evaluate(model: Path) -> subprocess.CompletedProcess:
    args = ["evaluate", str(model), "--opponent", "s1", "--rounds", "1", "--points", "1"]
    return subprocess.run([*HARU, *args], capture_output=True, text=True, cwd=ROOT, timeout=300)


@pytest.mark.parametrize("where", OUTSIDE_WEIGHTS)
def test_payload_outside_the_weights_is_never_run_and_the_weights_still_load(tmp_path, where):
    path, marker = _poisoned(tmp_path, (where,))
    if where in ("observation_space", "policy_class"):  # sanity check: the stable-baselines3 loader runs it
        from stable_baselines3 import PPO

        with contextlib.suppress(Exception):  # the payload may leave no usable model behind
            PPO.load(path, device="cpu")
        assert marker.exists()
        marker.unlink()
    player = PolicyPlayer(path, background=False)
    shipped = load_policy(ROOT / "models" / "haru_ppo.zip", player.meta)
    obs = np.random.default_rng(0).uniform(-4, 4, (500, OBSERVATION_SPACE.shape[0])).astype(np.float32)
    same = player.model.predict(obs, deterministic=True)[0] == shipped.predict(obs, deterministic=True)[0]
    assert same.all()
    assert not marker.exists()


@pytest.mark.slow
def test_haru_evaluate_plays_a_model_poisoned_outside_the_weights_without_running_it(tmp_path):
    path, marker = _poisoned(tmp_path, OUTSIDE_WEIGHTS)
    done = _evaluate(path)
    assert done.returncode == 0, done.stderr
    assert "round 1:" in done.stdout
    assert not marker.exists()


@pytest.mark.slow
def test_payload_in_the_weights_is_refused_unrun_in_one_line(tmp_path):
    path, marker = _poisoned(tmp_path, ("policy.pth",))
    player = PolicyPlayer(path, background=True)
    with pytest.raises(ModelFileError) as err:
        player.reset()
    message = str(err.value)
    head = "could not be loaded as a PPO model: its policy.pth is not plain weights, refused unrun"
    assert message.startswith(f"{path} {head}")
    assert "\n" not in message and message.count(str(path)) == 1 and "haru train" in message
    done = _evaluate(path)
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"haru: error: {path} could not be loaded"), done.stderr
    assert not marker.exists()


@pytest.mark.filterwarnings("ignore:Detected pickle protocol")
def test_broken_files_give_one_model_file_error_naming_the_file(tmp_path):
    meta = json.loads((ROOT / "models" / "haru_ppo.json").read_text())
    junk = tmp_path / "junk.zip"
    junk.write_bytes(b"not a zip")
    no_weights = tmp_path / "no_weights.zip"
    with zipfile.ZipFile(no_weights, "w") as zf:
        zf.writestr("data", "{}")
    marker = tmp_path / "MARKER"
    bare = tmp_path / "bare.zip"  # policy.pth a plain pickle that runs code
    with zipfile.ZipFile(bare, "w") as zf:
        zf.writestr("policy.pth", pickle.dumps(Touch(marker)))
    older = tmp_path / "older.zip"  # weights of a model that observed 11 features (before the relative ones)
    buf = io.BytesIO()
    old_space = gym.spaces.Box(-4.0, 4.0, shape=(11,), dtype=np.float32)
    torch.save(ActorCriticPolicy(old_space, ACTION_SPACE, lambda _: 0.0, net_arch=[64, 64]).state_dict(), buf)
    with zipfile.ZipFile(older, "w") as zf:
        zf.writestr("policy.pth", buf.getvalue())
    old_meta = {**meta, "config": {**meta["config"], "ppo": {**meta["config"]["ppo"], "net_arch": [64, 64]}}}
    wrong_arch = {**meta, "config": {**meta["config"], "ppo": {**meta["config"]["ppo"], "net_arch": [32]}}}
    bad_arch = {**meta, "config": {"ppo": {"net_arch": "big"}}}
    cases = [
        (junk, meta, "not a readable zip"),
        (no_weights, meta, "has no policy.pth"),
        (bare, meta, "policy.pth is not plain weights, refused unrun"),
        (ROOT / "models" / "haru_ppo.zip", wrong_arch, re.escape("do not fit net_arch [32]")),
        (ROOT / "models" / "haru_ppo.zip", bad_arch, "is not layer sizes"),
        (
            older,
            old_meta,
            "trained on an observation of 11 features and this version observes 12 or 13 features",
        ),
    ]
    for path, side, what in cases:
        with pytest.raises(ModelFileError, match=what) as err:
            load_policy(path, side)
        assert str(err.value).startswith(f"{path} could not be loaded") and "\n" not in str(err.value)
    assert not marker.exists()


def test_spaces_are_the_training_envs():
    from study.learning.env import PongEnv

    env = PongEnv()
    assert env.observation_space == OBSERVATION_SPACE and env.action_space == ACTION_SPACE


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_models_act_as_stable_baselines3_loaded_them(name):
    from stable_baselines3 import PPO

    path = ROOT / "models" / f"{name}.zip"
    policy = PolicyPlayer(path, background=False).model
    old = PPO.load(
        path, device="cpu", custom_objects={"lr_schedule": lambda _: 0.0, "clip_range": lambda _: 0.0}
    )
    obs, seed = np.zeros((0, OBSERVATION_SPACE.shape[0]), np.float32), 0
    while len(obs) < 2000:  # a few short real matches, both sides' observations
        seed += 1
        traj = play_match(
            PolicyPlayer(path, background=False),
            Strategy1(ScriptedConfig(seed=seed)),
            config=MatchConfig(points=2, seed=seed, max_frames=3000),
        )
        obs = np.concatenate([obs, observation(traj.state_left), observation(traj.state_right)])
    assert len(obs) >= 2000
    assert np.array_equal(policy.predict(obs, deterministic=True)[0], old.predict(obs, deterministic=True)[0])
    for o in obs[::50]:  # one observation at a time, as PolicyActor asks
        assert int(policy.predict(o, deterministic=True)[0]) == int(old.predict(o, deterministic=True)[0])


@pytest.mark.slow
@pytest.mark.parametrize("model", ["haru_gailhf_s1.zip", "haru_ppo.zip"])
def test_the_numpy_actor_chooses_what_sb3_chooses(model: str):
    """The loaded policy's fast deterministic predict gives SB3's action, on random features and in a
    whole match (the same frames as SB3's own predict)."""
    path = Path(__file__).resolve().parents[2] / "models" / model
    fast = PolicyPlayer(path)
    obs = np.random.default_rng(3).uniform(-4, 4, (1000, OBS_DIM)).astype(np.float32)
    policy = fast.model
    mine = [int(policy.predict(o, deterministic=True)[0]) for o in obs]
    sb3 = [int(ActorCriticPolicy.predict(policy, o, deterministic=True)[0]) for o in obs]
    assert mine == sb3
    slow = PolicyPlayer(path)
    slow.model._layers = None  # SB3's predict for every decision
    cfg = MatchConfig(points=2, seed=11, max_frames=6000)
    a = play_match(fast, Strategy1(ScriptedConfig(seed=2)), config=cfg)
    b = play_match(slow, Strategy1(ScriptedConfig(seed=2)), config=cfg)
    assert len(a) > 500 and np.array_equal(a.action_left, b.action_left)
