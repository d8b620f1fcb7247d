"""``train``: one call that builds the env, warm-starts, trains and returns the policy and its curve.

Methods: ``ppo`` learns from the game reward alone; ``gail`` from D's reward;
``gailhf`` from D's reward plus the human reward (see ``adversarial``). The
imitation methods start from a behaviour-cloning fit of the policy to the
demonstrations at the generator's decision frames (``data.decision_pairs``).
Models are saved as stable-baselines3 zips with a JSON sidecar (sha256, frame skip,
config, data, metrics, command) that ``PolicyPlayer`` requires (``study.learning.saved``).
The imitation methods' metrics carry ``diagnostics`` (``reward_diagnostics``): D's accuracy on held-out
demonstrated vs generated pairs and its reward spread, H's accuracy on held-out labels,
and the human reward's weight and size beside D's.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field

import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback, CallbackList

from study.game.match import MatchConfig, play_match
from study.game.players import PolicyActor, PolicyPlayer, observes_opponent
from study.game.pong import obs_dim
from study.learning.adversarial import LearnedRewardVecEnv, ReturnNormalizer, bc_step
from study.learning.config import TrainConfig, lag_of
from study.learning.data import (
    Demonstrations,
    Feedback,
    decision_next_observations,
    decision_observations,
    serve_timing,
)
from study.learning.discriminator import DiscriminatorTrainer
from study.learning.env import make_vec_env, opponent_factory
from study.learning.evaluate import EvalConfig
from study.learning.gailhf import GAILHF, Anchor
from study.learning.human_reward import HumanReward
from study.learning.pipeline import PipelinedPPO
from study.learning.rollout import LeanPolicy, LeanPPO, NumpyActor
from study.learning.simulated import EvaluatorConfig, SimulatedEvaluator

__all__ = [
    "TrainResult",
    "Trainer",
    "build_trainer",
    "behaviour_clone",
    "train",
    "start_from",
    "human_reward_rule",
    "quick_eval",
    "reward_diagnostics",
]


@dataclass
class TrainResult:
    """What a training run gives back."""

    model: PPO
    config: TrainConfig
    curve: list[tuple[int, float]] = field(default_factory=list)  # (step, game episode reward)
    evals: list[dict] = field(default_factory=list)  # periodic evaluations
    seconds: float = 0.0  # wall clock of the PPO phase
    bc_seconds: float = 0.0
    steps_per_s: float = 0.0
    feedback_labels: int = 0
    bc_accuracy: float | None = None
    diagnostics: dict = field(default_factory=dict)  # see ``reward_diagnostics``
    human_reward_rule: str | None = None  # gailhf: where its human reward came from (``human_reward_rule``)


def human_reward_rule(config: TrainConfig, feedback: Feedback | None) -> str | None:
    """How GAILHF gets its human reward from these data, in one line; refuses where none would apply.

    Raw feedback (+0.1/-0.1) rewards the very step it judged, so it exists only live: from a
    simulated evaluator during training. Stored labels judged other states, so offline they
    reach training only through H(s'), which needs ``config.human.threshold`` (200) labels,
    as the paper has it. So: stored labels at or above the threshold fit H(s') before the
    first step; with a simulated evaluator, its raw feedback until the buffer (stored labels
    included) reaches the threshold, then H(s'); stored labels below the threshold and no
    evaluator is refused, never a silent GAIL. None for gail and ppo.
    """
    if config.method != "gailhf":
        return None
    stored, need = (0 if feedback is None else len(feedback.values)), config.human.threshold
    if config.feedback_strategy is not None:
        return (
            f"raw feedback of the simulated evaluator ({config.teacher}) with {stored} stored labels "
            f"in H's buffer, then H(s') from {need} labels"
        )
    if stored >= need:
        return f"H(s') fitted on {stored} stored labels before training, refitted after each rollout"
    raise ValueError(
        f"gailhf from stored feedback needs {need} labels for H(s') and these data hold {stored}: raw "
        "feedback applies only live, to the state it judged, so training would be plain GAIL; collect "
        "more labels, add a simulated evaluator (--feedback s1|s2), or train gail"
    )


def behaviour_clone(
    model: PPO, obs: np.ndarray, actions: np.ndarray, *, epochs: int, batch_size: int, lr: float, seed: int
) -> float:
    """Fit the policy's action head (and trunk) to demonstrated pairs by max likelihood; train accuracy."""
    policy = model.policy
    gen = torch.Generator().manual_seed(seed)
    o = torch.as_tensor(obs, dtype=torch.float32)
    a = torch.as_tensor(actions, dtype=torch.long)
    opt = torch.optim.Adam(policy.parameters(), lr=lr, foreach=True)  # foreach: the per-tensor loop's numbers
    policy.set_training_mode(True)
    for _ in range(epochs):
        perm = torch.randperm(len(o), generator=gen)
        for start in range(0, len(o), batch_size):
            idx = perm[start : start + batch_size]
            bc_step(policy, opt, o[idx], a[idx])
    policy.set_training_mode(False)
    with torch.no_grad():
        pred = policy.get_distribution(o).distribution.probs.argmax(-1)
    return float((pred == a).float().mean())


class _CurveCallback(BaseCallback):
    """Game episode rewards from ``Monitor``; a periodic evaluation every ``eval_every`` steps."""

    def __init__(self, result: TrainResult, progress: object | None) -> None:
        super().__init__()
        self.result, self.progress = result, progress
        self.every = result.config.eval_interval()
        self.next_eval = self.every

    def _on_step(self) -> bool:
        for info in self.locals["infos"]:
            if "episode" in info:
                self.result.curve.append((int(self.num_timesteps), float(info["episode"]["r"])))
        if self.progress is not None:
            self.progress.update(self.training_env.num_envs)
        if self.every and self.num_timesteps >= self.next_eval:
            self.next_eval += self.every
            self.result.evals.append(
                {"step": int(self.num_timesteps), **quick_eval(self.model, self.result.config)}
            )
        return True


def quick_eval(model: PPO, config: TrainConfig) -> dict:
    """Mean score of a few deterministic rounds against the env's first opponent.

    Rounds run to the test rounds' frame cap (``EvalConfig``), not the training episodes' shorter
    one: good players' 5-point rounds outlast a training episode, and a capped round is no score.
    The policy plays through ``rollout.NumpyActor``: SB3's actions, faster.
    """
    cap = max(config.env.max_frames, EvalConfig().max_frames)
    scores = []
    actor = NumpyActor(model)
    for r in range(config.eval_rounds):
        opp = opponent_factory(config.env.opponents[0], config.env, seed=10_000 + r)
        traj = play_match(
            PolicyActor(actor, config.env.frame_skip, serve=config.env.serve, seed=r),
            opp,
            config=MatchConfig(points=config.env.points, seed=10_000 + r, max_frames=cap),
        )
        if traj.status == "complete":  # a capped or stalled round is no score
            left, right = traj.final_score
            scores.append(left - right)
    return {"mean_score": float(np.mean(scores)) if scores else None, "rounds": len(scores)}


def train(
    config: TrainConfig,
    demos: Demonstrations | None = None,
    feedback: Feedback | None = None,
    *,
    progress: object | None = None,
    callbacks: list[BaseCallback] | None = None,
) -> TrainResult:
    """Train Haru by ``config.method``; ``progress`` is anything with ``update(n)`` (e.g. tqdm).

    Extra SB3 ``callbacks`` run after the built-in ones (e.g. a benchmark's checkpoints).
    """
    torch.set_num_threads(1)
    if config.method in ("gail", "gailhf") and demos is None:
        raise ValueError(f"{config.method} needs demonstrations: give --demos FILE or --db")
    rule = human_reward_rule(config, feedback)
    demo_pairs = None
    if config.method != "ppo":
        assert demos is not None
        skip, opponent = config.env.frame_skip, config.env.observe_opponent
        demo_pairs = decision_observations(demos, skip, opponent=opponent)
        if config.bc is not None and config.bc.anchor_release:  # H's s' of the pairs, for the anchor
            demo_pairs = (*demo_pairs, decision_next_observations(demos, skip, opponent=opponent))
        # Serving is learned apart from steering: the demonstrator's own serve delays.
        config = dataclasses.replace(config, env=dataclasses.replace(config.env, serve=serve_timing(demos)))
    venv = make_vec_env(
        config.env,
        n_envs=config.n_envs,
        seed=config.seed,
        subproc=config.subproc,
        workers=config.workers,
        local=config.local_envs,
        rollout=config.rollout,
    )
    try:  # the env's worker processes end however training ends
        result = _train_on(venv, config, demo_pairs, feedback, progress, list(callbacks or []))
        result.human_reward_rule = rule
        return result
    finally:
        venv.close()


@dataclass
class Trainer:
    """PPO on an open vec env with its learned rewards, ready to ``learn`` (``build_trainer``)."""

    model: PPO
    result: TrainResult
    callbacks: list[BaseCallback]
    learner: GAILHF | None = None  # the imitation methods' round loop (None: PPO's own)

    @property
    def reward_env(self) -> LearnedRewardVecEnv | None:
        return None if self.learner is None else self.learner.rewards

    def learn(self, steps: int) -> None:
        """``steps`` more env steps (continuing the step count), timed into ``result``."""
        t0 = time.perf_counter()
        if self.learner is not None:
            self.learner.learn(steps, CallbackList(self.callbacks))
        else:
            first = self.model.num_timesteps == 0
            self.model.learn(
                total_timesteps=steps, callback=CallbackList(self.callbacks), reset_num_timesteps=first
            )
        self.result.seconds += time.perf_counter() - t0
        self.result.steps_per_s = self.model.num_timesteps / max(self.result.seconds, 1e-9)

    def finish(self) -> TrainResult:
        """The result with its labels and reward diagnostics filled in."""
        if self.learner is not None:
            self.result.feedback_labels = self.learner.rewards.labels_given
            self.result.diagnostics = reward_diagnostics(self.learner)
        return self.result


def _train_on(
    venv,
    config: TrainConfig,
    demo_pairs: tuple[np.ndarray, np.ndarray] | None,
    feedback: Feedback | None,
    progress: object | None,
    extra: list[BaseCallback],
) -> TrainResult:
    """``train`` on an open vec env (``train`` closes it)."""
    trainer = build_trainer(venv, config, demo_pairs, feedback, progress, extra)
    trainer.learn(config.steps)
    return trainer.finish()


def build_trainer(
    venv,
    config: TrainConfig,
    demo_pairs: tuple[np.ndarray, np.ndarray] | None,
    feedback: Feedback | None,
    progress: object | None = None,
    extra: list[BaseCallback] | None = None,
) -> Trainer:
    """PPO on an open vec env: reward wrappers, the warm start (``init`` or behaviour cloning).

    ``demo_pairs``: the demonstrated (observations, actions), and with ``BCConfig.anchor_release``
    their next observations third."""
    demo_next = demo_pairs[2] if demo_pairs is not None and len(demo_pairs) > 2 else None
    demo_pairs = demo_pairs[:2] if demo_pairs is not None else None
    reward_env = None
    callbacks: list[BaseCallback] = []
    if demo_pairs is not None:
        reward_env = _reward_env(venv, config, demo_pairs, feedback)
        venv = reward_env
    p = config.ppo
    lag = lag_of(config.rollout)
    # SB3's PPO with a lean rollout loop, the same numbers (rollout.LeanPPO), or with its rollouts
    # collected in worker processes (pipeline.PipelinedPPO, TrainConfig.rollout)
    model = (LeanPPO if lag is None else PipelinedPPO)(
        LeanPolicy,  # SB3's MlpPolicy with a lean rollout forward: the same numbers (rollout.LeanPolicy)
        venv,
        **p.sb3_kwargs(),
        # SB3's own Adam settings (eps 1e-5), stepped with foreach kernels: the same numbers, less overhead
        policy_kwargs={"net_arch": list(p.net_arch), "optimizer_kwargs": {"eps": 1e-5, "foreach": True}},
        seed=config.seed,
        device="cpu",
        verbose=0,
    )
    model.rollout_rewards = reward_env
    if lag is not None:
        model.lag = lag
    learner = None
    if reward_env is not None:
        bc = config.bc
        anchor = None
        if bc is not None and bc.anchor_steps > 0:
            anchor = Anchor(
                demo_pairs,
                steps=bc.anchor_steps,
                lr=bc.anchor_lr,
                until=bc.anchor_until if bc.anchor_until else float("inf"),
                total=config.steps,
                batch_size=bc.batch_size,
                seed=config.seed,
                on=bc.anchor_on,
            )
        if anchor is not None and demo_next is not None and reward_env.human is not None:
            human = reward_env.human
            anchor.release_where_judged(human, human.features(*demo_pairs, demo_next))
        learner = GAILHF(model, reward_env, anchor=anchor, critic_warmup=config.critic_warmup)
    if config.numpy_rollouts:
        model.policy.numpy_rollouts(config.seed)
    result = TrainResult(model=model, config=config)
    if config.init is not None:
        start_from(model, config)
    if demo_pairs is not None and config.bc is not None and config.init is None:
        t0 = time.perf_counter()
        result.bc_accuracy = behaviour_clone(
            model,
            *demo_pairs,
            epochs=config.bc.epochs,
            batch_size=config.bc.batch_size,
            lr=config.bc.lr,
            seed=config.seed,
        )
        result.bc_seconds = time.perf_counter() - t0
    callbacks.append(_CurveCallback(result, progress))
    callbacks.extend(extra or [])
    return Trainer(model, result, callbacks, learner)


def _reward_env(venv, config: TrainConfig, demo_pairs, feedback: Feedback | None) -> LearnedRewardVecEnv:
    """D, H and the feedback sources on the open vec env: the rewards set once per rollout."""
    disc = DiscriminatorTrainer(demo_pairs[0], demo_pairs[1], config.disc)
    human = sources = None
    if config.method == "gailhf":
        human = HumanReward(config.human, obs_dim=obs_dim(config.env.observe_opponent))
        if feedback is not None and len(feedback.values):
            human.add_states(feedback.states, feedback.values)
            if len(human) >= config.human.threshold:
                human.fit(steps=config.human.steps_per_fit * 4)
        if config.feedback_strategy is not None:
            budget = config.feedback_budget
            per_env = None if budget is None else -(-budget // config.n_envs)
            sources = [
                SimulatedEvaluator(
                    EvaluatorConfig(
                        strategy=config.feedback_strategy,
                        rate=config.evaluator_rate(),
                        mistake_rate=config.feedback_mistakes,
                        budget=per_env,
                        seed=config.seed * 31 + i,
                        teacher=config.teacher,
                        delay_frames=config.feedback_delay,
                    )
                )
                for i in range(config.n_envs)
            ]
    normalizer = None
    if config.ppo.normalize_reward:
        normalizer = ReturnNormalizer(venv.num_envs, gamma=config.ppo.gamma)
    return LearnedRewardVecEnv(
        venv, discriminator=disc, human=human, sources=sources, credit=config.credit, normalizer=normalizer
    )


def reward_diagnostics(learner: GAILHF) -> dict:
    """Whether the learned rewards can shape learning, for the sidecar's ``metrics.diagnostics``.

    ``discriminator``: D on held-out demonstrated pairs vs each rollout's generated pairs
    (before D trained on them), at the last rollout and averaged over the last quarter of
    rollouts. ``critic``: the value head's explained variance of each rollout's returns before
    PPO's update (near 0 or below: the advantages are mostly value error), first and last
    quarter. ``human_reward``: H's held-out accuracy against the majority share and its rank
    correlation with the labels (``HumanReward.heldout``), whether H was predicting at the end,
    and the labels. ``rewards``: D's and the human reward's mean and spread per step, the human
    reward's weight, and both as PPO sees them after the scaling
    (``LearnedRewardVecEnv.reward_diagnostics``). ``anchor_steps``: BC steps taken in all.
    """
    history = learner.history
    out: dict = {"rewards": learner.rewards.reward_diagnostics()}
    if history:
        last = history[-max(1, len(history) // 4) :]
        out["critic"] = {  # the value head's fit to each rollout's returns, before PPO's update on it
            "explained_variance_first": round(history[0].explained_variance, 4),
            "explained_variance_last_quarter": round(float(np.mean([h.explained_variance for h in last])), 4),
            "warmup_rounds": learner.critic_warmup,
        }
        out["anchor_steps"] = int(sum(h.anchor_steps for h in history))
    held = [h.disc for h in history if h.disc]
    if held:
        last = held[-max(1, len(held) // 4) :]
        keys = [k for k in held[-1] if k != "heldout_pairs"]
        out["discriminator"] = {
            "heldout_pairs": held[-1]["heldout_pairs"],
            "final": {k: round(float(held[-1][k]), 4) for k in keys},
            "last_quarter": {k: round(float(np.mean([h[k] for h in last])), 4) for k in keys},
            "rollouts": len(held),
        }
    human = learner.human
    if human is not None:
        out["human_reward"] = {
            "labels": len(human),
            "samples": len(human.values),
            "inputs": human.config.inputs,
            "predicting": human.predicting,
            "heldout": human.heldout(),
        }
    return out


def start_from(model: PPO, config: TrainConfig) -> None:
    """Copy the policy of model file ``config.init`` into ``model`` (verified as ``PolicyPlayer`` loads).

    Its network and frame skip must be this run's; the value head comes along, the optimizer
    starts fresh. The behaviour-cloning warm start is skipped: the weights are the start.
    """

    source = PolicyPlayer(config.init)
    arch = list(source.meta.get("config", {}).get("ppo", {}).get("net_arch", []))
    if arch != list(config.ppo.net_arch) or source.frame_skip != config.env.frame_skip:
        raise ValueError(
            f"--init {config.init}: its net {arch} at frame skip {source.frame_skip} is not this run's "
            f"{list(config.ppo.net_arch)} at frame skip {config.env.frame_skip}"
            "; give a model of the same method"
        )
    if observes_opponent(source.model) != config.env.observe_opponent:
        flag = "with" if observes_opponent(source.model) else "without"
        raise ValueError(f"--init {config.init} was trained {flag} --observe-opponent; train this run so too")
    model.policy.load_state_dict(source.model.state_dict())
