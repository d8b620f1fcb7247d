"""The preliminary study's definition: its simulated players, its budget and the plan of its runs."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from study.game.players import ScriptedConfig, scripted_class
from study.learning.config import TrainConfig, defaults_for
from study.learning.measures import load_measure, measure_name
from study.learning.teachers import teacher_class
from study.tables import TRAINED

__all__ = [
    "ADDED_FIELDS",
    "recorded_budget",
    "SimPlayer",
    "ExperimentConfig",
    "resolve_players",
    "study_frame_skip",
    "run_key",
    "plan",
    "plan_of",
    "METHODS",
    "PLAYERS",
]

METHODS: tuple[str, ...] = TRAINED  # the methods each player's demonstrations train


@dataclass(frozen=True, slots=True)
class SimPlayer:
    """A simulated participant: strategy, skill and how reliable its feedback is."""

    name: str
    strategy: str
    reaction_frames: int
    noise: float
    aim_sd: float
    mistake_rate: float

    def scripted(self) -> ScriptedConfig:
        return ScriptedConfig(reaction_frames=self.reaction_frames, noise=self.noise, aim_sd=self.aim_sd)


PLAYERS: tuple[SimPlayer, ...] = (
    SimPlayer("S1", "s1", 4, 0.05, 2.0, 0.0),
    SimPlayer("S2", "s2", 4, 0.05, 2.0, 0.0),
    SimPlayer("P1", "s1", 14, 0.30, 6.0, 0.20),
    SimPlayer("P2", "s2", 12, 0.20, 5.0, 0.15),
    SimPlayer("P3", "s1", 9, 0.15, 4.0, 0.10),
    SimPlayer("P4", "s2", 6, 0.10, 3.0, 0.10),
    SimPlayer("P5", "s1", 4, 0.05, 2.0, 0.05),
)


@dataclass(frozen=True, slots=True)
class ExperimentConfig:
    """Budget of the preliminary study."""

    players: tuple[str, ...] = tuple(p.name for p in PLAYERS)
    steps: int = 30_000
    seeds: int = 3
    test_rounds: int = 50
    demo_rounds: int = 4
    feedback_labels: int = 200
    feedback_rate: float | None = None  # None: the budget is spent in about the first quarter
    points: int = 5
    max_frames: int = 6000
    n_envs: int = 2
    subproc: bool = True
    teacher: str = "style"  # the simulated evaluator's rule (teachers)
    measures: tuple[str, ...] = ()  # behaviour measures, package.module:function (measures.Measure)
    preset: str | None = None  # gail/gailhf settings that go together (config.PRESETS); None: the defaults
    rollout: str = "sync"  # TrainConfig.rollout of every run ("pipelined": collected while it learns)

    def __post_init__(self) -> None:
        teacher_class(self.teacher)  # a plug-in is imported and checked before any run
        TrainConfig.for_method("gailhf", preset=self.preset, rollout=self.rollout)  # refuses unknown ones
        resolve_players(self.players)
        for spec in self.measures:
            load_measure(spec)
        names = [measure_name(spec) for spec in self.measures]
        twice = sorted({n for n in names if names.count(n) > 1})
        if twice:
            raise ValueError(
                f"--measure: two measures are named {twice[0]!r}; give each function its own name"
            )

    @classmethod
    def quick(cls) -> ExperimentConfig:
        """A tiny budget that runs every step of the study in under a minute (2 cores).

        Its 1280 steps are the fewest whole PPO rollouts (256) past ``max_frames``, so that at
        frame skip 1 every run ends an episode and ``curves.csv`` has a point per run.
        """
        return cls(
            players=("S1", "P2"),
            steps=1280,
            seeds=1,
            test_rounds=2,
            demo_rounds=2,
            feedback_labels=20,
            feedback_rate=0.2,
            points=2,
            max_frames=1200,
            n_envs=1,
            subproc=False,
        )

    def as_kwargs(self) -> dict:
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}


def resolve_players(names: tuple[str, ...]) -> dict[str, SimPlayer]:
    """The simulated players by name: ``PLAYERS``' names, or ``NAME=SPEC`` for a strategy at S1's skill."""
    known = {p.name: p for p in PLAYERS}
    chosen: dict[str, SimPlayer] = {}
    for entry in names:
        name, sep, spec = entry.partition("=")
        if sep:
            try:
                scripted_class(spec)
            except ValueError as exc:
                raise ValueError(f"player {entry!r}: {exc}") from None
            chosen[name] = dataclasses.replace(known["S1"], name=name, strategy=spec)
        elif entry in known:
            chosen[entry] = known[entry]
        else:
            raise ValueError(
                f"unknown simulated player {entry!r}; choose from {sorted(known)} or give NAME=STRATEGY "
                "(e.g. X=mylab.players:Mine)"
            )
    return chosen


def study_frame_skip() -> int:
    """The one frame skip of the study: that of every method it trains (``config.defaults_for``)."""
    (skip,) = {defaults_for(m).frame_skip for m in METHODS}
    return skip


def run_key(name: str, method: str, seed: int) -> str:
    """A run's name: its model's file stem and its record's under ``runs/``."""
    return f"{name}_{method}_seed{seed}"


def plan(config: ExperimentConfig) -> list[tuple[str, str, int]]:
    """Every (player, method, seed), in the order the outputs list them."""
    return [(n, m, s) for n in resolve_players(config.players) for m in METHODS for s in range(config.seeds)]


def plan_of(config: ExperimentConfig, name: str) -> list[tuple[str, str, int]]:
    return [p for p in plan(config) if p[0] == name]


# Budget fields added after run records were first written: a record without one ran its default
ADDED_FIELDS: tuple[str, ...] = ("rollout",)


def recorded_budget(run: dict) -> dict:
    """A run record's budget, ``ADDED_FIELDS`` it lacks at their defaults (a record written before
    ``rollout`` existed ran the synchronous rollout)."""
    given = dict(run.get("config") or {})
    fields = ExperimentConfig.__dataclass_fields__
    return {**{k: fields[k].default for k in ADDED_FIELDS if k not in given}, **given}
