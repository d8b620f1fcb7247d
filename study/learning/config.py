"""Training settings, one frozen dataclass per concern, gathered in ``TrainConfig``."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

from study.game.feedback import HUMAN_DELAY_FRAMES, CreditWindow
from study.learning.discriminator import DiscConfig
from study.learning.env import EnvConfig
from study.learning.human_reward import HumanRewardConfig
from study.learning.teachers import check_teacher

__all__ = [
    "Method",
    "METHODS",
    "PPOConfig",
    "IMITATION_PPO",
    "MethodDefaults",
    "defaults_for",
    "BCConfig",
    "ANCHOR_ON",
    "TrainConfig",
    "Preset",
    "PRESETS",
    "ROLLOUTS",
    "lag_of",
    "to_dict",
]

Method = Literal["gail", "gailhf", "ppo"]
METHODS: tuple[str, ...] = ("gail", "gailhf", "ppo")


@dataclass(frozen=True, slots=True)
class PPOConfig:
    """The generator: stable-baselines3 PPO with a tiny MLP."""

    learning_rate: float = 3e-4
    n_steps: int = 256  # per env, per rollout
    batch_size: int = 256
    n_epochs: int = 4
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    ent_coef: float = 0.01
    net_arch: tuple[int, ...] = (64, 64)
    normalize_reward: bool = True  # scale the learned reward as VecNormalize (adversarial.ReturnNormalizer)

    def sb3_kwargs(self) -> dict:
        """The keyword arguments of stable-baselines3's ``PPO`` that this config sets."""
        names = (
            "learning_rate",
            "n_steps",
            "batch_size",
            "n_epochs",
            "gamma",
            "gae_lambda",
            "clip_range",
            "ent_coef",
        )
        return {name: getattr(self, name) for name in names}


# The imitation methods' generator: no entropy bonus and a wider net, for a demonstrator's fine
# control (models/README.md says what the choices gave).
IMITATION_PPO = PPOConfig(ent_coef=0.0, net_arch=(128, 128))


@dataclass(frozen=True, slots=True)
class MethodDefaults:
    """What a method trains with unless told otherwise; ``TrainConfig.for_method`` applies it."""

    frame_skip: int  # emulator frames per policy decision
    opponents: tuple[str, ...]  # training opponents, one drawn per episode
    ppo: PPOConfig


# gail/gailhf copy a person who acts every frame: a demonstrator's skill needs frame-by-frame
# control (models/README.md); self-learned PPO decides every 4 frames against Strategy 1.
_DEFAULTS: dict[str, MethodDefaults] = {
    "gail": MethodDefaults(frame_skip=1, opponents=("s1", "s2"), ppo=IMITATION_PPO),
    "gailhf": MethodDefaults(frame_skip=1, opponents=("s1", "s2"), ppo=IMITATION_PPO),
    "ppo": MethodDefaults(frame_skip=4, opponents=("s1",), ppo=PPOConfig()),
}


def defaults_for(method: str) -> MethodDefaults:
    """The per-method defaults of ``method`` (one of ``METHODS``), the one home of them."""
    if method not in _DEFAULTS:
        raise ValueError(f"unknown method {method!r}; use one of {', '.join(METHODS)}")
    return _DEFAULTS[method]


# TrainConfig.rollout: "sync" (the learner steps the envs: ``rollout.LeanPPO``), "workers" (whole
# rollouts collected in worker processes, lag 0) and "pipelined" (collected while the learner
# learns, lag 1): ``study.learning.pipeline``
ROLLOUTS: tuple[str, ...] = ("sync", "workers", "pipelined")


def lag_of(rollout: str) -> int | None:
    """Updates a collecting policy is behind the learner for ``rollout`` (None: synchronous)."""
    if rollout not in ROLLOUTS:
        raise ValueError(f"rollout {rollout!r} unknown; use one of {', '.join(ROLLOUTS)}")
    return {"sync": None, "workers": 0, "pipelined": 1}[rollout]


