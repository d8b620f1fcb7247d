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

``summary.json`` holds the budget and seeds (``config``), ``teacher``, per player the
mean scores, fidelity and reward diagnostics (``diagnostics``, see
``train.reward_diagnostics``), and ``gailhf_vs_gail``: the paired t-test over players of
their mean GAILHF and GAIL scores (``scipy.stats.ttest_rel``, two-sided).

Outputs in ``out``: ``scores.csv`` (``player,method,round,score``; methods
``demonstrations``, ``gail``, ``gailhf``; gail/gailhf rounds are numbered across
seeds), ``curves.csv`` (``method,strategy,seed,step,episode_reward``; strategy =
the player), ``summary.json`` and the models under ``models/``.
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from study.game.players import PolicyActor, ScriptedConfig, scripted_class
from study.learning.config import IMITATION_PPO, BCConfig, TrainConfig
from study.learning.data import from_trajectories
from study.learning.env import EnvConfig
from study.learning.evaluate import EvalConfig, evaluate
from study.learning.simulated import record_demonstrations
from study.learning.teachers import check_teacher

__all__ = ["SimPlayer", "PLAYERS", "ExperimentConfig", "run_preliminary", "resolve_players", "paired_test"]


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

    def __post_init__(self) -> None:
        check_teacher(self.teacher)
        resolve_players(self.players)

    @classmethod
    def quick(cls) -> ExperimentConfig:
        """A tiny budget that runs every step of the study in well under a minute."""
        return cls(
            players=("S1", "P2"),
            steps=384,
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


def paired_test(gailhf: list[float], gail: list[float]) -> dict:
    """GAILHF minus GAIL over players (paired t-test on their mean scores, ``scipy.stats.ttest_rel``)."""
    from scipy import stats

    a, b = np.asarray(gailhf, float), np.asarray(gail, float)
    out: dict = {
        "test": "paired t-test over players' mean scores (scipy.stats.ttest_rel, two-sided)",
        "n_players": len(a),
        "mean_diff": float(np.mean(a - b)) if len(a) else None,
        "t": None,
        "p": None,
    }
    if len(a) >= 2 and np.std(a - b) > 0:
        res = stats.ttest_rel(a, b)
        out.update(t=float(res.statistic), p=float(res.pvalue))
    return out


def run_preliminary(config: ExperimentConfig, out: str | Path, *, log: Callable[[str], None] = print) -> dict:
    """Run the study; write ``scores.csv``, ``curves.csv``, ``summary.json``; the summary."""
    from study.learning.train import save_model, train

    players = resolve_players(config.players)
    out = Path(out)
    (out / "models").mkdir(parents=True, exist_ok=True)
    score_rows = ["player,method,round,score"]
    curve_rows = ["method,strategy,seed,step,episode_reward"]
    summary: dict = {
        "simulated": True,
        "teacher": config.teacher,
        "config": config.as_kwargs(),
        "players": {},
    }
    ev_cfg = dict(points=config.points, max_frames=config.max_frames)
    t_start = time.perf_counter()
    for name in config.players:
        player = players[name]
        trajs = record_demonstrations(
            player.strategy,
            rounds=config.demo_rounds,
            seed=1 + list(players).index(name),
            player_config=player.scripted(),
            points=config.points,
            max_frames=config.max_frames,
        )
        demo_scores = [t.final_score[1] - t.final_score[0] for t in trajs]
        for i, s in enumerate(demo_scores):
            score_rows.append(f"{name},demonstrations,{i + 1},{s}")
        demos = from_trajectories(trajs, source=f"simulated {name}")
        entry: dict = {"strategy": player.strategy, "demonstrations": float(np.mean(demo_scores))}
        for method in ("gail", "gailhf"):
            scores, fidelity, diagnostics = [], [], []
            for seed in range(config.seeds):
                tc = TrainConfig(
                    method=method,
                    steps=config.steps,
                    seed=seed,
                    n_envs=config.n_envs,
                    subproc=config.subproc,
                    env=EnvConfig(opponents=("s1", "s2"), points=config.points, max_frames=config.max_frames),
                    ppo=IMITATION_PPO,
                    bc=BCConfig(),
                    feedback_strategy=player.strategy if method == "gailhf" else None,
                    teacher=config.teacher,
                    feedback_rate=config.feedback_rate,
                    feedback_mistakes=player.mistake_rate,
                    feedback_budget=config.feedback_labels,
                    eval_every=0,
                )
                result = train(tc, demos)
                path = out / "models" / f"{name}_{method}_seed{seed}.zip"
                save_model(
                    result,
                    path,
                    name=path.stem,
                    data={
                        "player": name,
                        "simulated": True,
                        "demo_rounds": config.demo_rounds,
                        "teacher": config.teacher if method == "gailhf" else None,
                    },
                )
                diagnostics.append(_brief(result.diagnostics))
                for step, r in result.curve:
                    curve_rows.append(f"{method},{name},{seed},{step},{r:g}")
                res = evaluate(
                    PolicyActor(result.model, tc.env.frame_skip, serve=result.config.env.serve),
                    "s1",
                    EvalConfig(rounds=config.test_rounds, seed=1000 + seed, **ev_cfg),
                )
                for s in res.scores:
                    score_rows.append(f"{name},{method},{len(scores) + 1},{s}")
                    scores.append(s)
                fidelity.append(res.strategy_fractions().get(player.strategy, float("nan")))
                log(
                    f"{name} {method} seed {seed}: mean score {res.mean_score:+.2f}, "
                    f"fidelity {fidelity[-1]:.2f}, "
                    f"{result.steps_per_s:.0f} steps/s, {time.perf_counter() - t_start:.0f} s so far"
                )
            entry[method] = float(np.mean(scores))
            entry[f"{method}_sd"] = float(np.std(scores, ddof=1)) if len(scores) > 1 else 0.0
            entry[f"{method}_fidelity"] = float(np.mean(fidelity))
            entry[f"{method}_diagnostics"] = diagnostics
        summary["players"][name] = entry
        (out / "scores.csv").write_text("\n".join(score_rows) + "\n")  # rewritten after each player
        (out / "curves.csv").write_text("\n".join(curve_rows) + "\n")
    entries = summary["players"].values()
    summary["gailhf_vs_gail"] = paired_test([e["gailhf"] for e in entries], [e["gail"] for e in entries])
    summary["seconds"] = round(time.perf_counter() - t_start, 1)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary


def _brief(diagnostics: dict) -> dict:
    """The few numbers per run a summary needs: D's and H's held-out accuracy, the reward sizes."""
    disc = diagnostics.get("discriminator", {}).get("last_quarter", {})
    human = diagnostics.get("human_reward", {})
    rewards = diagnostics.get("rewards", {})
    return {
        "disc_heldout_accuracy": disc.get("accuracy"),
        "disc_reward_sd": disc.get("reward_sd"),
        "human_heldout_accuracy": human.get("heldout", {}).get("accuracy"),
        "human_labels": human.get("labels"),
        "human_predicting": human.get("predicting"),
        "weighted_human_abs_to_disc_sd": rewards.get("weighted_human_abs_to_disc_sd"),
    }
