"""TD3: the critics, the clipped double-Q target with smoothing, the delayed updates, truncation, checkpoints."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
import torch

from seeklib.agents.td3 import TD3Agent, TD3Config, clipped_double_q_target, smoothed_target_action
from seeklib.buffers import Batch
from seeklib.nets.mlp import Critic

torch.set_num_threads(1)

BOX1 = gym.spaces.Box(-np.inf, np.inf, (1,), np.float32)
ACT1 = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)


# ---- the critics: independent MLPs, the output layer in fp32 ---------------------------------------
def test_critic_is_n_independent_mlps_on_s_and_a():
    torch.manual_seed(0)
    critic = Critic(5, 2, (16, 8), n_critics=3)
    obs, act = torch.randn(7, 5), torch.randn(7, 2)
    q = critic(obs, act)
    assert q.shape == (3, 7)
    for k, net in enumerate(critic.critics):
        torch.testing.assert_close(q[k], net(torch.cat([obs, act], dim=-1))[:, 0])
    torch.testing.assert_close(critic.q1(obs, act), q[0])
    assert not torch.equal(q[0], q[1])  # initialised independently


def test_critic_output_layer_stays_fp32_under_bf16_autocast():
    """The hidden layers compute in bf16, the width-1 output layer in fp32: Q keeps fp32's resolution (bf16 would
    round a Q near 300 to a step of 2)."""
    torch.manual_seed(0)
    critic = Critic(3, 1, (8,), n_critics=1)
    with torch.no_grad():
        critic.critics[0][-1].bias.fill_(300.0)
    obs, act = torch.randn(64, 3), torch.randn(64, 1)
    with torch.autocast("cpu", torch.bfloat16):
        q = critic(obs, act)
        hidden = critic.critics[0][:-1](torch.cat([obs, act], dim=-1))
    assert q.dtype == torch.float32 and hidden.dtype == torch.bfloat16
    torch.testing.assert_close(q[0], critic.critics[0][-1](hidden.float())[:, 0])  # fp32 output of bf16 features
    assert len(torch.unique(q)) > 32  # fp32 steps, not bf16's steps of 2 near 300


# ---- the equations, against hand-computed values -----------------------------------------------
def test_smoothed_target_action_hand_computed():
    mu_next = torch.tensor([[0.9, -0.2], [0.0, 0.3]])
    noise = torch.tensor([[0.3, -0.7], [0.6, 0.1]])
    # clip(noise, -0.5, 0.5) = [[0.3, -0.5], [0.5, 0.1]]; mu + eps = [[1.2, -0.7], [0.5, 0.4]]; clip to [-1, 1]
    a = smoothed_target_action(mu_next, noise, 0.5, -1.0, 1.0)
    torch.testing.assert_close(a, torch.tensor([[1.0, -0.7], [0.5, 0.4]]))


def test_clipped_double_q_target_hand_computed():
    r = torch.tensor([1.0, 2.0, 3.0])
    terminated = torch.tensor([0.0, 1.0, 0.0])  # the third transition is a time-limit truncation: bootstraps
    q_next = torch.tensor([[5.0, 4.0, 10.0], [3.0, 6.0, 8.0]])  # min over critics: [3, 4, 8]
    y = clipped_double_q_target(r, terminated, q_next, gamma=0.99)
    torch.testing.assert_close(y, torch.tensor([1.0 + 0.99 * 3.0, 2.0, 3.0 + 0.99 * 8.0]))


def _hand_agent(gamma=0.9, **kw) -> TD3Agent:
    """obs_dim = act_dim = 1, one hidden unit, weights set by hand:
    mu'(s) = tanh(relu(s)), Q'_1(s, a) = relu(s + a), Q'_2(s, a) = relu(2 s)."""
    cfg = TD3Config(hidden=(1,), gamma=gamma, learning_starts=0, batch_size=2, fused_adam=False, **kw)
    agent = TD3Agent(BOX1, ACT1, cfg, device="cpu")
    with torch.no_grad():
        for m in agent.actor_target.modules():
            if isinstance(m, torch.nn.Linear):
                m.weight.fill_(1.0)
                m.bias.zero_()
        for q, w in zip(agent.critic_target.critics, ([[1.0, 1.0]], [[2.0, 0.0]])):  # layers Linear, ReLU, Linear
            q[0].weight.copy_(torch.tensor(w))
            q[2].weight.fill_(1.0)
            q[0].bias.zero_()
            q[2].bias.zero_()
    return agent


