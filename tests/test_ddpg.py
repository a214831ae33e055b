"""DDPG (seed 003, eq. 1-5), a configuration of TD3Agent: target and both losses against hand-computed values,
protocol, checkpoints."""

import copy
import math

import gymnasium as gym
import numpy as np
import pytest
import torch
from torch import nn

from seeklib.agents.ddpg import DDPGAgent, DDPGConfig, ddpg_target
from seeklib.agents.td3 import TD3Agent
from seeklib.buffers import Batch

torch.set_num_threads(1)

OBS = gym.spaces.Box(-10.0, 10.0, (1,), np.float32)
ACT = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)


class LinCritic(nn.Module):
    """q(s, a) = ws * s + wa * a + b, with fixed numbers; the critic protocol: ``(1, B)`` and ``q1`` ``(B,)``."""

    def __init__(self, ws, wa, b):
        super().__init__()
        self.ws, self.wa, self.b = nn.Parameter(torch.tensor(ws)), nn.Parameter(torch.tensor(wa)), b

    def q1(self, obs, a):
        return self.ws * obs[:, 0] + self.wa * a[:, 0] + self.b

    def forward(self, obs, a):
        return self.q1(obs, a)[None]


class TanhActor(nn.Module):
    """mu(s) = tanh(k * s)."""

    def __init__(self, k):
        super().__init__()
        self.k = nn.Parameter(torch.tensor(k))

    def forward(self, obs):
        return torch.tanh(self.k * obs)


def fixed_agent(**cfg) -> DDPGAgent:
    agent = DDPGAgent(OBS, ACT, DDPGConfig(gamma=0.9, **cfg), device="cpu", seed=0)
    agent.critic, agent.critic_target = LinCritic(2.0, 3.0, 0.5), LinCritic(1.0, 1.0, 0.0)
    agent.actor, agent.actor_target = TanhActor(0.5), TanhActor(1.0)
    agent.build_optimizers()
    return agent


def fixed_batch(terminated=(0.0, 1.0), truncated=(0.0, 0.0)) -> Batch:
    t = lambda x: torch.tensor(x, dtype=torch.float32)  # noqa: E731
    return Batch(
        obs=t([[0.2], [-0.4]]),
        actions=t([[0.5], [-1.0]]),
        rewards=t([1.0, -0.5]),
        next_obs=t([[1.0], [0.6]]),
        terminated=t(terminated),
        truncated=t(truncated),
        weights=t([1.0, 1.0]),
        indices=torch.tensor([0, 1]),
    )


def critic_loss(agent: DDPGAgent, batch: Batch) -> dict[str, torch.Tensor]:
    """Eq. 2-4 as the agent computes them in ``learn``: ``y`` (B,), ``q`` (B,), ``loss``."""
    s_boot = batch.next_obs if agent.config.target_state == "next" else batch.obs
    y = agent.target(s_boot, batch.rewards, batch.terminated)
    loss, q = agent.critic_loss(batch.obs, batch.actions, y)
    return {"y": y, "q": q[0], "loss": loss}


def test_ddpg_is_td3_with_its_fixes_off():
    cfg = DDPGConfig()
    assert (cfg.n_critics, cfg.policy_delay, cfg.policy_noise) == (1, 1, 0.0)
    assert isinstance(DDPGAgent(OBS, ACT, device="cpu"), TD3Agent)


def test_target_and_critic_loss_match_hand_computation():
    out = critic_loss(fixed_agent(), fixed_batch())
    # y_0 = R + gamma * q'(s', mu'(s')) = 1 + 0.9 * (1.0 + tanh(1.0)); y_1 = R (terminated)
    y0, y1 = 1.0 + 0.9 * (1.0 + math.tanh(1.0)), -0.5
    q0, q1 = 2 * 0.2 + 3 * 0.5 + 0.5, 2 * -0.4 + 3 * -1.0 + 0.5  # eq. 2 on the stored actions
    assert out["y"].tolist() == pytest.approx([y0, y1], abs=1e-6)
    assert out["q"].tolist() == pytest.approx([q0, q1], abs=1e-6)
    assert out["loss"].item() == pytest.approx(((q0 - y0) ** 2 + (q1 - y1) ** 2) / 2, abs=1e-5)  # eq. 4


def test_truncation_keeps_the_bootstrap_termination_stops_it():
    agent = fixed_agent()
    y_trunc = critic_loss(agent, fixed_batch(terminated=(0.0, 0.0), truncated=(0.0, 1.0)))["y"]
    y1 = -0.5 + 0.9 * (0.6 + math.tanh(0.6))
    assert y_trunc[1].item() == pytest.approx(y1, abs=1e-6)
    assert critic_loss(agent, fixed_batch())["y"][1].item() == pytest.approx(-0.5)


