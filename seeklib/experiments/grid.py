"""Run a grid of trainings (configurations x seeds) into run directories, cached and optionally in parallel.

A finished run leaves ``done.json`` holding its spec; asking for the same spec again reuses the run instead
of training it twice, so a notebook re-executed with the same profile costs only its plots.
"""

from __future__ import annotations

import json
import os
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field
from multiprocessing import get_context
from pathlib import Path
from typing import Any

from tqdm.auto import tqdm


@dataclass
class RunSpec:
    """One training run: ``algo`` on ``env_id`` with config ``overrides``, for ``total_steps`` steps."""

    name: str  # configuration label, e.g. "replay_10000"
    algo: str
    env_id: str
    seed: int
    total_steps: int
    overrides: dict[str, Any] = field(default_factory=dict)
    eval_every: int = 5_000
    eval_episodes: int = 10
    env_kwargs: dict[str, Any] = field(default_factory=dict)

    @property
    def run_name(self) -> str:
        return f"{self.name}__seed{self.seed}"


def _key(spec: RunSpec) -> str:
    return json.dumps(asdict(spec), sort_keys=True, default=str)


def run_one(spec: RunSpec, run_dir: str | Path) -> str:
    """Train one spec into ``run_dir`` on one thread (so two runs share two cores without thrashing)."""
    import torch

    import seeklib  # noqa: F401  (registers environments in a fresh worker process)
    from seeklib.agents import make_agent
    from seeklib.envs import make_env
    from seeklib.train import train

    torch.set_num_threads(1)
    run_dir = Path(run_dir)
    probe = make_env(spec.env_id, train=True, **spec.env_kwargs)
    agent = make_agent(
        spec.algo, probe.observation_space, probe.action_space, device="auto", seed=spec.seed, **spec.overrides
    )
    probe.close()
    train(
        agent,
        lambda train: make_env(spec.env_id, train=train, **spec.env_kwargs),
        spec.total_steps,
        run_dir,
        eval_every=spec.eval_every,
        eval_episodes=spec.eval_episodes,
        seed=spec.seed,
        progress=False,
        save_buffer=False,
        log_every=min(1_000, max(50, spec.total_steps // 50)),
        extra_config={"env_name": spec.env_id, "grid_name": spec.name},
    )
    (run_dir / "done.json").write_text(_key(spec))
    return str(run_dir)


def is_done(spec: RunSpec, run_dir: Path) -> bool:
    marker = run_dir / "done.json"
    return marker.exists() and marker.read_text() == _key(spec)


def run_grid(specs: list[RunSpec], root: str | Path, workers: int = 1, progress: bool = True) -> dict[str, list[Path]]:
    """Train every spec not already finished under ``root``; returns ``{name: [run_dir per seed]}``.

    ``workers`` > 1 trains that many runs at once in separate processes, each on one thread.
    """
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    todo = [s for s in specs if not is_done(s, root / s.run_name)]
    bar = tqdm(total=len(specs), initial=len(specs) - len(todo), desc="runs", disable=not progress)
    if workers <= 1 or len(todo) <= 1:
        for s in todo:
            bar.set_postfix_str(s.run_name)
            run_one(s, root / s.run_name)
            bar.update(1)
    else:
        env = {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
        os.environ.update(env)
        with ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn")) as pool:
            futures = {pool.submit(run_one, s, root / s.run_name): s for s in todo}
            for fut in as_completed(futures):
                fut.result()  # re-raise a worker's error here, with its traceback
                bar.set_postfix_str(futures[fut].run_name)
                bar.update(1)
    bar.close()
    out: dict[str, list[Path]] = {}
    for s in specs:
        out.setdefault(s.name, []).append(root / s.run_name)
    return out


def runs_root(notebook: str, profile: str) -> Path:
    """``build/runs/<notebook>/<profile>``: where a lesson's trainings live (ignored by git)."""
    from seeklib.figures import REPO_ROOT

    root = Path(os.environ.get("SEEKLIB_ROOT", REPO_ROOT)) / "build" / "runs" / notebook / profile
    root.mkdir(parents=True, exist_ok=True)
    return root


def final_metric(run_dirs, column: str = "eval_return_mean", last: int = 3) -> tuple[float, list[float]]:
    """Mean over seeds of each run's mean of its ``last`` evaluations; also the per-seed values."""
    from seeklib.plotting import read_runs

    per_seed = [float(f[column].tail(last).mean()) for f in read_runs(run_dirs) if column in f]
    return (float(sum(per_seed) / len(per_seed)) if per_seed else float("nan")), per_seed


def mean_over_training(run_dirs, column: str = "eval_return_mean") -> float:
    """Mean over seeds of the mean of every evaluation (the normalised area under the learning curve)."""
    from seeklib.plotting import read_runs

    vals = [float(f[column].mean()) for f in read_runs(run_dirs) if column in f]
    return float(sum(vals) / len(vals)) if vals else float("nan")
