"""The preliminary study, simulated: GAIL vs GAILHF vs the demonstrations (the paper's Fig. 6, Table I).

Players (all simulated, labelled so): ``S1`` and ``S2`` demonstrate Strategy 1 and 2
at a good skill; ``P1``..``P5`` are naive players of rising skill (slower reactions,
more noise and more feedback mistakes for the lower numbers). For each player we
record ``demo_rounds`` rounds against the house opponent (Strategy 1, 4-frame
reaction, 5% noise), train GAIL and GAILHF (GAILHF with a simulated evaluator of the
player's strategy giving ``feedback_labels`` labels online, judging by ``teacher``:
``style``, ``skill``, ``mixed``, ``random`` or a plug-in, see ``teachers``) over
``seeds`` seeds, and test each model for ``test_rounds`` rounds against the same house
opponent. A player may also be given as ``NAME=SPEC`` with SPEC a strategy (``s2`` or
a plug-in ``package.module:Class``), played at S1's skill.

Every run trains with its method's defaults (``TrainConfig.for_method``, as ``haru train``
does), so at the methods' one frame skip (``study_frame_skip``). A researcher's behaviour
``measures`` (``measures.Measure``, ``package.module:function``) are applied to each complete
test round.

``summary.json`` holds ``frame_skip``, ``steps``, ``seeds``, the whole budget (``config``),
``teacher``, per player (``players``, keyed by name) the mean scores, fidelity, reward
diagnostics (``diagnostics``, see ``train.reward_diagnostics``) and measures, and
``gailhf_vs_gail``: the paired t-test over players of their mean GAILHF and GAIL scores
(``paired_test``, through ``study.ttest``), ``gailhf_vs_demonstrations`` the
same test of GAILHF against the demonstrators' own scores, ``means`` the means over players
(``demonstrations``, ``gail``, ``gailhf`` and each method's style fidelity); ``measures`` holds per measure
the mean over players of each method's per-player means (``gail``, ``gailhf``) and the same
paired test of them (``mean_diff``, ``t``, ``p``, ``n_players``).

Outputs in ``out``: ``scores.csv`` and ``curves.csv`` (their contract: ``study.tables``),
``summary.json``, the models under ``models/`` and one record per finished run under ``runs/``
(what ``resume`` reads). Each (player, method, seed) run is one job of ``distributed.run_jobs``
(``run_one``: demonstrations, training, evaluation), in this process or as a Ray task;
``summary["runs"]`` gives each one's status, node and error.
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from study.game.model_file import sidecar_path
from study.game.players import PolicyActor, ScriptedConfig, scripted_class
from study.learning.config import TrainConfig, defaults_for
from study.learning.data import from_trajectories
from study.learning.distributed import Engine, Job, Outcome, pack_model, run_jobs, unpack_model
from study.learning.evaluate import EvalConfig, evaluate
from study.learning.measures import apply_measure, load_measure, measure_name
from study.learning.simulated import record_demonstrations
from study.learning.teachers import teacher_class
from study.learning.train import train
from study.tables import TRAINED, write_curves, write_scores
from study.ttest import t_test

__all__ = [
    "SimPlayer",
    "PLAYERS",
    "METHODS",
    "ExperimentConfig",
    "study_frame_skip",
    "run_preliminary",
    "run_one",
    "demonstrations",
    "train_config",
    "run_key",
    "resolve_players",
    "paired_test",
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

    def __post_init__(self) -> None:
        teacher_class(self.teacher)  # a plug-in is imported and checked before any run
        TrainConfig.for_method("gailhf", preset=self.preset)  # an unknown preset is refused here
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


def paired_test(gailhf: list[float], gail: list[float]) -> dict:
    """GAILHF minus GAIL over players: ``study.ttest``'s paired t-test on their means, as the summary
    gives it (``t`` and ``p`` None with fewer than two players or no spread in the differences)."""
    a, b = np.asarray(gailhf, float), np.asarray(gail, float)
    out: dict = {
        "test": "paired t-test over players' means (scipy.stats.ttest_rel, two-sided)",
        "n_players": len(a),
        "mean_diff": float(np.mean(a - b)) if len(a) else None,
        "t": None,
        "p": None,
    }
    if len(a) >= 2 and np.std(a - b) > 0:
        res = t_test(a, b, paired=True)
        out.update(t=res.t, p=res.p)
    return out


def demonstrations(config: ExperimentConfig, name: str) -> list:
    """Player ``name``'s recorded demonstration rounds (the same for every method and seed)."""
    players = resolve_players(config.players)
    player = players[name]
    return record_demonstrations(
        player.strategy,
        rounds=config.demo_rounds,
        seed=1 + list(players).index(name),
        player_config=player.scripted(),
        points=config.points,
        max_frames=config.max_frames,
    )