def test_seed_form_of_eq3_bootstraps_from_s_t():
    y = critic_loss(fixed_agent(target_state="seed"), fixed_batch())["y"]
    assert y[0].item() == pytest.approx(1.0 + 0.9 * (0.2 + math.tanh(0.2)), abs=1e-6)


def test_reward_scale_multiplies_r_only():
    y = ddpg_target(torch.tensor([2.0]), torch.tensor([0.0]), torch.tensor([3.0]), 0.5, reward_scale=0.1)
    assert y.item() == pytest.approx(0.1 * 2.0 + 0.5 * 3.0)


def test_actor_loss_matches_hand_computation():
    agent = fixed_agent()
    loss = agent.actor_loss(fixed_batch().obs)
    mu = [math.tanh(0.5 * 0.2), math.tanh(0.5 * -0.4)]
    q = [2 * 0.2 + 3 * mu[0] + 0.5, 2 * -0.4 + 3 * mu[1] + 0.5]
    assert loss.item() == pytest.approx(-(q[0] + q[1]) / 2, abs=1e-6)  # eq. 5


def test_learn_steps_critic_then_actor_and_soft_updates_targets():
    agent = fixed_agent(optimizer="sgd", critic_lr=0.1, actor_lr=0.1, tau=0.25)
    batch = fixed_batch()
    old_ws, old_target_ws = agent.critic.ws.item(), agent.critic_target.ws.item()
    out = critic_loss(agent, batch)
    out["loss"].backward()
    grad_ws = agent.critic.ws.grad.item()
    agent.critic.zero_grad()
    agent.learn(batch)
    new_ws = old_ws - 0.1 * grad_ws
    assert agent.critic.ws.item() == pytest.approx(new_ws, abs=1e-6)
    assert agent.critic_target.ws.item() == pytest.approx(0.75 * old_target_ws + 0.25 * new_ws, abs=1e-6)
    # the actor's step: k <- k + lr * d/dk mean_B q(s, tanh(k s)) = k + lr * mean_B wa s (1 - tanh^2(k s)), with
    # the *updated* critic's wa (eq. 5 is minimised: the actor climbs q)
    wa, s = agent.critic.wa.item(), [0.2, -0.4]
    dq_dk = sum(wa * x * (1 - math.tanh(0.5 * x) ** 2) for x in s) / 2
    assert abs(dq_dk) > 0.05 and agent.actor.k.item() == pytest.approx(0.5 + 0.1 * dq_dk, abs=1e-6)
    assert agent.critic.ws.requires_grad


def test_lr_decays_x01_every_100_epochs():
    agent = DDPGAgent(OBS, ACT, DDPGConfig(epoch_updates=10), device="cpu")
    assert agent.current_lr() == (2e-3, 2e-3)
    agent.num_updates = 999
    assert agent.current_lr()[0] == pytest.approx(2e-3)
    agent.num_updates = 1000  # 100 epochs of 10 updates
    assert agent.current_lr()[0] == pytest.approx(2e-4)
    agent.num_updates = 2000
    assert agent.current_lr()[1] == pytest.approx(2e-5)


def test_actions_stay_in_the_env_box_and_roundtrip():
    box = gym.spaces.Box(-2.0, 2.0, (1,), np.float32)
    agent = DDPGAgent(gym.spaces.Box(-1, 1, (3,), np.float32), box, DDPGConfig(learning_starts=0), device="cpu")
    for _ in range(50):
        a = agent.act(np.zeros(3, np.float32), explore=True)
        assert a.shape == (1,) and -2.0 <= a[0] <= 2.0
    agent.num_steps = 10**6  # past the random phase: mu(s) + OU noise, clipped to the box
    for _ in range(50):
        a = agent.act(np.zeros(3, np.float32), explore=True)
        assert a.shape == (1,) and -2.0 <= a[0] <= 2.0
    assert abs(agent.act(np.zeros(3, np.float32), explore=False)[0]) < 2.0  # tanh mapped onto [-2, 2]


