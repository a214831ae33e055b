"""Deep Deterministic Policy Gradient (Lillicrap et al. 2016) as seed 003 writes it, eq. 1-5: a configuration of
``seeklib.agents.td3.TD3Agent`` with TD3's three fixes switched off (one critic, no policy delay, no target
smoothing), as Stable-Baselines3 does it. This module holds seed 003's defaults and names its equations.

The equations, and the names the code gives them
------------------------------------------------

=====================================================================  ===========================================
eq. 1  ``a_t = mu(s_t | theta_mu) + N_t``  (clipped to the action box)   ``TD3Agent.act`` (OU noise ``N_t``)
eq. 2  ``y_t = q(s_t, a_t | theta_q)``                                  ``TD3Agent.critic_loss`` -> ``q``
eq. 3  ``y^_t = R_t + gamma (1 - terminated) q'(s_{t+1}, mu'(s_{t+1}))``  ``TD3Agent.target`` (``ddpg_target``)
eq. 4  ``L(theta_q) = E[(y_t - y^_t)^2]``                               ``TD3Agent.critic_loss`` -> ``loss``
eq. 5  ``L(theta_mu) = -E[q(s_t, mu(s_t))]``                            ``TD3Agent.actor_loss``
=====================================================================  ===========================================

*Eq. 3 as printed* bootstraps from ``q'(s_t, mu'(s_t))`` -- the value of the state the agent is already in,
not of the one it moved to. That target never "sees" the consequence of an action (``R_t`` is the only
part of ``y^`` that depends on ``a_t``), so the critic learns a one-step reward model plus a constant.
The correct Bellman target uses ``s_{t+1}``; ``DDPGConfig(target_state="seed")`` keeps the printed form so
lesson 05 can measure what it costs. ``terminated`` stops the bootstrap; a time-limit ``truncated`` does not.

Networks: ``Dict`` observations ``{"image": uint8 (C, H, W), "sensor": (C // 3,)}`` use listings 1-2
(``seeklib.nets.seed_ddpg``); vector observations use ``seeklib.nets.mlp``'s MLP ``Actor`` and a ``Critic`` with
one critic. The actor's tanh output is mapped linearly onto the environment's box.

Optimiser (section 3.4): SGD, learning rate 2e-3, decayed x0.1 every 100 *epochs*. An epoch here is
``epoch_updates`` gradient updates (default 1,000; the seed's PyTorch-Lightning loop never says how many
batches its epoch held). ``optimizer="adam"`` and ``"sgd_momentum"`` are the alternatives lesson 05 measures.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from seeklib.agents.td3 import TD3Agent, TD3Config, clipped_double_q_target


@dataclass
class DDPGConfig(TD3Config):
    """``TD3Config`` with seed 003's DDPG: one critic, every update moves the actor, no target smoothing;
    SGD 2e-3 decayed x0.1 every 100 epochs, tau = 0.001, batch 64, Ornstein-Uhlenbeck exploration (sigma 0.2)."""

    n_critics: int = 1
    policy_delay: int = 1
    policy_noise: float = 0.0
    tau: float = 0.001
    optimizer: str = "sgd"
    actor_lr: float = 2e-3
    critic_lr: float = 2e-3
    lr_decay_epochs: int = 100
    batch_size: int = 64
    buffer_size: int = 100_000
    learning_starts: int = 1_000
    noise: str = "ou"
    noise_sigma: float = 0.2
    log_interval: int = 1


class DDPGAgent(TD3Agent):
    """``TD3Agent`` with ``DDPGConfig`` defaults; its checkpoints name ``algo = "ddpg"``."""

    algo = "ddpg"
    version = 4  # 2: a TD3Agent configuration (actions in the env's units); 3: TD3Agent's version 3 (plain PyTorch);
    # 4: TD3Agent's version 4 (the OU noise's own stream)

    @classmethod
    def default_config(cls) -> DDPGConfig:
        return DDPGConfig()


def ddpg_target(reward, terminated, q_next, gamma: float, reward_scale: float = 1.0) -> torch.Tensor:
    """Eq. 3 (corrected): ``y = reward_scale * R + gamma * (1 - terminated) * q_next``, all ``(B,)``."""
    return clipped_double_q_target(reward, terminated, q_next[None], gamma, reward_scale)
