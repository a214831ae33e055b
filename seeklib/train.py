"""The one off-policy training loop every agent shares, and the noise-free evaluation of seed 004.

``train`` steps one environment, hands each transition to the agent, lets the agent decide when to learn,
evaluates every ``eval_every`` steps over ``eval_episodes`` noise-free episodes on a separate environment
instance (seed 004, modification 4), logs to a run directory and checkpoints so a killed run resumes
with the same number of steps and no lost or doubled log rows.
"""

from __future__ import annotations

import json
import random
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from tqdm.auto import tqdm

from seeklib.checkpoint import load_checkpoint, load_run_replay, save_run_checkpoint
from seeklib.logger import RunLogger

EVAL_SEED_OFFSET = 1_000_000  # evaluation episodes use seeds never used for training resets


def seed_everything(seed: int) -> None:
    """Seed Python, numpy and torch (the environments are seeded through ``reset(seed=...)``)."""
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


def evaluate(
    agent, env: gym.Env, episodes: int = 10, seed: int = EVAL_SEED_OFFSET, progress: bool = False
) -> dict[str, float]:
    """Mean and std of the return over ``episodes`` episodes with ``explore=False``.

    Episode ``i`` is reset with ``seed + i``, so every evaluation sees the same held-out starts. Where the
    environment reports ``info["is_success"]``, ``success_rate`` is the fraction of successful episodes.
    """
    returns, lengths, successes = [], [], []
    for i in tqdm(range(episodes), desc="evaluate", leave=False, disable=not progress):
        obs, info = env.reset(seed=seed + i)
        done, ret, length = False, 0.0, 0
        while not done:
            obs, reward, terminated, truncated, info = env.step(agent.act(obs, explore=False))
            ret += float(reward)
            length += 1
            done = terminated or truncated
        returns.append(ret)
        lengths.append(length)
        if "is_success" in info:
            successes.append(float(info["is_success"]))
    out = {
        "eval_return_mean": float(np.mean(returns)),
        "eval_return_std": float(np.std(returns)),
        "eval_length_mean": float(np.mean(lengths)),
    }
    if successes:
        out["success_rate"] = float(np.mean(successes))
    return out


def _make(make_env: Callable[..., gym.Env] | str, train: bool) -> gym.Env:
    if isinstance(make_env, str):
        from seeklib.envs import make_env as _make_env

        return _make_env(make_env, train=train)
    return make_env(train=train)


