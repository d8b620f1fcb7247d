"""GAIL and GAILHF on stable-baselines3's PPO, added through a VecEnv wrapper and a callback.

- ``LearnedRewardVecEnv`` replaces the game reward by the learned one,
  ``r = r_D(s, a) + r_h`` (``combine_rewards``), and keeps the game reward in
  ``info["game_reward"]`` (the ``Monitor`` inside each env also still records the
  game's episode reward, so learning curves are always game scores). It polls the
  feedback sources on the state each action was chosen on, at every step, and computes
  the rewards of a whole rollout in one batched call once it is collected
  (``rollout_rewards``, which ``LeanPPO`` asks for before the advantages).
- ``AdversarialCallback`` interleaves the discriminator's updates with PPO's rounds:
  after each rollout, D takes ``steps_per_round`` mini-batch steps on the
  demonstrations versus that rollout's pairs, and H is refitted on its buffer.

``gail`` is D's reward alone; ``gailhf`` adds the human reward, weighted,
``r = r_D + w r_h`` (``HumanRewardConfig.weight``, 1 in the paper; raw feedback, then
H(s') once ``threshold`` samples exist). A simulated evaluator judges the action taken
in state s at the step's first frame and presses later (``simulated``); the sample kept
is [s', r_h] with s' the state the credit rule picks (``study.game.feedback``), the same
rule as for a person's keys in a live round. Before the switch the raw value is the
reward of the step at which the key is pressed.

Diagnostics (``reward_diagnostics``, ``AdversarialCallback.history``): D's accuracy on
held-out demonstrated pairs versus each rollout's generated pairs before D trains on
them, D's reward on both, and the human reward's size beside D's.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.running_mean_std import RunningMeanStd
from stable_baselines3.common.utils import explained_variance
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from study.game.feedback import CreditWindow, StateHistory
from study.game.pong import STATE_DIM, observation
from study.learning.discriminator import DiscriminatorTrainer
from study.learning.human_reward import HumanReward, HumanRewardNet
from study.learning.lean_policy import lean_forward

__all__ = ["combine_rewards", "bc_step", "LearnedRewardVecEnv", "ReturnNormalizer", "AdversarialCallback"]


def bc_step(policy, optimizer, obs, actions) -> float:
    """One behaviour-cloning step: ``optimizer`` lowers the policy's mean NLL of ``actions`` in ``obs``.

    ``obs`` and ``actions`` are one minibatch of tensors; returns the loss before the step. Only
    the actor is run (``get_distribution``): the value head, which ``evaluate_actions`` would also
    compute, has no part in this loss, so the gradients and the step are the same without it.
    """
    log_prob = policy.get_distribution(obs).log_prob(actions)
    loss = -log_prob.mean()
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
        self.after: list[np.ndarray] = []  # s', the ego states the actions led to
        self.raw: list[np.ndarray] = []  # raw feedback pressed at each step
        self.dones: list[np.ndarray] = []
        self.labels: list[int] = []  # H's samples by the end of each step

    def __len__(self) -> int:
        return len(self.obs)


class LearnedRewardVecEnv(VecEnvWrapper):
    """Swaps the game reward for D's reward (+ the human reward); the game's stays in ``info``.

    Each step polls the feedback sources and records what the rewards need; the rewards are
    computed for a whole rollout in one batched call (``rollout_rewards``), since D and H only
    change between rollouts. ``LeanPPO`` calls it after collecting and before the advantages
    (``rollout_rewards=`` of ``train.build_trainer``); the step's own reward is then NaN, so a
    learner that never asks for the rollout's rewards fails loudly. With ``per_step=True`` it is
    a plain VecEnv instead, whose every step returns its learned reward at once (and in ``info``:
    ``disc_reward``, ``human_reward``), by the same computation on that one step.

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
        per_step: bool = True,
        normalizer: ReturnNormalizer | None = None,
    ) -> None:
        super().__init__(venv)
        self.discriminator = discriminator
        self.human = human
        self.weight = human.config.weight if human is not None else 0.0
        self.sources = list(sources or [])
        if self.sources and len(self.sources) != venv.num_envs:
            raise ValueError(f"give one feedback source per env ({venv.num_envs}), got {len(self.sources)}")
        if per_step and normalizer is not None:
            raise ValueError("a per-step LearnedRewardVecEnv is normalised by a VecNormalize on top")
        self.per_step = per_step
        self.normalizer = normalizer
        self.histories = [StateHistory(credit) for _ in range(venv.num_envs)]
        self.last_obs: np.ndarray | None = None
        self.actions: np.ndarray | None = None
        self.labels_given = 0
        self.totals = np.zeros(5)  # steps, sum r_D, sum r_D^2, sum |r_h|, steps with r_h != 0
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
        """Forget the steps of a rollout that was cut short."""
        self.steps = _Steps()

    def step_wait(self):
        obs, game_reward, dones, infos = self.venv.step_wait()
        assert self.last_obs is not None and self.actions is not None
        steps = self.steps
        steps.obs.append(self.last_obs)
        steps.actions.append(self.actions)
        steps.dones.append(np.asarray(dones, bool).copy())
        if self.human is not None:
            steps.after.append(np.stack([info.get("next_state", info["state"]) for info in infos]))
            steps.raw.append(self._poll(infos, dones))
            steps.labels.append(len(self.human))
        for i, info in enumerate(infos):
            info["game_reward"] = float(game_reward[i])
        self.last_obs = obs
        if not self.per_step:
            return obs, np.full(len(infos), np.nan, np.float32), dones, infos
        reward = self.rollout_rewards()[0]
        for i, info in enumerate(infos):
            info["disc_reward"] = float(self.last_rollout["disc"][0, i])
            if self.human is not None:
                info["human_reward"] = float(self.last_rollout["human"][0, i])
        return obs, reward, dones, infos

    def _poll(self, infos, dones) -> np.ndarray:
        """Each source's press this step (0: none); a press adds H's sample [s', r_h] at the
        state the credit rule picks."""
        raw = np.zeros(len(infos), np.float32)
        for i, source in enumerate(self.sources):
            info, history = infos[i], self.histories[i]
            frame = int(info.get("state_frame", len(history)))
            history.push(frame, info["state"])
            value = source.poll(frame, info["state"], int(self.actions[i]))
            if value:
                raw[i] = float(value)
                self.human.add(history.credited(frame)[None], raw[i : i + 1])
                self.labels_given += 1
            if dones[i]:
                history.clear()
                if hasattr(source, "reset"):
                    source.reset()
        return raw

    def rollout_rewards(self) -> np.ndarray:
        """The learned rewards of the steps recorded since ``start_rollout``, ``(steps, n_envs)``
        float32, normalised when a ``normalizer`` is set; the record is then cleared.

        D's reward for all steps in one forward, H's too, with the parameters they had while
        the steps were taken; before H predicts, a step's raw feedback (and, with
        ``match_radius``, the labels given by the end of that step)."""
        steps, self.steps = self.steps, _Steps()
        n, width = len(steps), self.venv.num_envs
        if n == 0:
            return np.zeros((0, width), np.float32)
        disc = self.discriminator.reward(np.concatenate(steps.obs), np.concatenate(steps.actions))
        human = None
        if self.human is not None:
            human = self._human_reward(np.concatenate(steps.after), np.concatenate(steps.raw), steps.labels)
            self.totals[3] += float(np.abs(human).sum())
            self.totals[4] += float((human != 0).sum())
        self.totals[:3] += (len(disc), float(disc.sum()), float((disc.astype(np.float64) ** 2).sum()))
        reward = combine_rewards(disc, human, self.weight).reshape(n, width)
        self.last_rollout = {"disc": disc.reshape(n, width)}
        if human is not None:
            self.last_rollout["human"] = human.reshape(n, width)
        if self.normalizer is not None:
            reward = self.normalizer(reward, np.stack(steps.dones))
        return reward

    def _human_reward(self, after: np.ndarray, raw: np.ndarray, labels: list[int]) -> np.ndarray:
        """``human.reward(after, raw)`` for the rollout's steps (``labels``: H's samples by the end
        of each). Once H predicts, its own forward made lean: each state's features by the
        one-state ``observation`` (bit for bit the batch's row) and H's layers as functions
        (``lean_policy.lean_forward``). Before, with ``match_radius``, each step matches only
        the labels given by then, as when it was taken."""
        human = self.human
        if human.predicting and type(human.net) is HumanRewardNet:
            obs = np.stack([observation(s) for s in np.asarray(after, np.float32).reshape(-1, STATE_DIM)])
            with torch.no_grad():
                h = lean_forward(human.net.net, torch.from_numpy(obs)).squeeze(-1)
            return h.numpy().astype(np.float32)
        if human.predicting or human.config.match_radius is None:
            return human.reward(after, raw)
        width = len(raw) // len(labels)
        out = np.empty(len(raw), np.float32)
        edges = [0, *np.flatnonzero(np.diff(labels)) + 1, len(labels)]
        for a, b in zip(edges[:-1], edges[1:], strict=True):  # steps with the same labels, together
            rows = slice(a * width, b * width)
            out[rows] = human.reward(after[rows], raw[rows], labels=labels[a])
        return out

    def reward_diagnostics(self) -> dict:
        """D's and the human reward's size over all steps so far, and the human reward's weight."""
        n, s, s2, h_abs, h_n = self.totals
        if n == 0:
            return {}
        mean = s / n
        sd = float(np.sqrt(max(s2 / n - mean**2, 0.0)))
        out = {"steps": int(n), "disc_reward_mean": float(mean), "disc_reward_sd": sd}
        scale = None
        if self.normalizer is not None:  # what PPO sees: both parts divided by the return's running sd
            scale = float(1.0 / np.sqrt(self.normalizer.ret_rms.var + self.normalizer.epsilon))
            out.update(normalizer_scale=scale, disc_reward_sd_normalized=sd * scale)
        if self.human is not None:
            out.update(
                human_weight=float(self.weight),
                human_reward_abs_mean=float(h_abs / n),
                human_reward_share=float(h_n / n),
                # the same before and after the scaling, which divides both parts alike
                weighted_human_abs_to_disc_sd=float(self.weight * h_abs / n / sd) if sd > 0 else None,
            )
            if scale is not None:
                out["weighted_human_abs_mean_normalized"] = float(self.weight * h_abs / n * scale)
        return out