def test_dict_observations_use_the_seed_nets():
    obs_space = gym.spaces.Dict(
        {
            "image": gym.spaces.Box(0, 255, (12, 32, 32), np.uint8),
            "sensor": gym.spaces.Box(0.0, 10.0, (4,), np.float32),
        }
    )
    act = gym.spaces.Box(-1.0, 1.0, (3,), np.float32)
    agent = DDPGAgent(obs_space, act, DDPGConfig(batch_size=4, learning_starts=4), device="cpu")
    assert type(agent.actor.net).__name__ == "SeedActor"
    o = obs_space.sample()
    for _ in range(5):
        agent.observe(o, act.sample(), 0.0, o, False, False)
    info = agent.update(5)
    assert set(info) >= {"loss/critic", "loss/actor", "q/mean"}
    assert agent.act(o, explore=False).shape == (3,)


def test_checkpoint_roundtrip_gives_the_same_actions(tmp_path):
    from seeklib.checkpoint import load_checkpoint, save_checkpoint

    agent = DDPGAgent(gym.spaces.Box(-1, 1, (3,), np.float32), ACT, DDPGConfig(hidden=[16]), device="cpu", seed=3)
    save_checkpoint(tmp_path / "c.pt", agent.checkpoint())
    clone = DDPGAgent.from_checkpoint(load_checkpoint(tmp_path / "c.pt"), device="cpu")
    o = np.array([0.1, -0.2, 0.3], np.float32)
    assert np.allclose(agent.act(o, explore=False), clone.act(o, explore=False))
    assert clone.config.hidden == (16,) and clone.seed == 3 and isinstance(clone, DDPGAgent)


def test_bad_config_fails_clearly():
    with pytest.raises(ValueError, match="valid: adam, sgd, sgd_momentum"):
        DDPGAgent(OBS, ACT, DDPGConfig(optimizer="rmsprop"), device="cpu")
    with pytest.raises(ValueError, match="valid: gaussian, ou, ou_seed, none"):
        DDPGConfig(noise="pink").validate()
    with pytest.raises(ValueError, match="1-D Box action space"):
        DDPGAgent(OBS, gym.spaces.Discrete(3), device="cpu")
    with pytest.raises(ValueError, match="unknown DDPGConfig field"):
        DDPGConfig.from_dict({"lr": 1.0})


# ---- the actor's direction: the deterministic policy gradient, on MLP nets and a fixed batch -------------------
def _mlp_agent(**cfg) -> tuple[DDPGAgent, Batch]:
    obs_space = gym.spaces.Box(-1.0, 1.0, (3,), np.float32)
    cfg = DDPGConfig(hidden=[16, 16], gamma=0.9, lr_decay_epochs=0, **cfg)
    agent = DDPGAgent(obs_space, gym.spaces.Box(-2.0, 2.0, (2,), np.float32), cfg, device="cpu", seed=0)
    g = torch.Generator().manual_seed(0)
    b = 8
    batch = Batch(
        obs=torch.rand(b, 3, generator=g) * 2 - 1,
        actions=torch.rand(b, 2, generator=g) * 2 - 1,
        rewards=torch.randn(b, generator=g),
        next_obs=torch.rand(b, 3, generator=g) * 2 - 1,
        terminated=torch.zeros(b),
        truncated=torch.zeros(b),
        weights=torch.ones(b),
        indices=torch.arange(b),
    )
    return agent, batch


def _policy_gradient(critic, actor, obs) -> list[torch.Tensor]:
    """grad_theta mean_B q(s, mu_theta(s)), by autograd through the critic into the actor's parameters."""
    return list(torch.autograd.grad(critic.q1(obs, actor(obs)).mean(), list(actor.parameters())))


def test_actor_loss_gradient_is_minus_the_deterministic_policy_gradient():
    agent, batch = _mlp_agent()
    dpg = _policy_gradient(agent.critic, agent.actor, batch.obs)
    assert sum(float(g.abs().sum()) for g in dpg) > 1e-3
    agent.actor.zero_grad()
    agent.actor_loss(batch.obs).backward()
    for p, g in zip(agent.actor.parameters(), dpg):
        torch.testing.assert_close(p.grad, -g)


def test_actor_step_climbs_the_policy_gradient_of_the_updated_critic():
    """One ``learn``: with SGD the actor moves by exactly +lr x the policy gradient of the critic it follows (the
    one just updated), and mean q(s, mu(s)) under that critic goes up."""
    lr = 0.05
    agent, batch = _mlp_agent(optimizer="sgd", actor_lr=lr, critic_lr=0.01)
    actor_before = copy.deepcopy(agent.actor)
    critic_before = copy.deepcopy(agent.critic)
    agent.learn(batch)
    critic = agent.critic  # updated by the critic step; the actor step leaves it as it is
    assert any(not torch.equal(p, q) for p, q in zip(critic.parameters(), critic_before.parameters()))
    dpg = _policy_gradient(critic, actor_before, batch.obs)
    for new, old, g in zip(agent.actor.parameters(), actor_before.parameters(), dpg):
        torch.testing.assert_close(new, old + lr * g, rtol=1e-5, atol=1e-7)
    with torch.no_grad():
        q_old = critic.q1(batch.obs, actor_before(batch.obs)).mean()
        q_new = critic.q1(batch.obs, agent.actor(batch.obs)).mean()
    assert q_new > q_old


