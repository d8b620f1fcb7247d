"""The training environment: Haru on the left paddle of the real Pong against a ``Player``.

Observation: ``pong.observation`` of Haru's ego state (9 floats, the one definition
every learner and ``PolicyPlayer`` use). Actions: ``Discrete(4)`` = NOOP, FIRE, UP,
DOWN. One env step holds Haru's action for ``frame_skip`` emulator frames while the
opponent acts every frame, as in a live match.

Serving: Haru's FIRE is decided by ``config.serve`` (a ``ServeTiming``), as in
``PolicyActor``: the policy steers, and a FIRE it chooses is a NOOP.

Reward: the game's, ``+1`` for a point Haru wins and ``-1`` for a point it loses,
read from the score counters (PettingZoo's extra serve-timer penalties are not
points and are left out). ``info`` carries ``game_reward`` and ``state``, the raw ego
state on which this step's action was chosen (for feedback sources), and ``next_state``,
the ego state the action led to, with their frames in the episode (``state_frame``,
``frame``: the feedback's timing and credit, ``study.game.feedback``). An episode ends
when a side reaches ``points`` or is truncated after ``max_frames`` frames.

Gymnasium's contract: every ``reset`` and ``step`` returns an observation and an info that
share no object with any earlier return or with the env's own state, so a caller may keep or
edit them (``tests/learning/test_env_conformance.py`` runs Gymnasium's and SB3's checkers).
"""

from __future__ import annotations

import copy
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import gymnasium as gym
import numpy as np

from study.game.players import Player, ScriptedConfig, make_player
from study.game.pong import ACTION_SPACE, Action, PongGame, observation, observation_space
from study.game.serve import ServeTiming, Serving

__all__ = ["ENV_ID", "EnvConfig", "PongEnv", "make_vec_env", "opponent_factory"]

_FIRE, _NOOP = int(Action.FIRE), int(Action.NOOP)


@dataclass(frozen=True, slots=True)
class EnvConfig:
    """How the training env is played."""

    opponents: tuple[str, ...] = ("s1",)  # player specs (s1, s2, random, model path), one drawn per episode
    frame_skip: int = 4  # emulator frames per policy decision
    points: int = 5  # an episode ends when a side has this many points
    max_frames: int = 6000  # ... or is truncated after this many frames
    reaction_frames: int = 4  # skill of scripted opponents
    noise: float = 0.05
    serve: ServeTiming = field(default_factory=ServeTiming)  # when Haru serves
    observe_opponent: bool = False  # opt-in: the observation's 13th feature, the opponent's offset
    # (``pong.observation``; models/README.md: what it cost the imitated Haru against other opponents)

    def __post_init__(self) -> None:
        if not 1 <= self.frame_skip <= 16:
            raise ValueError(f"frame_skip={self.frame_skip} must be 1..16")
        if not self.opponents:
            raise ValueError("at least one opponent is needed, e.g. ('s1',)")
        if not 1 <= self.points <= 21:
            raise ValueError(f"points={self.points} must be 1..21")


def opponent_factory(spec: str, config: EnvConfig, seed: int) -> Player:
    """A fresh opponent from its spec, with the env's scripted skill."""
    scripted = ScriptedConfig(reaction_frames=config.reaction_frames, noise=config.noise, seed=seed)
    return make_player(spec, seed=seed, config=scripted)


