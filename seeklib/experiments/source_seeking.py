"""Experiments of lessons 03-04: DDPG on ``seeklib/SourceSeeking-v0``, held-out success, visitation maps.

Everything a notebook of lessons 03 and 04 trains or measures goes through here, so the notebooks only
choose configurations and draw:

* ``env_factory(obs_mode, reward, **kw)`` -- the ``make_env(train)`` callable ``seeklib.train.train`` takes.
* ``train_run(...)`` -- one DDPG (or TD3) run in a run directory; returns the agent and the run summary.
* ``held_out_success(agent, ...)`` -- success rate on ``forests`` held-out forests (``HELD_OUT_SEED + i``,
  the environment's evaluation set, shared with the scripted baseline), never used for a training reset.
* ``VisitRecorder`` / ``visitation_maps`` -- where the drone went during training, in a frame that puts
  the start at the origin and the source on the +x axis, so maps from different forests add up.
* ``q_magnitudes(agent)`` -- the critic's Q on replayed states, to compare with the return's scale.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from seeklib.agents import make_agent
from seeklib.envs.baselines import HELD_OUT_SEED
from seeklib.envs.wrappers import (  # noqa: F401  (re-exported: lessons 03-04 use them as ss.<name>)
    CameraVector,
    GradientFeature,
    PositionFeature,
    SafetyFilter,
    VisitRecorder,
    env_factory,
)
from seeklib.train import train

#: Seed 003's setting (sec. 3.4-3.5): SGD 2e-3 decayed x0.1 every 100 epochs, tau = 1e-3, OU as printed.
SEED_CONFIG: dict[str, Any] = {
    "optimizer": "sgd",
    "actor_lr": 2e-3,
    "critic_lr": 2e-3,
    "lr_decay": 0.1,
    "lr_decay_epochs": 100,
    "tau": 0.001,
    "noise": "ou_seed",
    "noise_sigma": 0.2,
    "gamma": 0.99,
    "batch_size": 64,
    "target_state": "next",
    "hidden": [128, 128],
}

#: The fixes of lesson 04, each measured by its ablation: Adam with a faster critic, the standard OU form,
#: a faster soft update, and (outside the agent) the shaped reward and the Delta-log-s observation.
FIXED_CONFIG: dict[str, Any] = {
    "optimizer": "adam",
    "actor_lr": 3e-4,
    "critic_lr": 1e-3,
    "lr_decay_epochs": 0,
    "tau": 0.005,
    "noise": "ou",
    "noise_sigma": 0.2,
    "gamma": 0.99,
    "batch_size": 64,
    "target_state": "next",
    "hidden": [128, 128],
}

#: TD3 (``seeklib.agents.td3``) with the fixed setting's learning rates, soft-update rate, batch and networks;
#: its own exploration (Gaussian, 0.1), delay (2) and target smoothing (0.2, clipped at 0.5).
TD3_FIXED_CONFIG: dict[str, Any] = {
    "actor_lr": FIXED_CONFIG["actor_lr"],
    "critic_lr": FIXED_CONFIG["critic_lr"],
    "tau": FIXED_CONFIG["tau"],
    "batch_size": FIXED_CONFIG["batch_size"],
    "hidden": FIXED_CONFIG["hidden"],
    "buffer_size": 100_000,
}


#: Validation forests for model selection: disjoint from the held-out ``HELD_OUT_SEED + i`` (i < 100).
VALIDATION_SEED = 20_000

#: The observation of the fixed setting: the state vector plus ``GradientFeature``.
FIXED_ENV: dict[str, Any] = {"grad_feature": True}


#: State mode flying blind: the fixed setting's observation without the range finders -- what ``CameraVector``'s
#: policy knows apart from its camera, so the two measure what the camera adds.
BLIND_ENV: dict[str, Any] = {"grad_feature": True, "n_rays": 0}

#: The image observation of the best image-mode setting (``CameraVector``): camera, heat sensor, odometry, compass.
CAMERA_ENV: dict[str, Any] = {"camera_vector": True, "image_size": 32, "camera_pool": 4, "camera_gray": True}

#: Camera *and* range finders: the rays see 5 m all around, the camera what falls between two rays ahead.
FUSION_ENV: dict[str, Any] = {**CAMERA_ENV, "camera_rays": True}

#: Camera and range finders, trained and flown behind ``SafetyFilter`` (range-finder avoidance, geofence, altitude).
FILTERED_FUSION_ENV: dict[str, Any] = {**FUSION_ENV, "safety_filter": True}

#: Camera and range finders, and the GPS fix in the observation (``PositionFeature``), with no filter.
GPS_FUSION_ENV: dict[str, Any] = {**FUSION_ENV, "gps": True}


def train_run(
    config: dict | None,
    *,
    run_dir: str | Path | None,
    total_steps: int,
    seed: int = 0,
    obs_mode: str = "state",
    reward: str = "shaped",
    algo: str = "ddpg",
    eval_every: int = 0,
    eval_episodes: int = 10,
    record_visits: bool = False,
    env_kwargs: dict | None = None,
    resume: bool = False,
    progress: bool = True,
    device: str = "cpu",
    callbacks: tuple = (),
) -> dict[str, Any]:
    """Train one agent; returns ``{"agent", "summary", "visits", "wall_time_s", "train_wall_s", "run_dir"}``.

    ``callbacks`` go to ``seeklib.train.train`` (e.g. ``SelectBest`` for model selection on validation forests).

    ``visits`` is an array ``(n, 3)`` of ``(step, x, y)`` in the source-aligned frame (``record_visits``).
    ``wall_time_s`` is this call's time (a finished run only loads); ``train_wall_s`` the run's own training time
    in seconds over all its calls, kept in ``run_dir/train_time.json`` (``None`` for a run trained before that file
    existed), so a cached run still reports its real speed.
    """
    import json

    torch.set_num_threads(1)
    env_kwargs = dict(env_kwargs or {})
    recorders: list[VisitRecorder] = []
    make_env = env_factory(obs_mode, reward, record=recorders if record_visits else None, **env_kwargs)
    probe = make_env(train=False)
    agent = make_agent(algo, probe.observation_space, probe.action_space, device=device, seed=seed, **(config or {}))
    probe.close()
    ckpt = Path(run_dir) / "checkpoint.pt" if run_dir is not None else None
    steps_before = 0 if ckpt is None or not (resume and ckpt.exists()) else None  # None: resumed, steps unknown
    started = time.time()
    summary = train(
        agent,
        make_env,
        total_steps,
        run_dir,
        eval_every=eval_every,
        eval_episodes=eval_episodes,
        seed=seed,
        resume=resume,
        progress=progress,
        log_every=min(1_000, max(10, total_steps // 100)),
        extra_config={"env": {"obs_mode": obs_mode, "reward": reward, **env_kwargs}},
        callbacks=callbacks,
    )
    elapsed = time.time() - started
    visits = np.array(recorders[0].visits, dtype=np.float32) if recorders else np.zeros((0, 3), np.float32)
    train_wall_s = None
    if run_dir is not None:
        timing_path = Path(run_dir) / "train_time.json"
        timing = json.loads(timing_path.read_text()) if timing_path.exists() else None
        if timing is None and steps_before == 0:  # trained from scratch here: start the record
            timing = {"seconds": 0.0, "steps": 0}
        if timing is not None and summary["step"] > timing["steps"]:
            timing = {"seconds": timing["seconds"] + elapsed, "steps": int(summary["step"])}
            tmp = timing_path.with_suffix(".json.tmp")
            tmp.write_text(json.dumps(timing))
            tmp.replace(timing_path)
        train_wall_s = timing["seconds"] if timing is not None else None
    return {
        "agent": agent,
        "summary": summary,
        "visits": visits,
        "wall_time_s": elapsed,
        "train_wall_s": train_wall_s,
        "run_dir": str(run_dir) if run_dir else None,
    }


def held_out_success(
    agent,
    *,
    seed: int | None = None,
    obs_mode: str = "state",
    reward: str = "shaped",
    forests: int = 100,
    env_kwargs: dict | None = None,
    progress: bool = False,
) -> dict[str, float]:
    """The noise-free policy on the environment's held-out forests ``HELD_OUT_SEED + i``, ``i < forests``.

    The same forests as the scripted baseline (``seeklib.envs.baselines.evaluate_policy``). Training resets use
    the run's seed once and then the env's own generator, never these seeds. Returns ``success_rate``,
    ``collision_rate``, ``out_of_area_rate``, ``timeout_rate``, ``mean_steps``, ``mean_final_distance``,
    ``eval_return_mean``, ``eval_return_std`` and ``eval_length_mean``, and with ``env_kwargs["safety_filter"]``
    ``filter_intervention_rate``, the fraction of steps at which ``SafetyFilter`` changed the policy's horizontal
    command (avoidance, geofence), and ``filter_any_rate``, the fraction at which it changed any part of it.
    ``seed`` replaces ``HELD_OUT_SEED`` (``VALIDATION_SEED`` for model selection).
    """
    from seeklib.envs.baselines import evaluate_policy

    env = env_factory(obs_mode, reward, **(env_kwargs or {}))(train=False)
    try:
        res = evaluate_policy(
            lambda obs: agent.act(obs, explore=False),
            forests,
            seed=HELD_OUT_SEED if seed is None else seed,
            env=env,
            progress=progress,
        )
        shield = _find_wrapper(env, SafetyFilter)
    finally:
        env.close()
    out = res.summary()
    if shield is not None:
        out["filter_intervention_rate"] = shield.horizontal_interventions / max(shield.steps, 1)
        out["filter_any_rate"] = shield.interventions / max(shield.steps, 1)
    returns = [e["return"] for e in res.episodes]
    out.update(
        eval_return_mean=float(np.mean(returns)),
        eval_return_std=float(np.std(returns)),
        eval_length_mean=float(res.mean_steps),
        forests=forests,
    )
    return out


def held_out_cached(
    run_dir: str | Path,
    *,
    obs_mode: str = "state",
    reward: str = "shaped",
    forests: int = 100,
    env_kwargs: dict | None = None,
    checkpoint: str = "best.pt",
) -> dict[str, float]:
    """``held_out_success`` of a run's ``checkpoint``, reloaded with ``load_agent``, under ``env_kwargs``.

    For measuring a trained policy in another setting than it was trained in (behind ``SafetyFilter``, say).
    Cached in ``run_dir/heldout_env.json`` under the setting and the checkpoint's SHA-256, so a retrained run is
    measured again and a finished one is not.
    """
    import hashlib
    import json

    from seeklib.agents import load_agent
    from seeklib.figures import _write_json

    path = Path(run_dir) / checkpoint
    digest = hashlib.sha256(path.read_bytes()).hexdigest()[:16]
    key = json.dumps({"ckpt": digest, "forests": forests, "obs_mode": obs_mode, "reward": reward,
                      "env": env_kwargs or {}}, sort_keys=True)  # fmt: skip
    cache_path = Path(run_dir) / "heldout_env.json"
    cache = json.loads(cache_path.read_text()) if cache_path.exists() else {}
    if key not in cache:
        agent = load_agent(path, device="cpu")
        cache[key] = held_out_success(agent, obs_mode=obs_mode, reward=reward, forests=forests, env_kwargs=env_kwargs)
        _write_json(cache_path, cache)
    return cache[key]


def _find_wrapper(env: gym.Env, kind: type):
    """The first wrapper of type ``kind`` in ``env``'s chain, or ``None``."""
    while isinstance(env, gym.Wrapper):
        if isinstance(env, kind):
            return env
        env = env.env
    return None


