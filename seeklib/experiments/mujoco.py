"""What lesson 06 measures on MuJoCo: its grid of TD3 runs, and the critic's overestimation (TD3 paper, Fig. 1).

The runs are ``seeklib.train.train`` through ``seeklib.experiments.grid.run_grid`` (so the report's 1M-step runs
resume after a stop and can go to Ray); the overestimation curve is one ``train`` call with an ``Evaluation``
callback that measures ``value_estimate_bias`` every ``every`` steps. This module only composes them.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pandas as pd

from seeklib.experiments.grid import RunSpec, seed_specs

#: TD3Config overrides of the overestimation experiment: DDPG is TD3 with its three fixes switched off.
BIAS_VARIANTS: dict[str, dict[str, Any]] = {
    "ddpg": {"n_critics": 1, "policy_delay": 1, "policy_noise": 0.0},
    "td3": {},
}


def main_specs(budget: dict) -> list[RunSpec]:
    """One ``RunSpec`` per environment and seed of ``budget["envs"]`` / ``["seeds"]`` (the lesson's curves)."""
    overrides = {"learning_starts": budget["learning_starts"], **budget["curve_agent"]}
    return [spec for env_id in budget["envs"]
            for spec in seed_specs(f"{env_id}__td3", "td3", env_id, budget["total_steps"][env_id], overrides,
                                   budget["seeds"], budget)]  # fmt: skip


def bf16_specs(budget: dict, env_id: str = "Hopper-v5") -> list[RunSpec]:
    """The bf16 validation: TD3 on ``env_id`` with ``precision="bf16"`` for ``budget["bf16_steps"]`` per seed of
    ``budget["bf16_seeds"]``, otherwise the main runs' settings, so the main (fp32) runs' first ``bf16_steps`` are
    its reference (no schedule of TD3 depends on the total budget)."""
    overrides = {"learning_starts": budget["learning_starts"], **budget["curve_agent"], "precision": "bf16"}
    return seed_specs(f"{env_id}__td3_bf16", "td3", env_id, budget["bf16_steps"], overrides, budget["bf16_seeds"],
                      budget)  # fmt: skip


def bias_curve(
    overrides: dict[str, Any],
    seed: int,
    total_steps: int,
    every: int,
    episodes: int,
    env_id: str = "Hopper-v5",
    cache_dir: str | Path | None = None,
    cached_only: bool = False,
    **config: Any,
) -> pd.DataFrame | None:
    """Train TD3 with ``overrides`` (and ``config``) for ``total_steps`` and, every ``every`` steps once it has
    learned, measure its critic against the true return (``value_estimate_bias`` over ``episodes`` noise-free
    episodes). One row per measurement: ``step``, ``q_estimate``, ``mc_return``, ``bias``, ``states``.

    ``cache_dir``: keep the rows in ``cache_dir/bias_s<seed>-<hash>.csv``, named by everything the curve computes
    (``seeklib.runs.spec_hash``, the agent's version included), and read them from there when asked again, so a
    lesson re-executed costs its plots only.

    ``cached_only``: train nothing; the cached curve, or ``None`` where there is none (a lesson that only reads
    what is on disk)."""
    import gymnasium as gym

    from seeklib.agents import agent_version
    from seeklib.agents.td3 import TD3Agent, TD3Config, value_estimate_bias
    from seeklib.runs import spec_hash
    from seeklib.train import Evaluation, train

    cached = None
    if cache_dir is not None:
        spec = {"overrides": overrides, "config": config, "seed": seed, "total_steps": total_steps, "every": every,
                "episodes": episodes, "env_id": env_id, "version": agent_version("td3")}  # fmt: skip
        cached = Path(cache_dir) / f"bias_s{seed}-{spec_hash(spec)}.csv"
        if cached.exists():
            return pd.read_csv(cached)
    if cached_only:
        if cache_dir is None:
            raise ValueError("cached_only=True needs the cache_dir to read the curve from")
        return None

    env, eval_env = gym.make(env_id), gym.make(env_id)
    agent = TD3Agent(env.observation_space, env.action_space, TD3Config(**config, **overrides), device="cpu", seed=seed)
    rows: list[dict[str, float]] = []

    def measure(agent) -> dict[str, float]:
        if agent.num_updates:  # before the first update the critic is its random initialisation
            rows.append({"step": agent.num_steps, **value_estimate_bias(agent, eval_env, episodes)})
        return {}

    train(agent, env_id, total_steps, None, eval_every=0, seed=seed, progress=False,
          callbacks=[Evaluation(every, measure)])  # fmt: skip
    frame = pd.DataFrame(rows, columns=["step", "q_estimate", "mc_return", "bias", "states"])
    if cached is not None:  # written then renamed: a stopped notebook leaves no half-written curve
        cached.parent.mkdir(parents=True, exist_ok=True)
        frame.to_csv(cached.with_suffix(".csv.tmp"), index=False)
        cached.with_suffix(".csv.tmp").replace(cached)
    return frame
