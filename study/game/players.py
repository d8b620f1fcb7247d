"""Players: anything that turns an ego state into an action, once per frame.

All players see the ego state of their own side (``pong.STATE_FIELDS``), so the same
player can be put on either side. Scripted players are simulated humans: their
reaction delay and noise set their skill, and they always serve within the
120-frame serve limit.

Plug-ins. A researcher's own simulated participant is a ``ScriptedPlayer`` subclass in
their own module, named as ``package.module:Class`` wherever ``s1``/``s2`` are accepted
(``make_player``, ``haru train --simulate``, ``haru demonstrations record``, the
preliminary study's players). Naming one imports that module and so runs its code: that
is intended (it is the researcher's code, named on their command line), unlike data
files, which are only ever read as arrays.
"""

from __future__ import annotations

import collections
import importlib
import threading
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np

from study.game.model_file import ModelFileError, sidecar_path, verified_sidecar
from study.game.pong import COAST_FRAMES, HOME_Y, OBS_DIM, PADDLE_HEIGHT, Action, intercept_one, observation
from study.game.serve import SERVE_LIMIT_FRAMES, ServeTiming, Serving

__all__ = [
    "Player",
    "ScriptedConfig",
    "ScriptedPlayer",
    "Strategy1",
    "Strategy2",
    "RandomPlayer",
    "PolicyActor",
    "PolicyPlayer",
    "make_player",
    "scripted_player",
    "scripted_class",
    "load_plugin",
    "load_class",
    "is_plugin",
    "predict_intercept",
    "SCRIPTED",
    "HUMANLIKE",
]


@runtime_checkable
class Player(Protocol):
    """Chooses an ``Action`` for its own side each frame."""

    name: str
    simulated: bool

    def reset(self) -> None:
        """Forget everything from the last round."""

    def act(self, state: np.ndarray) -> int:
        """The action for this frame, given this side's ego state."""


@dataclass(frozen=True, slots=True)
class ScriptedConfig:
    """Skill of a simulated human."""

    reaction_frames: int = 4  # the player acts on the state this many frames old
    noise: float = 0.05  # chance per steering frame of a slip (a random move) instead of the intended one
    aim_sd: float = 2.0  # sd (pixels) of where on the paddle the player aims, drawn per rally
    serve_frames: int = 30  # frames waited before serving (must stay under 120)
    patience: int | None = None  # hits in one rally after which the player aims at a paddle edge
    # to end it, as a person tires of a rally that never ends (None: never; the default keeps
    # every demonstration and evaluation as it was)
    seed: int | None = None

    def __post_init__(self) -> None:
        if not 0 <= self.serve_frames < SERVE_LIMIT_FRAMES - self.reaction_frames:
            raise ValueError(
                f"serve_frames={self.serve_frames} must be below "
                f"{SERVE_LIMIT_FRAMES - self.reaction_frames} or the serve limit costs a point"
            )
        if not 0.0 <= self.noise <= 1.0:
            raise ValueError(f"noise={self.noise} must be a probability in [0, 1]")
        if self.patience is not None and self.patience < 1:
            raise ValueError(f"patience={self.patience} must be a positive number of hits, or None")


_NOOP, _FIRE, _UP, _DOWN = (int(a) for a in Action)


def _sign(x: float) -> int:
    return (x > 0) - (x < 0)


def predict_intercept(state: np.ndarray) -> float:
    """Where (ball y) the ball will cross the own paddle's face (``pong.intercept_y`` of one state)."""
    return intercept_one(*np.asarray(state, dtype=np.float64)[:4].tolist())


