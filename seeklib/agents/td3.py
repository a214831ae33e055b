"""Twin Delayed DDPG (Fujimoto et al. 2018), Algorithm 1 of seed 004, fast on a CPU.

The three fixes TD3 makes to DDPG, and the names the code gives them
-------------------------------------------------------------------

==========================================================================  ===================================
clipped double Q  ``y = r + gamma (1 - terminated) min_{i=1,2} Q'_i(s', a~)``     ``clipped_double_q_target``
target smoothing  ``a~ = clip(mu'(s') + clip(eps, -c, c), low, high)``,
                  ``eps ~ N(0, sigma~^2)``, sigma~ = 0.2, c = 0.5 (x action bound)  ``smoothed_target_action``
delayed updates   actor and targets every ``d = 2`` critic updates              ``policy_delay``
==========================================================================  ===================================

plus the rest of Algorithm 1: critic loss ``sum_i mean_B (y - Q_i(s, a))^2``; actor loss
``-mean_B Q_1(s, mu(s))``; soft targets ``theta' <- tau theta + (1 - tau) theta'`` (tau = 0.005); exploration
``a = clip(mu(s) + N(0, (0.1 bound)^2))``; uniform random actions for the first ``learning_starts`` steps.
``terminated`` stops the bootstrap; a time-limit ``truncated`` does not (the state after a time limit is
not terminal, so its value still counts).

Switching the fixes off (``n_critics=1, policy_delay=1, policy_noise=0``) gives DDPG with TD3's networks and
Gaussian exploration -- the "our DDPG" ablation of the TD3 paper, used by notebook 06.

Speed (no change to the arithmetic): both critics are one ``TwinCritic`` (one ``baddbmm`` per layer); the
actor step asks the critic for ``Q_1`` with its weights as constants (no weight gradients it would throw
away); fused Adam; one fused ``lerp`` per net for the soft update; losses are summed on the tensor side and
read with ``.item()`` only every ``log_interval`` updates. ``benchmarks/bench_td3.py`` measures it against a
plain CleanRL-style loop.

Shapes: ``obs (B, obs_dim)``, ``actions (B, act_dim)``, ``rewards / terminated (B,)``, critic output
``(n_critics, B)``. Actions are in the environment's units (Hopper: [-1, 1]^3; Humanoid: [-0.4, 0.4]^17).
"""

from __future__ import annotations

import copy
import dataclasses
from dataclasses import asdict, dataclass

import gymnasium as gym
import numpy as np
import torch
from torch import nn

from seeklib.agents.base import BatchActing, rng_state, set_rng_state
from seeklib.device import resolve_device
from seeklib.nets.mlp import Actor
from seeklib.nets.twin import TwinCritic
from seeklib.targets import soft_update