def test_td3_target_on_a_fixed_batch_hand_computed():
    agent = _hand_agent(gamma=0.9)
    next_obs = torch.tensor([[0.5], [2.0], [1.0]])
    rewards = torch.tensor([1.0, -1.0, 0.5])
    # scale = 1, so c = 0.5: the second draw is clipped to 0.5 (then the action bound clips a~ to 1), the third
    # to -0.5, and only the noise clip keeps that a~ from -0.038 (without it Q'_1 would be 0.96, not 1.26)
    noise = torch.tensor([[0.1], [0.9], [-0.8]])
    # a~ = [tanh(0.5) + 0.1, clip(tanh(2) + 0.5, 1), tanh(1) - 0.5] = [0.562117, 1.0, 0.261594]
    # Q'_1 = [relu(0.5 + 0.562117), relu(2 + 1), relu(1 + 0.261594)] = [1.062117, 3.0, 1.261594]
    # Q'_2 = [1.0, 4.0, 2.0];  min = [1.0, 3.0, 1.261594]
    q3 = 1.0 + math.tanh(1.0) - 0.5
    y_trunc = agent.target(next_obs, rewards, torch.tensor([0.0, 0.0, 0.0]), noise=noise)
    torch.testing.assert_close(y_trunc, torch.tensor([1.0 + 0.9 * 1.0, -1.0 + 0.9 * 3.0, 0.5 + 0.9 * q3]))
    y_term = agent.target(next_obs, rewards, torch.tensor([0.0, 1.0, 0.0]), noise=noise)
    torch.testing.assert_close(y_term, torch.tensor([1.9, -1.0, 0.5 + 0.9 * q3]))
    # the steps in between, through the agent's own nets: mu'(s'), a~ and both Q'_i(s', a~)
    mu_next = agent.actor_target(next_obs)
    torch.testing.assert_close(mu_next, torch.tanh(next_obs))
    a_next = smoothed_target_action(mu_next, noise, agent.smoothing_clip, agent.action_low, agent.action_high)
    torch.testing.assert_close(a_next, torch.tensor([[math.tanh(0.5) + 0.1], [1.0], [math.tanh(1.0) - 0.5]]))
    q_next = agent.critic_target(next_obs, a_next)
    torch.testing.assert_close(q_next, torch.tensor([[0.5 + math.tanh(0.5) + 0.1, 3.0, q3], [1.0, 4.0, 2.0]]))


def test_noise_is_scaled_by_the_action_bound():
    act = gym.spaces.Box(-0.4, 0.4, (3,), np.float32)
    agent = TD3Agent(
        gym.spaces.Box(-np.inf, np.inf, (4,), np.float32), act, TD3Config(hidden=(8,), learning_starts=0), device="cpu"
    )
    torch.testing.assert_close(agent.smoothing_sigma, torch.full((3,), 0.2 * 0.4))
    torch.testing.assert_close(agent.smoothing_clip, torch.full((3,), 0.5 * 0.4))
    obs = np.zeros(4, np.float32)
    mu = agent.act(obs, explore=False)
    acts = np.stack([agent.act(obs) for _ in range(3000)])
    assert np.all(acts >= -0.4) and np.all(acts <= 0.4)
    assert np.allclose((acts - mu).std(axis=0), 0.1 * 0.4, rtol=0.1)


@pytest.mark.parametrize("noise", ["ou", "ou_seed", "gaussian"])
def test_exploration_noise_replay_sampling_and_the_random_phase_draw_independent_streams(noise):
    """One seed, several generators: the exploration noise, the replay buffer's sampling and the agent's own
    generator must not repeat one another's numbers (the OU process once shared the buffer's seed), and a second
    seed changes each of them."""
    cfg = TD3Config(hidden=(8,), noise=noise)

    def first_draws(seed):
        agent = TD3Agent(BOX1, ACT1, cfg, device="cpu", seed=seed)
        noise_rng = agent.noise.rng if agent.noise is not None else None
        rngs = [r for r in (noise_rng, agent.buffer.rng, agent.rng) if r is not None]
        return [tuple(r.integers(0, 2**62, size=4)) for r in rngs]

    draws = first_draws(5)
    assert len(set(draws)) == len(draws), draws  # no two generators on one stream
    assert not set(draws) & set(first_draws(6))  # the seed reaches every one of them


