"""Deep Deterministic Policy Gradient (Lillicrap et al. 2016) as seed 003 writes it, eq. 1-5.

The equations, and the names the code gives them
------------------------------------------------

=====================================================================  ==========================
eq. 1  ``a_t = mu(s_t | theta_mu) + N_t``  (clipped to [-1, 1])        ``act``: ``mu`` + noise
eq. 2  ``y_t = q(s_t, a_t | theta_q)``                                  ``q``
eq. 3  ``y^_t = R_t + gamma (1 - terminated) q'(s_{t+1}, mu'(s_{t+1}))``  ``y`` (``q_next``)
eq. 4  ``L(theta_q) = E[(y_t - y^_t)^2]``                               ``loss/critic``
eq. 5  ``L(theta_mu) = -E[q(s_t, mu(s_t))]``                            ``loss/actor``
=====================================================================  ==========================

*Eq. 3 as printed* bootstraps from ``q'(s_t, mu'(s_t))`` -- the value of the state the agent is already in,
not of the one it moved to. That target never "sees" the consequence of an action (``R_t`` is the only
part of ``y^`` that depends on ``a_t``), so the critic learns a one-step reward model plus a constant.
The correct Bellman target uses ``s_{t+1}``; ``DDPGConfig(target_state="seed")`` keeps the printed form so
lesson 04 can measure what it costs. ``terminated`` stops the bootstrap; a time-limit ``truncated`` does not.

Networks: ``Dict`` observations ``{"image": uint8 (C, H, W), "sensor": (C // 3,)}`` use listings 1-2
(``seeklib.nets.seed_ddpg``); vector observations use the MLP actor and critic of ``seeklib.nets.mlp``.
The actor works in the normalised action box ``[-1, 1]^n``; ``act`` maps onto the environment's box.

Optimiser (section 3.4): SGD, learning rate 2e-3, decayed x0.1 every 100 *epochs*. An epoch here is
``epoch_updates`` gradient updates (default 1,000; the seed's PyTorch-Lightning loop never says how many
batches its epoch held). ``optimizer="adam"`` and ``"sgd_momentum"`` are the alternatives lesson 04 measures.
"""

from __future__ import annotations

import copy
import dataclasses
from dataclasses import asdict, dataclass, field

import gymnasium as gym
import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from seeklib.agents.base import BatchActing, rng_state, set_rng_state
from seeklib.device import resolve_device
from seeklib.noise import make_noise
from seeklib.targets import hard_update, soft_update

OPTIMIZERS = ("sgd", "sgd_momentum", "adam")
NOISES = ("ou", "ou_seed", "gaussian", "none")
TARGET_STATES = ("next", "seed")