def test_checkpoint_of_the_former_ddpg_agent_fails_with_a_clear_message():
    """Before DDPG became a TD3Agent configuration its nets were laid out differently (and it counted no actor
    updates): such a checkpoint must not half-load; it names the change."""
    from seeklib.checkpoint import CheckpointError

    agent = DDPGAgent(OBS, ACT, DDPGConfig(hidden=[4]), device="cpu", seed=2)
    payload = agent.checkpoint()
    payload["state"].pop("num_actor_updates")  # the former format had no actor-update counter
    with pytest.raises(CheckpointError, match="laid out differently"):
        DDPGAgent.from_checkpoint(payload, device="cpu")


# ---- the wiring of seed 003's options inside the shared agent -------------------------------------------------
def test_ou_exploration_is_mu_plus_the_bound_times_an_ou_process_reset_each_episode():
    from seeklib.noise import OrnsteinUhlenbeckNoise

    box = gym.spaces.Box(-2.0, 2.0, (2,), np.float32)
    cfg = DDPGConfig(hidden=[8], learning_starts=0, noise="ou", noise_sigma=0.3, ou_theta=0.5, ou_dt=0.1)
    agent = DDPGAgent(gym.spaces.Box(-1, 1, (3,), np.float32), box, cfg, device="cpu", seed=7)
    ref = OrnsteinUhlenbeckNoise(2, theta=0.5, sigma=0.3, dt=0.1, form="standard")
    ref.rng.bit_generator.state = agent.noise.rng.bit_generator.state  # the same draws: this tests the wiring
    o = np.array([0.1, -0.2, 0.3], np.float32)
    mu = agent.act(o, explore=False)
    for _episode in range(2):
        for _ in range(5):
            want = np.clip(mu + 2.0 * ref.sample(), -2.0, 2.0)  # the bound (half-width) is 2
            np.testing.assert_allclose(agent.act(o, explore=True), want, rtol=1e-6, atol=1e-6)
        agent.on_episode_end()
        ref.reset()
    seed_form = DDPGAgent(gym.spaces.Box(-1, 1, (3,), np.float32), box, DDPGConfig(hidden=[8], noise="ou_seed"))
    assert seed_form.noise.form == "seed"
    quiet = DDPGAgent(gym.spaces.Box(-1, 1, (3,), np.float32), box,
                      DDPGConfig(hidden=[8], learning_starts=0, noise="none"), device="cpu")  # fmt: skip
    assert np.array_equal(quiet.act(o, explore=True), quiet.act(o, explore=False))


def test_reward_scale_enters_the_agents_target():
    y = critic_loss(fixed_agent(reward_scale=0.1), fixed_batch())["y"]
    assert y[1].item() == pytest.approx(0.1 * -0.5)  # terminated: y = reward_scale * R
    assert y[0].item() == pytest.approx(0.1 * 1.0 + 0.9 * (1.0 + math.tanh(1.0)), abs=1e-6)


def test_optimizer_options_reach_the_optimizers_and_the_lr_decays_inside_learn():
    agent = DDPGAgent(OBS, ACT, DDPGConfig(optimizer="sgd_momentum", momentum=0.8, weight_decay=1e-3,
                                           epoch_updates=10, hidden=[4]), device="cpu")  # fmt: skip
    assert isinstance(agent.critic_opt, torch.optim.SGD) and agent.critic_opt.param_groups[0]["momentum"] == 0.8
    assert agent.critic_opt.param_groups[0]["weight_decay"] == 1e-3
    assert agent.actor_opt.param_groups[0]["weight_decay"] == 0.0  # the L2 penalty is the critic's only
    agent.num_updates = 1_000  # 100 epochs of 10 updates: the next learn() steps with lr x 0.1
    agent.learn(fixed_batch())
    assert agent.actor_opt.param_groups[0]["lr"] == pytest.approx(2e-4)
    assert agent.critic_opt.param_groups[0]["lr"] == pytest.approx(2e-4)
    adam = DDPGAgent(OBS, ACT, DDPGConfig(optimizer="adam", hidden=[4]), device="cpu")
    assert isinstance(adam.actor_opt, torch.optim.Adam)