def test_learn_bootstraps_a_truncated_row_and_stops_at_a_terminated_one():
    """Through ``learn``, on the hand-set nets and the batch of the test above: ``learn`` hands the target
    ``terminated`` (never ``truncated``), so y of the terminated row is r and y of the truncated row bootstraps."""
    agent = _hand_agent(gamma=0.9)
    seen, target = {}, agent.target

    def spy(next_obs, rewards, terminated, noise=None):
        seen["terminated"], seen["y"] = terminated.clone(), target(next_obs, rewards, terminated, noise)
        return seen["y"]

    agent.target = spy
    agent.smoothing_noise = lambda shape: torch.tensor([[0.1], [0.9], [-0.8]])  # eps, as in the test above
    col = lambda *x: np.array(x, np.float32)[:, None]  # noqa: E731
    batch = Batch(obs=col(0, 0, 0), actions=col(0, 0, 0), rewards=col(1.0, -1.0, 0.5)[:, 0],
                  next_obs=col(0.5, 2.0, 1.0), terminated=col(0, 1, 0)[:, 0], truncated=col(0, 0, 1)[:, 0],
                  weights=col(1, 1, 1)[:, 0], indices=np.arange(3))  # fmt: skip
    agent.learn(batch)
    torch.testing.assert_close(seen["terminated"], torch.tensor([0.0, 1.0, 0.0]))
    q3 = 1.0 + math.tanh(1.0) - 0.5  # min_i Q'_i(s', a~) of the truncated row (see the test above)
    torch.testing.assert_close(seen["y"], torch.tensor([1.0 + 0.9 * 1.0, -1.0, 0.5 + 0.9 * q3]))


def test_time_limit_is_stored_as_truncated_not_terminated():
    agent = TD3Agent(BOX1, ACT1, TD3Config(hidden=(4,), buffer_size=10), device="cpu")
    agent.observe(np.zeros(1), np.zeros(1), 1.0, np.ones(1), False, True)
    assert agent.buffer.terminated[0] == 0.0 and agent.buffer.truncated[0] == 1.0


# ---- delayed policy and target updates ----------------------------------------------------------
def _params(module):
    return [p.detach().clone() for p in module.parameters()]


def _filled_agent(policy_delay=2, tau=0.005, **extra) -> TD3Agent:
    cfg = TD3Config(
        hidden=(8, 8), learning_starts=0, batch_size=4, policy_delay=policy_delay, tau=tau, fused_adam=False, **extra
    )
    agent = TD3Agent(
        gym.spaces.Box(-np.inf, np.inf, (3,), np.float32),
        gym.spaces.Box(-1, 1, (2,), np.float32),
        cfg,
        device="cpu",
        seed=0,
    )
    rng = np.random.default_rng(0)
    for _ in range(16):
        agent.observe(rng.normal(size=3), rng.uniform(-1, 1, 2), rng.normal(), rng.normal(size=3), False, False)
    return agent


def _same(a, b):
    return all(torch.equal(x, y) for x, y in zip(a, b))


def test_delayed_actor_and_target_updates():
    agent = _filled_agent(policy_delay=2, tau=0.005)
    actor0, critic0 = _params(agent.actor), _params(agent.critic)
    actor_t0, critic_t0 = _params(agent.actor_target), _params(agent.critic_target)

    agent.update(step=1)  # update 1: critics only
    assert agent.num_updates == 1 and agent.num_actor_updates == 0
    assert not _same(_params(agent.critic), critic0)
    assert _same(_params(agent.actor), actor0)
    assert _same(_params(agent.actor_target), actor_t0) and _same(_params(agent.critic_target), critic_t0)

    agent.update(step=2)  # update 2: critics, then the actor, then theta' <- tau theta + (1 - tau) theta'
    assert agent.num_updates == 2 and agent.num_actor_updates == 1
    assert not _same(_params(agent.actor), actor0)
    for tgt, old, new in zip(_params(agent.critic_target), critic_t0, _params(agent.critic)):
        torch.testing.assert_close(tgt, old + 0.005 * (new - old))
    for tgt, old, new in zip(_params(agent.actor_target), actor_t0, _params(agent.actor)):
        torch.testing.assert_close(tgt, old + 0.005 * (new - old))

    actor2 = _params(agent.actor)
    agent.update(step=3)  # update 3: critics only again
    assert _same(_params(agent.actor), actor2) and agent.num_actor_updates == 1