ANCHOR_ON: tuple[str, ...] = ("all", "returns", "between")  # BCConfig.anchor_on (gailhf.Anchor)


@dataclass(frozen=True, slots=True)
class BCConfig:
    """Behaviour-cloning warm start of the policy from the demonstrations."""

    epochs: int = 60  # passes over the demonstrated pairs (models/README.md: what 30 and 60 gave)
    batch_size: int = 256
    lr: float = 1e-3
    anchor_steps: int = 40  # BC mini-batch steps before each rollout at the start of training
    anchor_lr: float = 3e-4
    anchor_until: float | None = 1.0  # the steps fade linearly to 0 by this fraction of training (None:
    # never). The same for GAIL and GAILHF; bench/feedback_shapes.py measures what it lets feedback do
    anchor_release: bool = False  # opt-in, gailhf: once H predicts, each demonstrated pair's BC weight
    # is 1 - |H(s')| / 0.1, so the anchor lets go where the teacher has spoken (gailhf.Anchor)
    anchor_on: str = "all"  # which demonstrated pairs the anchor holds: "all", or opt-in "returns" (the
    # ball coming towards Haru: the skill of returning it, leaving the play between returns to D and H)
    # or "between" (the other pairs, leaving the returns to D and H: both lost the skill in
    # results/teacher_outcomes_50k_between)

    def __post_init__(self) -> None:
        if self.anchor_on not in ANCHOR_ON:
            raise ValueError(f"anchor_on={self.anchor_on!r} unknown; use one of {', '.join(ANCHOR_ON)}")


@dataclass(frozen=True, slots=True)
class Preset:
    """Settings of gail and gailhf that go together, over the method's defaults and under what is
    given (``TrainConfig.for_method(preset=NAME)``): fields of ``PPOConfig``, ``BCConfig`` and
    ``HumanRewardConfig``."""

    ppo: Mapping[str, Any]
    bc: Mapping[str, Any]
    human: Mapping[str, Any]


PRESETS: dict[str, Preset] = {
    # An entropy bonus to explore, the BC anchor on returns only and never fading, the human reward
    # weighted 10: under these a teacher's feedback moved a behaviour the demonstrations never show,
    # where at the defaults it moved nothing (results/feedback_shapes/README.md)
    "teachable": Preset(
        ppo={"learning_rate": 1e-3, "ent_coef": 0.01},
        bc={"anchor_on": "returns", "anchor_until": None},
        human={"weight": 10.0},
    ),
}


