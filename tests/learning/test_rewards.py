"""D, H, the raw-then-predicted switch and the reward sum, on real game data."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from stable_baselines3.common.vec_env import DummyVecEnv

from study.game.feedback import CreditWindow
from study.game.match import MatchConfig, play_match
from study.game.players import RandomPlayer
from study.game.pong import observation
from study.learning.adversarial import LearnedRewardVecEnv, combine_rewards
from study.learning.data import decision_pairs, window_action
from study.learning.discriminator import DiscConfig, DiscriminatorTrainer
from study.learning.env import EnvConfig, PongEnv, make_vec_env
from study.learning.human_reward import HumanReward, HumanRewardConfig
from study.learning.simulated import EvaluatorConfig, SimulatedEvaluator

NOW = (0, 0)  # an evaluator that presses at once, and a credit window on the press's own state


def test_window_action_cancels_taps_and_keeps_serves():
    assert window_action(np.array([0, 1, 0, 0])) == 1
    assert window_action(np.array([2, 3, 2, 3])) == 0
    assert window_action(np.array([3, 3, 0, 3])) == 3
    assert window_action(np.array([2, 0, 2, 0])) == 2


def test_decision_pairs_one_per_window(s1_demos):
    states, actions = decision_pairs(s1_demos, 4)
    assert len(states) <= len(s1_demos.states) // 4 and len(states) >= len(s1_demos.states) // 4 - 2
    np.testing.assert_array_equal(states[0], s1_demos.states[0])
    assert set(np.unique(actions)) <= {0, 1, 2, 3}


def test_discriminator_tells_demonstrated_from_random_pairs(s1_demos):
    states, actions = decision_pairs(s1_demos, 4)
    rnd = play_match(RandomPlayer(1), RandomPlayer(2), config=MatchConfig(points=2, seed=1, max_frames=3000))
    r_states, r_actions = rnd.state_left[::4], rnd.action_left[::4].astype(int)
    half = len(states) // 2
    config = DiscConfig(seed=0, batch_size=64)  # small batches: the same accuracy in a tenth of the time
    disc = DiscriminatorTrainer(observation(states[:half]), actions[:half], config)
    before = disc.probability(observation(states[half:]), actions[half:]).mean()
    for _ in range(8):
        disc.update(observation(r_states[: len(r_states) // 2]), r_actions[: len(r_states) // 2], steps=20)
    p_demo = disc.probability(observation(states[half:]), actions[half:])
    p_rand = disc.probability(observation(r_states[len(r_states) // 2 :]), r_actions[len(r_states) // 2 :])
    accuracy = 0.5 * ((p_demo > 0.5).mean() + (p_rand < 0.5).mean())
    assert accuracy > 0.75, (accuracy, before)
    # reward = -log(1 - D): larger for demonstrated pairs
    r_demo = disc.reward(observation(states[half:]), actions[half:])
    np.testing.assert_allclose(r_demo, -np.log(1 - p_demo), rtol=1e-4, atol=1e-5)
    assert r_demo.mean() > disc.reward(observation(r_states), r_actions).mean()


def _known_feedback(states: np.ndarray) -> np.ndarray:
    """+0.1 when the paddle is within 20 px of the ball, else -0.1."""
    return np.where(np.abs(states[:, 1] - states[:, 4]) < 20, 0.1, -0.1).astype(np.float32)


@pytest.mark.slow
def test_human_reward_fits_a_known_feedback_function(s1_demos):
    states = s1_demos.states[s1_demos.states[:, 6] > 0]
    rng = np.random.default_rng(0)
    states = states[rng.permutation(len(states))]
    train, test = states[:2000], states[2000:3000]
    human = HumanReward(HumanRewardConfig(threshold=200, seed=0, steps_per_fit=100, lr=3e-3))
    human.add_states(train, _known_feedback(train))
    for _ in range(20):
        human.fit()
    truth = _known_feedback(test)
    pred = human.predict(observation(test))
    mse = float(((pred - truth) ** 2).mean())
    assert mse < 0.35 * float(truth.var()), (mse, truth.var())
    assert (np.sign(pred) == np.sign(truth)).mean() > 0.85


def test_switch_from_raw_feedback_to_prediction_at_the_threshold(s1_demos):
    states = s1_demos.states[:10]
    human = HumanReward(HumanRewardConfig(threshold=5, seed=0))
    raw = np.array([0.1, 0, -0.1, 0, 0, 0, 0, 0, 0, 0], np.float32)
    human.add_states(states[:4], _known_feedback(states[:4]))
    human.fit()
    assert not human.predicting
    inputs = observation(states)
    np.testing.assert_array_equal(human.reward(inputs, raw), raw)
    human.add_states(states[4:5], _known_feedback(states[4:5]))
    assert not human.predicting  # threshold reached but H not yet refitted
    human.fit()
    assert human.predicting
    np.testing.assert_allclose(human.reward(inputs, raw), human.predict(inputs))


def test_learned_reward_is_disc_plus_human_and_keeps_game_reward(s1_demos):
    states, actions = decision_pairs(s1_demos, 1)
    disc = DiscriminatorTrainer(observation(states), actions, DiscConfig(seed=0))
    venv = DummyVecEnv([lambda: PongEnv(EnvConfig(points=1, frame_skip=1, max_frames=2000), seed=5)])
    source = SimulatedEvaluator(EvaluatorConfig(strategy="s1", rate=1.0, seed=0, delay_frames=NOW))
    human = HumanReward(HumanRewardConfig(threshold=10_000))
    env = LearnedRewardVecEnv(
        venv, discriminator=disc, human=human, sources=[source], credit=CreditWindow(*NOW)
    )
    obs = env.reset()
    env.start_rollout()
    rng = np.random.default_rng(0)
    expected_disc, pressed, after, game = [], [], [], []
    for _ in range(300):
        a = rng.integers(0, 4, size=1)
        expected_disc.append(disc.reward(obs, a)[0])
        before = env.labels_given
        obs, placeholder, dones, infos = env.step(a)
        assert np.isnan(placeholder).all()  # a learner that never asks for the rollout's rewards fails
        pressed.append(env.labels_given > before)
        after.append(infos[0].get("terminal_observation", obs[0]) if dones[0] else obs[0])
        game.append(infos[0]["game_reward"])
    reward = env.rollout_rewards()[:, 0]
    human_reward = env.last_rollout["human"][:, 0]
    given = int(np.sum(pressed))
    # a press with no delay credits its own step, at full weight: that step's r_h is its +-0.1
    np.testing.assert_allclose(np.abs(human_reward[pressed]), 0.1)
    assert not human_reward[~np.asarray(pressed)].any()
    np.testing.assert_allclose(reward, combine_rewards(np.float32(expected_disc), human_reward), rtol=1e-6)
    assert given > 50 and len(human) == given and env.labels_given == given
    np.testing.assert_array_equal(human.inputs, np.stack(after)[pressed])  # samples [s', r_h]
    np.testing.assert_allclose(np.abs(human.values), 0.1)
    assert sum(game) != 0  # the game's reward is kept beside the learned one
    assert env.reward_diagnostics()["human_weight"] == 1.0
    venv.close()


def test_simulated_evaluator_agrees_with_its_strategy_and_is_simulated():
    ev = SimulatedEvaluator(EvaluatorConfig(strategy="s1", rate=1.0, seed=0, delay_frames=NOW))
    assert ev.simulated
    state = np.array([60.0, 120.0, -1.0, 0.0, 60.0, 80.0, 1.0], np.float32)  # ball well below, approaching
    assert ev.judge(state, 3) == 0.1  # DOWN follows the ball
    assert ev.judge(state, 2) == -0.1
    waiting = np.array([80.0, 80.0, 0.0, 0.0, 60.0, 80.0, 0.0], np.float32)
    assert ev.poll(0, waiting, 1) is None
    flips = SimulatedEvaluator(
        EvaluatorConfig(strategy="s1", rate=1.0, mistake_rate=1.0, seed=0, delay_frames=NOW)
    )
    assert flips.poll(0, state, 3) == -0.1
    capped = SimulatedEvaluator(EvaluatorConfig(strategy="s1", rate=1.0, budget=2, seed=0, delay_frames=NOW))
    assert [capped.poll(i, state, 3) for i in range(4)] == [0.1, 0.1, None, None]


def test_bc_anchor_fades_out_over_its_share_of_training():
    from study.learning.gailhf import Anchor

    pairs = (np.zeros((4, 9), np.float32), np.zeros(4, np.int64))
    anchor = Anchor(pairs, steps=10, lr=1e-3, until=0.5, total=1000, batch_size=4, seed=0)
    assert [anchor.steps_at(t) for t in (0, 250, 499, 500, 900)] == [10, 5, 0, 0, 0]
    never = Anchor(pairs, steps=10, lr=1e-3, until=float("inf"), total=1000, batch_size=4, seed=0)
    assert never.steps_at(900) == 10


def test_both_behaviour_cloning_loops_take_the_one_bc_step(monkeypatch, s1_demos):
    import torch
    from stable_baselines3 import PPO

    import study.learning.gailhf as gailhf
    import study.learning.train as train_module
    from study.learning.adversarial import bc_step
    from study.learning.gailhf import Anchor

    venv = make_vec_env(EnvConfig(points=1), n_envs=1, seed=0, subproc=False)
    model = PPO("MlpPolicy", venv, seed=0, device="cpu", n_steps=64, batch_size=32)
    states, actions = decision_pairs(s1_demos, 4)
    obs = observation(states)
    o, a = torch.as_tensor(obs[:64]), torch.as_tensor(actions[:64])
    # one step: returns the batch's NLL before the step, and lowers it
    opt = torch.optim.Adam(model.policy.parameters(), lr=1e-3)
    before = -model.policy.evaluate_actions(o, a)[1].mean().item()
    assert abs(bc_step(model.policy, opt, o, a) - before) < 1e-6
    assert -model.policy.evaluate_actions(o, a)[1].mean().item() < before

    calls = []

    def counted(*args):
        calls.append(len(args[2]))
        return bc_step(*args)

    monkeypatch.setattr(train_module, "bc_step", counted)
    monkeypatch.setattr(gailhf, "bc_step", counted)
    train_module.behaviour_clone(model, obs, actions, epochs=2, batch_size=100, lr=1e-3, seed=0)
    assert len(calls) == 2 * -(-len(obs) // 100) and sum(calls) == 2 * len(obs)
    calls.clear()
    anchor = Anchor((obs, actions), steps=3, lr=1e-3, until=float("inf"), total=0, batch_size=16, seed=0)
    assert anchor.step(model.policy, 0) == 3
    assert calls == [16, 16, 16]
    venv.close()


def test_a_spent_evaluator_stops_judging(monkeypatch):
    state = np.array([60.0, 120.0, -1.0, 0.0, 60.0, 80.0, 1.0], np.float32)
    capped = SimulatedEvaluator(EvaluatorConfig(strategy="s1", rate=1.0, budget=2, seed=0, delay_frames=NOW))
    judged = []
    real = capped.judge
    monkeypatch.setattr(capped, "judge", lambda s, a: judged.append(a) or real(s, a))
    assert [capped.poll(i, state, 3) for i in range(5)] == [0.1, 0.1, None, None, None]
    assert len(judged) == 2  # once the budget is spent, frames are no longer judged


def test_recorded_demonstrators_keep_the_given_skill(monkeypatch):
    import study.game.players as players
    import study.learning.simulated as simulated
    from study.game.players import ScriptedConfig

    seen = []
    real = players.SCRIPTED["s2"]

    class Seen(real):
        def __init__(self, cfg):
            seen.append(cfg)
            super().__init__(cfg)

    monkeypatch.setitem(players.SCRIPTED, "s2", Seen)
    skill = ScriptedConfig(reaction_frames=7, noise=0.2, aim_sd=5.0, serve_frames=11, seed=99)
    simulated.record_demonstrations("s2", rounds=2, seed=1, player_config=skill, points=1, max_frames=200)
    assert seen == [dataclasses.replace(skill, seed=1100), dataclasses.replace(skill, seed=1101)]


def test_the_human_reward_rule_never_falls_back_to_gail_silently():
    from study.learning.config import TrainConfig
    from study.learning.data import Feedback
    from study.learning.train import human_reward_rule

    def labels(n: int) -> Feedback:
        return Feedback(np.zeros((n, 7), np.float32), np.full(n, 0.1, np.float32))

    assert human_reward_rule(TrainConfig(method="gail"), labels(3)) is None
    stored = TrainConfig(method="gailhf", feedback_strategy=None)
    assert human_reward_rule(stored, labels(200)).startswith("H(s') fitted on 200 stored labels")
    with pytest.raises(ValueError, match="needs 200 labels for H.s'. and these data hold 199"):
        human_reward_rule(stored, labels(199))
    with pytest.raises(ValueError, match="hold 0: raw feedback applies only live"):
        human_reward_rule(stored, None)
    live = TrainConfig(method="gailhf", feedback_strategy="s1", teacher="skill")
    rule = human_reward_rule(live, labels(12))
    assert "raw feedback of the simulated evaluator (skill) with 12 stored labels" in rule


def test_discriminator_reward_forms_are_softplus_or_the_logit_itself(s1_demos):
    """GAIL's -log(1 - D) = softplus(l) by default; log D - log(1 - D) = l, zero where D = 0.5, opt-in."""
    import torch

    states, actions = decision_pairs(s1_demos, 4)
    obs = observation(states)
    gail = DiscriminatorTrainer(obs, actions, DiscConfig(seed=0))
    airl = DiscriminatorTrainer(obs, actions, DiscConfig(seed=0, reward="logit"))
    logit = gail._logit(obs[:50], actions[:50]).detach()
    np.testing.assert_allclose(airl.reward(obs[:50], actions[:50]), logit.numpy(), rtol=1e-6)
    softplus = torch.nn.functional.softplus(logit).numpy()
    np.testing.assert_allclose(gail.reward(obs[:50], actions[:50]), softplus)
    p = gail.probability(obs[:50], actions[:50])
    np.testing.assert_allclose(airl.reward(obs[:50], actions[:50]), np.log(p) - np.log1p(-p), atol=1e-5)
    with pytest.raises(ValueError, match="reward='log' must be one of softplus, logit"):
        DiscConfig(reward="log")
