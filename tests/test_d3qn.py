"""D3QN's equations against hand-computed values, and the agent protocol end to end on a real game."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest
import torch

from seeklib.agents.d3qn import (
    D3QNAgent,
    D3QNConfig,
    double_dqn_targets,
    epsilon_at,
    train_d3qn,
    weighted_huber,
)
from seeklib.nets.atari import DuelingQNetwork, dueling_aggregate

OBS = gym.spaces.Box(0, 255, (4, 84, 84), np.uint8)


def test_dueling_aggregation_hand_computed():
    # V = 2, A = (1, 2, 6): mean A = 3, Q = 2 + (1-3, 2-3, 6-3) = (0, 1, 5)
    # V = -1, A = (0, 0, 3): mean 1, Q = (-2, -2, 1)
    value = torch.tensor([[2.0], [-1.0]])
    adv = torch.tensor([[1.0, 2.0, 6.0], [0.0, 0.0, 3.0]])
    torch.testing.assert_close(dueling_aggregate(value, adv), torch.tensor([[0.0, 1.0, 5.0], [-2.0, -2.0, 1.0]]))
    # Q's mean over actions equals V: the advantage carries only the differences
    net = DuelingQNetwork(6)
    x = torch.randint(0, 256, (3, 4, 84, 84), dtype=torch.uint8)
    q = net(x)
    v = net.value(net.torso(x))
    torch.testing.assert_close(q.mean(dim=1, keepdim=True), v, atol=1e-5, rtol=1e-5)
    assert q.shape == (3, 6)


def test_double_dqn_target_terminal_and_truncated_hand_computed():
    """Batch of 3, gamma = 0.9, 2 actions.

    online Q(s')  = [[1, 3], [4, 2], [0, 5]]  -> a* = 1, 0, 1
    target Q'(s') = [[10, 20], [30, 40], [50, 60]] -> Q'(s', a*) = 20, 30, 60
    row 0: ordinary        y = 1 + 0.9 * 20 = 19
    row 1: terminated      y = -1 (no bootstrap)
    row 2: truncated only  y = 0.5 + 0.9 * 60 = 54.5 (a time limit is not terminal: it still bootstraps)
    Plain DQN (max of the target) on row 0: 1 + 0.9 * 20 = 19; on row 1 of a non-terminal copy: 0.9 * 40 = 36.
    """
    r = torch.tensor([1.0, -1.0, 0.5])
    terminated = torch.tensor([0.0, 1.0, 0.0])  # row 2 is truncated: terminated stays 0
    disc = torch.full((3,), 0.9)
    q_online = torch.tensor([[1.0, 3.0], [4.0, 2.0], [0.0, 5.0]])
    q_target = torch.tensor([[10.0, 20.0], [30.0, 40.0], [50.0, 60.0]])
    y = double_dqn_targets(r, terminated, disc, q_online, q_target, double=True)
    torch.testing.assert_close(y, torch.tensor([19.0, -1.0, 54.5]))
    y_plain = double_dqn_targets(torch.zeros(3), torch.zeros(3), disc, q_online, q_target, double=False)
    torch.testing.assert_close(y_plain, torch.tensor([18.0, 36.0, 54.0]))
    # n-step: discount gamma^m with m = 3 -> 0.729
    y3 = double_dqn_targets(torch.tensor([2.0]), torch.tensor([0.0]), torch.tensor([0.729]), q_online[:1], q_target[:1])
    torch.testing.assert_close(y3, torch.tensor([2.0 + 0.729 * 20.0]))


def test_weighted_huber_hand_computed():
    # errors 0.5 and 3: Huber = 0.5 * 0.25 = 0.125 and 3 - 0.5 = 2.5; weights 1 and 0.2 -> (0.125 + 0.5) / 2
    q, y, w = torch.tensor([0.5, 3.0]), torch.tensor([0.0, 0.0]), torch.tensor([1.0, 0.2])
    assert float(weighted_huber(q, y, w)) == pytest.approx(0.3125)


def test_epsilon_schedules():
    modern = D3QNConfig(eps_schedule="modern", eps_end=0.01, eps_decay_steps=100_000)
    assert epsilon_at(0, modern) == 1.0
    assert epsilon_at(50_000, modern) == pytest.approx(0.505)
    assert epsilon_at(10**7, modern) == pytest.approx(0.01)
    seed = D3QNConfig(eps_schedule="seed", eps_decay_steps=100_000)
    assert epsilon_at(49_999, seed) == 1.0  # seed 004: random for the first 50,000 steps
    assert epsilon_at(100_000, seed) == pytest.approx(0.55)
    assert epsilon_at(10**7, seed) == pytest.approx(0.1)  # never below 0.1
    with pytest.raises(ValueError, match="valid: modern, seed"):
        D3QNConfig(eps_schedule="fast")


def test_bad_spaces_fail_clearly():
    with pytest.raises(ValueError, match="Discrete action space"):
        D3QNAgent(OBS, gym.spaces.Box(-1, 1, (2,)))
    with pytest.raises(ValueError, match="uint8 frame stacks"):
        D3QNAgent(gym.spaces.Box(-1, 1, (4,)), gym.spaces.Discrete(2))


def test_learn_step_moves_q_toward_target_and_updates_priorities():
    cfg = D3QNConfig(buffer_size=2_000, batch_size=8, learning_starts=0, n_step=2, target_period=3, num_envs=1)
    agent = D3QNAgent(OBS, gym.spaces.Discrete(4), cfg, device="cpu", seed=0)
    rng = np.random.default_rng(0)
    obs = rng.integers(0, 256, (4, 84, 84), dtype=np.uint8)
    for t in range(60):
        nxt = np.concatenate([obs[1:], rng.integers(0, 256, (1, 84, 84), dtype=np.uint8)])
        agent.observe(obs, agent.act(obs), float(rng.integers(-1, 2)), nxt, t % 25 == 24, False)
        obs = nxt
    before = agent.replay.tree.total
    out = agent.learn()
    assert set(out) >= {"loss/q", "q/mean", "td/abs_mean", "epsilon"} and np.isfinite(out["loss/q"])
    assert agent.replay.tree.total != before  # PER priorities follow the new TD errors
    for _ in range(2):
        agent.learn()
    for p, pt in zip(agent.q.parameters(), agent.q_target.parameters()):
        torch.testing.assert_close(p, pt)  # hard copy after target_period = 3 updates


@pytest.mark.slow
def test_train_d3qn_writes_run_dir_and_resumes(tmp_path):
    kw = dict(
        num_envs=2,
        buffer_size=4_000,
        learning_starts=200,
        batch_size=8,
        eval_episodes=1,
        precision="fp32",
        progress=False,
        device="cpu",
    )
    out = train_d3qn("PongNoFrameskip-v4", 400, tmp_path, eval_every=400, **kw)
    assert out["step"] == 400 and out["agent"].updates > 0
    cfg = json.loads((tmp_path / "config.json").read_text())
    assert cfg["algo"] == "d3qn" and cfg["env_id"] == "PongNoFrameskip-v4"
    ev = (tmp_path / "eval.csv").read_text().splitlines()
    assert ev[0].startswith("step,eval_return_mean,eval_return_std") and len(ev) == 2
    assert "loss/q" in (tmp_path / "progress.csv").read_text().splitlines()[0]
    from seeklib.agents import load_agent

    agent = load_agent(tmp_path, device="cpu")
    assert isinstance(agent, D3QNAgent)
    action = agent.act(np.zeros((4, 84, 84), np.uint8), explore=False)
    assert 0 <= action < 6
    out2 = train_d3qn("PongNoFrameskip-v4", 600, tmp_path, eval_every=400, resume=True, **kw)
    assert out2["step"] == 600
    assert len((tmp_path / "eval.csv").read_text().splitlines()) == 3
