"""D3QN: Dueling Double DQN with prioritized replay on Atari (seed 004, section 3.1), fast on a CPU.

The four ingredients, each switchable for ablations (``D3QNConfig.double / dueling / prioritized``):

* DQN (Mnih et al. 2015): minimise Huber(Q(s, a) - y) with y = r + gamma (1 - terminated) max_a' Q'(s', a').
* Double DQN (van Hasselt et al. 2016): the online net selects, the target net evaluates,
  y = r + gamma (1 - terminated) Q'(s', argmax_a' Q(s', a')).
* Dueling (Wang et al. 2016): Q = V + (A - mean_a A)  (``seeklib.nets.atari.dueling_aggregate``).
* Prioritized replay (Schaul et al. 2016): P(i) ~ p_i^alpha, loss weighted by w_i = (N P(i))^-beta / max w.

Departures from the seed, each stated in notebook 05 with its reason: n-step returns (``n_step``, y uses
the m-step return and gamma^m), Adam's epsilon 1.5e-4 (Hessel et al. 2018), and a "modern" epsilon schedule
(linear 1 -> 0.01 over 100k steps) next to the seed's "learning mode" (epsilon = 1 for 50k steps, then a
linear decrease to the floor 0.1), selectable by ``eps_schedule``.

Speed: bf16 autocast + channels-last convolutions where the hardware has native bf16 (``precision="auto"``:
a GPU, or a CPU with AVX-512-BF16 / AMX; on an AVX2-only CPU bf16 is emulated and ~5x *slower*, so "auto"
stays in fp32 there), a frame buffer that stores each frame once and
samples with a vectorised sum tree, and ``train_d3qn`` -- a training loop over ale-py's C++ vector env that
acts for ``num_envs`` games with one batched forward pass.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
import torch.nn.functional as F
from tqdm.auto import tqdm

from seeklib.agents.base import CheckpointMixin, rng_state, set_rng_state
from seeklib.buffers.frame_buffer import FrameReplayBuffer, PrioritizedFrameReplayBuffer
from seeklib.device import autocast_context, keep_freed_memory, resolve_device
from seeklib.nets.atari import DuelingQNetwork
from seeklib.targets import hard_update

EPS_SCHEDULES = ("modern", "seed")
PRECISIONS = ("auto", "bf16", "fp32")


def native_bf16(device: torch.device) -> bool:
    """True where bf16 matmuls/convolutions run in hardware: CUDA, or a CPU with AVX-512-BF16 or AMX.

    Measured on an AVX2-only EPYC: the batch-32 update took ~5x longer under bf16 autocast than in fp32
    (emulated bf16); on AMX CPUs it is ~2x faster (NOTES.md).
    """
    if device.type == "cuda":
        return True
    try:
        flags = open("/proc/cpuinfo").read()
    except OSError:
        return False
    return any(f in flags for f in (" avx512_bf16", " amx_bf16"))


SEED_EPS_HOLD_STEPS = 50_000  # seed 004, modification 3: epsilon = 1 for the first 50,000 steps
SEED_EPS_FLOOR = 0.1  # ... then decreasing step by step, never below 0.1


@dataclass
class D3QNConfig:
    """Hyper-parameters of D3QN. Steps are agent steps (1 agent step = 4 emulator frames)."""

    gamma: float = 0.99  # discount factor, [0, 1)
    lr: float = 1e-4  # Adam learning rate (seed 004: 1e-4)
    adam_eps: float = 1.5e-4  # Adam epsilon (Rainbow's value; torch's 1e-8 is unstable with rare large grads)
    batch_size: int = 32  # transitions per update (seed 004: 32)
    buffer_size: int = 100_000  # replay capacity in frames (~transitions); 1M takes 7.1 GB
    learning_starts: int = 20_000  # agent steps of pure exploration before the first update
    train_freq: int = 8  # agent steps per gradient update (replay ratio 1/train_freq; lesson 05 says why 8)
    target_period: int = 500  # gradient updates between hard copies online -> target (4,000 agent steps)
    n_step: int = 3  # n of the n-step return (1 = the seed's one-step target)
    double: bool = True  # Double DQN target (online net selects, target net evaluates)
    dueling: bool = True  # dueling head Q = V + A - mean A; False = the Nature-DQN head
    prioritized: bool = True  # proportional prioritized replay; False = uniform replay
    alpha: float = 0.5  # PER prioritisation exponent, [0, 1]
    beta0: float = 0.4  # PER initial importance-sampling exponent, annealed to 1
    beta_steps: int = 125_000  # gradient updates over which beta reaches 1
    per_eps: float = 1e-6  # PER: p = |delta| + per_eps
    huber_delta: float = 1.0  # Huber loss threshold (in reward units, rewards clipped to [-1, 1])
    max_grad_norm: float = 10.0  # gradient clipping by global norm
    eps_schedule: str = "modern"  # "modern" (linear to eps_end) | "seed" (hold 1.0 for 50k, then to 0.1)
    eps_end: float = 0.01  # "modern": final epsilon
    eps_decay_steps: int = 100_000  # agent steps of the linear decrease (both schedules)
    hidden: int = 512  # width of each dueling stream's hidden layer
    precision: str = "auto"  # "auto" | "bf16" (autocast + channels-last) | "fp32"; auto = bf16 where native
    num_envs: int = 8  # games stepped together by train_d3qn (one batched forward pass to act)

    def __post_init__(self):
        if self.eps_schedule not in EPS_SCHEDULES:
            raise ValueError(f"unknown eps_schedule {self.eps_schedule!r}; valid: {', '.join(EPS_SCHEDULES)}")
        if not 0.0 <= self.gamma <= 1.0:
            raise ValueError(f"gamma must be in [0, 1], got {self.gamma}")
        for name in ("batch_size", "train_freq", "target_period", "n_step", "num_envs", "eps_decay_steps"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.precision not in PRECISIONS:
            raise ValueError(f"unknown precision {self.precision!r}; valid: {', '.join(PRECISIONS)}")
        if self.buffer_size < 4 * (4 + self.n_step) * self.num_envs:
            raise ValueError(f"buffer_size {self.buffer_size} is too small for num_envs={self.num_envs}")


def epsilon_at(step: int, cfg: D3QNConfig) -> float:
    """Exploration rate after ``step`` agent steps.

    modern: 1 -> ``eps_end`` linearly over ``eps_decay_steps``, then constant.
    seed:   1 for the first 50,000 steps, then 1 -> 0.1 linearly over ``eps_decay_steps``, then 0.1.
    """
    if cfg.eps_schedule == "seed":
        hold, floor = SEED_EPS_HOLD_STEPS, SEED_EPS_FLOOR
    else:
        hold, floor = 0, cfg.eps_end
    frac = min(1.0, max(0, step - hold) / cfg.eps_decay_steps)
    return 1.0 + frac * (floor - 1.0)


def double_dqn_targets(
    rewards: torch.Tensor,
    terminated: torch.Tensor,
    discounts: torch.Tensor,
    q_next_online: torch.Tensor,
    q_next_target: torch.Tensor,
    double: bool = True,
) -> torch.Tensor:
    """y = R + gamma^m (1 - terminated) Q'(s', a*), all ``(B,)``; ``q_next_*`` are ``(B, A)``.

    a* = argmax_a Q(s', a) (online net) when ``double``, else argmax_a Q'(s', a) (plain DQN's max).
    A truncated transition is not terminal: it bootstraps like any other (``terminated`` is 0 there).
    """
    chooser = q_next_online if double else q_next_target
    a_star = chooser.argmax(dim=1, keepdim=True)
    q_next = q_next_target.gather(1, a_star).squeeze(1)
    return rewards + discounts * (1.0 - terminated) * q_next


def weighted_huber(q: torch.Tensor, y: torch.Tensor, weights: torch.Tensor, delta: float = 1.0) -> torch.Tensor:
    """mean_i w_i * Huber_delta(q_i - y_i); Huber is quadratic for |x| <= delta and linear beyond."""
    return (weights * F.huber_loss(q, y, reduction="none", delta=delta)).mean()


class D3QNAgent(CheckpointMixin):
    """Dueling Double DQN with (prioritized) frame replay; the agent protocol of CONTRIBUTING.md.

    Args:
        obs_space: ``Box(0, 255, (4, 84, 84), uint8)`` (``seeklib.envs.make_env`` on an ALE id).
        action_space: ``Discrete(n)``.
        config: ``D3QNConfig``; ``None`` takes the defaults.
        device: ``"auto" | "cpu" | "cuda"``.
        seed: seeds the networks' initialisation, exploration and replay sampling.
    """

    algo = "d3qn"

    @staticmethod
    def default_config() -> D3QNConfig:
        return D3QNConfig()

    def __init__(
        self,
        obs_space: gym.Space,
        action_space: gym.Space,
        config: D3QNConfig | None = None,
        device: str = "auto",
        seed: int = 0,
    ):
        if not isinstance(action_space, gym.spaces.Discrete):
            raise ValueError(f"D3QN needs a Discrete action space, got {action_space}; use td3/ddpg for Box")
        if not (
            isinstance(obs_space, gym.spaces.Box) and obs_space.dtype == np.uint8 and obs_space.shape[1:] == (84, 84)
        ):
            raise ValueError(
                f"D3QN needs uint8 frame stacks of shape (C, 84, 84), got {obs_space}; build the env "
                "with seeklib.envs.make_env on an ALE id such as PongNoFrameskip-v4"
            )
        self.obs_space, self.action_space = obs_space, action_space
        self.config = config if config is not None else D3QNConfig()
        self.device = resolve_device(device)
        self.n_actions = int(action_space.n)
        self.seed = int(seed)
        torch.manual_seed(seed)
        cfg = self.config
        self.q = DuelingQNetwork(self.n_actions, cfg.hidden, cfg.dueling, obs_space.shape[0]).to(self.device)
        self.bf16 = cfg.precision == "bf16" or (cfg.precision == "auto" and native_bf16(self.device))
        # channels-last (NHWC) convolutions: faster with bf16 on AMX and still ~10 % faster in fp32 on AVX2 (CPU time)
        self.q.torso.channels_last = self.device.type == "cpu" or self.bf16
        if self.q.torso.channels_last:
            self.q = self.q.to(memory_format=torch.channels_last)
        self.q_target = copy.deepcopy(self.q).requires_grad_(False)
        try:  # the fused kernel updates all 3.3M parameters in one pass (a few ms less per update on a CPU)
            self.optimizer = torch.optim.Adam(self.q.parameters(), lr=cfg.lr, eps=cfg.adam_eps, fused=True)
        except (RuntimeError, TypeError):
            self.optimizer = torch.optim.Adam(self.q.parameters(), lr=cfg.lr, eps=cfg.adam_eps)
        self.rng = np.random.default_rng(seed)
        self.replay: FrameReplayBuffer | None = None
        self.env_steps = 0  # transitions observed (drives epsilon)
        self.updates = 0  # gradient steps taken (drives the target copy and PER's beta)

    # ------------------------------------------------------------------ acting
    def make_replay(self, n_envs: int = 1) -> FrameReplayBuffer:
        """(Re)create the replay buffer with ``n_envs`` streams; ``observe`` makes a 1-stream one lazily."""
        cfg = self.config
        if cfg.prioritized:
            self.replay = PrioritizedFrameReplayBuffer(
                cfg.buffer_size,
                n_envs,
                cfg.n_step,
                cfg.gamma,
                cfg.alpha,
                cfg.beta0,
                cfg.beta_steps,
                cfg.per_eps,
                seed=self.seed,
            )
        else:
            self.replay = FrameReplayBuffer(cfg.buffer_size, n_envs, cfg.n_step, cfg.gamma, seed=self.seed)
        return self.replay

    @property
    def epsilon(self) -> float:
        return epsilon_at(self.env_steps, self.config)

    @torch.no_grad()
    def q_values(self, obs) -> np.ndarray:
        """Q(s, .) as float32 ``(B, A)`` for uint8 observations ``(B, 4, 84, 84)`` (or one ``(4, 84, 84)``)."""
        x = torch.as_tensor(np.asarray(obs), device=self.device)
        if x.dim() == 3:
            x = x.unsqueeze(0)
        with autocast_context(self.device, self.bf16):
            return self.q(x).float().cpu().numpy()

    def act_batch(self, obs, explore: bool = True) -> np.ndarray:
        """epsilon-greedy actions ``(B,)`` int64 for a batch of observations (one forward pass)."""
        greedy = self.q_values(obs).argmax(axis=1)
        if not explore:
            return greedy
        random = self.rng.random(len(greedy)) < self.epsilon
        return np.where(random, self.rng.integers(0, self.n_actions, size=len(greedy)), greedy)

    def act(self, obs, explore: bool = True) -> int:
        """One action for one observation ``(4, 84, 84)``; greedy when ``explore=False``."""
        if explore and self.rng.random() < self.epsilon:
            return int(self.rng.integers(self.n_actions))
        return int(self.q_values(obs)[0].argmax())

    def observe(self, obs, action, reward, next_obs, terminated, truncated) -> None:
        """Store one transition (reward as given: the train env already clips it)."""
        if self.replay is None:
            self.make_replay(1)
        self.replay.add(obs, action, reward, next_obs, terminated, truncated)
        self.env_steps += 1

    def observe_batch(self, obs, actions, rewards, next_obs, terminated, truncated) -> None:
        """One transition per stream of a vector env (arrays with leading dimension ``num_envs``)."""
        if self.replay is None:
            self.make_replay(len(actions))
        self.replay.add_batch(obs, actions, rewards, next_obs, terminated, truncated)
        self.env_steps += len(actions)

    def on_episode_end(self) -> None:
        pass

    # ------------------------------------------------------------------ learning
    def ready(self) -> bool:
        """True once ``learning_starts`` transitions were observed and the buffer can fill a few batches.

        After a resume the counters say "learning" but the buffer is empty: it refills
        ``min(learning_starts, 5000)`` transitions first.
        """
        min_fill = min(self.config.learning_starts, 5_000)
        return (
            self.env_steps >= self.config.learning_starts
            and self.replay is not None
            and len(self.replay) >= max(self.config.batch_size, min_fill)
        )

    def update(self, step: int) -> dict[str, float] | None:
        """Called once per agent step by ``seeklib.train.train``: learn every ``train_freq`` steps."""
        if step % self.config.train_freq != 0 or not self.ready():
            return None
        return self.learn()

    def learn(self) -> dict[str, float]:
        """One gradient step on a sampled batch (the whole update; equations in the module docstring)."""
        cfg = self.config
        b = self.replay.sample(cfg.batch_size).to_torch(self.device)
        with autocast_context(self.device, self.bf16):
            q_all = self.q(b.obs)
            with torch.no_grad():
                q_next_target = self.q_target(b.next_obs).float()
                q_next_online = self.q(b.next_obs).float() if cfg.double else q_next_target
        q = q_all.float().gather(1, b.actions.long().unsqueeze(1)).squeeze(1)
        y = double_dqn_targets(b.rewards, b.terminated, b.discounts, q_next_online, q_next_target, cfg.double)
        loss = weighted_huber(q, y, b.weights, cfg.huber_delta)
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        grad_norm = torch.nn.utils.clip_grad_norm_(self.q.parameters(), cfg.max_grad_norm)
        self.optimizer.step()
        td = (y - q).detach()
        if self.replay.prioritized:
            self.replay.update_priorities(b.indices, td)
        self.updates += 1
        if self.updates % cfg.target_period == 0:
            hard_update(self.q_target, self.q)
        return {
            "loss/q": float(loss.detach()),
            "q/mean": float(q.detach().mean()),
            "td/abs_mean": float(td.abs().mean()),
            "grad_norm": float(grad_norm),
            "epsilon": self.epsilon,
        }

    # ------------------------------------------------------------------ checkpoints
    def state_dict(self) -> dict:
        """Nets, optimiser, counters and the exploration RNG; the replay buffer is saved beside it.

        ``replay_state()`` is kept out of this dict on purpose: 100k frames are 0.7 GB, and a policy loaded with
        ``seeklib.load_agent`` needs none of them. ``train_d3qn`` writes it to its own file next to the checkpoint.
        """
        return {
            "q": self.q.state_dict(),
            "q_target": self.q_target.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "env_steps": self.env_steps,
            "updates": self.updates,
            "seed": self.seed,
            "rng": rng_state(self.rng),
            "torch_rng": torch.get_rng_state(),
        }

    def policy_checkpoint(self) -> dict:
        """A checkpoint with the online net only (13 MB instead of 53): enough for ``act``, not to train on.

        ``seeklib.load_agent`` reads it like a full one; the target net is then a copy of the online net and the
        optimiser starts afresh. This is what lesson 05 keeps beside its figures.
        """
        payload = self.checkpoint()
        payload["state"] = {
            "q": self.q.state_dict(),
            "env_steps": self.env_steps,
            "updates": self.updates,
            "seed": self.seed,
        }
        return payload

    def load_state_dict(self, state: dict) -> None:
        self.q.load_state_dict(state["q"])
        self.q_target.load_state_dict(state.get("q_target", state["q"]))  # a policy checkpoint has no target
        if "optimizer" in state:
            self.optimizer.load_state_dict(state["optimizer"])
        self.env_steps, self.updates = int(state["env_steps"]), int(state["updates"])
        self.seed = int(state.get("seed", self.seed))  # older checkpoints did not keep it
        if "rng" in state:
            set_rng_state(self.rng, state["rng"])
        if "torch_rng" in state:
            torch.set_rng_state(state["torch_rng"])


# ---------------------------------------------------------------------- the vectorised training loop
def evaluate_atari(
    agent: D3QNAgent,
    env_id: str,
    episodes: int = 10,
    seed: int = 1_000_000,
    max_steps: int = 27_000,
    epsilon: float = 0.0,
) -> dict[str, float]:
    """Real game score of ``agent`` over ``episodes`` full games, all played at once.

    Each game runs in its own copy of the evaluation variant (no reward clipping, no life-loss episodes, FIRE
    after a lost life); reset seeds ``seed .. seed + episodes - 1``; at most ``max_steps`` agent steps each
    (27,000 = the 108,000-frame cap). ``epsilon``: the chance of a random action per step (0 = greedy, the
    seed's "no exploration"; 0.001 as in Dopamine keeps a deterministic policy from looping forever). The
    random actions come from a generator of their own, so evaluating never changes the training RNG.
    """
    from seeklib.envs.atari import fire_action_index, make_atari_vector

    rng = np.random.default_rng(seed)
    venv = make_atari_vector(env_id, episodes, train=False, autoreset_mode="SameStep")
    try:
        fire = fire_action_index(venv)
        obs, info = venv.reset(seed=seed)
        lives = info["lives"].copy()
        returns = np.zeros(episodes)
        lengths = np.zeros(episodes, np.int64)
        running = np.ones(episodes, bool)
        force_fire = np.zeros(episodes, bool)
        for _ in range(max_steps):
            actions = agent.act_batch(obs, explore=False)
            if epsilon > 0:
                random = rng.random(episodes) < epsilon
                actions = np.where(random, rng.integers(0, agent.n_actions, size=episodes), actions)
            if fire is not None:
                actions = np.where(force_fire, fire, actions)
            obs, r, te, tr, info = venv.step(actions.astype(np.int32))
            returns += np.where(running, r, 0.0)
            lengths += running
            force_fire = info["lives"] < lives
            lives = info["lives"].copy()
            running &= ~(te | tr)
            if not running.any():
                break
    finally:
        venv.close()
    return {
        "eval_return_mean": float(returns.mean()),
        "eval_return_std": float(returns.std()),
        "eval_length_mean": float(lengths.mean()),
    }


def train_d3qn(
    env_id: str,
    total_steps: int,
    run_dir: str | Path | None = None,
    *,
    seed: int = 0,
    config: D3QNConfig | None = None,
    device: str = "auto",
    eval_every: int = 50_000,
    eval_episodes: int = 10,
    eval_max_steps: int = 27_000,
    eval_epsilon: float = 0.001,
    checkpoint_every: int | None = None,
    resume: bool = False,
    log_every: int = 1_000,
    progress: bool = True,
    agent: D3QNAgent | None = None,
    _stop_at: int | None = None,
    **overrides,
) -> dict[str, Any]:
    """Train D3QN on an ALE game with ``config.num_envs`` games stepped together; what the CLI runs.

    Args:
        env_id: any ALE id (``PongNoFrameskip-v4``, ``BreakoutNoFrameskip-v4``, ...).
        total_steps: agent steps in all, summed over the games (x4 for emulator frames).
        run_dir: gets ``config.json``, ``provenance.json``, ``progress.csv``, ``eval.csv``, ``checkpoint.pt``
            and ``replay-<step>.pt``; ``None``: nothing.
        seed: seeds torch/numpy, the networks and the games' resets.
        config: ``D3QNConfig``; ``overrides`` (field=value) replace its fields, unknown names fail clearly.
        eval_every: agent steps between evaluations of ``eval_episodes`` full games (0: only at the end).
        eval_max_steps: cap on the agent steps of one evaluation game (27,000 = 108,000 frames).
        eval_epsilon: random-action rate while evaluating (``evaluate_atari``); 0.001 by default.
        checkpoint_every: agent steps between checkpoints (default 25,000); also after each evaluation and
            when the process gets SIGTERM or SIGINT (it then stops, the result says ``"stopped": True``).
        resume: continue from ``run_dir/checkpoint.pt``: nets, optimiser, replay buffer with its priorities,
            RNG states, counters and schedules. The games themselves restart (ALE's vector env cannot save its
            emulators): the games in progress at the checkpoint are dropped, not logged, and the replay cuts
            them as truncated. Refuses a run whose ``config.json`` differs from this call's settings.
        log_every: agent steps between rows of averaged losses.
        agent: continue training this agent instead of building one.

    Returns:
        ``{"agent", "run_dir", "step", "episodes", "wall_time_s", "steps_per_s", "last_eval", "returns",
        "stopped"}`` where ``returns`` holds ``(step, real game score)`` of each game finished in this call.
    """
    from seeklib.agents.base import config_from_overrides
    from seeklib.checkpoint import load_checkpoint, load_run_replay, save_run_checkpoint
    from seeklib.envs.atari import fire_action_index, make_atari_vector
    from seeklib.logger import RunLogger
    from seeklib.runs import GracefulStop, provenance

    if total_steps < 1:
        raise ValueError(f"total_steps must be >= 1, got {total_steps}")
    if config is None:
        config = config_from_overrides(D3QNConfig, overrides)
    elif overrides:
        config = dataclasses.replace(config, **overrides)
    np.random.seed(seed)
    torch.manual_seed(seed)
    keep_freed_memory()  # ~20 % faster updates on a CPU (seeklib.device)
    n = config.num_envs
    venv = make_atari_vector(env_id, n, train=True, seed=seed, autoreset_mode="SameStep")
    obs_space = gym.spaces.Box(0, 255, (4, 84, 84), np.uint8)
    if agent is None:
        agent = D3QNAgent(obs_space, venv.single_action_space, config, device=device, seed=seed)
    config = agent.config
    if agent.replay is None or agent.replay.n_envs != n:  # a given agent keeps its replay
        agent.make_replay(n)
    run_dir = Path(run_dir) if run_dir is not None else None
    step, episodes, wall_before, resumes = 0, 0, 0.0, 0
    logger = None
    if run_dir is not None:
        run_config = {
            "algo": "d3qn",
            "env_id": env_id,
            "total_steps": total_steps,
            "seed": seed,
            "eval_every": eval_every,
            "eval_episodes": eval_episodes,
            "eval_epsilon": eval_epsilon,
            "loop": "train_d3qn",
            "agent": json.loads(json.dumps(dataclasses.asdict(config))),
        }
        ckpt = run_dir / "checkpoint.pt"
        logger = RunLogger(run_dir, run_config, resume=resume and ckpt.exists())  # refuses a changed config
        if resume and ckpt.exists():
            payload = load_checkpoint(ckpt)
            agent.load_state_dict(payload["state"])
            train_state = payload["train"]
            step, episodes = int(train_state["step"]), int(train_state["episodes"])
            wall_before, resumes = float(train_state.get("wall_time_s", 0.0)), int(train_state.get("resumes", 0)) + 1
            replay_state = load_run_replay(run_dir, payload)
            if replay_state is not None:
                agent.replay.load_state_dict(replay_state)
            logger.truncate_after(step)
        elif resume:
            print(f"--resume: no checkpoint in {run_dir}; starting a fresh run there")
        (run_dir / "provenance.json").write_text(json.dumps({**provenance(), "resumes": resumes}, indent=2))

    fire = fire_action_index(venv)
    # A resumed run cannot restore the emulators: it starts new games, seeded apart from the first ones.
    obs, info = venv.reset(seed=seed + 104_729 * resumes)
    lives = info["lives"].copy()
    force_fire = np.zeros(n, bool)
    ep_ret, ep_len = np.zeros(n), np.zeros(n, np.int64)
    returns: list[tuple[int, float]] = []
    loss_sums: dict[str, float] = {}
    loss_count = 0
    last_eval: dict[str, float] = {}
    next_eval = (step // eval_every + 1) * eval_every if eval_every else math.inf
    checkpoint_every = checkpoint_every or 25_000
    next_ckpt = (step // checkpoint_every + 1) * checkpoint_every
    next_log = (step // log_every + 1) * log_every
    start, start_step = time.time(), step

    def checkpoint() -> None:
        if run_dir is not None:
            state = {"step": step, "episodes": episodes, "seed": seed, "env_id": env_id, "resumes": resumes}
            state["wall_time_s"] = wall_before + time.time() - start
            save_run_checkpoint(run_dir, agent.checkpoint(), state, agent.replay.state_dict())

    bar = tqdm(
        total=total_steps,
        initial=step,
        desc=f"d3qn {env_id}",
        disable=not progress,
        dynamic_ncols=True,
        mininterval=2.0,
    )
    stop = GracefulStop()
    try:
        with stop:
            while step < total_steps:
                actions = agent.act_batch(obs, explore=True)
                if fire is not None:  # after a lost life, serve the ball (what FireResetEnv does after reset)
                    actions = np.where(force_fire, fire, actions)
                next_obs, raw, te, tr, info = venv.step(actions.astype(np.int32))
                new_lives = info["lives"]
                life_lost = new_lives < lives
                game_over = tr | (te & ~life_lost)  # the C++ env reset these games already (SameStep)
                real_next = next_obs
                if game_over.any():
                    real_next = next_obs.copy()
                    real_next[game_over] = np.asarray(info["final_obs"])[game_over]
                # Learning sees clipped rewards and life loss as terminal; a real game over is terminal too.
                agent.observe_batch(obs, actions, np.sign(raw).astype(np.float32), real_next, te, tr & ~te)
                ep_ret += raw
                ep_len += 1
                step += n
                for i in np.flatnonzero(game_over):
                    episodes += 1
                    returns.append((step, float(ep_ret[i])))
                    if logger:
                        logger.log_progress(step, episode_return=float(ep_ret[i]), episode_length=int(ep_len[i]))
                    ep_ret[i], ep_len[i] = 0.0, 0
                force_fire = life_lost & ~game_over
                lives = new_lives.copy()
                obs = next_obs
                if agent.ready():
                    # one update per train_freq agent steps: n steps were just taken (n, train_freq integers)
                    for _ in range((step // config.train_freq) - ((step - n) // config.train_freq)):
                        for k, v in agent.learn().items():
                            loss_sums[k] = loss_sums.get(k, 0.0) + v
                        loss_count += 1
                bar.update(n)
                if step >= next_log or step >= total_steps:
                    next_log += log_every
                    if loss_count and logger:
                        logger.log_progress(step, **{k: v / loss_count for k, v in loss_sums.items()})
                    if returns:
                        recent = [r for _, r in returns[-10:]]
                        bar.set_postfix(
                            ret10=f"{np.mean(recent):.1f}",
                            eps=f"{agent.epsilon:.2f}",
                            **({"eval": f"{last_eval['eval_return_mean']:.1f}"} if last_eval else {}),
                        )
                    loss_sums, loss_count = {}, 0
                if step >= next_eval or step >= total_steps:
                    next_eval += eval_every if eval_every else 0
                    if eval_episodes:
                        last_eval = evaluate_atari(
                            agent, env_id, eval_episodes, max_steps=eval_max_steps, epsilon=eval_epsilon
                        )
                        if logger:
                            logger.log_eval(step, **last_eval)
                    checkpoint()
                    next_ckpt = (step // checkpoint_every + 1) * checkpoint_every
                elif step >= next_ckpt or stop.requested:
                    checkpoint()
                    next_ckpt = (step // checkpoint_every + 1) * checkpoint_every
                if stop.requested or (_stop_at is not None and step >= _stop_at):
                    break
    finally:
        bar.close()
        venv.close()
        if logger:
            logger.close()
    wall = time.time() - start
    if stop.requested:
        print(f"stopped by signal {stop.signum} at step {step:,}; checkpoint written, continue with --resume")
    return {
        "agent": agent,
        "run_dir": str(run_dir) if run_dir else None,
        "step": step,
        "episodes": episodes,
        "wall_time_s": wall,
        "steps_per_s": (step - start_step) / max(wall, 1e-9),
        "last_eval": last_eval,
        "returns": returns,
        "stopped": stop.requested,
        "signum": stop.signum,
    }


def play_frames(
    agent: D3QNAgent, env_id: str, steps: int = 1_000, seed: int = 2_000_000, epsilon: float = 0.0
) -> tuple[list[np.ndarray], dict[str, float]]:
    """Play one game (evaluation variant) for at most ``steps`` agent steps; return its frames.

    The agent acts greedily but for a random action with probability ``epsilon`` (the evaluation's rate).
    The frames are the screens rendered at each agent step, upscaled 2x (HxWx3 uint8); write them with
    ``seeklib.figures.save_gif``. Also returns ``{"score": real game score, "steps": agent steps played}``.
    """
    from seeklib.envs.atari import make_atari

    env = make_atari(env_id, train=False, render_mode="rgb_array")
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    frames, score, played = [env.render()], 0.0, 0
    for _ in range(steps):
        action = agent.act(obs, explore=False)
        if epsilon > 0 and rng.random() < epsilon:
            action = int(rng.integers(env.action_space.n))
        obs, r, te, tr, _ = env.step(action)
        score += r
        played += 1
        frames.append(env.render())
        if te or tr:
            break
    env.close()
    big = [np.kron(f, np.ones((2, 2, 1), np.uint8)) for f in frames]
    return big, {"score": score, "steps": played}


def update_timings(repeats: int = 10, batch_size: int = 32, n_actions: int = 6) -> dict[str, float]:
    """Milliseconds of one D3QN-sized update (3 forward passes, backward, Adam) per numerical set-up.

    Rows: plain fp32 with torch's default Adam; fp32 with the fused Adam kernel; fp32 channels-last; bf16
    autocast + channels-last. Random uint8 batches; the sampling is not included. Measured in CPU time of this
    process (with one torch thread that is the compute time, undistorted by other load on a shared machine).
    """
    out = {}
    cpu = torch.device("cpu")
    for name, channels_last, bf16, fused in (
        ("fp32", False, False, False),
        ("fp32 + fused Adam", False, False, True),
        ("fp32 channels-last + fused Adam", True, False, True),
        ("bf16 channels-last + fused Adam", True, True, True),
    ):
        torch.manual_seed(0)
        q, q_t = DuelingQNetwork(n_actions), DuelingQNetwork(n_actions)
        q.torso.channels_last = q_t.torso.channels_last = channels_last
        if channels_last:
            q, q_t = q.to(memory_format=torch.channels_last), q_t.to(memory_format=torch.channels_last)
        opt = torch.optim.Adam(q.parameters(), lr=1e-4, fused=fused)
        o = torch.randint(0, 256, (batch_size, 4, 84, 84), dtype=torch.uint8)
        a = torch.randint(0, n_actions, (batch_size, 1))

        def one_update(q=q, q_t=q_t, opt=opt, o=o, a=a, bf16=bf16):
            with autocast_context(cpu, bf16):
                qa = q(o).float().gather(1, a).squeeze(1)
                with torch.no_grad():
                    y = double_dqn_targets(
                        torch.zeros(len(o)),
                        torch.zeros(len(o)),
                        torch.full((len(o),), 0.99),
                        q(o).float(),
                        q_t(o).float(),
                    )
            loss = F.huber_loss(qa, y)
            opt.zero_grad()
            loss.backward()
            opt.step()

        for _ in range(2):
            one_update()
        t0 = time.process_time()
        for _ in range(repeats):
            one_update()
        out[name] = (time.process_time() - t0) / repeats * 1000
    return out