def train_config(
    config: ExperimentConfig, player: SimPlayer, method: str, seed: int, one_core: bool = False
) -> TrainConfig:
    """The training settings of one (player, method, seed) run: the method's defaults, the study's budget."""
    return TrainConfig.for_method(
        method,
        env={"points": config.points, "max_frames": config.max_frames},
        steps=config.steps,
        seed=seed,
        n_envs=config.n_envs,
        subproc=config.subproc and not one_core,
        preset=config.preset,
        feedback_strategy=player.strategy if method == "gailhf" else None,
        teacher=config.teacher,
        feedback_rate=config.feedback_rate,
        feedback_mistakes=player.mistake_rate,
        feedback_budget=config.feedback_labels,
        eval_every=0,
    )


def run_one(config: ExperimentConfig, name: str, method: str, seed: int, one_core: bool = False) -> dict:
    """One (player, method, seed) run: demonstrations, training, evaluation; its results as plain data.

    Writes nothing: the model comes back as bytes (``model``, ``sidecar``), so a worker on
    any node can run it. ``one_core`` trains in this process (a worker's one core).
    """
    player = resolve_players(config.players)[name]
    trajs = demonstrations(config, name)
    demos = from_trajectories(trajs, source=f"simulated {name}")
    tc = train_config(config, player, method, seed, one_core)
    result = train(tc, demos)
    key = run_key(name, method, seed)
    model, sidecar = pack_model(
        result,
        name=key,
        data={
            "player": name,
            "simulated": True,
            "demo_rounds": config.demo_rounds,
            "teacher": config.teacher if method == "gailhf" else None,
        },
    )
    res = evaluate(
        PolicyActor(result.model, tc.env.frame_skip, serve=result.config.env.serve),
        "s1",
        EvalConfig(
            rounds=config.test_rounds, seed=1000 + seed, points=config.points, max_frames=config.max_frames
        ),
        keep_trajectories=bool(config.measures),
    )
    complete = [t for t in res.trajectories if t.status == "complete"]  # the rounds ``scores`` lists
    fns = {spec: load_measure(spec) for spec in config.measures}  # imported again in a Ray worker
    measures = {measure_name(s): [apply_measure(fn, s, t) for t in complete] for s, fn in fns.items()}
    return {
        "player": name,
        "method": method,
        "seed": seed,
        "demo_scores": [int(t.final_score[1] - t.final_score[0]) for t in trajs],
        "scores": [int(s) for s in res.scores],
        "measures": measures,  # per measure, one value (None for NaN) per score
        "curve": [[int(step), float(r)] for step, r in result.curve],
        "fidelity": float(res.strategy_fractions().get(player.strategy, float("nan"))),
        "diagnostics": _brief(result.diagnostics),
        "mean_score": float(res.mean_score),
        "steps_per_s": float(result.steps_per_s),
        "model": model,
        "sidecar": sidecar,
    }


def run_key(name: str, method: str, seed: int) -> str:
    """A run's name: its model's file stem and its record's under ``runs/``."""
    return f"{name}_{method}_seed{seed}"


def _plan(config: ExperimentConfig) -> list[tuple[str, str, int]]:
    """Every (player, method, seed), in the order the outputs list them."""
    return [(n, m, s) for n in resolve_players(config.players) for m in METHODS for s in range(config.seeds)]