def test_actor_step_climbs_the_policy_gradient_of_q1():
    """Through ``learn``: the actor's first Adam step is
    ``+lr * g / (|g| + eps)`` elementwise, ``g = grad_theta mean_B Q_1(s, mu_theta(s))`` under the critic the step
    followed (the one just updated) -- sign and size -- and it raises mean Q_1(s, mu(s)) under that critic."""
    import copy

    agent = _filled_agent(policy_delay=1)
    batch = agent.buffer.sample(agent.config.batch_size)
    obs = torch.as_tensor(batch.obs)
    reference = copy.deepcopy(agent.actor)  # the actor before the step
    before = _params(agent.actor)
    agent.learn(batch)
    assert agent.num_actor_updates == 1
    q1 = agent.critic.q1(obs, reference(obs)).mean()
    dpg = torch.autograd.grad(q1, list(reference.parameters()))
    assert sum(float(g.abs().sum()) for g in dpg) > 1e-4
    lr = agent.config.actor_lr
    for new, old, g in zip(_params(agent.actor), before, dpg):
        torch.testing.assert_close(new - old, lr * g / (g.abs() + 1e-8), rtol=1e-3, atol=1e-9)
    with torch.no_grad():
        assert agent.critic.q1(obs, agent.actor(obs)).mean() > q1


def test_policy_delay_one_updates_the_actor_every_time():
    agent = _filled_agent(policy_delay=1)
    actor0 = _params(agent.actor)
    agent.update(step=1)
    assert agent.num_actor_updates == 1 and not _same(_params(agent.actor), actor0)


def test_no_update_during_the_random_start_phase():
    cfg = TD3Config(hidden=(4,), learning_starts=5, batch_size=2)
    agent = TD3Agent(BOX1, ACT1, cfg, device="cpu")
    for step in range(1, 5):
        a = agent.act(np.zeros(1))
        assert ACT1.contains(a)
        agent.observe(np.zeros(1), a, 0.0, np.zeros(1), False, False)
        assert agent.update(step) is None and agent.num_updates == 0
    agent.observe(np.zeros(1), np.zeros(1), 0.0, np.zeros(1), False, False)
    agent.update(5)
    assert agent.num_updates == 1


def test_update_reports_averaged_losses_every_log_interval():
    agent = _filled_agent()
    agent.config.log_interval = 2
    assert agent.update(1) is None
    out = agent.update(2)
    assert set(out) == {"loss/critic", "q/mean", "y/mean", "loss/actor"} and all(math.isfinite(v) for v in out.values())


# ---- bad input fails clearly --------------------------------------------------------------------
def test_bad_config_and_spaces_fail_clearly():
    with pytest.raises(ValueError, match=r"tau must be in \(0, 1\]"):
        TD3Config(tau=0.0).validate()
    with pytest.raises(ValueError, match="policy_delay must be an integer >= 1"):
        TD3Agent(BOX1, ACT1, TD3Config(policy_delay=0), device="cpu")
    with pytest.raises(ValueError, match="1-D Box action space"):
        TD3Agent(BOX1, gym.spaces.Discrete(3), device="cpu")
    with pytest.raises(ValueError, match="bounded action box"):
        TD3Agent(BOX1, gym.spaces.Box(-np.inf, np.inf, (1,), np.float32), device="cpu")


# ---- checkpoints --------------------------------------------------------------------------------
def test_checkpoint_round_trip(tmp_path):
    from seeklib.agents import load_agent
    from seeklib.checkpoint import save_checkpoint

    agent = _filled_agent()
    agent.update(1)
    agent.update(2)
    save_checkpoint(tmp_path / "checkpoint.pt", agent.checkpoint())
    loaded = load_agent(tmp_path, device="cpu")
    assert isinstance(loaded, TD3Agent) and loaded.num_updates == 2 and loaded.num_actor_updates == 1
    obs = np.array([0.1, -0.2, 0.3], np.float32)
    np.testing.assert_array_equal(loaded.act(obs, explore=False), agent.act(obs, explore=False))
    assert loaded.config == agent.config