class PongEnv(gym.Env):
    """Gymnasium env: Haru (left) against opponents drawn from ``config.opponents``."""

    metadata = {"render_modes": []}

    def __init__(self, config: EnvConfig | None = None, *, seed: int = 0) -> None:
        self.config = config or EnvConfig()
        # its own copies: a space carries its own random stream (``seed``, ``sample``)
        self.observation_space = observation_space(self.config.observe_opponent)
        self.action_space = copy.deepcopy(ACTION_SPACE)
        self.opponent_feature = self.config.observe_opponent
        self.game = PongGame(seed=seed)
        self.base_seed = seed
        self.rng = np.random.default_rng(seed)
        self.opponents = [opponent_factory(s, self.config, seed) for s in self.config.opponents]
        self.opponent = self.opponents[0]
        self.serving = Serving(self.config.serve, seed)
        self.episode = 0
        self.frames = 0

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self.base_seed = seed
            self.rng = np.random.default_rng(seed)
            self.episode = 0
        self.game.reset(self.base_seed)  # the emulator as seeded, no ROM reload (see PongGame)
        self.episode += 1
        self.opponent = self.opponents[int(self.rng.integers(len(self.opponents)))]
        self.opponent.reset()
        self.serving.reset()
        self.frames = 0
        self.score = (0, 0)
        state = self._state = self.game.state("left")
        self.prev = self.prev2 = state
        obs = observation(state, opponent=self.opponent_feature)
        return obs, {"state": state.copy()}  # infos are the caller's: never ours again

    def step(self, action):
        decided_on = self._state
        steer = int(action)
        if steer == _FIRE:
            steer = _NOOP
        game, opponent, serving, points = self.game, self.opponent, self.serving, self.config.points
        score_left, score_right = self.score
        reward = 0
        terminated = False
        prev = prev2 = None
        state = decided_on
        frames = 0
        for _ in range(self.config.frame_skip):
            right = opponent.act(game.state("right"))  # (mirrors the left state)
            result = game.step(_FIRE if serving.fire(game.in_play) else steer, right)
            prev2, prev = prev, state
            state = game.state("left")
            frames += 1
            reward += (result.score_left - score_left) - (result.score_right - score_right)
            score_left, score_right = result.score_left, result.score_right
            if score_left >= points or score_right >= points or result.game_over:
                terminated = True
                break
        # the two frames before the last (from earlier steps when this one was shorter)
        self.prev2, self.prev = (prev2, prev) if frames >= 2 else (self.prev, prev)
        self._state = state
        self.frames += frames
        self.score = (score_left, score_right)
        truncated = not terminated and self.frames >= self.config.max_frames
        reward = float(reward)
        info = {
            "game_reward": reward,
            "state": decided_on,
            "next_state": state.copy(),  # ``state`` is the next step's ``decided_on``: a copy to give away
            "score": self.score,
            "state_frame": self.frames - frames,  # the episode's frame of ``state``
            "frame": self.frames,  # ... and of ``next_state``
        }
        obs = observation(state, self.prev, self.prev2, opponent=self.opponent_feature)
        return obs, reward, terminated, truncated, info

    def close(self) -> None:
        self.game.close()


ENV_ID = "haru/Pong-v0"  # ``gymnasium.make(ENV_ID, config=EnvConfig(...), seed=0)``
if ENV_ID not in gym.registry:
    gym.register(id=ENV_ID, entry_point=PongEnv, disable_env_checker=True)  # the suite runs the checkers


def _env_fn(config: EnvConfig, seed: int) -> Callable[[], gym.Env]:
    def make() -> gym.Env:
        import torch
        from stable_baselines3.common.monitor import Monitor

        torch.set_num_threads(1)
        return Monitor(PongEnv(config, seed=seed))

    return make


def make_vec_env(
    config: EnvConfig,
    *,
    n_envs: int = 2,
    seed: int = 0,
    subproc: bool = True,
    workers: int | None = None,
    local: bool = True,
    rollout: str = "sync",
):
    """``n_envs`` monitored ``PongEnv`` copies; with ``subproc``, in ``workers`` shares (default:
    one per CPU core, at most ``n_envs``), several envs per share (``vec.WorkerVecEnv``); with
    ``local`` the first share steps in this process, the others in forked processes.

    The envs, their seeds and so what is learned are the same in-process or in any layout of workers.
    With ``rollout`` "workers" or "pipelined" every share is a worker that collects whole
    rollouts (``pipeline.RolloutWorkers``; ``subproc`` and ``local`` do not apply).
    """

    from study.learning.rollout import LeanDummyVecEnv
    from study.learning.vec import WorkerVecEnv

    fns: Sequence[Callable[[], gym.Env]] = [_env_fn(config, seed + 7919 * i) for i in range(n_envs)]
    if rollout != "sync":
        from study.learning.pipeline import RolloutWorkers

        return RolloutWorkers(fns, workers=min(n_envs, workers or os.cpu_count() or 1), seed=seed)
    if subproc and n_envs > 1:
        return WorkerVecEnv(fns, workers=min(n_envs, workers or os.cpu_count() or 1), local=local)
    return LeanDummyVecEnv(list(fns))