def baseline_success(forests: int = 100, reward: str = "shaped", env_kwargs: dict | None = None) -> dict:
    """The scripted signal-only searcher (``seeklib.envs.baselines.GradientSearcher``) on the same forests."""
    from seeklib.envs.baselines import GradientSearcher, evaluate_policy

    env = env_factory("state", reward, **(env_kwargs or {}))(train=False)
    try:
        res = evaluate_policy(GradientSearcher.for_env(env), forests, seed=HELD_OUT_SEED, env=env, progress=False)
        shield = _find_wrapper(env, SafetyFilter)
    finally:
        env.close()
    out = {**res.summary(), "forests": forests}
    if shield is not None:
        out["filter_intervention_rate"] = shield.horizontal_interventions / max(shield.steps, 1)
        out["filter_any_rate"] = shield.interventions / max(shield.steps, 1)
    return out


@torch.no_grad()
def q_magnitudes(agent, n: int = 1024) -> dict[str, float]:
    """Statistics of ``q(s, mu(s))`` on ``n`` replayed states, and of the replayed rewards."""
    batch = agent.buffer.sample(min(n, len(agent.buffer))).to_torch(agent.device)
    q = agent.critic(batch.obs, agent.actor(batch.obs))
    return {
        "q_mean": float(q.mean()),
        "q_abs_max": float(q.abs().max()),
        "q_std": float(q.std()),
        "reward_mean": float(batch.rewards.mean()),
        "reward_std": float(batch.rewards.std()),
    }


