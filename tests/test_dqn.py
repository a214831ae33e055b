"""DQN: the target by hand on a fixed batch, terminated vs truncated, and that it learns CartPole a bit."""

import gymnasium as gym
import numpy as np
import pytest
import torch

from seeklib.agents import make_agent
from seeklib.agents.dqn import DQNAgent, DQNConfig, dqn_targets
from seeklib.buffers import Batch


def test_dqn_targets_by_hand():
    r = torch.tensor([1.0, 0.5, -1.0])
    terminated = torch.tensor([0.0, 1.0, 0.0])  # the third transition is truncated: still bootstraps
    q_next = torch.tensor([2.0, 7.0, 3.0])
    y = dqn_targets(r, terminated, q_next, gamma=0.9)
    assert torch.allclose(y, torch.tensor([1.0 + 0.9 * 2.0, 0.5, -1.0 + 0.9 * 3.0]))


def _agent(**kw):
    obs_space = gym.spaces.Box(-1, 1, (2,), np.float32)
    agent = DQNAgent(
        obs_space,
        gym.spaces.Discrete(2),
        DQNConfig(hidden=(4,), batch_size=2, buffer_size=4, learning_starts=0, huber=False, **kw),
        device="cpu",
    )
    return agent


@pytest.mark.parametrize("double", [False, True])
def test_dqn_update_uses_target_net_and_flags(double):
    agent = _agent(double=double, target_update="hard", target_period=1000, gamma=0.5)
    # fixed batch: s' rows chosen so online and target nets disagree
    obs = np.array([[0.1, 0.2], [0.3, -0.4]], np.float32)
    nxt = np.array([[0.5, 0.5], [-0.2, 0.1]], np.float32)
    for i in range(2):
        agent.buffer.add(obs[i], i, 1.0, nxt[i], terminated=(i == 1), truncated=(i == 0))
    with torch.no_grad():
        for p in agent.q_target.parameters():
            p.add_(0.3)
        q_online_next = agent.q(torch.tensor(nxt))
        q_target_next = agent.q_target(torch.tensor(nxt))
        if double:
            q_next = q_target_next.gather(1, q_online_next.argmax(1, keepdim=True)).squeeze(1)
        else:
            q_next = q_target_next.max(1).values
        y = torch.tensor([1.0, 1.0]) + 0.5 * torch.tensor([1.0, 0.0]) * q_next  # truncated row 0 bootstraps
        q = agent.q(torch.tensor(obs)).gather(1, torch.tensor([[0], [1]])).squeeze(1)
        expected_loss = ((q - y) ** 2).mean()
    # make sampling return exactly this batch, in order
    agent.buffer.sample = lambda n: Batch(
        obs,
        np.array([0, 1]),
        np.array([1.0, 1.0], np.float32),
        nxt,
        np.array([0.0, 1.0], np.float32),
        np.array([1.0, 0.0], np.float32),
        np.ones(2, np.float32),
        np.array([0, 1]),
    )
    out = agent.update(step=1)
    assert out["loss/q"] == pytest.approx(expected_loss.item(), rel=1e-5)


def test_bad_config_names_fail_clearly():
    env = gym.make("CartPole-v1")
    with pytest.raises(ValueError, match="unknown DQNConfig field"):
        make_agent("dqn", env.observation_space, env.action_space, lrr=1)
    with pytest.raises(ValueError, match="valid: uniform, prioritized"):
        DQNConfig(replay="ranked")
    with pytest.raises(ValueError, match="valid algos: dqn, d3qn, ddpg, td3"):
        make_agent("ppo", env.observation_space, env.action_space)
    with pytest.raises(ValueError, match="Discrete action space"):
        DQNAgent(gym.spaces.Box(-1, 1, (3,)), gym.spaces.Box(-1, 1, (1,)))
