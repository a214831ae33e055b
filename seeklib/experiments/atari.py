"""What lesson 05 measures on Atari: its grid of runs, final scores over seeds, a random agent, kept policies.

The runs themselves are ``seeklib.train_atari.train_d3qn`` through ``seeklib.experiments.grid.run_grid`` (so
the report's 1M-step runs resume after a stop and can go to Ray); this module only composes them.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from seeklib.experiments.grid import RunSpec, seed_specs

# One switch per ingredient (D3QNConfig overrides); "d3qn" is the full recipe the others are compared with.
ABLATIONS: dict[str, dict[str, Any]] = {
    "d3qn": {},
    "no_double": {"double": False},  # plain DQN's max target
    "no_dueling": {"dueling": False},  # the Nature-DQN head
    "no_per": {"prioritized": False},  # uniform replay
    "n_step_1": {"n_step": 1},  # the one-step target of DQN and of seed 004
    "seed_eps": {"eps_schedule": "seed"},  # seed 004's "learning mode": eps = 1 for 50k steps, then to 0.1
}

# Published scores, for scale (agent steps; 1 agent step = 4 frames). Real game scores.
PUBLISHED = {
    "PongNoFrameskip-v4": [
        ("Nature DQN, 50M frames (Mnih et al. 2015)", 18.9),
        ("CleanRL DQN reaches about +18 only after ~3M agent steps", 18.0),
    ],
    "BreakoutNoFrameskip-v4": [
        ("Nature DQN, 50M frames (Mnih et al. 2015)", 401.2),
        ("CleanRL DQN at ~1.1M agent steps", 30.0),
    ],
}

# When CleanRL's dqn_atari.py (one env, 1-step target) first reaches a score: (score, agent step). From its
# published curves (NOTES: "What is published about learning Pong fast"); lesson 05 compares each seed's own
# first step at that score with them, which says how fast a seed learned where a final score alone cannot.
CLEANRL_MILESTONES = {
    "PongNoFrameskip-v4": [(0.0, 2_000_000), (18.0, 3_200_000)],
    "BreakoutNoFrameskip-v4": [(30.0, 1_100_000), (100.0, 2_000_000)],
}


def main_specs(budget: dict) -> list[RunSpec]:
    """One ``RunSpec`` per game and seed of ``budget["games"]`` / ``["seeds"]`` (the lesson's main runs)."""
    return [spec for game, total in budget["games"].items()
            for spec in seed_specs(f"{game}__d3qn", "d3qn", game, total, budget["agent"], budget["seeds"], budget,
                                   eval_max_steps=budget["eval_max_steps"])]  # fmt: skip


def ablation_specs(budget: dict) -> list[RunSpec]:
    """Every variant of ``budget["ablation"]`` but ``"d3qn"`` (whose reference is the main runs), per seed."""
    specs = []
    for game, ab in budget["ablation"].items():
        for variant in ab["variants"]:
            if variant not in ABLATIONS:
                raise ValueError(f"unknown ablation variant {variant!r}; valid: {', '.join(ABLATIONS)}")
            if variant != "d3qn":
                specs += seed_specs(f"{game}__{variant}", "d3qn", game, ab["steps"],
                                    {**budget["agent"], **ABLATIONS[variant]}, ab["seeds"], budget,
                                    eval_max_steps=budget["eval_max_steps"])  # fmt: skip
    return specs


def eval_table(run_dirs: list[Path], at_step: int | None = None) -> pd.DataFrame:
    """One row per run: ``run``, ``seed``, ``step`` and ``score`` of its last evaluation at or before ``at_step``.

    A run with no evaluation yet is left out. ``score`` is the mean real game score over the evaluation's games.
    """
    rows = []
    for d in run_dirs:
        path = Path(d) / "eval.csv"
        if not path.exists() or not path.stat().st_size:
            continue
        ev = pd.read_csv(path).dropna(subset=["eval_return_mean"])
        if at_step is not None:
            ev = ev[ev["step"] <= at_step]
        if ev.empty:
            continue
        last = ev.iloc[-1]
        seed = int(str(Path(d).name).rsplit("seed", 1)[-1]) if "seed" in Path(d).name else -1
        rows.append(
            {"run": Path(d).name, "seed": seed, "step": int(last["step"]), "score": float(last["eval_return_mean"])}
        )
    return pd.DataFrame(rows, columns=["run", "seed", "step", "score"])


def first_step_reaching(run_dirs: list[Path], score: float) -> dict[str, int | None]:
    """Run name -> the first evaluated agent step whose mean score is ``>= score`` (``None``: not reached yet).

    Runs with no ``eval.csv`` are left out. One evaluation is 10 games, so a single lucky evaluation counts: this
    measures when a seed first played that well, not that it stayed there.
    """
    firsts: dict[str, int | None] = {}
    for d in run_dirs:
        path = Path(d) / "eval.csv"
        if not path.exists() or not path.stat().st_size:
            continue
        ev = pd.read_csv(path).dropna(subset=["eval_return_mean"])
        hit = ev[ev["eval_return_mean"] >= score]
        firsts[Path(d).name] = int(hit["step"].iloc[0]) if len(hit) else None
    return firsts


class UniformRandomPlayer:
    """The random agent of the Atari literature: a uniform action every step (``act_batch`` for ``evaluate_atari``)."""

    def __init__(self, n_actions: int, seed: int = 0):
        self.n_actions = int(n_actions)
        self.rng = np.random.default_rng(seed)

    def act_batch(self, obs, explore: bool = False) -> np.ndarray:  # noqa: ARG002
        return self.rng.integers(0, self.n_actions, size=len(obs))


def random_score(env_id: str, episodes: int = 10, max_steps: int = 27_000, seed: int = 1_000_000) -> dict[str, float]:
    """The real game score of uniform random play, by the same evaluation code as the agents."""
    from seeklib.envs.atari import make_atari
    from seeklib.train_atari import evaluate_atari

    env = make_atari(env_id, train=False)
    n_actions = int(env.action_space.n)
    env.close()
    return evaluate_atari(UniformRandomPlayer(n_actions, seed), env_id, episodes, seed=seed, max_steps=max_steps)
