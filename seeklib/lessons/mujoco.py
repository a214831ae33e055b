"""What lesson 08 measures on MuJoCo: its grid of TD3 runs, and the critic's overestimation (TD3 paper, Fig. 1).

The runs are ``seeklib.train.train`` through ``seeklib.course.grid.run_grid`` (so the report's 1M-step runs
resume after a stop and can go to Ray); the overestimation curve is one ``train`` call with an ``Evaluation``
callback that measures ``value_estimate_bias`` every ``every`` steps. Also the lesson's own episodes: the critic's
bias against the true return (``value_estimate_bias``) and the GIF's frames (``record_frames``, ``follow_camera``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pandas as pd

from seeklib.course.grid import RunSpec, seed_specs
from seeklib.episodes import evaluate, play

#: TD3Config overrides of the overestimation experiment: DDPG is TD3 with its three fixes switched off.
BIAS_VARIANTS: dict[str, dict[str, Any]] = {
    "ddpg": {"n_critics": 1, "policy_delay": 1, "policy_noise": 0.0},
    "td3": {},
}


#: The TD3 paper's own Hopper-v1 learning curves, 10 trials (the file names its source: the authors' repository).
PAPER_HOPPER_CURVES = Path(__file__).resolve().parent / "references" / "td3_paper_hopper_v1.csv"

#: The terms of MuJoCo's locomotion rewards a step reports in ``info`` (Humanoid adds the contact cost).
REWARD_TERMS = ("reward_survive", "reward_forward", "reward_ctrl", "reward_contact")


def main_specs(budget: dict) -> list[RunSpec]:
    """One ``RunSpec`` per environment and seed of ``budget["envs"]`` / ``["seeds"]`` (the lesson's curves)."""
    overrides = {"learning_starts": budget["learning_starts"], **budget["curve_agent"]}
    return [spec for env_id in budget["envs"]
            for spec in seed_specs(f"{env_id}__td3", "td3", env_id, budget["total_steps"][env_id], overrides,
                                   budget["seeds"], budget)]  # fmt: skip


def pendulum_specs(budget: dict) -> list[RunSpec]:
    """The live section's runs: TD3 on ``budget["pendulum"]["env"]`` (Pendulum-v1: swing up and hold, 200 steps, no
    terminal state) for its ``total_steps`` per seed of its ``seeds``, after ``learning_starts`` random steps,
    evaluated every ``eval_every`` steps over ``eval_episodes`` noise-free episodes."""
    small = budget["pendulum"]
    overrides = {"learning_starts": small["learning_starts"], **small["agent"]}
    return seed_specs(f"{small['env']}__td3", "td3", small["env"], small["total_steps"], overrides, small["seeds"],
                      small)  # fmt: skip


def bias_curves(budget: dict, cache_dir: str | Path, cached_only: bool = False) -> dict[str, list] | None:
    """The overestimation experiment of ``budget``: ``bias_curve`` of every variant of ``BIAS_VARIANTS`` and seed of
    ``budget["bias_seeds"]``, as ``{variant: [one DataFrame per seed]}``; None where ``cached_only`` finds a curve
    missing on disk."""
    curves = {name: [bias_curve(overrides, seed, budget["bias_steps"], budget["bias_chunk"], budget["bias_episodes"],
                                learning_starts=budget["bias_learning_starts"], cache_dir=cache_dir,
                                cached_only=cached_only, **budget["bias_agent"]) for seed in budget["bias_seeds"]]
              for name, overrides in BIAS_VARIANTS.items()}  # fmt: skip
    return curves if all(f is not None for frames in curves.values() for f in frames) else None


def step_rows(objs, box: dict[int, str]) -> str:
    """A Markdown table that ties each numbered step ``(k)`` of a pseudocode ``box`` to the lines of ``objs``'
    source whose comments name it (``seeklib.course.source``): step, its words, file and line, the code there. A
    comment on its own line names the code line after it. Raises ``ValueError`` for a step of the box that no
    comment names, so the table cannot silently lose one."""
    import re

    from seeklib.course.source import source_text

    found: dict[int, list[str]] = {}
    for obj in objs:
        text, where, first = source_text(obj)
        lines = text.splitlines()
        for n, line in enumerate(lines):
            for k in re.findall(r"#.*?\((\d+)\)", line):
                at, end = n, n
                if line.lstrip().startswith("#"):  # a comment line names the code below it, up to the next comment
                    while at + 1 < len(lines) and lines[at].lstrip().startswith("#"):
                        at += 1
                    end, indent = at, len(lines[at]) - len(lines[at].lstrip())
                    while (end + 1 < len(lines) and lines[end + 1].strip() and not lines[end].rstrip().endswith(":")
                           and not lines[end + 1].lstrip().startswith("#") and "# (" not in lines[end + 1]
                           and len(lines[end + 1]) - len(lines[end + 1].lstrip()) == indent
                           and not lines[end + 1].rstrip().endswith(":")):  # fmt: skip
                        end += 1  # up to a blank line, a comment, another step, a change of block
                code = lines[at].split("  #")[0].strip().replace("|", "\\|")
                span = f"line {first + at}" if end == at else f"lines {first + at}–{first + end}"
                found.setdefault(int(k), []).append(f"`{where}` {span}: `{code}`" + (" …" if end > at else ""))
    missing = sorted(set(box) - set(found))
    if missing:
        raise ValueError(f"steps {missing} of the box are named by no comment of the code shown")
    rows = [f"| ({k}) | {box[k]} | {'<br>'.join(found[k])} |" for k in sorted(box)]
    return "| step | Algorithm 1 | where the code does it |\n|---|---|---|\n" + "\n".join(rows)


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
    (``seeklib.course.store.spec_hash``, the agent's version included), and read them from there when asked again, so a
    lesson re-executed costs its plots only.

    ``cached_only``: train nothing; the cached curve, or ``None`` where there is none (a lesson that only reads
    what is on disk)."""
    from seeklib.agents import agent_version
    from seeklib.agents.td3 import TD3Agent, TD3Config
    from seeklib.course.store import spec_hash
    from seeklib.runs import RunStopped
    from seeklib.train import Evaluation, train

    cached = None
    if cache_dir is not None:
        spec = {"overrides": overrides, "config": config, "seed": seed, "total_steps": total_steps, "every": every,
                "episodes": episodes, "env_id": env_id, "version": agent_version("td3")}  # fmt: skip
        cached = Path(cache_dir) / f"bias_s{seed}-{spec_hash(spec)}.csv"
        if cached.exists():
            return pd.read_csv(cached, float_precision="round_trip")  # the exact floats that were written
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

    result = train(agent, env_id, total_steps, None, eval_every=0, seed=seed, progress=False,
                   callbacks=[Evaluation(every, measure)])  # fmt: skip
    if result["stopped"]:  # a signal stopped it part-way: a shorter curve is not this one, so nothing is kept
        raise RunStopped(f"the bias curve of seed {seed} stopped at step {result['step']:,} of {total_steps:,} "
                         f"(signal {result['signum']}); it has no checkpoint: run it again")  # fmt: skip
    frame = pd.DataFrame(rows, columns=["step", "q_estimate", "mc_return", "bias", "states"])
    if cached is not None:  # written then renamed: a stopped notebook leaves no half-written curve
        cached.parent.mkdir(parents=True, exist_ok=True)
        frame.to_csv(cached.with_suffix(".csv.tmp"), index=False)
        cached.with_suffix(".csv.tmp").replace(cached)
    return frame


def value_estimate_bias(
    agent, env: gym.Env, episodes: int = 5, seed: int = 2_000_000, horizon: int | None = None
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
    for ep in play(agent, env, episodes, seed, steps=True):
        g, returns = 0.0, np.zeros(ep.length)
        for t in range(ep.length - 1, -1, -1):
            g = float(ep.rewards[t]) + gamma * g
            returns[t] = g
        keep = ep.length if ep.terminated else max(0, ep.length - horizon)
        if keep:
            q_all.append(agent.q_values(np.stack(ep.observations[:keep]))[0])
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
    agent,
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

    def frame(env):
        if not follow_camera(env):  # no MuJoCo viewer yet: the first render creates the one follow_camera moves
            env.render()
            follow_camera(env)
        return env.render()

    cap = (max_frames - 1) * every
    (ep,) = play(agent, env, 1, seed, max_steps=cap, frames=every, render=frame)
    if info is not None:
        info.update(steps=ep.length, max_steps=cap, capped=ep.capped)
    return ep.frames, ep.episode_return


def max_average_return(curves: list[pd.DataFrame], up_to: int) -> tuple[float, int]:
    """The TD3 paper's Table 1 statistic over some seeds: ``(value, step)`` of the best point of their mean
    evaluation curve -- each seed's ``eval_return_mean`` averaged step by step over the steps every seed has
    evaluated (``step`` <= ``up_to``), then the maximum over steps. ``(nan, -1)`` when no step is shared."""
    shared = pd.concat([f.set_index("step")["eval_return_mean"] for f in curves], axis=1, join="inner")
    mean_curve = shared[shared.index <= up_to].mean(axis=1)
    if mean_curve.empty:
        return float("nan"), -1
    return float(mean_curve.max()), int(mean_curve.idxmax())


def paper_curves(path: str | Path = PAPER_HOPPER_CURVES) -> list[pd.DataFrame]:
    """The TD3 paper's published evaluation curves: one frame per trial with ``step`` (0 to 1M every 5,000; step 0
    is the untrained actor) and ``eval_return_mean`` (mean return of 10 noise-free episodes), as this project's
    ``eval.csv`` has them, so ``max_average_return`` and the lesson's plots read both alike."""
    table = pd.read_csv(path, comment="#")
    return [pd.DataFrame({"step": table["step"], "eval_return_mean": table[c]}) for c in table.columns if c != "step"]


def reward_breakdown(agent, env_id: str, episodes: int = 10) -> dict[str, float]:
    """Where a trained agent's return comes from: ``episodes`` noise-free episodes of ``env_id`` from the starts of
    every evaluation (``seeklib.train.evaluate``), the return split into MuJoCo's reward terms.

    Returns means over the episodes of their per-episode sums: ``return``; ``survive`` (the bonus for staying up,
    per step); ``forward`` (the reward for moving along +x, ``forward_reward_weight`` × x velocity per step);
    ``ctrl`` and ``contact`` (the costs, <= 0; ``contact`` is 0 where the env has none); ``length`` (steps);
    ``distance`` (metres moved along x: the summed x velocity -- of the torso on Hopper, of the centre of mass on
    Humanoid -- times the env's ``dt``) and ``speed`` (m/s: that distance over the episodes' simulated time).
    Raises ``ValueError`` where the terms the env reports do not add up to its return (an env without them, such
    as the older MuJoCo versions): gymnasium's v5 locomotion envs report them all.
    """
    env = gym.make(env_id)
    try:
        m = evaluate(agent, env, episodes, sum_info=(*REWARD_TERMS, "x_velocity"))
        dt = float(env.unwrapped.dt)
    finally:
        env.close()
    out = {"return": m["eval_return_mean"], "length": m["eval_length_mean"]}
    out.update({k.removeprefix("reward_"): m[f"{k}_mean"] for k in REWARD_TERMS})
    terms = sum(out[k.removeprefix("reward_")] for k in REWARD_TERMS)
    if abs(terms - out["return"]) > 1e-6 * max(1.0, abs(out["return"])):
        raise ValueError(
            f"{env_id}: the reward terms its steps report ({', '.join(REWARD_TERMS)}) add up to {terms:.6g}, not to "
            f"its return {out['return']:.6g}; reward_breakdown needs an env that reports every term of its reward "
            "in info, such as gymnasium's MuJoCo v5 locomotion envs (Hopper-v5, Humanoid-v5, ...)"
        )
    out["distance"] = m["x_velocity_mean"] * dt
    out["speed"] = out["distance"] / max(out["length"] * dt, 1e-9)
    return out


def recent_evaluations(curve: pd.DataFrame, last: int = 20) -> dict[str, float]:
    """One seed's last ``last`` evaluations (20 = the last 100k steps at one every 5,000): how far its final
    evaluation is one draw of a curve that still moves. Returns ``mean``, ``sd`` (sample standard deviation; 0 for
    one row), ``min``, ``max`` of ``eval_return_mean`` over those rows, ``from_step`` (the first of them) and ``n``
    (fewer than ``last`` when the run has fewer evaluations), and whether the curve still climbs there:
    ``slope_per_100k``, the least-squares slope of return on step in return per 100,000 steps, with ``slope_se``,
    its standard error (residual variance on ``n - 2`` degrees of freedom); both None below 3 rows."""
    rows = curve.sort_values("step").tail(last)
    window = rows["eval_return_mean"]
    out = {"mean": float(window.mean()), "sd": float(window.std()) if len(window) > 1 else 0.0,
           "min": float(window.min()), "max": float(window.max()), "from_step": int(rows["step"].iloc[0]),
           "n": len(window), "slope_per_100k": None, "slope_se": None}  # fmt: skip
    if len(window) >= 3:
        x = rows["step"].to_numpy(float) / 1e5
        y = window.to_numpy(float)
        dx = x - x.mean()
        slope = float(dx @ (y - y.mean()) / (dx @ dx))
        residual = y - y.mean() - slope * dx
        out["slope_per_100k"] = slope
        out["slope_se"] = float(((residual @ residual) / (len(y) - 2) / (dx @ dx)) ** 0.5)
    return out


def trend(recent: dict[str, float]) -> str:
    """Which way a ``recent_evaluations`` window moves: "rising" or "falling" where its slope lies beyond the
    two-sided 95 % quantile of Student's t with ``n - 2`` degrees of freedom times its standard error, else "flat"
    (no slope measurable beyond the noise, which includes too few rows for a slope). Successive evaluations of one
    run are correlated, so the standard error is if anything too small: read "rising" / "falling" as a description
    of the window, not as a calibrated test."""
    from scipy.stats import t

    slope, se, n = recent.get("slope_per_100k"), recent.get("slope_se"), recent.get("n", 0)
    if slope is None or n < 3 or abs(slope) <= t.ppf(0.975, n - 2) * se:
        return "flat"
    return "rising" if slope > 0 else "falling"


def bf16_update_error(agent, batches: int = 30, batch_size: int = 256, seed: int = 0) -> dict[str, float]:
    """How far one TD3 update computed under bf16 autocast is from the same update in fp32, on ``agent``'s own
    replay buffer (a trained fp32 agent, e.g. ``seeklib.load_agent`` of a run plus its replay file).

    For each of ``batches`` minibatches of ``batch_size`` (the same batch and the same target-smoothing draw in both
    precisions) it takes the gradients of the critic loss and of the actor loss with respect to their networks'
    parameters, and returns, as plain floats:

    * ``{critic,actor}_cos_bf16``: mean cosine between the bf16 and the fp32 gradient of the same batch (1 = same
      direction);
    * ``{critic,actor}_cos_batches``: mean cosine between the fp32 gradients of two independent batches -- the
      minibatch noise every update already has, the yardstick for the first;
    * ``{critic,actor}_error_corr``: mean cosine between the bf16 errors (bf16 - fp32 gradient) of different
      batches: near 0 the error is noise that averages out over updates, near 1 a bias that does not;
    * ``q_offset_mean``, ``q_offset_sd``: ``Q_1`` under bf16 minus ``Q_1`` in fp32 on the replayed pairs (return
      units), beside ``reward_abs_mean``, the mean |r| of one step.
    """
    import torch

    from seeklib.device import autocast_context

    cfg = agent.config
    params = {"critic": list(agent.critic.parameters()), "actor": list(agent.actor.parameters())}
    gen = torch.Generator().manual_seed(seed)
    own_rng, agent.buffer.rng = agent.buffer.rng, np.random.default_rng(seed)  # the probe's own draws, put back
    cos = torch.nn.functional.cosine_similarity

    def gradients(batch, noise, bf16: bool) -> dict[str, torch.Tensor]:
        obs, actions, rewards, next_obs, terminated = batch
        with autocast_context(agent.device, bf16):
            y = agent.target(next_obs if cfg.target_state == "next" else obs, rewards, terminated, noise)
            losses = {"critic": agent.critic_loss(obs, actions, y)[0], "actor": agent.actor_loss(obs)}
        return {k: torch.cat([g.flatten() for g in torch.autograd.grad(losses[k], params[k])]) for k in losses}

    def draw():
        batch = agent.batch_tensors(agent.buffer.sample(min(batch_size, len(agent.buffer))))
        noise = torch.randn(batch[1].shape, generator=gen) * agent.smoothing_sigma.cpu()  # 0 without smoothing (DDPG)
        return batch, noise.to(agent.device)

    g32, g16, g32_other = [], [], []
    try:
        for _ in range(batches):
            (batch, noise), (other, other_noise) = draw(), draw()
            g32.append(gradients(batch, noise, False))
            g16.append(gradients(batch, noise, True))
            g32_other.append(gradients(other, other_noise, False))
        batch, _ = draw()
    finally:
        agent.buffer.rng = own_rng
    out: dict[str, float] = {}
    for k in ("critic", "actor"):
        errors = [b[k] - a[k] for a, b in zip(g32, g16)]
        out[f"{k}_cos_bf16"] = float(np.mean([cos(a[k], b[k], dim=0) for a, b in zip(g32, g16)]))
        out[f"{k}_cos_batches"] = float(np.mean([cos(a[k], b[k], dim=0) for a, b in zip(g32, g32_other)]))
        out[f"{k}_error_corr"] = float(np.mean([cos(errors[i], errors[j], dim=0) for i in range(batches)
                                                for j in range(i + 1, batches)]))  # fmt: skip
    with torch.no_grad():
        q32 = agent.critic.q1(batch[0], batch[1])
        with autocast_context(agent.device, True):
            q16 = agent.critic.q1(batch[0], batch[1]).float()
    offset = (q16 - q32).flatten()
    out.update(q_offset_mean=float(offset.mean()), q_offset_sd=float(offset.std()),
               reward_abs_mean=float(batch[2].abs().mean()))  # fmt: skip
    return out
