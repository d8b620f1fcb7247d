"""The preliminary study, simulated: GAIL vs GAILHF vs the demonstrations (the paper's Fig. 6, Table I).

Players (all simulated, labelled so): ``S1`` and ``S2`` demonstrate Strategy 1 and 2
at a good skill; ``P1``..``P5`` are naive players of rising skill (slower reactions,
more noise and more feedback mistakes for the lower numbers). For each player we
record ``demo_rounds`` rounds against the house opponent (Strategy 1, 4-frame
reaction, 5% noise), train GAIL and GAILHF (GAILHF with a simulated evaluator of the
player's strategy giving ``feedback_labels`` labels online) over ``seeds`` seeds, and
test each model for ``test_rounds`` rounds against the same house opponent.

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

from study.game.players import PolicyActor, ScriptedConfig
from study.learning.config import IMITATION_PPO, BCConfig, TrainConfig
from study.learning.data import from_trajectories
from study.learning.env import EnvConfig
from study.learning.evaluate import EvalConfig, evaluate
from study.learning.simulated import record_demonstrations

__all__ = ["SimPlayer", "PLAYERS", "ExperimentConfig", "run_preliminary"]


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


def run_preliminary(config: ExperimentConfig, out: str | Path, *, log: Callable[[str], None] = print) -> dict:
    """Run the study; write ``scores.csv``, ``curves.csv``, ``summary.json``; the summary."""
    from study.learning.train import save_model, train

    players = {p.name: p for p in PLAYERS}
    unknown = [n for n in config.players if n not in players]
    if unknown:
        raise ValueError(f"unknown simulated players {unknown}; choose from {sorted(players)}")
    out = Path(out)
    (out / "models").mkdir(parents=True, exist_ok=True)
    score_rows = ["player,method,round,score"]
    curve_rows = ["method,strategy,seed,step,episode_reward"]
    summary: dict = {"simulated": True, "config": config.as_kwargs(), "players": {}}
    ev_cfg = dict(points=config.points, max_frames=config.max_frames)
    t_start = time.perf_counter()
    for name in config.players:
        player = players[name]
        trajs = record_demonstrations(
            player.strategy,
            rounds=config.demo_rounds,
            seed=1 + [p.name for p in PLAYERS].index(name),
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
            scores, fidelity = [], []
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
                    data={"player": name, "simulated": True, "demo_rounds": config.demo_rounds},
                )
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
                fidelity.append(res.strategy_fractions()[player.strategy])
                log(
                    f"{name} {method} seed {seed}: mean score {res.mean_score:+.2f}, "
                    f"fidelity {fidelity[-1]:.2f}, "
                    f"{result.steps_per_s:.0f} steps/s, {time.perf_counter() - t_start:.0f} s so far"
                )
            entry[method] = float(np.mean(scores))
            entry[f"{method}_sd"] = float(np.std(scores, ddof=1)) if len(scores) > 1 else 0.0
            entry[f"{method}_fidelity"] = float(np.mean(fidelity))
        summary["players"][name] = entry
        (out / "scores.csv").write_text("\n".join(score_rows) + "\n")  # rewritten after each player
        (out / "curves.csv").write_text("\n".join(curve_rows) + "\n")
    summary["seconds"] = round(time.perf_counter() - t_start, 1)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary
