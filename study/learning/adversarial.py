"""The learned rewards of GAIL and GAILHF, set once per PPO rollout.

``LearnedRewardVecEnv`` replaces the game reward by the learned one, ``r = r_D(s, a) + w r_h``
(``combine_rewards``; ``w`` is ``HumanRewardConfig.weight``, 1 in the paper), and keeps the game
reward in ``info["game_reward"]`` (the ``Monitor`` inside each env also still records the game's
episode reward, so learning curves are always game scores). It polls the feedback sources at
every step, credits each press to the steps of its delay window (``study.game.feedback``), and
computes the rewards of a whole rollout in one batched call once it is collected
(``rollout_rewards``, which ``LeanPPO`` asks for before the advantages).

The reward's form and scale:
- ``r_D`` is GAIL's ``-log(1 - D(s, a))`` (``DiscConfig.reward``; opt-in ``logit``, the centred
  ``log D - log(1 - D)``).
- ``r_h`` is the press's raw +0.1/-0.1 times each credited step's credit until H(s') has
  ``threshold`` labels, then H's prediction at every step (``human_reward``).
- The sum is scaled as SB3's ``VecNormalize`` scales rewards (``ReturnNormalizer``: divided by the
  running spread of the discounted return), which divides both parts alike, so the weight ``w`` is
  the human reward's share against D's. ``reward_diagnostics`` reports both spreads and their ratio.

The round loop that uses them is ``study.learning.gailhf``.
"""

from __future__ import annotations

import collections
from collections.abc import Sequence

import numpy as np
from stable_baselines3.common.running_mean_std import RunningMeanStd
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from study.game.feedback import CreditWindow
from study.learning.discriminator import DiscriminatorTrainer
from study.learning.human_reward import HumanReward

__all__ = ["combine_rewards", "bc_step", "LearnedRewardVecEnv", "ReturnNormalizer"]


def bc_step(policy, optimizer, obs, actions, weights=None) -> float:
    """One behaviour-cloning step: ``optimizer`` lowers the policy's mean NLL of ``actions`` in ``obs``
    (weighted by ``weights`` when given).

    ``obs`` and ``actions`` are one minibatch of tensors; returns the loss before the step. Only
    the actor is run (``get_distribution``): the value head, which ``evaluate_actions`` would also
    compute, has no part in this loss, so the gradients and the step are the same without it.
    """
    log_prob = policy.get_distribution(obs).log_prob(actions)
    if weights is None:
        loss = -log_prob.mean()
    else:
        loss = -(weights * log_prob).sum() / weights.sum().clamp_min(1e-8)
    optimizer.zero_grad()
    loss.backward()
    optimizer.step()
    return float(loss.detach())


def combine_rewards(
    disc_reward: np.ndarray, human_reward: np.ndarray | None, weight: float = 1.0
) -> np.ndarray:
    """The generator's reward: D's reward plus ``weight`` times the human reward (none for ``gail``)."""
    d = np.asarray(disc_reward, np.float32)
    return d if human_reward is None else d + np.float32(weight) * np.asarray(human_reward, np.float32)


class ReturnNormalizer:
    """SB3's ``VecNormalize(norm_obs=False, norm_reward=True)`` reward scaling, replayed over a
    rollout: step by step, the discounted return's running variance is updated and the step's
    reward divided by its root and clipped, with VecNormalize's own arithmetic, so the numbers
    are the same as a VecNormalize stepped with the rollout (``tests/learning/test_rewards.py``).
    ``reset`` is VecNormalize's at an env reset."""

    def __init__(self, n_envs: int, *, gamma: float, clip: float = 10.0, epsilon: float = 1e-8) -> None:
        self.ret_rms = RunningMeanStd(shape=())
        self.n_envs, self.gamma, self.clip, self.epsilon = n_envs, gamma, clip, epsilon
        self.returns = np.zeros(n_envs)

    def reset(self) -> None:
        self.returns = np.zeros(self.n_envs)

    def __call__(self, rewards: np.ndarray, dones: np.ndarray) -> np.ndarray:
        """The rollout's ``(steps, n_envs)`` rewards scaled, as float32."""
        out = np.empty(rewards.shape, np.float32)
        for t, (reward, done) in enumerate(zip(rewards, dones, strict=True)):
            self.returns = self.returns * self.gamma + reward
            self.ret_rms.update(self.returns)
            out[t] = np.clip(reward / np.sqrt(self.ret_rms.var + self.epsilon), -self.clip, self.clip)
            self.returns[done] = 0
        return out


class _Steps:
    """What a rollout's learned rewards need, recorded step by step (``LearnedRewardVecEnv``)."""

    def __init__(self) -> None:
        self.obs: list[np.ndarray] = []  # the observations the actions were chosen on
        self.actions: list[np.ndarray] = []
        self.after: list[np.ndarray] = []  # H's inputs of each step (its s', or s and a)
        self.dones: list[np.ndarray] = []
        self.credits: list[tuple[int, int, float]] = []  # (row, env, raw value) of each credited step

    def __len__(self) -> int:
        return len(self.obs)


