"""Does feedback teach a behaviour the demonstrations never show? GAIL against GAILHF, paired by seed.

Issue 26's target 9a. The demonstrator is Strategy 1: it follows the ball and goes home to the
middle after each return, so it neither rests high nor waits high. Two plug-in teachers (below,
each as a person would teach it, with the measure of the same name):
- ``rests_high`` (``RestsHigh``): while the ball goes away from Haru, rewards a paddle resting in
  the upper third or rising towards it, punishes one below it that is not rising. It judges what
  a person sees over the last moments (a position, a quarter second's rise), which stays true
  over the 0.3-1 s a press comes late.
- ``waits_high`` (``WaitsHigh``, the first try): while the ball comes, rewards waiting in the upper
  third and each move up from below; it judges the key of a single frame.

Each seed trains GAIL and GAILHF from the same demonstrations with the same settings; both are
tested on the same rounds against Strategy 1. The measure, the score and the style fidelity (the
share of test rounds classed as Strategy 1) are compared, paired by seed. ``--null`` gives the
built-in ``random`` teacher instead (target 9b: it should move nothing).

Everything is simulated: the demonstrator, the teacher and the opponents.

Usage: ``python bench/feedback_shapes.py [--teacher rests_high] [--null] [--seeds 5] [--steps 20000]
[--human-weight 1] [--anchor-steps 40] [--anchor-until F] [--anchor-on all|returns] [--lr F] [--ent-coef F]
[--critic-warmup 2]
[--h-inputs next_state|state_action] [--disc-reward softplus|logit] [--jobs 2] [--out DIR]
[--gail-from DIR]``.
Prints one line per run and the paired test; with ``--out``, writes ``runs.csv`` and
``summary.json`` there.
"""

from __future__ import annotations

import argparse
import collections
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))  # this file is the teacher's module too

from run_files import read_runs, write_outputs  # noqa: E402

from study.game.pong import PADDLE_HEIGHT, PLAY_HEIGHT  # noqa: E402
from study.learning.config import ANCHOR_ON, BCConfig  # noqa: E402
from study.learning.measures import waits_high  # noqa: E402, F401 (the waits_high teacher's measure)
from study.learning.teachers import FEEDBACK, TeacherRule, moving  # noqa: E402

HIGH = PLAY_HEIGHT / 3  # the upper third, as ``measures.waits_high`` counts it


class WaitsHigh(TeacherRule):
    """A person teaching Haru to wait high: while the ball comes towards Haru, +0.1 for a paddle
    in the upper third that stays there or for moving up from below it, -0.1 for moving down or
    keeping still below it; no opinion while the ball goes away or is out of play."""

    name = "waits_high"

    def judge(self, state: np.ndarray, action: int) -> float | None:
        if state[6] < 0.5 or state[2] >= 0:
            return None
        move = moving(action)
        if state[4] < HIGH:
            return FEEDBACK if move <= 0 or state[4] < HIGH - PADDLE_HEIGHT else -FEEDBACK
        return FEEDBACK if move < 0 else -FEEDBACK


class RestsHigh(TeacherRule):
    """A person teaching Haru to rest high between its returns, judging what they see over the
    last moments rather than one frame's key: while the ball goes away from Haru, +0.1 for a
    paddle resting in the upper third, or for one rising towards it (up by half a paddle over
    the last quarter second); -0.1 for a paddle below it that is not rising. No opinion while
    the ball comes or is out of play. Strategy 1 goes home to the middle instead."""

    name = "rests_high"
    MEMORY = 15  # frames (calls) the rule remembers the paddle over: a quarter second at frame skip 1

    def __init__(self, *, strategy: str = "s1", seed: int = 0) -> None:
        super().__init__(strategy=strategy, seed=seed)
        self.recent: collections.deque[float] = collections.deque(maxlen=self.MEMORY)

    def reset(self) -> None:
        self.recent.clear()

    def judge(self, state: np.ndarray, action: int) -> float | None:
        self.recent.append(float(state[4]))
        if state[6] < 0.5 or state[2] <= 0:
            return None
        if state[4] < HIGH:
            return FEEDBACK
        rising = self.recent[0] - float(state[4]) >= PADDLE_HEIGHT / 2
        return FEEDBACK if rising else -FEEDBACK


def rests_high(traj) -> float:
    """Share of the frames with the ball in play and going away from Haru in which Haru's paddle
    centre is in the upper third (``own_y < PLAY_HEIGHT / 3``); NaN with no such frame."""
    states = traj.state_left
    away = (states[:, 6] >= 0.5) & (states[:, 2] > 0)
    if not away.any():
        return float("nan")
    return float(np.mean(states[away, 4] < HIGH))