def _kept_runs(config: ExperimentConfig, out: Path) -> dict[str, dict]:
    """The finished runs of this same budget already in ``out/runs`` (what ``resume`` keeps)."""
    wanted = json.loads(json.dumps(config.as_kwargs()))
    kept: dict[str, dict] = {}
    for name, method, seed in _plan(config):
        key = run_key(name, method, seed)
        record = out / "runs" / f"{key}.json"
        if not record.exists() or not (out / "models" / f"{key}.zip").exists():
            continue
        run = json.loads(record.read_text())
        if run.get("config") != wanted:
            raise ValueError(
                f"--resume: {record} was run with another budget ({run.get('config')}); "
                "give the same options or a new --out"
            )
        kept[key] = run
    return kept


def _reuse_gail(config: ExperimentConfig, out: Path, source: Path, have: dict) -> dict[str, dict]:
    """The GAIL runs of the study in ``source`` that this budget would run again, copied into ``out``.

    GAIL learns no feedback, so a study that differs only in its ``teacher`` (or in how many
    ``seeds`` it ran: a run is its seed's whatever the count) trained the same GAIL models: their
    records and models are copied (the record notes ``reused_from``) instead of trained again; the
    runs in ``have`` are left as they are. A record of another budget is refused in one line.
    """
    wanted = json.loads(json.dumps(config.as_kwargs()))
    kept: dict[str, dict] = {}
    for name, method, seed in _plan(config):
        key = run_key(name, method, seed)
        record, model = source / "runs" / f"{key}.json", source / "models" / f"{key}.zip"
        if method != "gail" or key in have or not record.exists() or not model.exists():
            continue
        run = json.loads(record.read_text())
        free = ("teacher", "seeds")
        theirs = {k: v for k, v in (run.get("config") or {}).items() if k not in free}
        if theirs != {k: v for k, v in wanted.items() if k not in free}:
            raise ValueError(
                f"--gail-from: {record} was run with another budget ({run.get('config')}); "
                "name a study of the same options but the teacher and the seeds"
            )
        for src in (model, sidecar_path(model)):
            if src.exists():
                shutil.copyfile(src, out / "models" / src.name)
        run.update(config=wanted, reused_from=str(source))
        (out / "runs" / f"{key}.json").write_text(json.dumps(run) + "\n")
        kept[key] = run
    return kept