class _Recent:
    """One env's steps that a press can still credit: their frames, H inputs and rollout rows."""

    def __init__(self, window: CreditWindow) -> None:
        self.window = window
        self.starts: collections.deque[int] = collections.deque()
        self.ends: collections.deque[int] = collections.deque()
        self.inputs: collections.deque[np.ndarray] = collections.deque()
        self.rows: collections.deque[int] = collections.deque()  # -1: a step of an earlier rollout

    def push(self, start: int, end: int, inputs: np.ndarray, row: int) -> None:
        while self.ends and self.ends[0] <= start - self.window.earliest:  # out of every later window
            for q in (self.starts, self.ends, self.inputs, self.rows):
                q.popleft()
        for q, v in ((self.starts, start), (self.ends, end), (self.inputs, inputs), (self.rows, row)):
            q.append(v)

    def new_rollout(self) -> None:
        self.rows = collections.deque([-1] * len(self.rows))

    def clear(self) -> None:
        for q in (self.starts, self.ends, self.inputs, self.rows):
            q.clear()

    def credit(self, press_frame: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The credited steps' H inputs, weights and rollout rows (``CreditWindow.weights`` > 0)."""
        w = self.window.weights(press_frame, np.asarray(self.starts), np.asarray(self.ends))
        hit = np.flatnonzero(w > 0)
        inputs = np.stack([self.inputs[i] for i in hit]) if len(hit) else np.zeros((0, 0), np.float32)
        return inputs, w[hit], np.asarray(self.rows)[hit]


class LearnedRewardVecEnv(VecEnvWrapper):
    """Swaps the game reward for D's reward (+ the human reward); the game's stays in ``info``.

    Each step polls the feedback sources and records what the rewards need. A press credits
    the steps of its delay window (``study.game.feedback.CreditWindow``): each becomes one of
    H's samples, its H input with the press's value and its credit as the weight, and, before
    H predicts, the press's raw value times that credit is those steps' human reward (steps of
    an earlier rollout, already learned from, keep only the samples). The rewards are computed
    for a whole rollout in one batched call (``rollout_rewards``), since D and H only change
    between rollouts; ``LeanPPO`` calls it after collecting and before the advantages
    (``rollout_rewards=`` of ``train.build_trainer``). The step's own reward is NaN, so a
    learner that never asks for the rollout's rewards fails loudly.

    ``normalizer`` (a ``ReturnNormalizer``) scales the rollout's rewards as VecNormalize would.
    """

    def __init__(
        self,
        venv: VecEnv,
        *,
        discriminator: DiscriminatorTrainer,
        human: HumanReward | None = None,
        sources: Sequence | None = None,
        credit: CreditWindow | None = None,
        normalizer: ReturnNormalizer | None = None,
    ) -> None:
        super().__init__(venv)
        self.discriminator = discriminator
        self.human = human
        self.weight = human.config.weight if human is not None else 0.0
        self.sources = list(sources or [])
        if self.sources and len(self.sources) != venv.num_envs:
            raise ValueError(f"give one feedback source per env ({venv.num_envs}), got {len(self.sources)}")
        self.normalizer = normalizer
        self.recent = [_Recent(credit or CreditWindow()) for _ in range(venv.num_envs)]
        self.last_obs: np.ndarray | None = None
        self.actions: np.ndarray | None = None
        self.labels_given = 0
        self.sums = _RewardSums()
        self.steps = _Steps()
        self.last_rollout: dict[str, np.ndarray] = {}  # the last rollout's r_D and r_h, (steps, n_envs)

    def reset(self) -> np.ndarray:
        self.last_obs = self.venv.reset()
        if self.normalizer is not None:
            self.normalizer.reset()
        return self.last_obs

    def step_async(self, actions: np.ndarray) -> None:
        self.actions = np.asarray(actions)
        self.venv.step_async(actions)

    def start_rollout(self) -> None:
        """Forget the steps of a rollout that was cut short; earlier steps keep only H's samples."""
        self.steps = _Steps()
        for recent in self.recent:
            recent.new_rollout()

    def step_wait(self):
        return self.record_step(self.actions, *self.venv.step_wait())

    def record_step(self, actions: np.ndarray, obs, game_reward, dones, infos):
        """One step of the wrapped env, taken with ``actions`` from ``last_obs``: recorded, its
        presses polled and credited; the step as this wrapper returns it. ``step_wait`` calls it,
        and a rollout collected in workers replays its steps through it (``pipeline``)."""
        self.actions = np.asarray(actions)
        assert self.last_obs is not None
        steps = self.steps
        steps.obs.append(self.last_obs)
        steps.actions.append(self.actions)
        steps.dones.append(np.asarray(dones, bool).copy())
        if self.human is not None:
            after = obs  # s', copied only where an ended episode's last observation replaces a row
            for i in np.flatnonzero(dones):
                if infos[i].get("terminal_observation") is not None:
                    after = after.copy() if after is obs else after
                    after[i] = infos[i]["terminal_observation"]
            steps.after.append(self.human.features(self.last_obs, self.actions, after))
            self._poll(infos, dones, len(steps) - 1)
        for i, info in enumerate(infos):
            info["game_reward"] = float(game_reward[i])
        self.last_obs = obs
        return obs, np.full(len(infos), np.nan, np.float32), dones, infos

    def _poll(self, infos, dones, row: int) -> None:
        """Each source's press this step: its window's steps become H's samples and, in this
        rollout, the raw credit."""
        for i, source in enumerate(self.sources):
            info, recent = infos[i], self.recent[i]
            start = int(info.get("state_frame", 0))
            recent.push(start, int(info.get("frame", start + 1)), self.steps.after[row][i], row)
            value = source.poll(start, info["state"], int(self.actions[i]))
            if value:
                inputs, weights, rows = recent.credit(start)
                if len(weights):
                    self.human.add_label(inputs, float(value), weights)
                    self.labels_given += 1
                    mine = rows >= 0  # steps of this rollout
                    self.steps.credits += [
                        (int(r), i, float(value) * float(w))
                        for r, w in zip(rows[mine], weights[mine], strict=True)
                    ]
            if dones[i]:
                recent.clear()
                if hasattr(source, "reset"):
                    source.reset()

    def rollout_rewards(self) -> np.ndarray:
        """The learned rewards of the steps recorded since ``start_rollout``, ``(steps, n_envs)``
        float32, normalised when a ``normalizer`` is set; the record is then cleared.

        D's reward for all steps in one forward, H's too, with the parameters they had while
        the steps were taken; before H predicts, the presses' raw credit."""
        steps, self.steps = self.steps, _Steps()
        n, width = len(steps), self.venv.num_envs
        if n == 0:
            return np.zeros((0, width), np.float32)
        disc = self.discriminator.reward(np.concatenate(steps.obs), np.concatenate(steps.actions))
        human = None
        if self.human is not None:
            raw = np.zeros((n, width), np.float32)
            for r, i, v in steps.credits:
                raw[r, i] += v
            human = self.human.reward(np.concatenate(steps.after), raw.reshape(-1))
        self.sums.add(disc, human)
        reward = combine_rewards(disc, human, self.weight).reshape(n, width)
        self.last_rollout = {"disc": disc.reshape(n, width)}
        if human is not None:
            self.last_rollout["human"] = human.reshape(n, width)
        if self.normalizer is not None:
            reward = self.normalizer(reward, np.stack(steps.dones))
        return reward

    def reward_diagnostics(self) -> dict:
        """D's and the human reward's size over all steps so far, and the human reward's weight."""
        scale = None
        if self.normalizer is not None:  # what PPO sees: both parts divided by the return's running sd
            scale = float(1.0 / np.sqrt(self.normalizer.ret_rms.var + self.normalizer.epsilon))
        return self.sums.report(self.weight if self.human is not None else None, scale)


class _RewardSums:
    """Running sums of D's and the human reward over the steps, for ``reward_diagnostics``."""

    def __init__(self) -> None:
        self.n = 0
        self.d = np.zeros(2)  # sum r_D, sum r_D^2
        self.h = np.zeros(3)  # sum r_h, sum r_h^2, steps with r_h != 0

    def add(self, disc: np.ndarray, human: np.ndarray | None) -> None:
        d = disc.astype(np.float64)
        self.n += len(d)
        self.d += (d.sum(), (d**2).sum())
        if human is not None:
            h = human.astype(np.float64)
            self.h += (h.sum(), (h**2).sum(), float((h != 0).sum()))

    @staticmethod
    def _sd(total: float, squares: float, n: int) -> float:
        mean = total / n
        return float(np.sqrt(max(squares / n - mean**2, 0.0)))

    def report(self, weight: float | None, scale: float | None) -> dict:
        """Means and spreads per step; ``weight``: the human reward's (None: no human reward);
        ``scale``: the normaliser's factor on both (None: none)."""
        if self.n == 0:
            return {}
        d_sd = self._sd(*self.d, self.n)
        out = {"steps": self.n, "disc_reward_mean": float(self.d[0] / self.n), "disc_reward_sd": d_sd}
        if scale is not None:
            out.update(normalizer_scale=scale, disc_reward_sd_normalized=d_sd * scale)
        if weight is not None:
            h_sd = self._sd(*self.h[:2], self.n)
            out.update(
                human_weight=float(weight),
                human_reward_mean=float(self.h[0] / self.n),
                human_reward_sd=h_sd,
                human_reward_share=float(self.h[2] / self.n),  # steps with a human reward
                # the ratio PPO sees: the same before and after the scaling, which divides both alike
                weighted_human_sd_to_disc_sd=float(weight * h_sd / d_sd) if d_sd > 0 else None,
            )
            if scale is not None:
                out["weighted_human_reward_sd_normalized"] = float(weight * h_sd * scale)
        return out
