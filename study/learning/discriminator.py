r"""The GAIL discriminator D(s, a): demonstrated versus generated state-action pairs.

D is a small MLP on ``pong.observation(s)`` and a one-hot action, giving a logit
``l(s, a)`` with ``D = sigmoid(l)`` the probability that the pair is the
demonstrator's. It is trained with binary cross-entropy, demonstrations labelled 1
and the generator's pairs 0 (labels optionally smoothed), plus a gradient penalty
on pairs interpolated between the two sets, which keeps D smooth so that its reward
does not saturate while the generator is still far from the demonstrations.

Reward. GAIL's generator minimises :math:`E_\pi[\log(1 - D(s, a))]`; we give PPO

.. math:: r(s, a) = -\log(1 - D(s, a)) = \mathrm{softplus}(l(s, a)),

which is that objective as a per-step reward to maximise. It is positive, growing
without bound as a pair looks more demonstrated (so a pair D is sure of still gets
a gradient) and near 0 for pairs D rejects. In Pong an episode's length is set by
the game, not by the policy dying early, so the positive sign adds no survival
incentive that a bounded-length episode would not have. ``log D`` would instead
be <= 0 and vanish in gradient where D is confident, which is why it is not used.
``DiscConfig(reward="logit")`` gives instead :math:`\log D - \log(1 - D) = l`, zero where
D cannot tell the pairs apart (AIRL's form), so that a constant ``log 2`` per step does not
set the scale of the return and of its normalisation.

Held out. The last ``holdout`` share of the demonstrated pairs (the end of the last
recorded round: a block, since neighbouring frames are near copies) is kept from D's
training; ``heldout`` measures D on it against generated pairs D has not trained on yet
(a rollout's, before ``update`` sees them): accuracy and the spread of D's reward.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from study.game.pong import OBS_DIM
from study.learning.rollout import lean_forward

__all__ = ["DiscConfig", "Discriminator", "DiscriminatorTrainer", "one_hot"]

N_ACTIONS = 4


@dataclass(frozen=True, slots=True)
class DiscConfig:
    """Discriminator size and schedule."""

    hidden: int = 64
    lr: float = 3e-4
    batch_size: int = 256
    steps_per_round: int = 16  # mini-batch updates after each PPO rollout
    label_smoothing: float = 0.1  # demonstrations labelled 1 - eps, generator eps
    grad_penalty: float = 1.0  # weight of (|grad l| - 0) ** 2 on interpolated pairs
    holdout: float = 0.1  # share of demonstrated pairs kept out of D's training, to measure it on
    reward: str = "softplus"  # the generator's reward of a logit (REWARDS; see the module docstring)
    seed: int = 0

    def __post_init__(self) -> None:
        if not 0.0 <= self.holdout < 0.5:
            raise ValueError(f"DiscConfig holdout={self.holdout} must be in [0, 0.5), e.g. 0.1")
        if self.reward not in REWARDS:
            raise ValueError(f"DiscConfig reward={self.reward!r} must be one of {', '.join(REWARDS)}")


# The generator's reward of D's logit l: -log(1 - D) = softplus(l), GAIL's; or log D - log(1 - D) = l,
# zero where D cannot tell (D = 0.5), so the return's scale is set by what D tells apart, not by
# softplus's log 2 on every step (opt-in: ``DiscConfig.reward``).
REWARDS = {"softplus": nn.functional.softplus, "logit": lambda logit: logit}


_EYE = np.eye(N_ACTIONS, dtype=np.float32)


def one_hot(actions: np.ndarray | torch.Tensor) -> torch.Tensor:
    """(n,) integer actions as (n, 4) float one-hot rows."""
    return torch.from_numpy(_EYE[np.asarray(actions).reshape(-1).astype(np.int64)])


class Discriminator(nn.Module):
    """Logit of D(s, a) from observation features and a one-hot action."""

    def __init__(self, hidden: int = 64, obs_dim: int = OBS_DIM) -> None:
        super().__init__()
        self.net = nn.Sequential(
            nn.Linear(obs_dim + N_ACTIONS, hidden),
            nn.Tanh(),
            nn.Linear(hidden, hidden),
            nn.Tanh(),
            nn.Linear(hidden, 1),
        )

    def forward(self, obs: torch.Tensor, act_1h: torch.Tensor) -> torch.Tensor:
        return self.net(torch.cat([obs, act_1h], dim=-1)).squeeze(-1)

    def lean(self, obs: torch.Tensor, act_1h: torch.Tensor) -> torch.Tensor:
        """``forward`` bit for bit, without module calls (D's reward is asked for every env step)."""
        return lean_forward(self.net, torch.cat([obs, act_1h], dim=-1)).squeeze(-1)


class DiscriminatorTrainer:
    """Holds D and the demonstrations; updates D and turns it into the generator's reward."""

    def __init__(
        self, demo_obs: np.ndarray, demo_actions: np.ndarray, config: DiscConfig | None = None
    ) -> None:
        self.config = config or DiscConfig()
        torch.manual_seed(self.config.seed)
        self.rng = np.random.default_rng(self.config.seed)
        self.obs_dim = np.shape(demo_obs)[-1]  # the observation's width (``pong.obs_dim``)
        self.net = Discriminator(self.config.hidden, self.obs_dim)
        # foreach: one kernel per step for all parameters, the same numbers as the per-tensor loop
        self.opt = torch.optim.Adam(self.net.parameters(), lr=self.config.lr, foreach=True)
        self.set_demonstrations(demo_obs, demo_actions)
        self.last_stats: dict[str, float] = {}
        self._last: tuple[int, np.ndarray, np.ndarray, torch.Tensor] | None = None  # ``_logit``'s memo

    def set_demonstrations(self, demo_obs: np.ndarray, demo_actions: np.ndarray) -> None:
        """The demonstrated pairs D learns from (the last ``holdout`` share kept out to measure D on).

        Live teaching calls it again as rounds come in; D's weights stay as they are.
        """
        if len(demo_obs) == 0:
            raise ValueError("the discriminator needs at least one demonstrated pair")
        if np.shape(demo_obs)[-1] != self.obs_dim:
            raise ValueError(f"demonstrations of {np.shape(demo_obs)[-1]} features for a D of {self.obs_dim}")
        n_held = int(len(demo_obs) * self.config.holdout) if len(demo_obs) >= 20 else 0
        cut = len(demo_obs) - n_held
        self.demo_obs = torch.as_tensor(demo_obs[:cut], dtype=torch.float32)
        self.demo_act = one_hot(demo_actions[:cut])
        self.held_obs = np.asarray(demo_obs[cut:], np.float32)
        self.held_act = np.asarray(demo_actions[cut:])

    def update(
        self, gen_obs: np.ndarray, gen_actions: np.ndarray, steps: int | None = None
    ) -> dict[str, float]:
        """``steps`` mini-batch BCE updates on demonstrated vs generated pairs; loss and accuracy."""
        cfg = self.config
        g_obs = torch.as_tensor(gen_obs, dtype=torch.float32).reshape(-1, self.obs_dim)
        g_act = one_hot(gen_actions)
        half = cfg.batch_size // 2
        eps = cfg.label_smoothing
        labels = torch.cat([torch.full((half,), 1.0 - eps), torch.full((half,), eps)])
        truth = labels > 0.5
        losses, accs = [], []
        for _ in range(cfg.steps_per_round if steps is None else steps):
            di = torch.as_tensor(self.rng.integers(0, len(self.demo_obs), half))
            gi = torch.as_tensor(self.rng.integers(0, len(g_obs), half))
            obs = torch.cat([self.demo_obs[di], g_obs[gi]])
            act = torch.cat([self.demo_act[di], g_act[gi]])
            logits = self.net.lean(obs, act)
            loss = nn.functional.binary_cross_entropy_with_logits(logits, labels)
            if cfg.grad_penalty > 0:
                alpha = torch.rand(half, 1)
                mix_o = (alpha * self.demo_obs[di] + (1 - alpha) * g_obs[gi]).requires_grad_(True)
                mix_a = (alpha * self.demo_act[di] + (1 - alpha) * g_act[gi]).requires_grad_(True)
                out = self.net.lean(mix_o, mix_a)
                grads = torch.autograd.grad(out.sum(), [mix_o, mix_a], create_graph=True)
                norm2 = sum((g**2).sum(-1) for g in grads)
                loss = loss + cfg.grad_penalty * norm2.mean()
            self.opt.zero_grad()
            loss.backward()
            self.opt.step()
            losses.append(loss.item())
            accs.append(float(((logits > 0) == truth).float().mean()))
        self.last_stats = {"disc_loss": float(np.mean(losses)), "disc_acc": float(np.mean(accs))}
        return self.last_stats

    def heldout(self, gen_obs: np.ndarray, gen_actions: np.ndarray) -> dict[str, float]:
        """D on the held-out demonstrated pairs vs generated pairs it has not trained on ({} if none held).

        ``accuracy`` is the balanced share classified right (0.5: chance); ``reward_*`` are
        D's reward ``-log(1 - D)`` on each set, ``reward_sd`` over both together.
        """
        if not len(self.held_obs) or not len(gen_obs):
            return {}
        g_obs = np.asarray(gen_obs, np.float32).reshape(-1, self.obs_dim)
        with torch.no_grad():  # one forward a set: D(s, a) = sigmoid(logit), the reward softplus(logit)
            l_demo, l_gen = self._logit(self.held_obs, self.held_act), self._logit(g_obs, gen_actions)
        p_demo, p_gen = torch.sigmoid(l_demo).numpy(), torch.sigmoid(l_gen).numpy()
        form = REWARDS[self.config.reward]
        r_demo, r_gen = form(l_demo).numpy().astype(np.float32), form(l_gen).numpy().astype(np.float32)
        return {
            "accuracy": float(0.5 * ((p_demo > 0.5).mean() + (p_gen < 0.5).mean())),
            "reward_demo_mean": float(r_demo.mean()),
            "reward_gen_mean": float(r_gen.mean()),
            "reward_sd": float(np.concatenate([r_demo, r_gen]).std()),
            "heldout_pairs": len(self.held_obs),
        }

    @torch.no_grad()
    def probability(self, obs: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """D(s, a): the probability that each pair is demonstrated."""
        return torch.sigmoid(self._logit(obs, actions)).numpy()

    @torch.no_grad()
    def reward(self, obs: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """The generator's reward: ``-log(1 - D(s, a)) = softplus(logit)``, or the logit itself with
        ``config.reward = "logit"`` (see the module docstring)."""
        return (
            REWARDS[self.config.reward](self._logit(obs, actions, remember=True)).numpy().astype(np.float32)
        )

    def _logit(self, obs: np.ndarray, actions: np.ndarray, remember: bool = False) -> torch.Tensor:
        """D's logits of the pairs. A rollout's pairs are asked for twice with the same weights (its
        rewards, then ``heldout`` before ``update``): ``remember`` keeps this call's pairs and logits,
        and a later call for equal pairs while no weight has changed (their versions) gets those
        logits, the numbers a second forward of the same batch would give."""
        obs = np.asarray(obs, np.float32).reshape(-1, self.obs_dim)
        actions = np.asarray(actions).reshape(-1).astype(np.int64)
        version = sum(p._version for p in self.net.parameters())
        last = self._last
        if (
            last is not None
            and last[0] == version
            and np.array_equal(last[1], obs)
            and np.array_equal(last[2], actions)
        ):
            return last[3]
        logits = self.net.lean(torch.as_tensor(obs), one_hot(actions))
        if remember:  # copies: a caller's arrays (a rollout buffer) are refilled later
            self._last = (version, obs.copy(), actions.copy(), logits)
        return logits