@dataclass
class DDPGConfig:
    """Every hyper-parameter of DDPG; the defaults are seed 003's where it gives one."""

    gamma: float = 0.99
    """discount factor gamma in [0, 1)."""
    tau: float = 0.001
    """soft target rate, theta' <- tau theta + (1 - tau) theta', applied after every update (seed: 0.001)."""
    batch_size: int = 64
    """transitions per gradient update."""
    buffer_size: int = 100_000
    """replay capacity (transitions)."""
    learning_starts: int = 1_000
    """env steps of uniform-random actions before the first update."""
    train_freq: int = 1
    """update every ``train_freq`` env steps ..."""
    gradient_steps: int = 1
    """... with this many gradient updates each time."""
    optimizer: str = "sgd"
    """``sgd`` (seed), ``sgd_momentum`` (SGD with ``momentum``) or ``adam``."""
    actor_lr: float = 2e-3
    """actor learning rate (seed: 2e-3)."""
    critic_lr: float = 2e-3
    """critic learning rate (seed: 2e-3)."""
    momentum: float = 0.9
    """momentum of ``sgd_momentum``."""
    lr_decay: float = 0.1
    """multiply both learning rates by this every ``lr_decay_epochs`` epochs (seed: 0.1) ..."""
    lr_decay_epochs: int = 100
    """... (seed: 100); 0 turns the decay off."""
    epoch_updates: int = 1_000
    """gradient updates per "epoch" (the unit of the seed's 300-epoch schedule)."""
    noise: str = "ou"
    """exploration noise N_t: ``ou`` (sigma g sqrt(dt)), ``ou_seed`` (eq. 10 as printed: sigma g dt),
    ``gaussian`` or ``none``."""
    noise_sigma: float = 0.2
    """sigma of the noise (seed: 0.2)."""
    ou_theta: float = 0.15
    """OU mean reversion theta (seed: 0.15)."""
    ou_dt: float = 0.01
    """OU time step dt (seed: 0.01)."""
    target_state: str = "next"
    """``next``: y = R + gamma q'(s_{t+1}, mu'(s_{t+1})) (correct); ``seed``: eq. 3 as printed, s_t."""
    reward_scale: float = 1.0
    """rewards are multiplied by this inside the target (changes Q magnitudes, not the optimal policy)."""
    hidden: list[int] = field(default_factory=lambda: [256, 256])
    """hidden sizes of the MLP actor and critic (vector observations only)."""
    max_grad_norm: float = 0.0
    """clip gradient norms to this (0: no clipping)."""
    weight_decay: float = 0.0
    """L2 penalty of the critic's optimiser."""

    def validate(self) -> DDPGConfig:
        """Raise ``ValueError`` naming the valid values when a field is out of range."""
        if self.optimizer not in OPTIMIZERS:
            raise ValueError(f"unknown optimizer {self.optimizer!r}; valid: {', '.join(OPTIMIZERS)}")
        if self.noise not in NOISES:
            raise ValueError(f"unknown noise {self.noise!r}; valid: {', '.join(NOISES)}")
        if self.target_state not in TARGET_STATES:
            raise ValueError(f"unknown target_state {self.target_state!r}; valid: {', '.join(TARGET_STATES)}")
        if not 0.0 <= self.gamma < 1.0:
            raise ValueError(f"gamma must be in [0, 1), got {self.gamma}")
        if not 0.0 < self.tau <= 1.0:
            raise ValueError(f"tau must be in (0, 1], got {self.tau}")
        for name in ("batch_size", "buffer_size", "train_freq", "gradient_steps", "epoch_updates"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.learning_starts < 0:
            raise ValueError(f"learning_starts must be >= 0, got {self.learning_starts}")
        return self

    @classmethod
    def from_dict(cls, d: dict) -> DDPGConfig:
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - names)
        if unknown:
            raise ValueError(f"unknown DDPGConfig field(s) {unknown}; valid: {', '.join(sorted(names))}")
        return cls(**d)


# ---------------------------------------------------------------------------------------------------
# Networks: one calling convention, actor(obs) and critic(obs, a), for vector and dict observations
# ---------------------------------------------------------------------------------------------------
class _ImageActor(nn.Module):
    def __init__(self, image_shape, action_dim):
        super().__init__()
        from seeklib.nets.seed_ddpg import SeedActor

        self.net = SeedActor(image_shape, action_dim)

    def forward(self, obs: dict) -> torch.Tensor:
        return self.net(obs["image"], obs["sensor"])


class _ImageCritic(nn.Module):
    def __init__(self, image_shape, action_dim):
        super().__init__()
        from seeklib.nets.seed_ddpg import SeedCritic

        self.net = SeedCritic(image_shape, action_dim)

    def forward(self, obs: dict, action: torch.Tensor) -> torch.Tensor:
        return self.net(obs["image"], obs["sensor"], action)


class _VecActor(nn.Module):
    def __init__(self, obs_dim, action_dim, hidden):
        super().__init__()
        from seeklib.nets.mlp import Actor

        self.net = Actor(obs_dim, action_dim, hidden)  # tanh output in [-1, 1]

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.net(obs.float())