def test_make_agent_registry_builds_td3():
    from seeklib.agents import make_agent

    agent = make_agent("td3", BOX1, ACT1, device="cpu", hidden=(4,), learning_starts=3)
    assert isinstance(agent, TD3Agent) and agent.config.learning_starts == 3


def test_resume_ends_with_the_same_steps_and_no_lost_rows(tmp_path):
    import pandas as pd

    from seeklib.train import train

    def make(train: bool = True):
        return gym.make("Pendulum-v1")

    def fresh():
        return TD3Agent(
            make().observation_space,
            make().action_space,
            TD3Config(hidden=(16,), learning_starts=50, batch_size=16),
            device="cpu",
            seed=0,
        )

    run = tmp_path / "run"
    from seeklib.runs import RunDir
    from seeklib.train import StopAt

    kw = dict(eval_every=100, eval_episodes=1, progress=False)
    train(fresh(), make, 400, RunDir(run, log_every=50), callbacks=[StopAt(250)], **kw)
    agent = fresh()
    out = train(agent, make, 400, RunDir(run, log_every=50), resume=True, **kw)
    assert out["step"] == 400
    ev = pd.read_csv(run / "eval.csv")
    assert list(ev["step"]) == [100, 200, 300, 400]
    # it continued from the checkpoint at 200: one (200-step) episode in this call, not the two of a restart;
    # the agent's counters and buffer came back (an empty buffer would delay the updates by 50 steps)
    assert len(out["returns"]) == 1
    episodes = pd.read_csv(run / "progress.csv").dropna(subset=["episode_return"])
    assert list(episodes["step"]) == [200, 400]
    assert agent.num_steps == 400 and agent.num_updates == 400 - 50 + 1 and len(agent.buffer) == 400


# ---- learning ------------------------------------------------------------------------------------
@pytest.mark.slow
@pytest.mark.timeout(600)  # ~30 s of CPU; a loaded machine may take several times that
def test_short_pendulum_run_improves_the_evaluation_return():
    """8,000 steps (~25 s of CPU): Pendulum-v1 goes from ~-1,350 (untrained) to about -150 (measured on seeds 0-2:
    -158, -149, -148; at 6,000 steps seed 0 was still at -725, too close to call)."""
    from seeklib.train import evaluate, train

    cfg = TD3Config(hidden=(64, 64), batch_size=128, learning_starts=500, actor_lr=1e-3, critic_lr=1e-3, gamma=0.98)
    env = gym.make("Pendulum-v1")
    agent = TD3Agent(env.observation_space, env.action_space, cfg, device="cpu", seed=0)
    before = evaluate(agent, gym.make("Pendulum-v1"), 5)["eval_return_mean"]
    train(agent, lambda train: gym.make("Pendulum-v1"), 8_000, None, eval_every=0, progress=False, seed=0)
    after = evaluate(agent, gym.make("Pendulum-v1"), 5)["eval_return_mean"]
    assert after > before + 500 and after > -400, (before, after)


