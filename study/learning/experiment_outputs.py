"""The preliminary study's outputs: ``scores.csv`` and ``curves.csv`` (``study.tables``) and the summary.

What ``summary.json`` holds is said in ``study.learning.experiment``."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from study.learning.experiment_config import (
    METHODS,
    ExperimentConfig,
    plan_of,
    recorded_budget,
    resolve_players,
    run_key,
    study_frame_skip,
)
from study.learning.measures import measure_name
from study.tables import write_curves, write_scores
from study.ttest import t_test

__all__ = ["paired_test", "write_tables", "summarise", "brief", "teacher_vs_null"]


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


def write_tables(config: ExperimentConfig, out: Path, runs: dict[str, dict]) -> None:
    """``scores.csv`` and ``curves.csv`` (``study.tables``) from the finished runs, in the plan's order."""
    names = [measure_name(spec) for spec in config.measures]
    scores: list[tuple] = []
    curves: list[tuple] = []
    for name in resolve_players(config.players):
        mine = [runs[k] for k in (run_key(name, m, s) for _, m, s in plan_of(config, name)) if k in runs]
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


def summarise(config: ExperimentConfig, runs: dict[str, dict]) -> dict:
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
        mine = [runs[run_key(*p)] for p in plan_of(config, name) if run_key(*p) in runs]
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


def brief(diagnostics: dict) -> dict:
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


def _study(folder: Path, flag: str) -> dict:
    """A finished study's summary, or one line saying what is missing."""
    path = Path(folder) / "summary.json"
    if not path.is_file():
        raise ValueError(f"{flag}: no {path}; give the --out folder of a 'haru experiment preliminary' run")
    return json.loads(path.read_text())


def _gailhf_means(folder: Path, players: list[str], seeds: list[int]) -> dict[str, float]:
    """Each player's GAILHF mean score over ``seeds`` from the run records (a seed with no complete
    test round is left out; a player with none is absent)."""
    means = {}
    for name in players:
        scores = []
        for seed in seeds:
            record = Path(folder) / "runs" / f"{run_key(name, 'gailhf', seed)}.json"
            score = json.loads(record.read_text())["mean_score"] if record.is_file() else None
            if score is not None and score == score:
                scores.append(float(score))
        if scores:
            means[name] = float(np.mean(scores))
    return means


def teacher_vs_null(study: Path, null: Path) -> dict:
    """GAILHF taught by ``study``'s teacher against GAILHF taught by the ``random`` null teacher
    (``null``, a study of the same budget but the teacher and the seeds), paired over players on
    the seeds both ran: what the teacher's verdicts add beyond feedback of the same rate and size.
    Refused in one line: a ``null`` of another teacher, or of another budget."""
    mine, theirs = _study(study, "the study"), _study(null, "--null")
    if theirs.get("teacher") != "random":
        raise ValueError(
            f"--null: {null} was taught by {theirs.get('teacher')!r}; give a study of the random teacher"
        )
    free = ("teacher", "seeds")
    a, b = recorded_budget(mine), recorded_budget(theirs)
    if {k: v for k, v in a.items() if k not in free} != {k: v for k, v in b.items() if k not in free}:
        raise ValueError(f"--null: {null} was run with another budget; give a study of the same options")
    seeds = list(range(min(a["seeds"], b["seeds"])))
    players = list(a["players"])
    x, y = _gailhf_means(study, players, seeds), _gailhf_means(null, players, seeds)
    both = [name for name in players if name in x and name in y]
    out = paired_test([x[n] for n in both], [y[n] for n in both])
    return {
        "teacher": mine.get("teacher"),
        "null": str(null),
        "seeds": seeds,
        "players": {n: {"teacher": x[n], "null": y[n]} for n in both},
        **out,
    }