class _VecCritic(nn.Module):
    def __init__(self, obs_dim, action_dim, hidden):
        super().__init__()
        from seeklib.nets.mlp import Critic

        self.net = Critic(obs_dim, action_dim, hidden)

    def forward(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        return self.net(obs.float(), action)


def build_nets(obs_space: gym.Space, action_dim: int, hidden) -> tuple[nn.Module, nn.Module]:
    """Listings 1-2 for ``Dict(image, sensor)`` observations, MLPs for 1-D ``Box`` observations."""
    if isinstance(obs_space, gym.spaces.Dict):
        if set(obs_space.spaces) != {"image", "sensor"}:
            raise ValueError(f"Dict observations must have keys 'image' and 'sensor', got {sorted(obs_space.spaces)}")
        shape = obs_space["image"].shape
        return _ImageActor(shape, action_dim), _ImageCritic(shape, action_dim)
    if isinstance(obs_space, gym.spaces.Box) and len(obs_space.shape) == 1:
        d = obs_space.shape[0]
        return _VecActor(d, action_dim, hidden), _VecCritic(d, action_dim, hidden)
    raise ValueError(f"DDPG supports 1-D Box or Dict(image, sensor) observations, got {obs_space}")


def ddpg_target(reward, terminated, q_next, gamma: float, reward_scale: float = 1.0) -> torch.Tensor:
    """Eq. 3 (corrected): ``y = reward_scale * R + gamma * (1 - terminated) * q_next``, all ``(B,)``."""
    return reward_scale * reward + gamma * (1.0 - terminated) * q_next


def _make_optimizer(kind: str, params, lr: float, momentum: float, weight_decay: float = 0.0):
    if kind == "sgd":
        return torch.optim.SGD(params, lr=lr, weight_decay=weight_decay)
    if kind == "sgd_momentum":
        return torch.optim.SGD(params, lr=lr, momentum=momentum, weight_decay=weight_decay)
    return torch.optim.Adam(params, lr=lr, weight_decay=weight_decay)


class DDPGAgent(BatchActing):
    """DDPG with the agent protocol of CONTRIBUTING.md (``act``, ``observe``, ``update``, checkpoints).

    Args:
        obs_space: 1-D ``Box`` (state mode) or ``Dict(image=uint8 (C, H, W), sensor=(C // 3,))`` (image mode).
        action_space: a ``Box``; the actor's tanh output ``[-1, 1]`` is mapped linearly onto it.
        config: a ``DDPGConfig`` (defaults: seed 003).
        device: ``"auto"`` (CUDA if present), ``"cpu"`` or ``"cuda"``.
        seed: seeds the nets' init, the noise, the replay sampling and the warm-up actions.
    """

    algo = "ddpg"

    def __init__(
        self,
        obs_space: gym.Space,
        action_space: gym.Space,
        config: DDPGConfig | None = None,
        device: str = "auto",
        seed: int = 0,
    ):
        if not isinstance(action_space, gym.spaces.Box) or len(action_space.shape) != 1:
            raise ValueError(f"DDPG needs a 1-D Box action space, got {action_space}")
        self.config = (config or DDPGConfig()).validate()
        cfg = self.config
        self.obs_space, self.action_space = obs_space, action_space
        self.device = resolve_device(device)
        self.seed = int(seed)
        self.action_dim = int(action_space.shape[0])
        self._low = action_space.low.astype(np.float32)
        self._high = action_space.high.astype(np.float32)
        self._dict_obs = isinstance(obs_space, gym.spaces.Dict)

        torch.manual_seed(seed)
        self.actor, self.critic = build_nets(obs_space, self.action_dim, cfg.hidden)
        self.actor.to(self.device)
        self.critic.to(self.device)
        self.actor_target = copy.deepcopy(self.actor).requires_grad_(False)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        self.build_optimizers()
        self.noise = None
        if cfg.noise != "none":
            kw = {"theta": cfg.ou_theta, "dt": cfg.ou_dt} if cfg.noise.startswith("ou") else {}
            self.noise = make_noise(cfg.noise, self.action_dim, cfg.noise_sigma, seed=seed, **kw)

        from seeklib.buffers import ReplayBuffer

        norm_space = gym.spaces.Box(-1.0, 1.0, (self.action_dim,), np.float32)
        self.buffer = ReplayBuffer(cfg.buffer_size, obs_space, norm_space, seed=seed)
        self.rng = np.random.default_rng(seed + 10_007)
        self.num_updates = 0
        self.num_steps = 0  # transitions observed

    def build_optimizers(self) -> None:
        """(Re)create both optimisers over the current nets' parameters."""
        cfg = self.config
        self.actor_opt = _make_optimizer(cfg.optimizer, self.actor.parameters(), cfg.actor_lr, cfg.momentum)
        self.critic_opt = _make_optimizer(
            cfg.optimizer, self.critic.parameters(), cfg.critic_lr, cfg.momentum, cfg.weight_decay
        )

    # ---- actions: the actor lives in [-1, 1]^n, the env in [low, high]^n ----
    def _to_env(self, a: np.ndarray) -> np.ndarray:
        return (self._low + (a + 1.0) * 0.5 * (self._high - self._low)).astype(np.float32)

    def _from_env(self, a) -> np.ndarray:
        a = np.asarray(a, dtype=np.float32)
        return np.clip(2.0 * (a - self._low) / (self._high - self._low) - 1.0, -1.0, 1.0)

    def _obs_tensor(self, obs, batched: bool):
        def conv(x):
            t = torch.as_tensor(np.asarray(x), device=self.device)
            return t if batched else t.unsqueeze(0)

        if self._dict_obs:
            return {k: conv(obs[k]) for k in ("image", "sensor")}
        return conv(obs)

    @torch.no_grad()
    def act(self, obs, explore: bool = True) -> np.ndarray:
        """Eq. 1 for one observation: ``mu(s) + N_t`` clipped to [-1, 1] (``explore=False``: ``mu(s)``).

        Before ``learning_starts`` transitions, exploring actions are uniform in the action box.
        Returns an array ``(action_dim,)`` in the environment's action box.
        """
        if explore and self.num_steps < self.config.learning_starts:
            return self._to_env(self.rng.uniform(-1.0, 1.0, self.action_dim).astype(np.float32))
        mu = self.actor(self._obs_tensor(obs, batched=False))[0].float().cpu().numpy()
        if explore and self.noise is not None:
            mu = np.clip(mu + self.noise.sample(), -1.0, 1.0)
        return self._to_env(mu)

    def observe(self, obs, action, reward, next_obs, terminated, truncated) -> None:
        """Store one transition (the action as given to the env; kept normalised to [-1, 1])."""
        self.buffer.add(obs, self._from_env(action), float(reward), next_obs, bool(terminated), bool(truncated))
        self.num_steps += 1

    def on_episode_end(self) -> None:
        """Restart the OU process at its mean for the next episode."""
        if self.noise is not None:
            self.noise.reset()

    # ---- learning ----
    def current_lr(self) -> tuple[float, float]:
        """Actor and critic learning rates after the step decay (x lr_decay every lr_decay_epochs)."""
        cfg = self.config
        k = (self.num_updates // cfg.epoch_updates) // cfg.lr_decay_epochs if cfg.lr_decay_epochs > 0 else 0
        f = cfg.lr_decay**k
        return cfg.actor_lr * f, cfg.critic_lr * f

    def _set_lr(self) -> None:
        a_lr, c_lr = self.current_lr()
        for g in self.actor_opt.param_groups:
            g["lr"] = a_lr
        for g in self.critic_opt.param_groups:
            g["lr"] = c_lr

    def critic_loss(self, batch) -> dict[str, torch.Tensor]:
        """Eq. 2-4 on a torch batch (``Batch.to_torch``): ``q``, ``q_next``, ``y`` (all (B,)) and ``loss``."""
        cfg = self.config
        with torch.no_grad():
            s_boot = batch.next_obs if cfg.target_state == "next" else batch.obs  # "seed": eq. 3 as printed
            q_next = self.critic_target(s_boot, self.actor_target(s_boot))
            y = ddpg_target(batch.rewards.float(), batch.terminated.float(), q_next, cfg.gamma, cfg.reward_scale)
        q = self.critic(batch.obs, batch.actions.float())  # eq. 2
        return {"q": q, "q_next": q_next, "y": y, "loss": F.mse_loss(q, y)}  # eq. 4

    def actor_loss(self, obs) -> torch.Tensor:
        """Eq. 5: ``-mean_B q(s, mu(s))`` (a scalar)."""
        return -self.critic(obs, self.actor(obs)).mean()

    def _step(self, opt, loss, params) -> None:
        opt.zero_grad(set_to_none=True)
        loss.backward()
        if self.config.max_grad_norm > 0:
            nn.utils.clip_grad_norm_(params, self.config.max_grad_norm)
        opt.step()

    def learn(self, batch) -> dict[str, float]:
        """One critic step (eq. 4), one actor step (eq. 5) on the updated critic, then soft target updates."""
        cfg = self.config
        self._set_lr()
        out = self.critic_loss(batch)
        self._step(self.critic_opt, out["loss"], self.critic.parameters())
        self.critic.requires_grad_(False)  # the actor's gradient flows *through* q, not into it
        actor_loss = self.actor_loss(batch.obs)
        self._step(self.actor_opt, actor_loss, self.actor.parameters())
        self.critic.requires_grad_(True)
        soft_update(self.critic_target, self.critic, cfg.tau)
        soft_update(self.actor_target, self.actor, cfg.tau)
        self.num_updates += 1
        return {
            "loss/critic": out["loss"].item(),
            "loss/actor": actor_loss.item(),
            "q/mean": out["q"].mean().item(),
            "y/mean": out["y"].mean().item(),
            "lr/actor": self.actor_opt.param_groups[0]["lr"],
        }

    def update(self, step: int) -> dict[str, float] | None:
        """Called once per env step; learns every ``train_freq`` steps after ``learning_starts``."""
        cfg = self.config
        if len(self.buffer) < max(cfg.learning_starts, cfg.batch_size) or step % cfg.train_freq != 0:
            return None
        info = None
        for _ in range(cfg.gradient_steps):
            batch = self.buffer.sample(cfg.batch_size).to_torch(self.device)
            info = self.learn(batch)
        return info

    # ---- checkpoints: plain data and tensors only (torch.load(weights_only=True)) ----
    def state_dict(self, include_buffer: bool = False) -> dict:
        """Nets, optimisers, counters, generator states; the replay buffer only if ``include_buffer``
        (``seeklib.train`` saves it separately, in the ``replay-<step>.pt`` its checkpoint names)."""
        state = {
            "actor": self.actor.state_dict(),
            "critic": self.critic.state_dict(),
            "actor_target": self.actor_target.state_dict(),
            "critic_target": self.critic_target.state_dict(),
            "actor_opt": self.actor_opt.state_dict(),
            "critic_opt": self.critic_opt.state_dict(),
            "num_updates": self.num_updates,
            "num_steps": self.num_steps,
            "rng": rng_state(self.rng),
            "noise": _noise_state(self.noise),
            "buffer_rng": rng_state(self.buffer.rng),
        }
        if include_buffer:
            state["buffer"] = self.buffer.state_dict()
        return state

    def load_state_dict(self, state: dict) -> None:
        self.actor.load_state_dict(state["actor"])
        self.critic.load_state_dict(state["critic"])
        self.actor_target.load_state_dict(state["actor_target"])
        self.critic_target.load_state_dict(state["critic_target"])
        self.actor_opt.load_state_dict(state["actor_opt"])
        self.critic_opt.load_state_dict(state["critic_opt"])
        self.num_updates = int(state["num_updates"])
        self.num_steps = int(state["num_steps"])
        set_rng_state(self.rng, state["rng"])
        _set_noise_state(self.noise, state.get("noise"))
        if "buffer" in state:
            self.buffer.load_state_dict(state["buffer"])
        set_rng_state(self.buffer.rng, state["buffer_rng"])

    def checkpoint(self, include_buffer: bool = False) -> dict:
        """``{"algo", "config", "obs_space", "action_space", "seed", "state"}`` -- data only."""
        from seeklib.checkpoint import space_to_dict

        return {
            "algo": self.algo,
            "config": asdict(self.config),
            "obs_space": space_to_dict(self.obs_space),
            "action_space": space_to_dict(self.action_space),
            "seed": self.seed,
            "state": self.state_dict(include_buffer=include_buffer),
        }

    @classmethod
    def from_checkpoint(cls, payload: dict, device: str = "auto") -> DDPGAgent:
        from seeklib.checkpoint import space_from_dict

        agent = cls(
            space_from_dict(payload["obs_space"]),
            space_from_dict(payload["action_space"]),
            DDPGConfig.from_dict(payload["config"]),
            device=device,
            seed=int(payload.get("seed", 0)),
        )
        agent.load_state_dict(payload["state"])
        return agent

    def sync_targets(self) -> None:
        """theta' <- theta for both nets (used by tests and the notebooks' demonstrations)."""
        hard_update(self.actor_target, self.actor)
        hard_update(self.critic_target, self.critic)


def _noise_state(noise) -> dict | None:
    if noise is None:
        return None
    out = {"rng": rng_state(noise.rng)}
    if hasattr(noise, "x"):
        out["x"] = torch.as_tensor(noise.x)
    return out


def _set_noise_state(noise, d: dict | None) -> None:
    if noise is None or d is None:
        return
    set_rng_state(noise.rng, d["rng"])
    if "x" in d:
        noise.x = d["x"].numpy().astype(np.float64)
