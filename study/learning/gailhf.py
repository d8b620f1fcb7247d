"""GAILHF, the one adversarial learner: GAIL is the same object with no feedback source.

The object owns the discriminator D, the human reward H with its feedback sources (all in
``adversarial.LearnedRewardVecEnv``), the behaviour-cloning anchor and the round loop, written
once here, as imitation's ``AdversarialTrainer`` writes it:

    anchor -> rollout -> the rollout's rewards -> D update -> H refit -> PPO update

- **anchor** (``Anchor``): behaviour-cloning mini-batch steps on the demonstrations before each
  rollout, fading linearly from ``BCConfig.anchor_steps`` to 0 at ``anchor_until`` of the run;
- **rollout**: ``LeanPPO.collect_rollouts``, whose rewards are set once the rollout is collected
  and before the advantages (``LearnedRewardVecEnv.rollout_rewards``, r = r_D + w r_h, scaled);
- **D update**: ``DiscConfig.steps_per_round`` mini-batch steps, demonstrations vs the rollout,
  after D's held-out accuracy on the rollout is measured;
- **H refit**: ``HumanRewardConfig.steps_per_fit`` weighted steps once H has ``threshold`` labels
  (four times that at the switch);
- **PPO update**: SB3's ``PPO.train``. For the first ``critic_warmup`` rounds the value head alone
  is fitted to the rollout's returns, so the first policy updates do not follow value error.

Each round's diagnostics are a ``Round`` record (``GAILHF.history``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import torch
from stable_baselines3.common.utils import explained_variance
from torch.nn import functional as F

from study.game.pong import ball_coming
from study.learning.adversarial import LearnedRewardVecEnv, bc_step
from study.learning.rollout import LeanPPO

__all__ = ["Anchor", "Round", "GAILHF"]


class Anchor:
    """Behaviour-cloning steps towards the demonstrations before each rollout, fading out.

    ``steps`` mini-batch steps of its own Adam (``lr``) at the start, fading linearly to 0 at
    ``until`` (a fraction of ``total`` steps; ``inf``: never). ``on="returns"`` holds only the
    pairs with the ball coming towards Haru (``pong.ball_coming``), ``"between"`` the others (the
    play between returns, serves included); ``"all"`` holds every pair."""

    def __init__(
        self,
        pairs: tuple[np.ndarray, np.ndarray],
        *,
        steps: int,
        lr: float,
        until: float,
        total: int,
        batch_size: int,
        seed: int,
        on: str = "all",
    ) -> None:
        self.on = on
        self.set_demonstrations(*pairs)
        self.steps, self.lr, self.until, self.total = steps, lr, until, total
        self.batch_size = batch_size
        self.rng = np.random.default_rng(seed)
        self.opt: torch.optim.Optimizer | None = None
        self.loss: float | None = None
        self.release = None  # opt-in (``BCConfig.anchor_release``): (H, the pairs' H inputs)

    def release_where_judged(self, human, inputs: np.ndarray) -> None:
        """Weight each pair's BC loss by ``1 - |H(x)| / 0.1`` (clipped to [0, 1]) once H predicts:
        the anchor lets go of the demonstrated states the teacher has an opinion on."""
        self.release = (human, np.asarray(inputs, np.float32)[self.held])

    def _weights(self) -> torch.Tensor | None:
        if self.release is None or not self.release[0].predicting:
            return None
        human, inputs = self.release
        return torch.as_tensor(np.clip(1.0 - np.abs(human.predict(inputs)) / 0.1, 0.0, 1.0))

    def set_demonstrations(self, obs: np.ndarray, actions: np.ndarray) -> None:
        """Anchor to these demonstrated pairs (of them, those ``on`` holds) from now on (live
        teaching: new rounds came in)."""
        obs = np.asarray(obs, np.float32)
        coming = ball_coming(obs)
        self.held = {"returns": coming, "between": ~coming}.get(self.on, np.ones(len(obs), bool))
        if not self.held.any():
            raise ValueError(f"the anchor on {self.on!r} holds none of the {len(obs)} demonstrated pairs")
        self.obs = torch.as_tensor(obs[self.held])
        self.actions = torch.as_tensor(np.asarray(actions)[self.held], dtype=torch.long)

    def steps_at(self, done: int) -> int:
        """BC steps before the rollout that starts after ``done`` env steps."""
        if self.steps <= 0:
            return 0
        if self.total <= 0:
            return self.steps
        return max(0, round(self.steps * (1.0 - done / (self.until * self.total))))

    def step(self, policy, done: int) -> int:
        """Take the BC steps due after ``done`` env steps; how many were taken."""
        n = self.steps_at(done)
        if n <= 0:
            return 0
        if self.opt is None:
            self.opt = torch.optim.Adam(policy.parameters(), lr=self.lr, foreach=True)
        weights = self._weights()
        policy.set_training_mode(True)
        for _ in range(n):
            idx = torch.as_tensor(self.rng.integers(0, len(self.obs), self.batch_size))
            w = None if weights is None else weights[idx]
            self.loss = bc_step(policy, self.opt, self.obs[idx], self.actions[idx], w)
        policy.set_training_mode(False)
        return n


@dataclass(frozen=True, slots=True)
class Round:
    """One round's diagnostics, measured before D and PPO learn from its rollout."""

    step: int  # env steps at the round's end
    explained_variance: (
        float  # the critic's fit to the rollout's returns (near 0: advantages are value error)
    )
    anchor_steps: int  # BC steps taken before the rollout
    critic_only: bool  # the PPO update fitted the value head alone (``critic_warmup``)
    disc: dict  # D on held-out demonstrated pairs vs the rollout (``DiscriminatorTrainer.heldout``; {}: none)
    human_loss: float | None  # H's fit loss this round (None: not fitted)
    labels: int  # H's labels by the round's end (0 for GAIL)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