def train(
    agent,
    make_env: Callable[..., gym.Env] | str,
    total_steps: int,
    run_dir: str | Path | None = None,
    *,
    eval_every: int = 5_000,
    eval_episodes: int = 10,
    seed: int = 0,
    resume: bool = False,
    checkpoint_every: int | None = None,
    log_every: int = 1_000,
    save_buffer: bool = True,
    progress: bool = True,
    tensorboard: bool = False,
    extra_config: dict | None = None,
    _stop_at: int | None = None,
) -> dict[str, Any]:
    """Train ``agent`` for ``total_steps`` environment steps.

    Args:
        agent: follows the agent protocol of CONTRIBUTING.md (act, observe, update, on_episode_end, ...).
        make_env: an env id, or ``make_env(train: bool) -> gym.Env``; ``train=False`` builds the eval env.
        total_steps: environment steps in all (a resumed run continues to this number).
        run_dir: where config/progress/eval/checkpoint go; ``None`` keeps nothing on disk.
        eval_every: evaluate every this many steps (and once at the end); 0 disables evaluation.
        eval_episodes: noise-free episodes per evaluation (seed 004: 10).
        seed: seeds torch/numpy and the first training reset.
        resume: continue from ``run_dir/checkpoint.pt`` if present.
        checkpoint_every: steps between checkpoints (default ``eval_every``, or 10,000 if that is 0).
        log_every: steps between rows of averaged losses in ``progress.csv``.
        save_buffer: also checkpoint the replay buffer (``replay-<step>.pt``, named by the checkpoint).

    Returns:
        ``{"run_dir", "step", "episodes", "wall_time_s", "last_eval", "returns"}``.
    """
    seed_everything(seed)
    run_dir = Path(run_dir) if run_dir is not None else None
    checkpoint_every = checkpoint_every or (eval_every if eval_every else 10_000)
    config = {
        "algo": agent.algo,
        "total_steps": total_steps,
        "seed": seed,
        "eval_every": eval_every,
        "eval_episodes": eval_episodes,
        "agent": _jsonable(agent.config),
        **(extra_config or {}),
    }
    step, episodes, first_reset_seed = 0, 0, seed
    logger = None
    if run_dir is not None:
        ckpt = run_dir / "checkpoint.pt"
        if resume and ckpt.exists():
            payload = load_checkpoint(ckpt)
            agent.load_state_dict(payload["state"])
            step, episodes = int(payload["train"]["step"]), int(payload["train"]["episodes"])
            if save_buffer and hasattr(agent, "buffer"):
                replay_state = load_run_replay(run_dir, payload)  # the replay-<step>.pt this checkpoint names
                if replay_state is None and (run_dir / "buffer.pt").exists():  # names none: the old layout
                    replay_state = load_checkpoint(run_dir / "buffer.pt")
                if replay_state is not None:
                    agent.buffer.load_state_dict(replay_state)
            first_reset_seed = seed + 7919 * (episodes + 1)  # a fresh episode, not a replay of the first
        logger = RunLogger(run_dir, config, resume=resume, tensorboard=tensorboard)
        if resume:
            logger.truncate_after(step)

    env, eval_env = _make(make_env, train=True), _make(make_env, train=False) if eval_every else None

    def checkpoint() -> None:
        if run_dir is None:
            return
        # replay-<step>.pt first, then the checkpoint.pt that names it: a kill between the two writes leaves the
        # previous checkpoint with its own replay file, never a buffer newer than the checkpoint
        replay = agent.buffer.state_dict() if save_buffer and hasattr(agent, "buffer") else None
        save_run_checkpoint(run_dir, agent.checkpoint(), {"step": step, "episodes": episodes, "seed": seed}, replay)
        (run_dir / "buffer.pt").unlink(missing_ok=True)  # the old layout's buffer, superseded from here on

    start = time.time()
    last_eval: dict[str, float] = {}
    returns: list[float] = []
    loss_sums: dict[str, float] = {}
    loss_count = 0
    obs, info = env.reset(seed=first_reset_seed)
    ep_return, ep_length = 0.0, 0
    bar = tqdm(total=total_steps, initial=step, desc=f"{agent.algo} train", disable=not progress, dynamic_ncols=True)
    try:
        while step < total_steps:
            action = agent.act(obs, explore=True)
            next_obs, reward, terminated, truncated, info = env.step(action)
            agent.observe(obs, action, float(reward), next_obs, bool(terminated), bool(truncated))
            step += 1
            ep_return += float(reward)
            ep_length += 1
            losses = agent.update(step)
            if losses:
                for k, v in losses.items():
                    loss_sums[k] = loss_sums.get(k, 0.0) + float(v)
                loss_count += 1
            obs = next_obs
            if terminated or truncated:
                episodes += 1
                returns.append(ep_return)
                row = {"episode_return": ep_return, "episode_length": ep_length}
                if "episode" in info:  # RecordEpisodeStatistics below reward clipping: the real score
                    row["episode_score"] = float(np.asarray(info["episode"]["r"]))
                if "is_success" in info:
                    row["is_success"] = float(info["is_success"])
                if logger:
                    logger.log_progress(step, **row)
                agent.on_episode_end()
                obs, info = env.reset()
                bar.set_postfix(
                    ret=f"{ep_return:.3g}", **({"eval": f"{last_eval['eval_return_mean']:.3g}"} if last_eval else {})
                )
                ep_return, ep_length = 0.0, 0
            if loss_count and step % log_every == 0:
                if logger:
                    logger.log_progress(step, **{k: v / loss_count for k, v in loss_sums.items()})
                loss_sums, loss_count = {}, 0
            if eval_env is not None and (step % eval_every == 0 or step == total_steps):
                last_eval = evaluate(agent, eval_env, eval_episodes)
                if logger:
                    logger.log_eval(step, **last_eval)
            if step % checkpoint_every == 0 or step == total_steps:
                checkpoint()
            bar.update(1)
            if _stop_at is not None and step >= _stop_at:  # tests: emulate a run killed here
                break
    finally:
        bar.close()
        env.close()
        if eval_env is not None:
            eval_env.close()
        if logger:
            logger.close()
    return {
        "run_dir": str(run_dir) if run_dir else None,
        "step": step,
        "episodes": episodes,
        "wall_time_s": time.time() - start,
        "last_eval": last_eval,
        "returns": returns,
    }


def _jsonable(cfg: Any) -> Any:
    """A dataclass config as a JSON-friendly dict."""
    from dataclasses import asdict, is_dataclass

    d = asdict(cfg) if is_dataclass(cfg) else dict(cfg or {})
    return json.loads(json.dumps(d, default=str))