@dataclass
class TD3Config:
    """Every hyper-parameter of TD3; defaults are the seed's run and the TD3 paper's (Fujimoto et al. 2018)."""

    gamma: float = 0.99
    """discount factor gamma, in [0, 1)."""
    tau: float = 0.005
    """soft target rate in (0, 1]: theta' <- tau theta + (1 - tau) theta'."""
    actor_lr: float = 3e-4
    """Adam learning rate of the actor (seed: 3e-4)."""
    critic_lr: float = 3e-4
    """Adam learning rate of the critics (seed: 3e-4)."""
    batch_size: int = 256
    """transitions per gradient update N (seed: 256)."""
    buffer_size: int = 1_000_000
    """replay capacity in transitions (memory is only touched as it fills)."""
    learning_starts: int = 25_000
    """env steps of uniform random actions before the first update (TD3 repo: 25,000)."""
    hidden: tuple[int, ...] = (256, 256)
    """hidden widths of the actor and of each critic (seed: 256-256)."""
    exploration_noise: float = 0.1
    """std of the Gaussian exploration noise, as a fraction of the action bound (0.1)."""
    policy_noise: float = 0.2
    """target policy smoothing std sigma~, fraction of the action bound (0.2); 0 switches smoothing off."""
    noise_clip: float = 0.5
    """clip c of the smoothing noise, fraction of the action bound (0.5)."""
    policy_delay: int = 2
    """d: actor and target updates once every d critic updates (2); 1 is DDPG's schedule."""
    n_critics: int = 2
    """critics whose minimum forms the target (2: clipped double Q; 1: DDPG's single critic)."""
    train_freq: int = 1
    """one gradient update every ``train_freq`` env steps (1, as Algorithm 1)."""
    log_interval: int = 100
    """``update`` returns averaged losses every this many updates (``None`` otherwise: fewer syncs)."""
    fused_adam: bool = True
    """use ``torch.optim.Adam(fused=True)`` (same maths, one kernel for all parameters)."""

    def __post_init__(self):
        self.hidden = tuple(int(h) for h in self.hidden)

    def validate(self) -> TD3Config:
        """Raise ``ValueError`` naming the valid range when a field is out of it; returns ``self``."""
        if not 0.0 <= self.gamma < 1.0:
            raise ValueError(f"gamma must be in [0, 1), got {self.gamma}")
        if not 0.0 < self.tau <= 1.0:
            raise ValueError(f"tau must be in (0, 1], got {self.tau}")
        for name in ("actor_lr", "critic_lr"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        for name in ("batch_size", "buffer_size", "policy_delay", "n_critics", "train_freq", "log_interval"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {getattr(self, name)}")
        if self.learning_starts < 0:
            raise ValueError(f"learning_starts must be >= 0, got {self.learning_starts}")
        for name in ("exploration_noise", "policy_noise", "noise_clip"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0 (a fraction of the action bound), got {getattr(self, name)}")
        if not self.hidden or min(self.hidden) < 1:
            raise ValueError(f"hidden must be a non-empty list of positive widths, got {list(self.hidden)}")
        return self


# --------------------------------------------------------------------------------------------------
# The equations, as functions of tensors (tested against hand-computed values)
# --------------------------------------------------------------------------------------------------
def smoothed_target_action(
    mu_next: torch.Tensor,
    noise: torch.Tensor,
    noise_clip: torch.Tensor | float,
    low: torch.Tensor | float,
    high: torch.Tensor | float,
) -> torch.Tensor:
    """Target policy smoothing: ``a~ = clip(mu'(s') + clip(noise, -c, c), low, high)``, all ``(B, act_dim)``.

    ``noise`` is one draw of ``N(0, sigma~^2)`` per entry, already in action units (``sigma~ x bound``);
    ``noise_clip`` is ``c`` in action units (``0.5 x bound``).
    """
    eps = torch.maximum(torch.minimum(noise, torch.as_tensor(noise_clip)), -torch.as_tensor(noise_clip))
    return torch.maximum(torch.minimum(mu_next + eps, torch.as_tensor(high)), torch.as_tensor(low))


def clipped_double_q_target(
    rewards: torch.Tensor, terminated: torch.Tensor, q_next: torch.Tensor, gamma: float
) -> torch.Tensor:
    """``y = r + gamma (1 - terminated) min_i Q'_i(s', a~)``: rewards, terminated ``(B,)``; q_next ``(K, B)``.

    ``terminated`` is 1 only for a true end of the task; a time-limit truncation keeps the bootstrap.
    """
    return rewards + gamma * (1.0 - terminated) * q_next.min(dim=0).values


def _float32_box(space: gym.spaces.Box) -> gym.spaces.Box:
    return gym.spaces.Box(space.low.astype(np.float32), space.high.astype(np.float32), space.shape, np.float32)


def _flat_optimizer_state(opt_state: dict) -> dict:
    """An Adam state over one flat tensor; a state saved per layer (checkpoints written before the
    parameters were flattened) is concatenated in parameter order, which is the flat tensor's order."""
    params = opt_state["param_groups"][0]["params"]
    if len(opt_state["param_groups"]) == 1 and len(params) == 1:
        return opt_state
    if len(opt_state["param_groups"]) != 1:
        raise ValueError("cannot read an optimiser state with several parameter groups; expected one")
    per = [opt_state["state"].get(i, opt_state["state"].get(str(i))) for i in params]
    if any(p is None for p in per):  # no step taken yet: nothing to carry over
        flat_state = {}
    else:
        flat_state = {
            0: {k: (torch.cat([p[k].reshape(-1) for p in per]) if k != "step" else per[0][k]) for k in per[0]}
        }
    group = dict(opt_state["param_groups"][0], params=[0])
    return {"state": flat_state, "param_groups": [group]}


class FlatParams:
    """All parameters of ``module`` as views into one flat tensor, with one flat gradient beside it.

    Adam then steps one tensor instead of one per layer, zeroing the gradients is one ``zero_()``, and the
    soft update of a target is one ``lerp_`` -- the same arithmetic, element for element, with fewer
    kernel launches. ``module.load_state_dict`` copies into the views, so checkpoints are unchanged.
    """

    def __init__(self, module: nn.Module, with_grad: bool = True):
        params = list(module.parameters())
        self.flat = torch.cat([p.detach().reshape(-1) for p in params])
        self.grad = torch.zeros_like(self.flat) if with_grad else None
        offset = 0
        for p in params:
            n = p.numel()
            p.data = self.flat[offset : offset + n].view_as(p)
            if with_grad:
                p.grad = self.grad[offset : offset + n].view_as(p)
            offset += n
        self.param = nn.Parameter(self.flat, requires_grad=with_grad)  # shares storage with the views
        if with_grad:
            self.param.grad = self.grad
        self.module = nn.Module()  # a one-parameter module, so seeklib.targets.soft_update applies as is
        self.module.register_parameter("flat", self.param)

    def zero_grad(self) -> None:
        self.grad.zero_()


class TD3Agent(BatchActing):
    """TD3 with the agent protocol of CONTRIBUTING.md.

    Args:
        obs_space: a 1-D ``Box`` (Hopper-v5: 11 dims, Humanoid-v5: 348 dims).
        action_space: a 1-D bounded ``Box``; noise scales use its half-width ``(high - low) / 2``.
        config: a ``TD3Config`` (defaults: the seed's run).
        device: ``"auto"`` (CUDA if present), ``"cpu"`` or ``"cuda"``.
        seed: seeds the nets' initialisation, the noises, the random start phase and replay sampling.

    Counters: ``num_steps`` transitions observed, ``num_updates`` critic updates, ``num_actor_updates``.
    """

    algo = "td3"

    def __init__(
        self,
        obs_space: gym.Space,
        action_space: gym.Space,
        config: TD3Config | None = None,
        device: str = "auto",
        seed: int = 0,
    ):
        if not isinstance(obs_space, gym.spaces.Box) or len(obs_space.shape) != 1:
            raise ValueError(f"TD3 needs a 1-D Box observation space (e.g. Hopper-v5), got {obs_space}")
        if not isinstance(action_space, gym.spaces.Box) or len(action_space.shape) != 1:
            raise ValueError(f"TD3 needs a 1-D Box action space (continuous control), got {action_space}")
        if not (np.all(np.isfinite(action_space.low)) and np.all(np.isfinite(action_space.high))):
            raise ValueError(f"TD3 needs a bounded action box (finite low and high), got {action_space}")
        self.config = (config or TD3Config()).validate()
        cfg = self.config
        self.obs_space, self.action_space = obs_space, action_space
        self.device = resolve_device(device)
        self.seed = int(seed)
        self.obs_dim, self.act_dim = int(obs_space.shape[0]), int(action_space.shape[0])
        self._low_np = action_space.low.astype(np.float32)
        self._high_np = action_space.high.astype(np.float32)
        self._scale_np = (self._high_np - self._low_np) / 2

        torch.manual_seed(seed)
        self.actor = Actor(
            self.obs_dim, self.act_dim, cfg.hidden, torch.as_tensor(self._low_np), torch.as_tensor(self._high_np)
        ).to(self.device)
        self.critic = TwinCritic(self.obs_dim, self.act_dim, cfg.hidden, cfg.n_critics).to(self.device)
        self.actor_target = copy.deepcopy(self.actor).requires_grad_(False)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        fused = {"fused": True} if cfg.fused_adam else {}
        # One flat tensor per net (see FlatParams); the optimisers and the soft updates act on those.
        self._actor_flat, self._critic_flat = FlatParams(self.actor), FlatParams(self.critic)
        self._actor_target_flat = FlatParams(self.actor_target, with_grad=False)
        self._critic_target_flat = FlatParams(self.critic_target, with_grad=False)
        self.actor_opt = torch.optim.Adam([self._actor_flat.param], lr=cfg.actor_lr, **fused)
        self.critic_opt = torch.optim.Adam([self._critic_flat.param], lr=cfg.critic_lr, **fused)

        dev = self.device
        self._low = torch.as_tensor(self._low_np, device=dev)
        self._high = torch.as_tensor(self._high_np, device=dev)
        scale = torch.as_tensor(self._scale_np, device=dev)
        self._policy_sigma = cfg.policy_noise * scale  # sigma~ in action units, (act_dim,)
        self._noise_clip = cfg.noise_clip * scale  # c in action units, (act_dim,)

        from seeklib.buffers import ReplayBuffer

        self.buffer = ReplayBuffer(cfg.buffer_size, _float32_box(obs_space), _float32_box(action_space), seed=seed)
        self.rng = np.random.default_rng(seed + 10_007)  # exploration noise and the random start phase
        self.num_steps = 0
        self.num_updates = 0
        self.num_actor_updates = 0
        self._sums: dict[str, torch.Tensor] = {}
        self._sum_counts = {"critic": 0, "actor": 0}

    # ---- acting ----
    @torch.no_grad()
    def act(self, obs, explore: bool = True) -> np.ndarray:
        """One action ``(act_dim,)`` float32 in the action box for one observation ``(obs_dim,)``.

        ``explore=True``: uniform random during the first ``learning_starts`` steps, then
        ``clip(mu(s) + N(0, (0.1 bound)^2))``. ``explore=False``: ``mu(s)`` (evaluation, no noise).
        """
        cfg = self.config
        if explore and self.num_steps < cfg.learning_starts:
            return self.rng.uniform(self._low_np, self._high_np).astype(np.float32)
        obs_t = torch.as_tensor(np.asarray(obs, dtype=np.float32), device=self.device).unsqueeze(0)
        a = self.actor(obs_t)[0].cpu().numpy()
        if explore and cfg.exploration_noise > 0:
            a = a + cfg.exploration_noise * self._scale_np * self.rng.standard_normal(self.act_dim)
            a = np.clip(a, self._low_np, self._high_np)
        return a.astype(np.float32)

    def observe(self, obs, action, reward, next_obs, terminated, truncated) -> None:
        """Store ``(s, a, r, s', terminated, truncated)``; ``truncated`` is stored but never stops a bootstrap."""
        self.buffer.add(
            np.asarray(obs, np.float32),
            np.asarray(action, np.float32),
            float(reward),
            np.asarray(next_obs, np.float32),
            bool(terminated),
            bool(truncated),
        )
        self.num_steps += 1

    def on_episode_end(self) -> None:
        """Gaussian exploration has no state to reset."""

    # ---- learning ----
    def _tensors(self, batch) -> tuple[torch.Tensor, ...]:
        dev = self.device

        def t(x):
            return torch.as_tensor(x, device=dev)

        return t(batch.obs), t(batch.actions), t(batch.rewards), t(batch.next_obs), t(batch.terminated)

    @torch.no_grad()
    def target(
        self, next_obs: torch.Tensor, rewards: torch.Tensor, terminated: torch.Tensor, noise: torch.Tensor | None = None
    ) -> torch.Tensor:
        """The critics' regression target y ``(B,)`` (Algorithm 1, lines 9-10).

        ``noise`` ``(B, act_dim)`` in action units replaces the draw from ``N(0, sigma~^2)`` (tests).
        """
        mu_next = self.actor_target(next_obs)
        if noise is None:
            noise = torch.randn_like(mu_next) * self._policy_sigma
        a_next = smoothed_target_action(mu_next, noise, self._noise_clip, self._low, self._high)  # a~
        q_next = self.critic_target(next_obs, a_next)  # (K, B): Q'_i(s', a~)
        return clipped_double_q_target(rewards, terminated, q_next, self.config.gamma)

    def critic_update(self, obs, actions, y) -> tuple[torch.Tensor, torch.Tensor]:
        """One Adam step on ``sum_i mean_B (y - Q_i(s, a))^2``; returns (loss, mean Q) as 0-d tensors."""
        q = self.critic(obs, actions)  # (K, B)
        loss = (q - y).square().mean(dim=1).sum()
        self._critic_flat.zero_grad()
        loss.backward()
        self.critic_opt.step()
        return loss.detach(), q.detach().mean()

    def actor_update(self, obs) -> torch.Tensor:
        """One Adam step on ``-mean_B Q_1(s, mu(s))`` (the deterministic policy gradient), then soft targets."""
        loss = -self.critic.q1(obs, self.actor(obs), detach_params=True).mean()
        self._actor_flat.zero_grad()
        loss.backward()
        self.actor_opt.step()
        # theta' <- tau theta + (1 - tau) theta' (seeklib.targets.soft_update), on the two flat tensors
        soft_update(self._critic_target_flat.module, self._critic_flat.module, self.config.tau)
        soft_update(self._actor_target_flat.module, self._actor_flat.module, self.config.tau)
        return loss.detach()

    def learn(self, batch) -> None:
        """One iteration of Algorithm 1 on a ``Batch``: critic step; every ``policy_delay``-th, actor + targets."""
        obs, actions, rewards, next_obs, terminated = self._tensors(batch)
        y = self.target(next_obs, rewards, terminated)
        loss_q, q_mean = self.critic_update(obs, actions, y)
        self.num_updates += 1
        self._accumulate("critic", {"loss/critic": loss_q, "q/mean": q_mean})
        if self.num_updates % self.config.policy_delay == 0:
            loss_pi = self.actor_update(obs)
            self.num_actor_updates += 1
            self._accumulate("actor", {"loss/actor": loss_pi})

    def _accumulate(self, group: str, values: dict[str, torch.Tensor]) -> None:
        for k, v in values.items():
            self._sums[k] = self._sums[k] + v if k in self._sums else v.clone()
        self._sum_counts[group] += 1

    def _drain(self) -> dict[str, float]:
        out = {}
        for k, v in self._sums.items():
            n = self._sum_counts["actor" if k == "loss/actor" else "critic"]
            out[k] = float(v) / max(n, 1)
        self._sums, self._sum_counts = {}, {"critic": 0, "actor": 0}
        return out

    def update(self, step: int) -> dict[str, float] | None:
        """Called once per env step; learns once every ``train_freq`` steps after ``learning_starts``.

        Returns ``{"loss/critic", "loss/actor", "q/mean"}`` averaged over the last ``log_interval`` updates
        every ``log_interval`` updates, else ``None`` (reading a loss forces a sync; most steps skip it).
        """
        cfg = self.config
        if self.num_steps < max(cfg.learning_starts, cfg.batch_size) or step % cfg.train_freq != 0:
            return None
        self.learn(self.buffer.sample(cfg.batch_size))
        if self.num_updates % cfg.log_interval == 0:
            return self._drain()
        return None

    # ---- evaluation helpers for the notebook ----
    @torch.no_grad()
    def q_values(self, obs, actions=None) -> np.ndarray:
        """Critic estimates ``(n_critics, B)`` at ``actions`` (default ``mu(s)``) for observations ``(B, obs_dim)``."""
        obs_t = torch.as_tensor(np.asarray(obs, np.float32), device=self.device)
        a = (
            self.actor(obs_t)
            if actions is None
            else torch.as_tensor(np.asarray(actions, np.float32), device=self.device)
        )
        return self.critic(obs_t, a).cpu().numpy()

    # ---- checkpoints: tensors and plain data only (torch.load(weights_only=True)) ----
    def state_dict(self) -> dict:
        """Nets, target nets, optimisers, counters and generator states (the buffer is saved by ``train``)."""
        return {
            "actor": self.actor.state_dict(),
            "critic": self.critic.state_dict(),
            "actor_target": self.actor_target.state_dict(),
            "critic_target": self.critic_target.state_dict(),
            "actor_opt": self.actor_opt.state_dict(),
            "critic_opt": self.critic_opt.state_dict(),
            "num_steps": self.num_steps,
            "num_updates": self.num_updates,
            "num_actor_updates": self.num_actor_updates,
            "rng": rng_state(self.rng),
            "buffer_rng": rng_state(self.buffer.rng),
            "torch_rng": torch.get_rng_state(),
        }

    def load_state_dict(self, state: dict) -> None:
        for name in ("actor", "critic", "actor_target", "critic_target"):
            getattr(self, name).load_state_dict(state[name])
        for name in ("actor_opt", "critic_opt"):
            getattr(self, name).load_state_dict(_flat_optimizer_state(state[name]))
        self.num_steps = int(state["num_steps"])
        self.num_updates = int(state["num_updates"])
        self.num_actor_updates = int(state["num_actor_updates"])
        set_rng_state(self.rng, state["rng"])
        set_rng_state(self.buffer.rng, state["buffer_rng"])
        if "torch_rng" in state:
            torch.set_rng_state(state["torch_rng"])

    def checkpoint(self) -> dict:
        """``{"algo", "config", "obs_space", "action_space", "seed", "state"}`` -- data only."""
        from seeklib.checkpoint import space_to_dict

        return {
            "algo": self.algo,
            "config": asdict(self.config),
            "obs_space": space_to_dict(self.obs_space),
            "action_space": space_to_dict(self.action_space),
            "seed": self.seed,
            "state": self.state_dict(),
        }

    @classmethod
    def from_checkpoint(cls, payload: dict, device: str = "auto") -> TD3Agent:
        """Rebuild an agent from ``checkpoint()``'s payload (e.g. via ``seeklib.load_agent``)."""
        from seeklib.checkpoint import space_from_dict

        names = {f.name for f in dataclasses.fields(TD3Config)}
        config = TD3Config(**{k: v for k, v in payload["config"].items() if k in names})
        agent = cls(
            space_from_dict(payload["obs_space"]),
            space_from_dict(payload["action_space"]),
            config,
            device=device,
            seed=int(payload.get("seed", 0)),
        )
        agent.load_state_dict(payload["state"])
        return agent

    @classmethod
    def default_config(cls) -> TD3Config:
        return TD3Config()


def value_estimate_bias(
    agent: TD3Agent, env: gym.Env, episodes: int = 5, seed: int = 2_000_000, horizon: int | None = None
) -> dict[str, float]:
    """Critic estimate ``Q_1(s, mu(s))`` against the true discounted return of ``mu`` from ``s`` (TD3 paper Fig. 1).

    Runs ``episodes`` noise-free episodes (reset seeds ``seed + i``). At every visited state the Monte-Carlo
    return ``G_t = sum_k gamma^k r_{t+k}`` is exact when the episode terminated; after a time-limit
    truncation only states with at least ``horizon`` steps left are kept (default ``3 / (1 - gamma)``, where
    the missing tail weighs ``gamma^horizon`` < 5 %). Returns ``{"q_estimate", "mc_return", "bias",
    "states"}`` -- means over the kept states; ``bias = q_estimate - mc_return`` (> 0: overestimation).
    """
    gamma = agent.config.gamma
    horizon = int(round(3 / (1 - gamma))) if horizon is None else int(horizon)
    q_all, g_all = [], []
    for i in range(episodes):
        obs, _ = env.reset(seed=seed + i)
        states, rewards, terminated, truncated = [obs], [], False, False
        while not (terminated or truncated):
            obs, r, terminated, truncated, _ = env.step(agent.act(obs, explore=False))
            rewards.append(float(r))
            states.append(obs)
        g, returns = 0.0, np.zeros(len(rewards))
        for t in range(len(rewards) - 1, -1, -1):
            g = rewards[t] + gamma * g
            returns[t] = g
        keep = len(rewards) if terminated else max(0, len(rewards) - horizon)
        if keep:
            q_all.append(agent.q_values(np.stack(states[:keep]))[0])
            g_all.append(returns[:keep])
    if not q_all:
        return {"q_estimate": float("nan"), "mc_return": float("nan"), "bias": float("nan"), "states": 0}
    q, g = np.concatenate(q_all), np.concatenate(g_all)
    return {
        "q_estimate": float(q.mean()),
        "mc_return": float(g.mean()),
        "bias": float((q - g).mean()),
        "states": int(q.size),
    }


def follow_camera(env: gym.Env) -> bool:
    """Point MuJoCo's render camera at the body gymnasium's camera config means it to track.

    gymnasium's MuJoCo envs name a ``trackbodyid`` (Hopper's torso) but render with a *free* camera whose
    ``lookat`` stays where it started, so an agent that travels -- Hopper hops away forward -- leaves the frame.
    Moving ``lookat`` to that body before each frame keeps it in the middle. Returns False (and does nothing)
    for an env without a MuJoCo viewer yet (call ``env.render()`` once first) or without a tracked body.
    """
    u = env.unwrapped
    renderer = getattr(u, "mujoco_renderer", None)
    viewer = getattr(renderer, "viewer", None)
    body = (getattr(renderer, "default_cam_config", None) or {}).get("trackbodyid")
    if viewer is None or body is None or body < 0:
        return False
    viewer.cam.lookat[:] = u.data.xpos[body]
    return True


def record_frames(
    agent: TD3Agent,
    env: gym.Env,
    max_frames: int = 300,
    every: int = 2,
    seed: int = 3_000_000,
    info: dict | None = None,
):
    """RGB frames ``(H, W, 3)`` of one noise-free episode of ``env`` (made with ``render_mode="rgb_array"``),
    one every ``every`` steps, at most ``max_frames``, the camera following the agent (``follow_camera``); also
    returns the return of the steps flown. The episode stops at ``max_frames`` frames, so its return is that of
    a capped episode, not an evaluation; ``info`` (a dict), if given, receives ``steps`` (flown), ``max_steps``
    (the cap, ``(max_frames - 1) * every``) and ``capped`` (whether the cap, not the env, ended it)."""

    def frame():
        follow_camera(env)
        return env.render()

    obs, _ = env.reset(seed=seed)
    env.render()  # creates the MuJoCo viewer, whose camera follow_camera moves
    frames, ret, t, done = [frame()], 0.0, 0, False
    while not done and len(frames) < max_frames:
        obs, r, terminated, truncated, _ = env.step(agent.act(obs, explore=False))
        ret += float(r)
        t += 1
        done = terminated or truncated
        if t % every == 0:
            frames.append(frame())
    if info is not None:
        info.update(steps=t, max_steps=(max_frames - 1) * every, capped=not done)
    return frames, ret


def parameter_count(module: nn.Module) -> int:
    """Number of trainable scalars in ``module``."""
    return sum(p.numel() for p in module.parameters())
