"""Atari preprocessing: 84x84x4 uint8 stacks, clipped vs real rewards, life loss vs game over."""

from __future__ import annotations

import numpy as np
import pytest

from seeklib.envs import make_env
from seeklib.envs.atari import atari_game, fire_action_index, make_atari, make_atari_vector


@pytest.mark.parametrize("train", [True, False])
def test_preprocessing_yields_84x84x4_uint8(train):
    env = make_env("BreakoutNoFrameskip-v4", train=train, seed=0)
    obs, info = env.reset(seed=0)
    assert env.observation_space.shape == (4, 84, 84) and env.observation_space.dtype == np.uint8
    assert obs.shape == (4, 84, 84) and obs.dtype == np.uint8
    assert env.observation_space.contains(obs)
    assert info["lives"] == 5
    prev = obs
    for _ in range(20):
        obs, r, te, tr, info = env.step(env.action_space.sample())
        assert obs.shape == (4, 84, 84) and obs.dtype == np.uint8
        np.testing.assert_array_equal(obs[:3], prev[1:])  # a stack: newest frame last
        prev = obs
        if te or tr:
            break
    env.close()


def test_train_variant_ends_episodes_at_life_loss_and_clips_rewards():
    env = make_atari("BreakoutNoFrameskip-v4", train=True)
    env.reset(seed=1)
    rng = np.random.default_rng(0)
    lives_at_end, raw_rewards, rewards = [], [], []
    for _ in range(3000):
        obs, r, te, tr, info = env.step(int(rng.integers(env.action_space.n)))
        rewards.append(r)
        raw_rewards.append(info["raw_reward"])
        if te or tr:
            lives_at_end.append(info["lives"])
            if info["game_over"]:
                break
            obs, info = env.reset()  # soft reset: the same game continues
    assert lives_at_end[:4] == [4, 3, 2, 1]  # each lost life ended a training episode
    assert set(np.unique(rewards)) <= {0.0, 1.0}
    assert np.sign(raw_rewards).tolist() == rewards
    env.close()


def test_eval_variant_plays_the_whole_game_and_reports_the_real_score():
    env = make_atari("BreakoutNoFrameskip-v4", train=False)
    env.reset(seed=2)
    rng = np.random.default_rng(1)
    total, lives_seen = 0.0, set()
    for _ in range(5000):
        obs, r, te, tr, info = env.step(int(rng.integers(env.action_space.n)))
        total += r
        lives_seen.add(info["lives"])
        if te or tr:
            break
    assert te and info["lives"] == 0 and {4, 3, 2, 1} <= lives_seen  # one episode spans every life
    env.close()


def test_vector_env_and_names():
    assert atari_game("PongNoFrameskip-v4") == ("pong", 0.0)
    venv = make_atari_vector("PongNoFrameskip-v4", 2, train=True)
    obs, info = venv.reset(seed=0)
    assert obs.shape == (2, 4, 84, 84) and obs.dtype == np.uint8
    assert fire_action_index(venv) == 1
    venv.close()
    with pytest.raises(ValueError, match="unknown environment"):
        make_env("PongNoFrameskp-v4", train=True)
    with pytest.raises(ValueError, match="valid: render_mode"):
        make_atari("PongNoFrameskip-v4", train=True, frame_skip=3)


@pytest.mark.filterwarnings("error")  # check_env only warns about most problems: each warning fails the test
@pytest.mark.parametrize("train", [True, False])
def test_gymnasium_check_env_and_seeding(train):
    from gymnasium.utils.env_checker import check_env

    env = make_atari("PongNoFrameskip-v4", train=train)
    check_env(env, skip_render_check=True)
    a, _ = env.reset(seed=3)
    b, _ = env.reset(seed=3)
    np.testing.assert_array_equal(a, b)
    env.close()