def test_learn_is_algorithm_1_written_out():
    """One ``learn`` (``policy_delay=1``) equals Algorithm 1 written out in plain PyTorch, as CleanRL writes it, on
    copies of the nets: the critics' Adam step on ``sum_i mean (y - Q_i(s, a))^2`` with ``y`` from the target nets
    at the smoothed target action, then the actor's Adam step on ``-mean Q_1(s, pi(s))`` under the updated critics,
    then both soft updates."""
    import copy

    import torch.nn.functional as F

    agent = _filled_agent(policy_delay=1, tau=0.3)
    actor, critic, actor_t, critic_t = (copy.deepcopy(getattr(agent, n)) for n in
                                        ("actor", "critic", "actor_target", "critic_target"))  # fmt: skip
    a_opt, c_opt = torch.optim.Adam(actor.parameters(), lr=3e-4), torch.optim.Adam(critic.parameters(), lr=3e-4)
    gen = torch.Generator()
    gen.set_state(agent.torch_gen.get_state())  # the agent's next smoothing draw
    batch = agent.buffer.sample(4)
    s, a, r, s2, d = (torch.as_tensor(x) for x in (batch.obs, batch.actions, batch.rewards, batch.next_obs,
                                                   batch.terminated))  # fmt: skip
    with torch.no_grad():
        a2 = (actor_t(s2) + (torch.randn(a.shape, generator=gen) * 0.2).clamp(-0.5, 0.5)).clamp(-1.0, 1.0)
        y = r + 0.99 * (1 - d) * torch.min(*critic_t(s2, a2))
    q1, q2 = critic(s, a)
    c_opt.zero_grad()
    (F.mse_loss(q1, y) + F.mse_loss(q2, y)).backward()
    c_opt.step()
    a_opt.zero_grad()
    (-critic.q1(s, actor(s)).mean()).backward()
    a_opt.step()
    with torch.no_grad():
        for target, online in ((actor_t, actor), (critic_t, critic)):
            for pt, po in zip(target.parameters(), online.parameters()):
                pt.mul_(0.7).add_(0.3 * po)
    agent.learn(batch)
    for name, net in (("actor", actor), ("critic", critic), ("actor_target", actor_t), ("critic_target", critic_t)):
        for (k, want), got in zip(net.named_parameters(), getattr(agent, name).parameters()):
            torch.testing.assert_close(got, want, rtol=1e-5, atol=1e-7, msg=f"{name}.{k}")


def test_a_checkpoint_of_the_former_layout_fails_with_one_clear_message():
    """Before version 3 both critics were one batched ``TwinCritic`` (keys ``weights.0``, ``biases.0``, ...) and each
    net's optimiser state was that of one flat tensor: such a checkpoint (an old run directory) does not half-load;
    the message names the change."""
    from seeklib.checkpoint import CheckpointError

    agent = _filled_agent()
    old_critic = {"weights.0": torch.zeros(2, 5, 8), "biases.0": torch.zeros(2, 1, 8)}
    payload = agent.checkpoint()
    payload["state"].update(critic=old_critic, critic_target=old_critic)
    with pytest.raises(CheckpointError, match="before TD3Agent version 3 made them plain PyTorch"):
        TD3Agent.from_checkpoint(payload, device="cpu")
    payload = agent.checkpoint()
    payload["state"]["actor_opt"]["param_groups"][0]["params"] = [0]  # the state of one flat tensor
    with pytest.raises(CheckpointError, match="before TD3Agent version 3 made them plain PyTorch"):
        TD3Agent.from_checkpoint(payload, device="cpu")


def test_precision_auto_stays_fp32_without_native_bf16_and_bf16_keeps_outputs_in_fp32(monkeypatch):
    """``auto`` is fp32 on a CPU without native bf16; forced ``bf16`` runs the hidden layers in bf16 but the
    critic's output, the TD target, the losses and the weights stay fp32, and a step lands near the fp32 one."""
    from seeklib import device as dev

    monkeypatch.setattr(dev, "native_bf16", lambda d: False)
    assert not TD3Agent(BOX1, ACT1, TD3Config(hidden=(4,), precision="auto"), device="cpu").bf16
    monkeypatch.setattr(dev, "native_bf16", lambda d: True)
    assert TD3Agent(BOX1, ACT1, TD3Config(hidden=(4,), precision="auto"), device="cpu").bf16
    with pytest.raises(ValueError, match="valid: auto, bf16, fp32"):
        TD3Config(precision="fp16").validate()

    agents = {p: _filled_agent(precision=p) for p in ("fp32", "bf16")}
    batch = agents["fp32"].buffer.sample(8)
    obs, actions, rewards, next_obs, terminated = agents["bf16"].batch_tensors(batch)
    with dev.autocast_context(agents["bf16"].device, True):
        y = agents["bf16"].target(next_obs, rewards, terminated)
        loss, q = agents["bf16"].critic_loss(obs, actions, y)
    assert y.dtype == q.dtype == loss.dtype == torch.float32
    for p in ("fp32", "bf16"):
        agents[p].learn(batch)  # the same smoothing draw: both generators are seed 0's
    assert all(t.dtype == torch.float32 for t in agents["bf16"].critic.parameters())
    for a, b in zip(agents["fp32"].critic.parameters(), agents["bf16"].critic.parameters()):
        torch.testing.assert_close(a, b, rtol=0, atol=2e-3)  # one Adam step moves each weight by ~lr = 3e-4