class GAILHF:
    """The round loop of GAIL and GAILHF on a ``LeanPPO`` whose env is ``rewards`` (module docstring)."""

    def __init__(
        self,
        ppo: LeanPPO,
        rewards: LearnedRewardVecEnv,
        *,
        anchor: Anchor | None = None,
        critic_warmup: int = 0,
    ) -> None:
        if ppo.rollout_rewards is not rewards:
            raise ValueError("the PPO's rollout rewards must be this learner's LearnedRewardVecEnv")
        self.ppo, self.rewards, self.anchor = ppo, rewards, anchor
        self.critic_warmup = critic_warmup
        self.rounds = 0
        self.history: list[Round] = []

    @property
    def discriminator(self):
        return self.rewards.discriminator

    @property
    def human(self):
        return self.rewards.human

    def learn(self, steps: int, callback=None) -> None:
        """``steps`` more env steps of rounds (continuing the count); SB3 ``callback``s see each step."""
        ppo = self.ppo
        total, callback = ppo._setup_learn(steps, callback, reset_num_timesteps=ppo.num_timesteps == 0)
        callback.on_training_start(locals(), globals())
        while ppo.num_timesteps < total:
            anchored = self.anchor.step(ppo.policy, ppo.num_timesteps) if self.anchor is not None else 0
            if not ppo.collect_rollouts(ppo.env, callback, ppo.rollout_buffer, n_rollout_steps=ppo.n_steps):
                break
            record = self._learn_rewards(anchored)
            ppo._update_current_progress_remaining(ppo.num_timesteps, total)
            if record.critic_only:
                self._fit_critic()
            else:
                ppo.train()
            self.rounds += 1
        callback.on_training_end()

    def _learn_rewards(self, anchored: int) -> Round:
        """D's held-out check and update on the rollout, then H's refit; the round's record."""
        buf = self.ppo.rollout_buffer
        obs = buf.observations.reshape(-1, buf.observations.shape[-1])
        actions = buf.actions.reshape(-1)
        held = self.discriminator.heldout(obs, actions)  # before D sees this rollout
        ev = float(explained_variance(buf.values.flatten(), buf.returns.flatten()))
        self.discriminator.update(obs, actions)
        human, loss = self.human, None
        if human is not None and len(human) >= human.config.threshold:
            steps = None if human.predicting else 4 * human.config.steps_per_fit  # longer at the switch
            loss = human.fit(steps)
        record = Round(
            step=int(self.ppo.num_timesteps),
            explained_variance=ev,
            anchor_steps=anchored,
            critic_only=self.rounds < self.critic_warmup,
            disc=held,
            human_loss=loss,
            labels=0 if human is None else len(human),
        )
        self.history.append(record)
        return record

    def _fit_critic(self) -> None:
        """PPO's value loss alone on the rollout, with PPO's epochs, batches, optimiser and clipping."""
        ppo = self.ppo
        policy = ppo.policy
        policy.set_training_mode(True)
        for _ in range(ppo.n_epochs):
            for data in ppo.rollout_buffer.get(ppo.batch_size):
                values = policy.predict_values(data.observations).flatten()
                loss = ppo.vf_coef * F.mse_loss(data.returns, values)
                policy.optimizer.zero_grad()
                loss.backward()
                torch.nn.utils.clip_grad_norm_(policy.parameters(), ppo.max_grad_norm)
                policy.optimizer.step()
        policy.set_training_mode(False)
