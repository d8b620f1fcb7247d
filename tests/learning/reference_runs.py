"""Short fixed-seed training runs, and the one rule for comparing their parameters across kernels.

A run is named (``RUNS``) and returns the policy's parameters as float arrays. The tests compare
two runs *made in one test on this machine*: the same run twice, in two env layouts, or under
two of torch's CPU kernel sets (``in_other_kernels`` runs it in a child process with another
``ATEN_CPU_CAPABILITY``, as another CPU would pick). No expected value is recorded anywhere.

``KERNEL_ATOL`` is the tolerance of a comparison across kernels. AVX-512, AVX2 and the default
kernels sum in different orders, so one float32 update rounds differently in the last bits; on
an AMD EPYC (AVX-512) these runs ended 2e-6 (PPO, 512 and 1,024 steps) and 4e-6 (GAILHF, 1,536
steps) apart under ``default``, and bit for bit alike under ``avx2``. A learning rate 10% higher
moves them 4e-4 (PPO) and 1.2e-3 (GAILHF), another seed by about 1. 5e-5 lies between, with a
factor of 7 or more to either side.

Run as a script (``python reference_runs.py NAME OUT.npz``) it trains ``NAME`` with the ``study``
package that the environment imports and saves the parameters: the child process of
``in_other_kernels``, and of ``bench/learning_unchanged.py``, which compares two commits.
"""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np

KERNEL_ATOL = 5e-5


def _ppo(steps: int, subproc: bool, learning_rate: float | None = None, seed: int = 0) -> list[np.ndarray]:
    from study.learning.config import PPOConfig, TrainConfig
    from study.learning.env import EnvConfig
    from study.learning.train import train

    ppo = PPOConfig()
    if learning_rate is not None:
        ppo = dataclasses.replace(ppo, learning_rate=learning_rate)
    config = TrainConfig(
        method="ppo",
        steps=steps,
        seed=seed,
        n_envs=2,
        subproc=subproc,
        env=EnvConfig(opponents=("s1",), frame_skip=4),
        ppo=ppo,
        eval_every=0,
    )
    return parameters(train(config, None).model)


def _gailhf(learning_rate: float | None = None) -> list[np.ndarray]:
    """1,536 steps at frame skip 1 with an evaluator pressing at every poll: the 200 labels are
    given and H(s') takes over within the run (raw feedback, D with gradient penalty, H's fits,
    the BC anchor and the reward scaling are all in it)."""
    from study.learning.config import IMITATION_PPO, BCConfig, TrainConfig
    from study.learning.data import from_trajectories
    from study.learning.env import EnvConfig
    from study.learning.simulated import record_demonstrations
    from study.learning.train import train

    ppo = IMITATION_PPO
    if learning_rate is not None:
        ppo = dataclasses.replace(ppo, learning_rate=learning_rate)
    demos = from_trajectories(record_demonstrations("s1", rounds=2, seed=3, points=2, max_frames=2500))
    config = TrainConfig(
        method="gailhf",
        steps=1536,
        seed=0,
        n_envs=2,
        subproc=False,
        env=EnvConfig(opponents=("s1", "s2"), frame_skip=1),
        ppo=ppo,
        bc=BCConfig(epochs=2),
        feedback_strategy="s1",
        feedback_rate=1.0,
        eval_every=0,
    )
    result = train(config, demos)
    if result.feedback_labels != 200 or not result.diagnostics["human_reward"]["predicting"]:
        raise AssertionError(f"the run gave {result.feedback_labels} labels and H(s') did not take over")
    return parameters(result.model)


RUNS: dict[str, Callable[[], list[np.ndarray]]] = {
    "ppo-512": lambda: _ppo(512, subproc=False),  # one rollout and update, in-process
    "ppo-1024-workers": lambda: _ppo(1024, subproc=True),  # two, in the default worker layout
    "gailhf-1536": _gailhf,
}


def parameters(model) -> list[np.ndarray]:
    """Every tensor of the policy's ``state_dict``, as numpy arrays."""
    return [v.detach().cpu().numpy().copy() for v in model.policy.state_dict().values()]


def run(name: str) -> list[np.ndarray]:
    """Train ``name`` in this process with one torch thread (the child's setting too)."""
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        return RUNS[name]()
    finally:
        torch.set_num_threads(threads)


def other_capability() -> str | None:
    """A kernel set other than this process's: ``default`` where this one is vectorised, else
    None (the machine's own best, which is ``default`` only where the CPU has nothing better)."""
    import torch

    return None if torch.backends.cpu.get_cpu_capability() == "DEFAULT" else "default"


def in_other_kernels(name: str) -> tuple[list[np.ndarray], str]:
    """``name`` trained in a child process under ``other_capability()``, and that capability's name."""
    env = dict(os.environ)
    capability = other_capability()
    env.pop("ATEN_CPU_CAPABILITY", None)
    if capability:
        env["ATEN_CPU_CAPABILITY"] = capability
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "params.npz"
        done = subprocess.run(
            [sys.executable, __file__, name, str(out)], env=env, capture_output=True, text=True, timeout=600
        )
        if done.returncode:
            raise RuntimeError(f"{name} under ATEN_CPU_CAPABILITY={capability}: {done.stderr[-2000:]}")
        with np.load(out) as saved:
            return [saved[f"arr_{i}"] for i in range(len(saved.files))], capability or "native"


def assert_same_within_kernels(a: list[np.ndarray], b: list[np.ndarray]) -> None:
    """Raise AssertionError unless every parameter agrees to ``KERNEL_ATOL``."""
    assert len(a) == len(b), (len(a), len(b))
    for i, (x, y) in enumerate(zip(a, b, strict=True)):
        np.testing.assert_allclose(x, y, rtol=0, atol=KERNEL_ATOL, err_msg=f"parameter {i}")


def max_difference(a: list[np.ndarray], b: list[np.ndarray]) -> float:
    return max(float(np.abs(x - y).max()) for x, y in zip(a, b, strict=True))


if __name__ == "__main__":  # ``study`` from the environment (PYTHONPATH picks a tree to compare)
    np.savez(sys.argv[2], *run(sys.argv[1]))