def visitation_maps(visits: np.ndarray, edges: list[int], bins: int = 40, extent: float = 1.5):
    """2-D histograms of the drone's source-aligned positions in the step windows ``[edges[i], edges[i+1])``.

    Returns ``(hists, extent)`` with ``hists`` of shape ``(len(edges) - 1, bins, bins)`` normalised to sum 1
    (rows: y, columns: x) and the plotting extent ``(-extent, extent, -extent, extent)`` in units of d0.
    """
    out = []
    rng = [[-extent, extent], [-extent, extent]]
    for lo, hi in zip(edges[:-1], edges[1:]):
        sel = visits[(visits[:, 0] >= lo) & (visits[:, 0] < hi)]
        h, _, _ = np.histogram2d(sel[:, 2], sel[:, 1], bins=bins, range=rng)
        out.append(h / max(h.sum(), 1.0))
    return np.stack(out), (-extent, extent, -extent, extent)


def visit_stats(visits: np.ndarray, edges: list[int]) -> list[dict[str, float]]:
    """Per window: mean progress along the start->source axis (x, 1 = at the source) and the fraction of
    positions within 0.1 d0 of the start -- "the replay buffer fills with the same states"."""
    rows = []
    for lo, hi in zip(edges[:-1], edges[1:]):
        sel = visits[(visits[:, 0] >= lo) & (visits[:, 0] < hi)]
        if len(sel) == 0:
            rows.append({"from_step": lo, "to_step": hi, "mean_progress": float("nan"), "near_start": float("nan")})
            continue
        near = np.hypot(sel[:, 1], sel[:, 2]) < 0.1
        rows.append(
            {
                "from_step": int(lo),
                "to_step": int(hi),
                "mean_progress": float(sel[:, 1].mean()),
                "near_start": float(near.mean()),
            }
        )
    return rows