def run_preliminary(
    config: ExperimentConfig,
    out: str | Path,
    *,
    engine: Engine | None = None,
    resume: bool = False,
    gail_from: str | Path | None = None,
    progress: bool = False,
    log: Callable[[str], None] = print,
) -> dict:
    """Run the study; write ``scores.csv``, ``curves.csv``, ``summary.json``; the summary.

    Each run is a job of ``engine`` (default: one after another in this process); this
    driver alone writes ``out``: each finished run's record (``runs/KEY.json``) and model as
    it comes back, and the tables, always in the order of ``_plan``, so they are the same
    whatever the number of workers. A run that failed after its retries is listed with its
    error in ``summary["runs"]``; ``resume`` keeps the finished runs of ``out`` and does the rest;
    ``gail_from`` takes the GAIL runs of another teacher's study of this budget (``_reuse_gail``).
    """
    engine = engine or Engine()
    out = Path(out)
    (out / "runs").mkdir(parents=True, exist_ok=True)
    (out / "models").mkdir(parents=True, exist_ok=True)
    runs = _kept_runs(config, out) if resume else {}
    status = {key: {"status": "kept", "node": run.get("node")} for key, run in runs.items()}
    if resume:
        log(f"resume: {len(runs)} of {len(_plan(config))} runs kept from {out}")
    if gail_from is not None:
        reused = _reuse_gail(config, out, Path(gail_from), runs)
        runs.update(reused)
        status.update({k: {"status": "reused", "from": str(gail_from)} for k in reused})
        gail = sum(1 for _, m, _ in _plan(config) if m == "gail")
        log(f"gail-from: {len(reused)} of {gail} GAIL runs reused from {gail_from}")
    stored = json.loads(json.dumps(config.as_kwargs()))
    t_start = time.perf_counter()

    def done(outcome: Outcome) -> str:
        if not outcome.ok:
            status[outcome.key] = {
                "status": "failed",
                "error": outcome.error,
                "seconds": round(outcome.seconds, 1),
            }
            _write_tables(config, out, runs)
            return f"{outcome.key}: FAILED after {engine.retries} retries: {outcome.error}"
        run = dict(outcome.value)
        unpack_model(out / "models" / f"{outcome.key}.zip", run.pop("model"), run.pop("sidecar"))
        run.update(config=stored, node=outcome.node, seconds=round(outcome.seconds, 1))
        record = out / "runs" / f"{outcome.key}.json"
        partial = record.with_suffix(".json.partial")  # a record appears whole or not at all (Ctrl-C)
        partial.write_text(json.dumps(run) + "\n")
        os.replace(partial, record)
        runs[outcome.key] = run
        status[outcome.key] = {"status": "done", "node": outcome.node, "seconds": run["seconds"]}
        _write_tables(config, out, runs)
        score = run["mean_score"]
        score = "no complete test round" if score != score else f"mean score {score:+.2f}"
        return (
            f"{run['player']} {run['method']} seed {run['seed']}: {score}, "
            f"fidelity {run['fidelity']:.2f}, {run['steps_per_s']:.0f} steps/s, "
            f"{time.perf_counter() - t_start:.0f} s so far"
        )

    one_core = engine.uses_ray
    jobs = [
        Job(run_key(n, m, s), run_one, (config, n, m, s, one_core))
        for n, m, s in _plan(config)
        if run_key(n, m, s) not in runs
    ]
    run_jobs(jobs, engine, on_done=done, progress=progress, log=log)
    summary = _summary(config, runs)
    summary["runs"] = {run_key(*k): status.get(run_key(*k), {"status": "missing"}) for k in _plan(config)}
    summary["failed"] = sorted(k for k, v in status.items() if v["status"] == "failed")
    summary["engine"] = {"workers": engine.workers, "address": engine.address, "retries": engine.retries}
    summary["seconds"] = round(time.perf_counter() - t_start, 1)
    _write_tables(config, out, runs)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary


def _write_tables(config: ExperimentConfig, out: Path, runs: dict[str, dict]) -> None:
    """``scores.csv`` and ``curves.csv`` (``study.tables``) from the finished runs, in the plan's order."""
    names = [measure_name(spec) for spec in config.measures]
    scores: list[tuple] = []
    curves: list[tuple] = []
    for name in resolve_players(config.players):
        mine = [runs[k] for k in (run_key(name, m, s) for _, m, s in _plan_of(config, name)) if k in runs]
        if mine:
            blank = [None] * len(names)
            scores += [
                (name, "demonstrations", i + 1, s, *blank) for i, s in enumerate(mine[0]["demo_scores"])
            ]
        for method in METHODS:
            n = 0
            for seed in range(config.seeds):
                run = runs.get(run_key(name, method, seed))
                if run is None:
                    continue
                curves += [(method, name, seed, step, r) for step, r in run["curve"]]
                for i, s in enumerate(run["scores"]):
                    n += 1
                    scores.append((name, method, n, s, *(run["measures"][m][i] for m in names)))
    write_scores(out / "scores.csv", names, scores)
    write_curves(out / "curves.csv", curves)


def _plan_of(config: ExperimentConfig, name: str) -> list[tuple[str, str, int]]:
    return [p for p in _plan(config) if p[0] == name]