TEACHERS = {"waits_high": "WaitsHigh", "rests_high": "RestsHigh"}  # teacher -> its rule, measured by its name


def run(method: str, seed: int, args, demos) -> dict:
    """Train one model and test it: its measure and score, H's held-out accuracy, the diagnostics."""

    import feedback_shapes  # this file as the plug-in module the teacher is named in

    from study.game.players import PolicyActor
    from study.learning.config import TrainConfig
    from study.learning.discriminator import DiscConfig
    from study.learning.evaluate import EvalConfig, evaluate
    from study.learning.human_reward import HumanRewardConfig
    from study.learning.train import train

    measure = getattr(feedback_shapes, args.teacher)
    bc = BCConfig(
        anchor_steps=args.anchor_steps,
        anchor_until=args.anchor_until or None,
        anchor_release=args.anchor_release,
        anchor_on=args.anchor_on,
    )
    config = TrainConfig.for_method(
        method,
        ppo={"learning_rate": args.lr or None, "ent_coef": args.ent_coef},  # not given: the method's
        steps=args.steps,
        seed=seed,
        n_envs=2,
        subproc=args.jobs == 1,  # parallel runs step their envs in-process: the same numbers
        bc=bc,
        disc=DiscConfig(reward=args.disc_reward),
        human=HumanRewardConfig(weight=args.human_weight, inputs=args.h_inputs),
        feedback_strategy="s1" if method == "gailhf" else None,
        teacher="random" if args.null else f"feedback_shapes:{TEACHERS[args.teacher]}",
        critic_warmup=args.critic_warmup,
        eval_every=0,
    )
    t0 = time.perf_counter()
    result = train(config, demos)
    seconds = time.perf_counter() - t0
    actor = PolicyActor(result.model, config.env.frame_skip, serve=result.config.env.serve)
    res = evaluate(actor, "s1", EvalConfig(rounds=args.test_rounds, seed=1000 + seed), keep_trajectories=True)
    shares = [measure(t) for t in res.trajectories if t.status == "complete"]
    shares = [x for x in shares if x == x]
    diag = result.diagnostics
    held = diag.get("human_reward", {}).get("heldout", {})
    rewards = diag.get("rewards", {})
    return {
        "method": method,
        "seed": seed,
        "measure": float(np.mean(shares)) if shares else float("nan"),
        "score": float(res.mean_score) if res.scores else float("nan"),
        "fidelity": float(res.strategy_fractions().get("s1", float("nan"))),  # style: rounds classed as s1
        "labels": result.feedback_labels,
        "h_accuracy": held.get("accuracy"),
        "h_majority": held.get("majority"),
        "h_rank": held.get("rank_correlation"),
        "human_to_disc_sd": rewards.get("weighted_human_sd_to_disc_sd"),
        "ev_last": diag.get("critic", {}).get("explained_variance_last_quarter"),
        "seconds": round(seconds, 1),
    }


def _settings(args) -> dict:
    """The run's settings as summary.json records them (paths as strings)."""
    return {
        k: str(v) if isinstance(v, Path) else v for k, v in vars(args).items() if k not in ("out", "jobs")
    }


def _gail_from(args) -> list[dict]:
    """The GAIL rows of an earlier run whose settings equal these (``--null`` and ``--gail-from`` aside)."""
    summary = json.loads((args.gail_from / "summary.json").read_text())
    ours = {k: v for k, v in _settings(args).items() if k not in ("null", "gail_from")}
    theirs = {k: summary.get(k) for k in ours}
    if ours != theirs:
        diff = {k: (ours[k], theirs[k]) for k in ours if ours[k] != theirs[k]}
        raise SystemExit(f"--gail-from {args.gail_from}: its settings differ from these: {diff}")
    rows = []
    for row in read_runs(args.gail_from):
        if row["method"] == "gail" and int(row["seed"]) < args.seeds:
            rows.append({k: _value(v) for k, v in row.items()} | {"method": "gail", "seed": int(row["seed"])})
    return rows


def _value(text: str):
    """A runs.csv cell back as a number (or None), else the text."""
    if text == "None":
        return None
    try:
        return float(text)
    except ValueError:
        return text