class ScriptedPlayer:
    """Base class of scripted (simulated) players: a subclass says where to steer, this does the rest.

    Contract for a subclass (a plug-in demonstrator, see the module docstring):

    - ``name``: a short class attribute naming the strategy (``s1``);
    - ``__init__(config: ScriptedConfig | None = None)``: call ``super().__init__(config)`` last;
    - ``target(state) -> float | None``: the paddle-centre y to steer to in this ego state
      (already seen with the reaction delay), or None to keep still. Called only while a
      ball is in play.

    This class adds the human part: the reaction delay, slips (``noise``), a per-rally aim
    offset (``aim_sd``), an edge hit once a rally outlasts ``patience``, steering for the
    paddle's coasting, and serving after ``serve_frames``. ``reset()`` restarts its random
    stream from ``config.seed``.
    """

    name = "scripted"
    simulated = True
    serve_source = "scripted"

    def __init__(self, config: ScriptedConfig | None = None) -> None:
        self.config = config or ScriptedConfig()
        self.reset()

    def reset(self) -> None:
        self.rng = np.random.default_rng(self.config.seed)
        self.delay: collections.deque[list[float]] = collections.deque(  # the states seen, as lists
            maxlen=max(self.config.reaction_frames + 1, 3)
        )
        self.waiting = 0
        self.aim = 0.0
        self.last_dx = 0.0
        self.hits = 0  # direction changes of the ball in this rally

    def target(self, state: np.ndarray) -> float | None:  # pragma: no cover - abstract
        raise NotImplementedError

    def act(self, state: np.ndarray) -> int:
        now = np.asarray(state).tolist()
        delay = self.delay
        delay.append(now)
        # The ball is seen with the reaction delay; one's own paddle is felt at once.
        old = delay[-1 - min(len(delay) - 1, self.config.reaction_frames)]
        seen = np.array((old[0], old[1], old[2], old[3], now[4], now[5], old[6]), dtype=np.float32)
        _, _, dx, _, own, _, ball_in = seen.tolist()
        if ball_in < 0.5:  # no ball: serve after a human-like pause
            self.waiting += 1
            if self.waiting >= self.config.serve_frames:
                self.waiting = 0
                return _FIRE
            self.hits = 0
            return _NOOP
        self.waiting = 0
        if _sign(dx) != _sign(self.last_dx):
            self.aim = float(self.rng.normal(0.0, self.config.aim_sd))
            self.hits += 1
            patience = self.config.patience
            if patience is not None and self.hits > patience:  # tired of it: hit with an edge
                self.aim = float(self.rng.choice((-1.0, 1.0))) * (PADDLE_HEIGHT / 2 - 2)
        self.last_dx = dx
        goal = self.target(seen)
        if goal is None:
            return _NOOP
        # The paddle coasts after a key is let go: steer where it will stop, not where it is.
        speed = (own - (delay[-3] if len(delay) >= 3 else now)[4]) / 2.0
        gap = goal + self.aim - (own + COAST_FRAMES * speed)
        if self.rng.random() < self.config.noise:  # a slip while steering
            return int(self.rng.choice((Action.NOOP, Action.UP, Action.DOWN)))
        if abs(gap) <= PADDLE_HEIGHT / 4:
            return _NOOP
        return _DOWN if gap > 0 else _UP


class Strategy1(ScriptedPlayer):
    """Follows the ball while it approaches, and goes back home after each return."""

    name = "s1"

    def __init__(self, config: ScriptedConfig | None = None, *, home_y: float = HOME_Y) -> None:
        self.home_y = home_y
        super().__init__(config)

    def target(self, state: np.ndarray) -> float | None:
        if state[2] >= 0:
            return self.home_y
        # A player follows where the ball is now, extrapolating over its own delay.
        return float(state[1] + state[3] * self.config.reaction_frames)


class Strategy2(ScriptedPlayer):
    """Keeps still; moves fast to the predicted intercept only when the ball comes near.

    After the hit the paddle stays where it met the ball.
    """

    name = "s2"

    def __init__(self, config: ScriptedConfig | None = None, *, trigger_x: float = 80.0) -> None:
        self.trigger_x = trigger_x
        super().__init__(config)

    def target(self, state: np.ndarray) -> float | None:
        if state[2] < 0 and state[0] < self.trigger_x:
            return predict_intercept(state)
        return None


class RandomPlayer:
    """Uniformly random actions (it serves by chance, usually within the limit)."""

    name = "random"
    simulated = True
    serve_source = "random"

    def __init__(self, seed: int | None = None) -> None:
        self.seed = seed
        self.reset()

    def reset(self) -> None:
        self.rng = np.random.default_rng(self.seed)

    def act(self, state: np.ndarray) -> int:
        return int(self.rng.integers(0, 4))