def _summary(config: ExperimentConfig, runs: dict[str, dict]) -> dict:
    """Per player the means over its finished runs; the paired tests over players with both methods."""
    names = [measure_name(spec) for spec in config.measures]
    summary: dict = {
        "simulated": True,
        "teacher": config.teacher,
        "frame_skip": study_frame_skip(),
        "steps": config.steps,
        "seeds": config.seeds,
        "config": config.as_kwargs(),
        "players": {},
    }
    players = resolve_players(config.players)
    for name in players:
        mine = [runs[run_key(*p)] for p in _plan_of(config, name) if run_key(*p) in runs]
        entry: dict = {
            "strategy": players[name].strategy,
            "demonstrations": float(np.mean(mine[0]["demo_scores"])) if mine else None,
        }
        for method in METHODS:
            done = [r for r in mine if r["method"] == method]
            scores = [s for r in done for s in r["scores"]]
            entry[method] = float(np.mean(scores)) if scores else None
            entry[f"{method}_sd"] = float(np.std(scores, ddof=1)) if len(scores) > 1 else 0.0
            entry[f"{method}_fidelity"] = float(np.mean([r["fidelity"] for r in done])) if done else None
            entry[f"{method}_diagnostics"] = [r["diagnostics"] for r in done]
        entry["measures"] = {
            m: {
                method: _mean([v for r in mine if r["method"] == method for v in r["measures"][m]])
                for method in METHODS
            }
            for m in names
        }
        summary["players"][name] = entry
    both = [e for e in summary["players"].values() if e["gail"] is not None and e["gailhf"] is not None]
    summary["gailhf_vs_gail"] = paired_test([e["gailhf"] for e in both], [e["gail"] for e in both])
    demos = [e for e in both if e["demonstrations"] is not None]
    summary["gailhf_vs_demonstrations"] = paired_test(
        [e["gailhf"] for e in demos], [e["demonstrations"] for e in demos]
    )
    summary["means"] = {  # over players: the demonstrators' own score, then each method's
        "demonstrations": _mean([e["demonstrations"] for e in both]),
        **{m: _mean([e[m] for e in both]) for m in ("gail", "gailhf")},
        **{f"{m}_fidelity": _mean([e[f"{m}_fidelity"] for e in both]) for m in ("gail", "gailhf")},
    }
    summary["measures"] = {
        m: _measure_test([e["measures"][m] for e in summary["players"].values()]) for m in names
    }
    return summary


def _mean(values: list[float | None]) -> float | None:
    """The mean of the values that are not None (NaN rounds); None if there are none."""
    kept = [v for v in values if v is not None]
    return float(np.mean(kept)) if kept else None


def _measure_test(per_player: list[dict]) -> dict:
    """One measure over players: each method's mean of the player means, and GAILHF vs GAIL paired."""
    both = [e for e in per_player if e["gail"] is not None and e["gailhf"] is not None]
    test = paired_test([e["gailhf"] for e in both], [e["gail"] for e in both])
    return {
        "gail": _mean([e["gail"] for e in both]),
        "gailhf": _mean([e["gailhf"] for e in both]),
        "mean_diff": test["mean_diff"],
        "t": test["t"],
        "p": test["p"],
        "n_players": test["n_players"],
    }


def _brief(diagnostics: dict) -> dict:
    """The few numbers per run a summary needs: D's and H's held-out accuracy (H's against the
    majority share and its rank correlation: an H that learned only the commoner label shows as
    ``human_beats_majority: false``), the reward spreads, the critic's fit."""
    disc = diagnostics.get("discriminator", {}).get("last_quarter", {})
    human = diagnostics.get("human_reward", {})
    held = human.get("heldout", {})
    rewards = diagnostics.get("rewards", {})
    critic = diagnostics.get("critic", {})
    return {
        "disc_heldout_accuracy": disc.get("accuracy"),
        "disc_reward_sd": disc.get("reward_sd"),
        "human_heldout_accuracy": held.get("accuracy"),
        "human_majority": held.get("majority"),
        "human_beats_majority": held.get("beats_majority"),
        "human_rank_correlation": held.get("rank_correlation"),
        "human_labels": human.get("labels"),
        "human_predicting": human.get("predicting"),
        "disc_reward_sd_normalized": rewards.get("disc_reward_sd_normalized"),
        "weighted_human_reward_sd_normalized": rewards.get("weighted_human_reward_sd_normalized"),
        "weighted_human_sd_to_disc_sd": rewards.get("weighted_human_sd_to_disc_sd"),
        "explained_variance_last_quarter": critic.get("explained_variance_last_quarter"),
    }