class AdversarialCallback(BaseCallback):
    """After each PPO rollout: update D on demonstrations vs the rollout, refit H.

    With ``anchor`` (demonstrated observations and actions) and ``anchor_steps`` > 0,
    the policy also takes up to that many behaviour-cloning mini-batch steps before
    each rollout, which keeps PPO's early, noisy updates (its critic starts
    untrained) from erasing the warm start; the count fades to 0 at ``anchor_until``
    (a fraction of ``total_steps``), after which the learned reward alone drives PPO.
    """

    def __init__(
        self,
        reward_env: LearnedRewardVecEnv,
        *,
        anchor: tuple[np.ndarray, np.ndarray] | None = None,
        anchor_steps: int = 0,
        anchor_lr: float = 3e-4,
        anchor_until: float = 1.0,
        total_steps: int = 0,
        batch_size: int = 256,
        seed: int = 0,
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose)
        self.reward_env = reward_env
        self.anchor = anchor
        self.anchor_steps = anchor_steps
        self.anchor_lr = anchor_lr
        self.anchor_until = anchor_until
        self.total_steps = total_steps
        self.batch_size = batch_size
        self.rng = np.random.default_rng(seed)
        self.opt = None
        self.history: list[dict] = []  # per rollout: the critic's explained variance before the update,
        # and D on held-out pairs (``DiscriminatorTrainer.heldout``) when demonstrations are held out

    def anchor_steps_now(self) -> int:
        """BC steps for the coming rollout: ``anchor_steps`` fading linearly to 0 at ``anchor_until``."""
        if self.anchor is None or self.anchor_steps <= 0:
            return 0
        if self.total_steps <= 0:
            return self.anchor_steps
        left = 1.0 - self.num_timesteps / (self.anchor_until * self.total_steps)
        return max(0, round(self.anchor_steps * left))

    def _on_rollout_start(self) -> None:
        steps = self.anchor_steps_now()
        if steps <= 0:
            return
        policy = self.model.policy
        if self.opt is None:
            self.opt = torch.optim.Adam(policy.parameters(), lr=self.anchor_lr, foreach=True)  # same steps
        obs = torch.as_tensor(self.anchor[0], dtype=torch.float32)
        act = torch.as_tensor(self.anchor[1], dtype=torch.long)
        policy.set_training_mode(True)
        for _ in range(steps):
            idx = torch.as_tensor(self.rng.integers(0, len(obs), self.batch_size))
            loss = bc_step(policy, self.opt, obs[idx], act[idx])
        policy.set_training_mode(False)
        self.logger.record("train/anchor_nll", loss)

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        buf = self.model.rollout_buffer
        obs = buf.observations.reshape(-1, buf.observations.shape[-1])
        actions = buf.actions.reshape(-1)
        held = self.reward_env.discriminator.heldout(obs, actions)  # before D sees this rollout
        # the critic's fit before PPO's update on this rollout (what SB3's train/explained_variance reports)
        ev = float(explained_variance(buf.values.flatten(), buf.returns.flatten()))
        self.history.append({"step": int(self.num_timesteps), "explained_variance": ev, **held})
        if held:
            self.logger.record("train/disc_heldout_acc", held["accuracy"])
            self.logger.record("train/disc_reward_sd", held["reward_sd"])
        stats = self.reward_env.discriminator.update(obs, actions)
        self.logger.record("train/disc_loss", stats["disc_loss"])
        self.logger.record("train/disc_acc", stats["disc_acc"])
        human = self.reward_env.human
        if human is not None:
            if len(human) >= human.config.threshold:  # a longer first fit at the switch to H(s')
                steps = None if human.predicting else 4 * human.config.steps_per_fit
                self.logger.record("train/human_loss", human.fit(steps))
            self.logger.record("train/human_samples", len(human))