class PolicyActor:
    """A policy as a player: steers on ``pong.observation`` every ``frame_skip`` frames.

    While no ball is in play the policy still moves the paddle, but never FIREs:
    ``serve`` (a ``ServeTiming``) decides the frame of each serve.
    """

    simulated = True

    def __init__(
        self,
        model,
        frame_skip: int,
        *,
        name: str = "haru",
        deterministic: bool = True,
        serve: ServeTiming | None = None,
        seed: int | None = None,
    ) -> None:
        self._model = model
        self.frame_skip, self.name, self.deterministic = int(frame_skip), name, deterministic
        self.serving = Serving(serve or ServeTiming(), seed)
        self.count, self.action = 0, int(Action.NOOP)
        self.prev = self.prev2 = None
        self.opponent: bool | None = None  # whether the model observes the opponent (known at its first act)

    @property
    def model(self):
        """The model that chooses the actions (anything with SB3's ``predict``)."""
        return self._model

    @property
    def serve_source(self) -> str | None:
        """How the last serve was decided (``ServeTiming``)."""
        return self.serving.serve_source

    def reset(self) -> None:
        _ = self.model
        self.count, self.action = 0, int(Action.NOOP)
        self.prev = self.prev2 = None
        self.serving.reset()

    def act(self, state: np.ndarray) -> int:
        if self.count % self.frame_skip == 0:
            if self.opponent is None:
                self.opponent = observes_opponent(self.model)
            obs = observation(state, self.prev, self.prev2, opponent=self.opponent)
            action, _ = self.model.predict(obs, deterministic=self.deterministic)
            self.action = int(action)
        self.count += 1
        self.prev2, self.prev = self.prev, state
        if self.serving.fire(bool(state[6] >= 0.5)):
            return int(Action.FIRE)
        if self.action == Action.FIRE:  # only the serve clock serves
            return int(Action.NOOP)
        return self.action


def observes_opponent(model) -> bool:
    """Whether a policy's observation holds the opt-in opponent's offset (13 features, not 12)."""
    space = getattr(model, "observation_space", None)
    return space is not None and space.shape[0] > OBS_DIM


_LOADING = threading.Lock()  # one model load (and its first imports) at a time


class PolicyPlayer(PolicyActor):
    """A PPO model file made by ``haru train``, as a player (see ``PolicyActor``).

    The model's sidecar ``<model>.json`` (written by ``haru train``) must carry the
    file's sha256, the integrity check (``model_file.verified_sidecar``): a file that
    changed since is refused, with a ``model_file.ModelFileError``. Only
    the weights are read from the zip (``policy_file.load_policy``: ``policy.pth``
    through torch's weights-only unpickler, which refuses anything but tensors; no
    other member is unpickled), and the network is rebuilt from the sidecar's
    ``config.ppo.net_arch``. The sha256 proves the file is unchanged, not that it is safe.
    """

    simulated = True

    def __init__(
        self, path: str | Path, *, deterministic: bool = True, background: bool = False, seed: int | None = 0
    ) -> None:
        self.path = Path(path)
        self.meta, self.sha256 = verified_sidecar(self.path)  # ModelFileError: missing, bad or changed
        self.frame_skip = int(self.meta.get("frame_skip", 4))
        self.deterministic = deterministic
        self.name = str(self.meta.get("name", self.path.stem))
        try:
            self.serving = Serving(ServeTiming.from_json(self.meta.get("serve")), seed)
        except (KeyError, TypeError, ValueError) as exc:
            raise ModelFileError(
                f"{sidecar_path(self.path)} has a bad 'serve' entry ({exc}); retrain the model"
            ) from None
        self._model = None
        self._error: BaseException | None = None
        self.count, self.action = 0, int(Action.NOOP)
        self.prev = self.prev2 = None
        self.opponent = None  # PolicyActor's: known at the first act
        # ``background=True`` loads in a thread (torch takes seconds to import). Off by default:
        # two threads importing torch, gymnasium or stable-baselines3 at once can fail with
        # "partially initialized module" (seen in 'haru evaluate' on a loaded machine), so loads
        # are also serialised by ``_LOADING``. A session loads its models before consent anyway.
        self._loader = threading.Thread(target=self._load, name=f"load {self.path.name}", daemon=True)
        self._loader.start()
        if not background:
            self._loader.join()
            _ = self.model

    def _load(self) -> None:
        try:
            with _LOADING:
                # imported here, not at the top: torch takes seconds, and a scripted player needs none
                from study.game.policy_file import load_policy

                self._model = load_policy(self.path, self.meta)
        except Exception as exc:  # reported in the caller's thread by ``model``, after the file's name
            self._error = ModelFileError(getattr(exc, "why", exc))

    @property
    def model(self):
        """The loaded stable-baselines3 policy (waits for the background load)."""
        if self._model is None:
            self._loader.join()
            if self._error is not None:
                raise ModelFileError(f"{self.path} could not be loaded as a PPO model: {self._error}")
        return self._model


