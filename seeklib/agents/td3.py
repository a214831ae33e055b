"""Twin Delayed DDPG (Fujimoto et al. 2018, arXiv:1802.09477), Algorithm 1 -- and DDPG as one of its configurations.

The three fixes TD3 makes to DDPG, and the names the code gives them
-------------------------------------------------------------------

==========================================================================  ===================================
clipped double Q  ``y = r + gamma (1 - terminated) min_{i=1,2} Q'_i(s', a~)``     ``clipped_double_q_target``
target smoothing  ``a~ = clip(mu'(s') + clip(eps, -c, c), low, high)``,
                  ``eps ~ N(0, sigma~^2)``, sigma~ = 0.2, c = 0.5 (x action bound)  ``smoothed_target_action``
delayed updates   actor and targets every ``d = 2`` critic updates              ``policy_delay``
==========================================================================  ===================================

plus the rest of Algorithm 1: critic loss ``sum_i mean_N (y - Q_i(s, a))^2``; actor loss
``-mean_N Q_1(s, mu(s))``; soft targets ``theta' <- tau theta + (1 - tau) theta'`` (tau = 0.005); exploration
``a = clip(mu(s) + N(0, (0.1 bound)^2))``; uniform random actions for the first ``learning_starts`` steps.
``terminated`` stops the bootstrap; a time-limit ``truncated`` does not (the state after a time limit is
not terminal, so its value still counts).

**DDPG is this agent with the fixes switched off** (``n_critics=1, policy_delay=1, policy_noise=0``), as in
Stable-Baselines3: ``seeklib.agents.ddpg.DDPGConfig`` sets that and seed 003's optimiser (SGD with a step
decay), Ornstein-Uhlenbeck exploration and its variants of eq. 3 (``target_state``, ``reward_scale``).
Observations are a 1-D ``Box`` (``seeklib.nets.mlp``'s ``Actor`` and ``Critic``) or ``Dict(image, sensor)`` (the
listings of seed 003, ``seeklib.nets.seed_ddpg``).

The update is ``TD3Agent.learn``, plain PyTorch on one seed's networks, with ``target``, ``critic_loss`` and
``actor_loss`` above it naming Algorithm 1's steps. Shapes: ``obs (N, obs_dim)``, ``actions (N, act_dim)``,
``rewards``, ``terminated`` and ``y`` ``(N,)``, critic outputs ``(n_critics, N)``; actions in the environment's
units (Hopper: [-1, 1]^3; Humanoid: [-0.4, 0.4]^17). Speed that changes no formula: fused Adam (``fused_adam``),
the soft updates as one fused ``lerp`` each (``seeklib.targets.soft_update``), no weight gradients for the critic
in the actor step, losses read with ``.item()`` only every ``log_interval`` updates (``benchmarks/bench_td3.py``).
Several seeds in one process are opt in: ``seeklib.agents.seed_stack.SeedStack`` runs these same three methods for
``K`` seeds at once (``python -m seeklib.run --seeds 0 1 2``).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import torch
from torch import nn

from seeklib.agents.base import BatchActing, CheckpointMixin, rng_state, set_rng_state
from seeklib.device import PRECISIONS, resolve_device, use_bf16
from seeklib.nets import build_actor_critic
from seeklib.targets import clipped_double_q_target, smoothed_target_action, soft_update

OPTIMIZERS = ("adam", "sgd", "sgd_momentum")
NETS = ("actor", "critic", "actor_target", "critic_target")  # the networks a checkpoint holds
NOISES = ("gaussian", "ou", "ou_seed", "none")
TARGET_STATES = ("next", "seed")


@dataclass
class TD3Config:
    """Every hyper-parameter of the deterministic actor-critic; defaults are the seed's TD3 run and the TD3
    paper's (Fujimoto et al. 2018). ``DDPGConfig`` holds seed 003's DDPG defaults for the same fields."""

    gamma: float = 0.99
    """discount factor gamma, in [0, 1)."""
    tau: float = 0.005
    """soft target rate in (0, 1]: theta' <- tau theta + (1 - tau) theta'."""
    actor_lr: float = 3e-4
    """learning rate of the actor (seed 004: 3e-4)."""
    critic_lr: float = 3e-4
    """learning rate of the critics (seed 004: 3e-4)."""
    batch_size: int = 256
    """transitions per gradient update N (seed 004: 256)."""
    buffer_size: int = 1_000_000
    """replay capacity in transitions (memory is only touched as it fills)."""
    learning_starts: int = 25_000
    """env steps of uniform random actions before the first update (TD3 repo: 25,000)."""
    hidden: tuple[int, ...] = (256, 256)
    """hidden widths of the actor and of each critic (MLPs; vector observations only; seed 004: 256-256)."""
    noise: str = "gaussian"
    """exploration noise N_t: ``gaussian``, ``ou`` (Ornstein-Uhlenbeck, sigma sqrt(dt)), ``ou_seed`` (seed 003's
    eq. 10 as printed, sigma dt) or ``none``."""
    noise_sigma: float = 0.1
    """sigma of the exploration noise, as a fraction of the action bound (TD3: 0.1)."""
    ou_theta: float = 0.15
    """OU mean reversion theta (seed 003: 0.15)."""
    ou_dt: float = 0.01
    """OU time step dt (seed 003: 0.01)."""
    policy_noise: float = 0.2
    """target policy smoothing std sigma~, fraction of the action bound (0.2); 0 switches smoothing off."""
    noise_clip: float = 0.5
    """clip c of the smoothing noise, fraction of the action bound (0.5)."""
    policy_delay: int = 2
    """d: actor and target updates once every d critic updates (2); 1 is DDPG's schedule."""
    n_critics: int = 2
    """critics whose minimum forms the target (2: clipped double Q; 1: DDPG's single critic)."""
    train_freq: int = 1
    """learn every ``train_freq`` env steps ..."""
    gradient_steps: int = 1
    """... with this many gradient updates each time (1, as Algorithm 1)."""
    optimizer: str = "adam"
    """``adam``, ``sgd`` (seed 003) or ``sgd_momentum`` (SGD with ``momentum``)."""
    momentum: float = 0.9
    """momentum of ``sgd_momentum``."""
    weight_decay: float = 0.0
    """L2 penalty of the critics' optimiser."""
    max_grad_norm: float = 0.0
    """clip each net's gradient norm to this (0: no clipping)."""
    lr_decay: float = 0.1
    """multiply both learning rates by this every ``lr_decay_epochs`` epochs (seed 003: 0.1) ..."""
    lr_decay_epochs: int = 0
    """... (seed 003: 100; 0 turns the decay off) ..."""
    epoch_updates: int = 1_000
    """... where an epoch is this many critic updates (seed 003 never says how many batches its epoch held)."""
    target_state: str = "next"
    """``next``: bootstrap from s_{t+1} (correct); ``seed``: seed 003's eq. 3 as printed, from s_t."""
    reward_scale: float = 1.0
    """rewards are multiplied by this inside the target (changes Q magnitudes, not the optimal policy)."""
    log_interval: int = 100
    """``update`` returns averaged losses every this many updates (``None`` otherwise: fewer syncs)."""
    fused_adam: bool = True
    """use ``torch.optim.Adam(fused=True)`` (same maths, one kernel for all parameters)."""
    precision: str = "fp32"
    """``fp32``; ``bf16``: autocast the hidden layers' matrix products to bf16, keeping in fp32 the critics' output
    layer, the TD target, the losses and the weights the optimiser steps; ``auto``: bf16 only where the hardware
    has it (CUDA, AMX / AVX-512-BF16 CPUs; ``seeklib.device.native_bf16``), else fp32. fp32 stays the default
    until lesson 08 shows bf16 runs within the fp32 seeds' spread on Hopper."""

    def __post_init__(self):
        self.hidden = tuple(int(h) for h in self.hidden)

    def validate(self):
        """Raise ``ValueError`` naming the valid values when a field is out of range; returns ``self``."""
        choices = (
            ("optimizer", OPTIMIZERS),
            ("noise", NOISES),
            ("target_state", TARGET_STATES),
            ("precision", PRECISIONS),
        )
        for name, valid in choices:
            if getattr(self, name) not in valid:
                raise ValueError(f"unknown {name} {getattr(self, name)!r}; valid: {', '.join(valid)}")
        if not 0.0 <= self.gamma < 1.0:
            raise ValueError(f"gamma must be in [0, 1), got {self.gamma}")
        if not 0.0 < self.tau <= 1.0:
            raise ValueError(f"tau must be in (0, 1], got {self.tau}")
        for name in ("actor_lr", "critic_lr"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        ints = ("batch_size", "buffer_size", "policy_delay", "n_critics", "train_freq", "gradient_steps",
                "log_interval", "epoch_updates")  # fmt: skip
        for name in ints:
            if int(getattr(self, name)) < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {getattr(self, name)}")
        for name in ("learning_starts", "lr_decay_epochs"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        for name in ("noise_sigma", "policy_noise", "noise_clip", "weight_decay", "max_grad_norm"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        if not self.hidden or min(self.hidden) < 1:
            raise ValueError(f"hidden must be a non-empty list of positive widths, got {list(self.hidden)}")
        return self

    @classmethod
    def from_dict(cls, d: dict):
        """``cls(**d)``, failing with the list of valid fields on an unknown name."""
        from seeklib.agents.base import config_from_overrides

        return config_from_overrides(cls, d)


# --------------------------------------------------------------------------------------------------
# The equations, as functions of tensors (tested against hand-computed values)
# --------------------------------------------------------------------------------------------------
def _make_optimizer(cfg: TD3Config, params, lr: float, weight_decay: float = 0.0):
    if cfg.optimizer == "adam":
        fused = {"fused": True} if cfg.fused_adam else {}
        return torch.optim.Adam(params, lr=lr, weight_decay=weight_decay, **fused)
    momentum = cfg.momentum if cfg.optimizer == "sgd_momentum" else 0.0
    return torch.optim.SGD(params, lr=lr, momentum=momentum, weight_decay=weight_decay)


class TD3Agent(CheckpointMixin, BatchActing):
    """TD3 (and, with ``DDPGConfig``, DDPG) with the agent protocol of CONTRIBUTING.md.

    Args:
        obs_space: a 1-D ``Box`` (Hopper-v5: 11 dims) or ``Dict(image=uint8 (C, H, W), sensor=(C // 3,))``.
        action_space: a 1-D bounded ``Box``; noise scales use its half-width ``(high - low) / 2``.
        config: a ``TD3Config`` (defaults: the seed's run).
        device: ``"auto"`` (CUDA if present), ``"cpu"`` or ``"cuda"``.
        seed: seeds the nets' initialisation, the noises, the random start phase and replay sampling.

    Networks ``actor``, ``critic`` and their copies ``actor_target``, ``critic_target`` (``torch.nn.Module`` s);
    optimisers ``actor_opt``, ``critic_opt``. Counters: ``num_steps`` transitions observed, ``num_updates`` critic
    updates, ``num_actor_updates``.
    """

    algo = "td3"
    #: bumped whenever a change alters what the agent computes for the same config and seed; it is part of the
    #: spec that names a lesson's cached runs (``seeklib.course.store.spec_hash``), so such a change retrains them
    version = 4  # 2: its own torch generator for the smoothing noise; 3: plain nn.Linear critics and per-parameter
    # optimisers (other initial weights, other rounding: the same maths, other numbers for the same seed); 4: the OU
    # noise draws from a stream of its own (it shared the replay buffer's generator seed; Gaussian runs unchanged)

    def __init__(self, obs_space: gym.Space, action_space: gym.Space, config=None, device: str = "auto", seed: int = 0):
        if not isinstance(action_space, gym.spaces.Box) or len(action_space.shape) != 1:
            raise ValueError(
                f"{self.algo.upper()} needs a 1-D Box action space (continuous control), got {action_space}"
            )
        if not (np.all(np.isfinite(action_space.low)) and np.all(np.isfinite(action_space.high))):
            raise ValueError(
                f"{self.algo.upper()} needs a bounded action box (finite low and high), got {action_space}"
            )
        self.config = (config or self.default_config()).validate()
        cfg = self.config
        self.obs_space, self.action_space = obs_space, action_space
        self.device = resolve_device(device)
        self.bf16 = use_bf16(cfg.precision, self.device)  # what "auto" chose here
        self.seed = int(seed)
        self.act_dim = int(action_space.shape[0])
        self._dict_obs = isinstance(obs_space, gym.spaces.Dict)
        self._low_np = action_space.low.astype(np.float32)
        self._high_np = action_space.high.astype(np.float32)
        self._scale_np = (self._high_np - self._low_np) / 2

        torch.manual_seed(seed)
        self.actor, self.critic = build_actor_critic(obs_space, action_space, cfg.hidden, cfg.n_critics)
        self.actor.to(self.device)
        self.critic.to(self.device)
        self.actor_target = copy.deepcopy(self.actor).requires_grad_(False)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        self.build_optimizers()

        dev = self.device
        self.action_low = torch.as_tensor(self._low_np, device=dev)
        self.action_high = torch.as_tensor(self._high_np, device=dev)
        scale = torch.as_tensor(self._scale_np, device=dev)
        self.smoothing_sigma = cfg.policy_noise * scale  # sigma~ in action units, (act_dim,)
        self.smoothing_clip = cfg.noise_clip * scale  # c in action units, (act_dim,)
        self.noise = None  # Gaussian noise draws from self.rng; OU is a process with a state of its own
        if cfg.noise.startswith("ou"):
            from seeklib.noise import make_noise

            self.noise = make_noise(
                cfg.noise, self.act_dim, cfg.noise_sigma, seed=seed + 30_011, theta=cfg.ou_theta, dt=cfg.ou_dt
            )

        from seeklib.buffers import ReplayBuffer

        self.buffer = ReplayBuffer(cfg.buffer_size, obs_space, action_space, seed=seed)
        self.rng = np.random.default_rng(seed + 10_007)  # Gaussian exploration noise and the random start phase
        # the target smoothing noise: a generator of the agent's own, so that agents trained side by side (or in a
        # seeklib.agents.seed_stack.SeedStack) draw the same numbers as each alone, and loading one leaves the
        # global torch generator alone
        self.torch_gen = torch.Generator(device=self.device)
        self.torch_gen.manual_seed(seed + 20_011)
        self.stack = None  # the SeedStack this agent learns in, if any (it then does the updates)
        self.num_steps = 0
        self.num_updates = 0
        self.num_actor_updates = 0
        self._sums: dict[str, tuple[torch.Tensor, int]] = {}  # logged value -> (sum, count) since the last log

    @classmethod
    def default_config(cls) -> TD3Config:
        return TD3Config()

    def build_optimizers(self) -> None:
        """The actor's and the critics' optimisers (``weight_decay``: the critics' only), over their parameters."""
        cfg = self.config
        self.actor_opt = _make_optimizer(cfg, self.actor.parameters(), cfg.actor_lr)
        self.critic_opt = _make_optimizer(cfg, self.critic.parameters(), cfg.critic_lr, cfg.weight_decay)

    # ---- acting ----
    def _obs_tensor(self, obs) -> torch.Tensor | dict:
        if self._dict_obs:
            return {k: torch.as_tensor(np.asarray(v), device=self.device) for k, v in obs.items()}
        return torch.as_tensor(np.asarray(obs, dtype=np.float32), device=self.device)

    @torch.no_grad()
    def act(self, obs, explore: bool = True) -> np.ndarray:
        """One action ``(act_dim,)`` float32 in the action box for one observation.

        ``explore=True``: uniform random during the first ``learning_starts`` steps, then
        ``clip(mu(s) + bound x N_t)`` (eq. 1 of seed 003). ``explore=False``: ``mu(s)`` (evaluation, no noise).
        """
        cfg = self.config
        if explore and self.num_steps < cfg.learning_starts:
            return self.rng.uniform(self._low_np, self._high_np).astype(np.float32)
        one = {k: v[None] for k, v in obs.items()} if self._dict_obs else np.asarray(obs)[None]
        a = self.actor(self._obs_tensor(one))[0].float().cpu().numpy()
        if explore and cfg.noise != "none" and cfg.noise_sigma > 0:
            if self.noise is not None:
                a = a + self._scale_np * self.noise.sample()
            else:
                a = a + cfg.noise_sigma * self._scale_np * self.rng.standard_normal(self.act_dim)
            a = np.clip(a, self._low_np, self._high_np)
        return a.astype(np.float32)

    def observe(self, obs, action, reward, next_obs, terminated, truncated) -> None:
        """Store ``(s, a, r, s', terminated, truncated)``; ``truncated`` is stored but never stops a bootstrap."""
        # the buffer stores floating point as float32 (a MuJoCo observation is float64)
        self.buffer.add(obs, action, float(reward), next_obs, bool(terminated), bool(truncated))
        self.num_steps += 1

    def on_episode_end(self) -> None:
        """Restart the OU process at its mean for the next episode (Gaussian noise has no state)."""
        if self.noise is not None:
            self.noise.reset()

    # ---- learning: Algorithm 1 of the TD3 paper, from a sampled minibatch of N transitions to the optimiser steps ----
    def smoothing_noise(self, shape) -> torch.Tensor:
        """``eps ~ N(0, sigma~^2)`` of ``shape``, in action units, from the agent's own generator (DDPG: 0)."""
        return torch.randn(shape, generator=self.torch_gen, device=self.device) * self.smoothing_sigma

    @torch.no_grad()
    def target(self, next_obs, rewards: torch.Tensor, terminated: torch.Tensor, noise=None) -> torch.Tensor:
        """``y`` ``(N,)``: ``a~ <- pi_phi'(s') + eps``, ``eps ~ clip(N(0, sigma~), -c, c)``; ``y <- r + gamma
        min_i Q_theta'_i(s', a~)``. ``noise`` ``(N, act_dim)`` in action units replaces the draw (tests)."""
        mu_next = self.actor_target(next_obs)  # pi_phi'(s')
        noise = self.smoothing_noise(mu_next.shape) if noise is None else noise
        # (2) a~ <- pi_phi'(s') + eps, eps ~ clip(N(0, sigma~), -c, c), kept in the action box
        a_tilde = smoothed_target_action(mu_next, noise, self.smoothing_clip, self.action_low, self.action_high)
        q_next = self.critic_target(next_obs, a_tilde)  # Q_theta'_i(s', a~), (n_critics, N)
        # (3) y <- r + gamma (1 - terminated) min_i Q_theta'_i(s', a~)
        return clipped_double_q_target(rewards, terminated, q_next, self.config.gamma, self.config.reward_scale)

    def critic_loss(self, obs, actions: torch.Tensor, y: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(sum_i N^-1 sum (y - Q_theta_i(s, a))^2, q)`` with ``q = Q_theta_i(s, a)`` ``(n_critics, N)``."""
        q = self.critic(obs, actions)  # on the replayed actions a
        return (q - y).square().mean(dim=-1).sum(dim=0), q  # (4) the loss the critics' step goes down

    def actor_loss(self, obs) -> torch.Tensor:
        """``-N^-1 sum Q_theta1(s, pi_phi(s))``: its gradient is minus the deterministic policy gradient."""
        return -self.critic.q1(obs, self.actor(obs)).mean(dim=-1)  # (6) the loss the actor's step goes down

    def learn(self, batch) -> None:
        """One iteration of Algorithm 1 on ``batch``, a minibatch of N transitions ``(s, a, r, s')`` sampled from
        the replay buffer: the critics' step, then every ``policy_delay``-th time the actor's and the targets'.

        The steps of Algorithm 1's update, numbered as the comments ``# (k)`` below number them (the loop's first
        two lines, acting with exploration noise and storing the transition in the buffer, are ``act`` and
        ``observe``; ``update`` samples the batch and calls this, in Algorithm 1 once per environment step):

        (1) take the minibatch of N transitions (s, a, r, s') sampled from the replay buffer;
        (2) pick the target action: the target actor's action at s' plus a small clipped noise (smoothing);
        (3) compute the target y: the reward plus gamma times the smaller of the two target critics' values of
            (s', a~), with no bootstrap where the episode terminated;
        (4) update the critics: one gradient step on the squared error between y and each critic's Q(s, a);
        (5) every d-th critic update (d = ``policy_delay``), and only then, do (6) and (7):
        (6) update the actor: one gradient step that raises the first critic's value of the actor's own action;
        (7) move the target networks a fraction tau towards the online ones (soft update).
        """
        cfg = self.config
        # (1) the minibatch of N transitions (s, a, r, s') that update() sampled from the buffer, as tensors
        obs, actions, rewards, next_obs, terminated = self.batch_tensors(batch)
        for opt, lr in zip((self.actor_opt, self.critic_opt), self.current_lr()):
            opt.param_groups[0]["lr"] = lr  # constant, or seed 003's step decay (lr_decay_epochs > 0)
        bf16 = torch.autocast(self.device.type, torch.bfloat16, enabled=self.bf16)  # hidden layers only
        with bf16:
            # (2) a~ <- pi_phi'(s') + eps, eps ~ clip(N(0, sigma~), -c, c)
            # (3) y <- r + gamma min_i Q_theta'_i(s', a~), both in self.target
            # (terminated, not truncated, stops the bootstrap; target_state="seed" is seed 003's eq. 3 from s)
            y = self.target(next_obs if cfg.target_state == "next" else obs, rewards, terminated)
            # (4) update critics theta_i <- argmin_theta_i N^-1 sum (y - Q_theta_i(s, a))^2, by one gradient step
            critic_loss, q = self.critic_loss(obs, actions, y)
        self._step(self.critic_opt, self.critic, critic_loss)
        self.num_updates += 1
        self._accumulate({"loss/critic": critic_loss.detach(), "q/mean": q.detach().mean(),
                                    "y/mean": y.mean()})  # fmt: skip
        if self.num_updates % cfg.policy_delay == 0:  # (5) if t mod d then
            # (6) update phi by the deterministic policy gradient N^-1 sum grad_a Q_theta1(s, a)|a=pi_phi(s) grad_phi
            # pi_phi(s), i.e. a step down -Q_theta1(s, pi_phi(s)); Q_theta1's weights are constants of this step
            self.critic.requires_grad_(False)
            with bf16:
                actor_loss = self.actor_loss(obs)
            self._step(self.actor_opt, self.actor, actor_loss)
            self.critic.requires_grad_(True)
            # (7) update target networks: theta'_i <- tau theta_i + (1 - tau) theta'_i; phi' <- tau phi + (1 - tau) phi'
            soft_update(self.critic_target, self.critic, cfg.tau)
            soft_update(self.actor_target, self.actor, cfg.tau)
            self.num_actor_updates += 1
            self._accumulate({"loss/actor": actor_loss.detach()})

    def _step(self, opt: torch.optim.Optimizer, net: nn.Module, loss: torch.Tensor) -> None:
        """One gradient step of ``net`` down ``loss``, its gradient norm first clipped to ``max_grad_norm`` (if > 0)."""
        opt.zero_grad()
        loss.backward()
        if self.config.max_grad_norm > 0:
            nn.utils.clip_grad_norm_(net.parameters(), self.config.max_grad_norm)
        opt.step()

    def batch_tensors(self, batch) -> tuple:
        """``obs, actions, rewards, next_obs, terminated`` of a replayed ``seeklib.buffers.Batch``, as tensors on the
        agent's device (``truncated`` is left out: it never stops a bootstrap)."""
        b = batch.to_torch(self.device)
        return b.obs, b.actions, b.rewards, b.next_obs, b.terminated

    def current_lr(self) -> tuple[float, float]:
        """Actor and critic learning rates after the step decay (x ``lr_decay`` every ``lr_decay_epochs``)."""
        cfg = self.config
        k = (self.num_updates // cfg.epoch_updates) // cfg.lr_decay_epochs if cfg.lr_decay_epochs > 0 else 0
        return cfg.actor_lr * cfg.lr_decay**k, cfg.critic_lr * cfg.lr_decay**k

    def _accumulate(self, values: dict[str, torch.Tensor]) -> None:
        for k, v in values.items():
            total, n = self._sums.get(k, (0.0, 0))
            self._sums[k] = (total + v, n + 1)

    def _drain(self) -> dict[str, float]:
        out = {k: float(total) / n for k, (total, n) in self._sums.items()}
        self._sums = {}
        return out

    def update(self, step: int) -> dict[str, float] | None:
        """Called once per env step; ``gradient_steps`` updates every ``train_freq`` steps after ``learning_starts``
        (in a ``SeedStack``, the stack runs them for all its seeds at once).

        Returns ``{"loss/critic", "loss/actor", "q/mean", "y/mean"}`` averaged since the last return each time
        ``num_updates`` passes a multiple of ``log_interval``, else ``None`` (reading a loss forces a sync).
        """
        cfg = self.config
        if self.num_steps < max(cfg.learning_starts, cfg.batch_size) or step % cfg.train_freq != 0:
            return None
        logged = self.num_updates // cfg.log_interval
        for _ in range(cfg.gradient_steps):
            batch = self.buffer.sample(cfg.batch_size)
            if self.stack is not None:
                self.stack.submit(self, batch)
            else:
                self.learn(batch)
        return self._drain() if self.num_updates // cfg.log_interval > logged else None

    # ---- evaluation helpers for the notebooks ----
    @torch.no_grad()
    def q_values(self, obs, actions=None) -> np.ndarray:
        """Critic estimates ``(n_critics, N)`` at ``actions`` (default ``mu(s)``) for a batch of observations."""
        obs_t = self._obs_tensor(obs)
        a = (
            self.actor(obs_t)
            if actions is None
            else torch.as_tensor(np.asarray(actions, np.float32), device=self.device)
        )
        return self.critic(obs_t, a).cpu().numpy()

    # ---- checkpoints: tensors and plain data only (torch.load(weights_only=True)); format: CheckpointMixin ----
    def state_dict(self) -> dict:
        """Nets, target nets, optimisers, counters and generator states (the buffer is saved by ``train``)."""
        state = {name: getattr(self, name).state_dict() for name in (*NETS, "actor_opt", "critic_opt")}
        state.update(
            num_steps=self.num_steps,
            num_updates=self.num_updates,
            num_actor_updates=self.num_actor_updates,
            rng=rng_state(self.rng),
            buffer_rng=rng_state(self.buffer.rng),
            torch_gen=self.torch_gen.get_state(),
        )
        if self.noise is not None:
            state["noise"] = {"rng": rng_state(self.noise.rng), "x": torch.as_tensor(self.noise.x)}
        return state

    def load_state_dict(self, state: dict) -> None:
        from seeklib.checkpoint import CheckpointError

        opts = ("actor_opt", "critic_opt")
        same = [set(state.get(n, ())) == set(getattr(self, n).state_dict()) for n in NETS]  # the nets' layout
        same += [len(state[o]["param_groups"][0]["params"]) == len(getattr(self, o).param_groups[0]["params"])
                 for o in opts if o in state]  # fmt: skip
        if "num_actor_updates" not in state or not all(same):
            raise CheckpointError(
                "this checkpoint was written by an older seeklib whose TD3/DDPG networks were laid out differently "
                "(before TD3Agent version 3 made them plain PyTorch: an nn.Linear MLP per critic, one optimiser "
                "state per parameter); train it again with this seeklib"
            )
        for name in (*NETS, *opts):
            getattr(self, name).load_state_dict(state[name])
        self.num_steps = int(state["num_steps"])
        self.num_updates = int(state["num_updates"])
        self.num_actor_updates = int(state["num_actor_updates"])
        set_rng_state(self.rng, state["rng"])
        set_rng_state(self.buffer.rng, state["buffer_rng"])
        self.torch_gen.set_state(state["torch_gen"])
        if self.noise is not None and "noise" in state:
            set_rng_state(self.noise.rng, state["noise"]["rng"])
            self.noise.x = state["noise"]["x"].numpy().astype(np.float64)