def _one(job):
    method, seed, args, demos = job
    return run(method, seed, args, demos)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--teacher", choices=sorted(TEACHERS), default="waits_high", help="rule and measure")
    parser.add_argument(
        "--null",
        action="store_true",
        help="the built-in random teacher instead (the null control), same measure",
    )
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--steps", type=int, default=20_000)
    parser.add_argument("--test-rounds", type=int, default=4)
    parser.add_argument("--human-weight", type=float, default=1.0, help="weight of r_h beside D's reward")
    parser.add_argument("--anchor-steps", type=int, default=40, help="BC anchor steps a rollout, at first")
    parser.add_argument(
        "--anchor-until",
        type=float,
        default=BCConfig().anchor_until,
        help="fade the BC anchor to 0 by this share of training (default: BCConfig's; 0: never fades)",
    )
    parser.add_argument(
        "--anchor-on", choices=ANCHOR_ON, default="all", help="which demonstrated pairs the anchor holds"
    )
    parser.add_argument(
        "--anchor-release", action="store_true", help="the anchor lets go where H has an opinion (opt-in)"
    )
    parser.add_argument("--critic-warmup", type=int, default=2, help="first rounds fitting the critic alone")
    parser.add_argument("--h-inputs", default="next_state", help="H's input: next_state or state_action")
    parser.add_argument("--lr", type=float, default=None, help="PPO learning rate (default: the method's)")
    parser.add_argument(
        "--ent-coef", type=float, default=None, help="PPO entropy bonus, both methods (default: the method's)"
    )
    parser.add_argument("--disc-reward", default="softplus", help="D's reward form: softplus or logit")
    parser.add_argument("--jobs", type=int, default=1, help="runs at once, each in one process")
    parser.add_argument("--out", type=Path, default=None, help="folder for runs.csv and summary.json")
    parser.add_argument(
        "--gail-from",
        type=Path,
        default=None,
        help="take the GAIL runs from this earlier --out (its settings must equal these but --null): "
        "GAIL learns nothing from the teacher, so a null control need not train it again",
    )
    args = parser.parse_args()
    from concurrent.futures import ProcessPoolExecutor

    from scipy import stats

    from study.learning.data import from_trajectories
    from study.learning.simulated import record_demonstrations

    demos = from_trajectories(record_demonstrations("s1", rounds=4, seed=1))
    rows = _gail_from(args) if args.gail_from else []
    done = {(r["method"], r["seed"]) for r in rows}
    jobs = [(m, s, args, demos) for s in range(args.seeds) for m in ("gail", "gailhf") if (m, s) not in done]
    with ProcessPoolExecutor(args.jobs) as pool:
        for row in pool.map(_one, jobs):
            rows.append(row)
            print(json.dumps(row), flush=True)
    rows.sort(key=lambda r: (r["seed"], r["method"]))
    by = {m: np.array([r["measure"] for r in rows if r["method"] == m]) for m in ("gail", "gailhf")}
    score = {m: np.array([r["score"] for r in rows if r["method"] == m]) for m in ("gail", "gailhf")}
    diff = by["gailhf"] - by["gail"]
    paired = np.isfinite(diff)  # a seed whose model never let the ball go away has no measure
    test = stats.ttest_rel(by["gailhf"][paired], by["gail"][paired]) if paired.sum() > 1 else None
    settings = _settings(args)
    summary = {
        "simulated": True,
        "teacher": "random (null control)"
        if args.null
        else f"bench/feedback_shapes.py:{TEACHERS[args.teacher]}",
        "measure": f"bench/feedback_shapes.py:{args.teacher}",
        "demonstrator": "s1",
        "frame_skip": 1,
        **settings,
        args.teacher: {"gail": by["gail"].tolist(), "gailhf": by["gailhf"].tolist()},
        "mean_diff_pp": float(100 * diff[paired].mean()) if paired.any() else None,
        "diff_pp": [round(float(100 * d), 1) if np.isfinite(d) else None for d in diff],
        "paired_seeds": int(paired.sum()),
        "every_seed_at_least_10pp": bool(paired.all() and (diff >= 0.10).all()),
        "t": None if test is None else float(test.statistic),
        "p": None if test is None else float(test.pvalue),
        "score": {"gail": float(score["gail"].mean()), "gailhf": float(score["gailhf"].mean())},
        "fidelity": {
            m: float(np.mean([r["fidelity"] for r in rows if r["method"] == m])) for m in ("gail", "gailhf")
        },
    }
    print(json.dumps(summary, indent=1))
    if args.out:
        write_outputs(args.out, rows, summary)


if __name__ == "__main__":
    main()