SCRIPTED = {"s1": Strategy1, "s2": Strategy2}
# A human-like (slower, noisier) scripted player: spec ``s1-human`` or ``s2-human``.
HUMANLIKE = ScriptedConfig(reaction_frames=15, noise=0.2, aim_sd=4.0, serve_frames=40)


def is_plugin(spec: str) -> bool:
    """True for a ``package.module:Class`` spec (not a file path)."""
    module, sep, cls = spec.partition(":")
    return bool(sep) and bool(cls) and all(part.isidentifier() for part in module.split(".") + [cls])


def load_plugin(spec: str, *, what: str, kind: str = "class") -> Any:
    """The attribute ``Name`` of module ``package.module`` for the spec ``package.module:Name``.

    The one loader of plug-ins: the module is imported by name (which runs it: the caller named
    it) and the attribute taken by name; nothing else of the spec is evaluated. ``kind`` is what
    the attribute must be: ``"class"`` or ``"function"`` (a callable that is not a class). A bad
    spec is a one-line ValueError naming ``what`` (e.g. "teacher") and the spec.
    """
    shape = "ClassName" if kind == "class" else "function_name"
    if not is_plugin(spec):
        raise ValueError(f"{what} {spec!r} must look like 'package.module:{shape}'")
    module_name, _, attr = spec.partition(":")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise ValueError(
            f"{what} {spec!r}: cannot import module {module_name!r} ({exc}); put it on PYTHONPATH"
        ) from None
    if not hasattr(module, attr):
        raise ValueError(f"{what} {spec!r}: module {module_name!r} has no {kind} {attr!r}; check the name")
    value = getattr(module, attr)
    is_class = isinstance(value, type)
    if (kind == "class" and not is_class) or (kind != "class" and (is_class or not callable(value))):
        raise ValueError(f"{what} {spec!r}: {attr!r} in module {module_name!r} is not a {kind}; name one")
    return value


def load_class(spec: str, *, what: str) -> type:
    """Import ``package.module:Class`` and return the class (``load_plugin`` with ``kind="class"``)."""
    return load_plugin(spec, what=what, kind="class")


def scripted_class(spec: str) -> type:
    """The scripted player class of a strategy spec: ``s1``, ``s2`` or a plug-in ``package.module:Class``.

    A plug-in must subclass ``ScriptedPlayer`` (its contract is there).
    """
    if spec in SCRIPTED:
        return SCRIPTED[spec]
    if not is_plugin(spec):
        raise ValueError(
            f"unknown strategy {spec!r}; use {', '.join(sorted(SCRIPTED))} or a plug-in package.module:Class"
        )
    cls = load_class(spec, what="strategy")
    if not issubclass(cls, ScriptedPlayer):
        raise ValueError(
            f"strategy {spec!r} is not a ScriptedPlayer subclass; subclass study.game.players.ScriptedPlayer "
            "and give it target(state)"
        )
    return cls


def scripted_player(spec: str, config: ScriptedConfig | None = None) -> ScriptedPlayer:
    """A scripted player of strategy ``spec`` (see ``scripted_class``) with ``config``'s skill."""
    player = scripted_class(spec)(config)
    if is_plugin(spec) and getattr(player, "name", ScriptedPlayer.name) == ScriptedPlayer.name:
        player.name = spec  # recorded rounds name the plug-in
    return player


def make_player(spec: str, *, seed: int | None = None, config: ScriptedConfig | None = None):
    """A player from its command-line name: ``s1``, ``s2``, ``s1-human``, ``s2-human``, ``random``,
    a plug-in strategy ``package.module:Class`` (a ``ScriptedPlayer`` subclass) or a model path.

    ``-human`` plays the strategy with ``HUMANLIKE`` skill (about 250 ms reaction, 20% noise).
    (``human`` needs a window; ``study.game.window`` makes that one.)
    """
    if spec.endswith("-human") and spec.removesuffix("-human") in SCRIPTED:
        return SCRIPTED[spec.removesuffix("-human")](replace(HUMANLIKE, seed=seed))
    if spec in SCRIPTED or is_plugin(spec):
        return scripted_player(spec, config or ScriptedConfig(seed=seed))
    if spec == "random":
        return RandomPlayer(seed)
    if spec.endswith(".zip") or Path(spec).exists():
        return PolicyPlayer(spec)
    raise ValueError(
        f"unknown player {spec!r}; use s1, s2, s1-human, s2-human, random, human, "
        "a plug-in package.module:Class or a model .zip path"
    )
