"""PongGame's own stepping and resets against PettingZoo's: same frames, same emulator state."""

import time
import warnings

import numpy as np
import pytest

from study.game.pong import (
    AGENT_OF_SIDE,
    SCREEN_WIDTH,
    PongGame,
    _raw_coordinates,
    ego_state,
    rom_folder,
)


def _pettingzoo(seed: int, render: bool = False):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        from pettingzoo.atari import pong_v3

        env = pong_v3.parallel_env(
            obs_type="ram",
            auto_rom_install_path=rom_folder(),
            max_cycles=10**9,
            render_mode="rgb_array" if render else None,
        ).unwrapped
    env.reset(seed=seed)
    return env


def _system_state(ale) -> bytes:
    """The whole emulator, random state included, as bytes."""
    ref = ale.cloneSystemState()
    try:
        return ale.encodeState(ref).tobytes()
    finally:
        ale.deleteState(ref)


def _reference_state(ram, prev_ram, side) -> np.ndarray:
    """The ego state as the adapter computed it before its lean path (issue 14), kept verbatim."""

    def coords(r):
        in_play = int(r[54]) != 0
        bx = float(r[49]) - 49 + 1.0 if in_play else 80.0
        by = float(r[54]) - 14 - 34 + 2.0 if in_play else 80.0
        return bx, by, float(r[50]) - 14 - 34 + 8.0, float(r[51]) - 13 - 34 + 8.0, in_play

    bx, by, ly, ry, in_play = coords(ram)
    dx = dy = 0.0
    if prev_ram is not None and in_play:
        pbx, pby, _, _, prev_in_play = coords(prev_ram)
        if prev_in_play:
            dx, dy = bx - pbx, by - pby
    s = np.array([bx, by, dx, dy, ly, ry, float(in_play)], dtype=np.float32)
    if side == "right":
        m = s.copy()
        m[0], m[2], m[4], m[5] = SCREEN_WIDTH - s[0], -s[2], s[5], s[4]
        return m
    return s


@pytest.mark.slow
def test_a_whole_game_steps_as_pettingzoo_steps_it():
    """RAM, rewards (serve penalties too), scores and the game's end, frame by frame."""
    game, env = PongGame(seed=4), _pettingzoo(4)
    for _ in range(500):  # a game under way, then a new one
        game.step(2, 1)
    game.reset()
    obs, _ = env.reset(seed=4)
    assert game.ram.tobytes() == obs[AGENT_OF_SIDE["right"]].tobytes()
    rng = np.random.default_rng(0)
    prev = None
    frames = penalties = 0
    # FIRE is rare, so a server now and then waits past the serve limit and is penalised
    for left, right in rng.choice(4, size=(30_000, 2), p=[0.4, 0.02, 0.29, 0.29]):
        result = game.step(left, right)
        obs, rewards, terms, _, _ = env.step(
            {AGENT_OF_SIDE["left"]: int(left), AGENT_OF_SIDE["right"]: int(right)}
        )
        ram = obs[AGENT_OF_SIDE["right"]]
        frames += 1
        assert game.ram.tobytes() == ram.tobytes(), frames
        assert (result.reward_left, result.reward_right) == (
            rewards[AGENT_OF_SIDE["left"]],
            rewards[AGENT_OF_SIDE["right"]],
        )
        assert (result.score_left, result.score_right) == game.scores == (ram[13], ram[14])
        assert result.game_over == any(terms.values())
        assert game.in_play == (ram[54] != 0)
        for side in ("left", "right"):
            assert game.state(side).tobytes() == _reference_state(ram, prev, side).tobytes()
            assert game.state(side).tobytes() == ego_state(ram, prev, side).tobytes()
        penalties += (result.reward_left, result.reward_right) in ((0, -1), (-1, 0))
        prev = ram
        if result.game_over:
            break
    assert result.game_over and max(game.scores) == 21, (frames, game.scores)
    assert penalties > 0  # the serve-timer penalties came through as rewards
    game.close()


def test_raw_coordinates_are_the_reference_formula():
    ram = np.zeros(128, dtype=np.uint8)
    ram[[49, 50, 51, 54]] = (100, 120, 90, 0)
    assert _raw_coordinates(ram) == (80.0, 80.0, 120 - 40.0, 90 - 39.0, False)
    ram[54] = 77
    assert _raw_coordinates(ram) == (100 - 48.0, 77 - 46.0, 80.0, 51.0, True)


def test_reset_restores_the_seeded_emulator_without_reloading_the_rom():
    game = PongGame(seed=5)
    game.reset()
    rng = np.random.default_rng(1)
    for left, right in rng.integers(0, 4, (3000, 2)):
        game.step(left, right)
    start = time.perf_counter()
    for _ in range(30):
        game.reset(5)
    per_reset = (time.perf_counter() - start) / 30
    start = time.perf_counter()
    PongGame(seed=5).close()  # what a reset that reloaded the ROM would cost, on this machine now
    load = time.perf_counter() - start
    # a restore takes well under 1 ms, a ROM load about 0.1 s: a factor of 100 on any machine
    assert per_reset < load / 5, f"a reset took {per_reset * 1e3:.1f} ms, a ROM load {load * 1e3:.1f}"
    assert _system_state(game.env.ale) == _system_state(_pettingzoo(5).ale)
    assert game.frame == 0 and game.prev_ram is None and game.scores == (0, 0)
    game.close()


def test_another_seed_reloads_and_reset_returns_to_the_games_own_seed():
    game = PongGame(seed=5)
    game.reset(seed=8)
    assert _system_state(game.env.ale) == _system_state(_pettingzoo(8).ale)
    for _ in range(50):
        game.step(1, 1)
    game.reset()
    assert _system_state(game.env.ale) == _system_state(_pettingzoo(5).ale)
    game.close()


def test_every_game_from_a_seed_replays_the_same_frames():
    game = PongGame(seed=2)
    actions = np.random.default_rng(3).integers(0, 4, (1500, 2))

    def play() -> bytes:
        game.reset()
        rams = []
        for left, right in actions:
            game.step(left, right)
            rams.append(game.ram.tobytes())
        return b"".join(rams)

    first, second = play(), play()
    assert first == second
    other = PongGame(seed=12345)  # Pong ignores the emulator's seed (no sticky actions)
    other.reset()
    assert b"".join(other.step(a, b) and other.ram.tobytes() for a, b in actions) == first
    game.close()
    other.close()


def test_the_screen_after_a_reset_is_the_fresh_games():
    game, env = PongGame(seed=3, render=True), _pettingzoo(3, render=True)
    game.reset()
    for _ in range(200):
        game.step(1, 2)
    game.reset()
    np.testing.assert_array_equal(game.rgb(), env.ale.getScreenRGB())
    game.step(0, 0)
    env.step({"first_0": 0, "second_0": 0})
    np.testing.assert_array_equal(game.rgb(), env.ale.getScreenRGB())
    game.close()


@pytest.mark.parametrize("seed", [-1, 2**31, 1.5])
def test_a_bad_seed_is_refused_with_a_clear_message(seed):
    with pytest.raises((ValueError, TypeError), match="seed"):
        PongGame(seed=0).reset(seed)