def read_csv(run_dir: str | Path, name: str):
    """``progress.csv`` / ``eval.csv`` of a run as a pandas DataFrame."""
    import pandas as pd

    return pd.read_csv(Path(run_dir) / name)


def runs_dir(profile: str, notebook: str) -> Path:
    """Where a lesson's trainings live: ``seeklib.runs.lesson_runs`` (``<run root>/<notebook>/<profile>``)."""
    from seeklib.runs import lesson_runs

    return lesson_runs(notebook, profile)


def run_variant(
    name: str,
    config: dict,
    *,
    root: Path,
    total_steps: int,
    seed: int = 0,
    reward: str = "shaped",
    obs_mode: str = "state",
    algo: str = "ddpg",
    forests: int = 20,
    record_visits: bool = False,
    env_kwargs: dict | None = None,
    progress: bool = True,
    select_every: int = 0,
    select_forests: int = 20,
) -> dict[str, Any]:
    """Train (or resume a finished run of) one configuration, then measure it on ``forests`` held-out forests.

    The run lives in ``root/<name>_s<seed>-<hash of its spec>`` (``seeklib.runs.spec_hash``: any change of config,
    env, reward or selection makes a new run); the held-out result is cached in ``heldout.json`` there and the
    visits in ``visits.npy``, so re-executing a notebook reuses finished runs and only those.

    ``select_every > 0`` adds *model selection* (``seeklib.train.SelectBest``): every ``select_every`` steps the
    noise-free policy is scored on ``select_forests`` **validation** forests (``VALIDATION_SEED + i``, disjoint
    from the held-out ones), the best snapshot is kept as ``best.pt`` (loadable with ``seeklib.load_agent``), and
    the held-out measurement uses it. DDPG's policy quality swings during training; selecting on validation forests
    and testing on others keeps the held-out number honest.

    Returns ``train_run``'s dict plus ``heldout`` (``held_out_success``), ``q`` (``q_magnitudes``), ``selection``
    (``[(step, validation success, mean return)]``), ``name``, ``seed``.
    """
    import json

    from seeklib.checkpoint import load_checkpoint
    from seeklib.runs import spec_hash

    # the directory is named by everything the run computes (not its step budget, so a longer budget resumes it)
    spec = {"config": config, "algo": algo, "obs_mode": obs_mode, "reward": reward, "env_kwargs": env_kwargs or {},
            "seed": seed, "select_every": select_every, "select_forests": select_forests}  # fmt: skip
    run_dir = Path(root) / f"{name}_s{seed}-{spec_hash(spec)}"
    kw = dict(config=config, run_dir=run_dir, seed=seed, obs_mode=obs_mode, reward=reward, algo=algo,
              record_visits=record_visits, env_kwargs=env_kwargs, resume=True, progress=progress)  # fmt: skip
    selection: list = []
    if select_every > 0:
        from seeklib.train import SelectBest

        def validation_score(agent) -> tuple[float, float]:
            val = held_out_success(agent, obs_mode=obs_mode, reward=reward, forests=select_forests,
                                   env_kwargs=env_kwargs, seed=VALIDATION_SEED)  # fmt: skip
            return val["success_rate"], val["eval_return_mean"]

        select = SelectBest(select_every, validation_score)
        out = train_run(total_steps=total_steps, callbacks=(select,), **kw)
        selection = select.history
        out["agent"].load_state_dict(load_checkpoint(run_dir / "best.pt")["state"])
    else:
        out = train_run(total_steps=total_steps, **kw)
    out["selection"] = selection
    visits_path = run_dir / "visits.npy"
    if record_visits and len(out["visits"]) > 1:
        np.save(visits_path, out["visits"])
    elif visits_path.exists():
        out["visits"] = np.load(visits_path)
    cache = run_dir / "heldout.json"
    key = f"{forests}:{total_steps}:{select_every}"
    cached = json.loads(cache.read_text()) if cache.exists() else {}
    if key not in cached:
        cached[key] = held_out_success(
            out["agent"], obs_mode=obs_mode, reward=reward, forests=forests, env_kwargs=env_kwargs
        )
        cache.write_text(json.dumps(cached, indent=1))
    out["heldout"] = cached[key]
    out["q"] = q_magnitudes(out["agent"]) if len(getattr(out["agent"], "buffer", [])) > 1 else {}
    out.update(name=name, seed=seed)
    return out