@dataclass(frozen=True, slots=True)
class TrainConfig:
    """Everything ``train`` needs besides the data."""

    method: str = "gailhf"
    steps: int = 50_000
    seed: int = 0
    n_envs: int = 2
    subproc: bool = True  # envs in processes (``env.make_vec_env``); what is learned is the same
    workers: int | None = None  # env shares with subproc (None: one per CPU core, at most n_envs)
    local_envs: bool = True  # the first share steps in the learner's process (``vec.WorkerVecEnv``)
    rollout: str = "sync"  # opt-in "workers" or "pipelined": rollouts collected in worker processes,
    # beside the learning (``ROLLOUTS``, ``study.learning.pipeline``: other draws, reproducible by seed)
    numpy_rollouts: bool = False  # opt-in: the rollout's policy forward and draws in numpy (faster;
    # learns the same way, not bit for bit: ``rollout.LeanPolicy``)
    env: EnvConfig = field(default_factory=EnvConfig)
    ppo: PPOConfig = field(default_factory=PPOConfig)
    bc: BCConfig | None = field(default_factory=BCConfig)  # None: no warm start
    disc: DiscConfig = field(default_factory=DiscConfig)
    human: HumanRewardConfig = field(default_factory=HumanRewardConfig)
    feedback_rate: float | None = None  # simulated evaluator's chance of a label per step (None: auto)
    feedback_mistakes: float = 0.0
    feedback_budget: int | None = 200  # labels the simulated evaluator gives in all
    feedback_strategy: str | None = None  # simulated evaluator's strategy; None: no online feedback
    teacher: str = "style"  # simulated evaluator's rule: style, skill, mixed, random, package.module:Class
    feedback_delay: tuple[int, int] = HUMAN_DELAY_FRAMES  # its key press comes this many frames late
    credit: CreditWindow = field(default_factory=CreditWindow)  # which state a press labels (game.feedback)
    eval_every: int | None = None  # steps between periodic evaluations (None: ten over the run, at
    # least 10,000 steps apart; 0: none), each ``eval_rounds`` whole rounds; they change nothing
    # that is learned
    eval_rounds: int = 2
    init: str | None = None  # a model made by 'haru train' whose policy weights training starts from
    critic_warmup: int = 2  # gail/gailhf: first rounds whose PPO update fits the value head alone
    preset: str | None = None  # the ``PRESETS`` entry ``for_method`` applied (None: the method's defaults)

    @classmethod
    def for_method(
        cls,
        method: str,
        *,
        env: Mapping[str, Any] | None = None,
        ppo: Mapping[str, Any] | None = None,
        preset: str | None = None,
        **fields: Any,
    ) -> TrainConfig:
        """``method``'s config: its defaults (``defaults_for``: opponents, frame skip, PPO settings),
        then the ``preset``'s settings (``PRESETS``; gail and gailhf), under the ``env`` and ``ppo``
        fields given (a None keeps the method's), then ``fields`` (a ``bc`` or ``human`` given
        replaces the preset's whole).

        The one way ``haru train``, the live learner, the experiment and bench/ build a config.
        An unknown method or preset is refused (``ValueError``).
        """
        defaults = defaults_for(method)
        env_given = {k: v for k, v in (env or {}).items() if v is not None}
        ppo_given = {k: v for k, v in (ppo or {}).items() if v is not None}
        chosen = _preset(preset, method)
        if chosen is not None:
            ppo_given = {**chosen.ppo, **ppo_given}
            fields.setdefault("bc", BCConfig(**chosen.bc))
            fields.setdefault("human", HumanRewardConfig(**chosen.human))
        return cls(
            method=method,
            env=EnvConfig(
                **{"opponents": defaults.opponents, "frame_skip": defaults.frame_skip, **env_given}
            ),
            ppo=dataclasses.replace(defaults.ppo, **ppo_given),
            preset=preset,
            **fields,
        )

    def eval_interval(self) -> int:
        """Steps between periodic evaluations (0: none); see ``eval_every``."""
        if self.eval_every is not None:
            return self.eval_every
        return max(10_000, -(-self.steps // 10))

    def evaluator_rate(self) -> float:
        """The evaluator's label rate: given, or one that spends the budget in about the first
        quarter of training (balls are in play most of the time), so H(s') drives the rest."""
        if self.feedback_rate is not None:
            return self.feedback_rate
        if self.feedback_budget is None:
            return 0.05
        return min(1.0, 5.0 * self.feedback_budget / self.steps)

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ValueError(f"method {self.method!r} unknown; use one of {', '.join(METHODS)}")
        if self.steps < 1:
            raise ValueError(f"--steps {self.steps} must be a positive number of env steps")
        if self.n_envs < 1:
            raise ValueError(f"n_envs={self.n_envs} must be at least 1")
        check_teacher(self.teacher)
        lag_of(self.rollout)


def _preset(name: str | None, method: str) -> Preset | None:
    """The preset ``name`` for ``method`` (None: none); an unknown one, or one for ppo, is refused."""
    if name is None:
        return None
    if name not in PRESETS:
        raise ValueError(f"preset {name!r} unknown; use one of {', '.join(PRESETS)}")
    if method == "ppo":
        raise ValueError(f"preset {name!r} is for gail and gailhf, which learn from demonstrations; not ppo")
    return PRESETS[name]


def to_dict(config: Any) -> dict:
    """A config as plain JSON-able data."""
    return dataclasses.asdict(config)
