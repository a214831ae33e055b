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

from seeklib.envs import SOURCE_SEEKING_ID, register_envs
from seeklib.envs.baselines import HELD_OUT_SEED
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


class VisitRecorder(gym.Wrapper):
    """Record every position of the drone in a source-aligned frame during training.

    The frame: origin at the episode's start, +x towards the source, lengths divided by the start-source
    distance ``d0`` -- so the source is always at ``(1, 0)`` and maps over many forests add up.
    ``self.visits`` is a list of ``(global_step, x, y)``.
    """

    def __init__(self, env: gym.Env):
        super().__init__(env)
        self.visits: list[tuple[int, float, float]] = []
        self.t = 0
        self._origin = np.zeros(2)
        self._rot = np.eye(2)
        self._scale = 1.0

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        forest = self.env.unwrapped.forest
        start, source = np.asarray(forest.start[:2], float), np.asarray(forest.source[:2], float)
        delta = source - start
        self._scale = float(np.linalg.norm(delta)) or 1.0
        c, s = delta / self._scale
        self._origin, self._rot = start, np.array([[c, s], [-s, c]])
        self._record(info)
        return obs, info

    def _record(self, info) -> None:
        p = (np.asarray(info["position"][:2], float) - self._origin) @ self._rot.T / self._scale
        self.visits.append((self.t, float(p[0]), float(p[1])))

    def step(self, action):
        out = self.env.step(action)
        self.t += 1
        self._record(out[4])
        return out


class GradientFeature(gym.ObservationWrapper):
    """Append a least-squares estimate of the signal's gradient direction to the state observation.

    From the observation alone (no simulator access, no source position): ``Delta log s_k ~ g . Delta x_k`` over
    the last K steps (``seeklib.envs.baselines.GradientSearcher.gradient``), solved for the horizontal ``g``.
    Appends ``(g_x, g_y) / |g|`` and ``tanh(|g| * 100)``; the net no longer has to learn a 2 x 2 least-squares
    solve from 20 numbers. Lesson 04 measures what this costs to leave out (the ablation).
    """

    def __init__(self, env: gym.Env):
        super().__init__(env)
        from seeklib.envs.baselines import GradientSearcher

        if not isinstance(env.observation_space, gym.spaces.Box):
            raise ValueError("GradientFeature needs obs_mode='state'")
        self.searcher = GradientSearcher.for_env(env)
        low = np.concatenate([env.observation_space.low, -np.ones(3, np.float32)])
        high = np.concatenate([env.observation_space.high, np.ones(3, np.float32)])
        self.observation_space = gym.spaces.Box(low, high, dtype=np.float32)

    def observation(self, obs):
        g = self.searcher.gradient(obs)
        n = float(np.linalg.norm(g))
        u = g / n if n > 1e-9 else np.zeros(2)
        return np.concatenate([obs, [u[0], u[1], np.tanh(n * 100.0)]]).astype(np.float32)


class CameraVector(gym.ObservationWrapper):
    """Image mode for a vector policy: the camera's last frame plus the drone's own sensors.

    Needs ``obs_mode="image", image_state=True`` (``env_factory(..., camera_vector=True)`` sets them, and
    ``n_rays=0`` unless ``camera_rays=True``). The observation is one ``float32`` vector
    ``[state (23 + n_rays), gradient feature (3), pixels]``:

    * ``state``: the heat sensor's ``log s`` and ``100 Delta log s``, odometry, the last action, the altitude and
      the compass heading -- the state vector of ``obs_mode="state"``, whose range finders are there only if the
      env has them (``n_rays``; lesson 04's camera runs have none, its fusion runs 16);
    * the gradient feature of ``GradientFeature`` (from the same readings);
    * ``pixels``: the newest frame -- RGB, or its luma if ``gray`` -- average-pooled by ``pool``, scaled to
      ``[0, 1]`` and centred (``- 0.5``, range ``[-0.5, 0.5]``), channel-first and flattened:
      ``c * (H / pool) * (W / pool)`` numbers, ``c`` = 3 or 1. ``CAMERA_ENV`` (lesson 04) takes 32 x 32 frames,
      gray, ``pool=4``: 8 x 8 = 64 numbers, where a trunk 2 m ahead is about 1.5 pixels wide.

    Why: the seed's image observation (4 frames, 4 raw readings) holds no heading and no odometry while the
    actions are world-frame velocities, so a memoryless policy cannot tell which way it flies (notebook 04,
    section 8). Here the camera is the only way to see a trunk; everything else a real drone knows about itself
    (IMU, compass, altimeter) is given, as in state mode. The picture is small and centred because a vector policy
    (an MLP) learns slowly when hundreds of pixels with a large common offset swamp the 26 numbers that steer it.
    """

    def __init__(self, env: gym.Env, pool: int = 2, gray: bool = False):
        super().__init__(env)
        from seeklib.envs.baselines import GradientSearcher

        e = env.unwrapped
        if getattr(e, "obs_mode", None) != "image" or not getattr(e, "image_state", False):
            raise ValueError("CameraVector needs obs_mode='image' and image_state=True")
        frames, h, w = env.observation_space["image"].shape
        if pool < 1 or h % pool or w % pool:
            raise ValueError(f"pool must be a positive divisor of the frame size {h} x {w}, got {pool}")
        self.pool, self.gray = int(pool), bool(gray)
        self.searcher = GradientSearcher(
            obs_slices=e.obs_slices, max_speed=e.max_speed, max_vertical_speed=e.max_vertical_speed, dt=e.dt,
            ceiling=e.ceiling, ray_range=e.ray_range, n_rays=e.n_rays, alpha=e.alpha,
        )  # fmt: skip
        state = env.observation_space["state"]
        n_pix = (1 if gray else 3) * (h // pool) * (w // pool)
        low = np.concatenate([state.low, -np.ones(3, np.float32), np.full(n_pix, -0.5, np.float32)])
        high = np.concatenate([state.high, np.ones(3, np.float32), np.full(n_pix, 0.5, np.float32)])
        self.observation_space = gym.spaces.Box(low, high, dtype=np.float32)

    def observation(self, obs):
        state = np.asarray(obs["state"], np.float32)
        g = self.searcher.gradient(state)
        n = float(np.linalg.norm(g))
        u = g / n if n > 1e-9 else np.zeros(2)
        frame = np.asarray(obs["image"][-3:], np.float32)  # (3, H, W), the newest frame
        k = self.pool
        if self.gray:  # ITU-R 601 luma: brown trunks ~0.3, green ground ~0.5, sky ~0.7
            frame = np.tensordot(np.array([0.299, 0.587, 0.114], np.float32), frame, axes=1)[None]
        pix = frame.reshape(len(frame), frame.shape[1] // k, k, frame.shape[2] // k, k).mean(axis=(2, 4)) / 255.0
        pix -= 0.5  # centred: a constant sky-and-ground picture should not act as a large bias
        return np.concatenate([state, [u[0], u[1], np.tanh(n * 100.0)], pix.ravel()]).astype(np.float32)


class SafetyFilter(gym.Wrapper):
    """A velocity safety filter between the policy and the drone: the scripted searcher's avoidance, and a geofence.

    The policy's action is turned into the velocity command the env would fly (clipped, horizontal part at most
    unit length) and then filtered, as a shield (Alshiekh et al. 2018) or safety layer (Dalal et al. 2018) would:

    * **range finders** -- ``seeklib.envs.baselines.avoid_obstacles``, the very filter of the scripted searcher,
      on the newest range-finder readings of the observation (if the env has rays);
    * **geofence** (``geofence=True``) -- the same cap with the area's border as the obstacle: the velocity toward
      the nearest border along x and along y may be at most ``brake_gain * (b - border_margin)`` m/s, ``b`` the
      distance to that border (m), from the drone's position (a GPS fix, ``info["position"]``; the policy never
      sees it);
    * **altitude band** -- the same cap toward the ground below ``floor`` + room and toward ``ceiling - floor``.

    The filtered command is what the env flies and what its observation's ``last_action`` reports; the agent
    stores its own action, so to the agent the filter is part of the environment's dynamics. ``info`` gains
    ``filtered`` (the filter changed the command) and ``filtered_horizontal`` (it changed the horizontal velocity:
    avoidance or geofence, not only the altitude band). Collisions and leaving the area stay possible (a trunk between
    two rays, the velocity lag) and still end the episode with their penalty.
    """

    def __init__(self, env: gym.Env, *, geofence: bool = True, border_margin: float = 2.0, floor: float = 1.0,
                 safe_distance: float = 4.0, stop_distance: float = 0.9, brake_gain: float = 1.2):  # fmt: skip
        super().__init__(env)
        e = env.unwrapped
        if not hasattr(e, "obs_slices") or not hasattr(e, "forest_size"):
            raise ValueError("SafetyFilter wraps seeklib/SourceSeeking-v0")
        if border_margin < 0 or floor < 0 or stop_distance < 0 or brake_gain <= 0:
            raise ValueError("border_margin, floor and stop_distance must be >= 0 and brake_gain > 0")
        self.geofence, self.border_margin, self.floor = bool(geofence), float(border_margin), float(floor)
        self.safe_distance, self.stop_distance, self.brake_gain = (
            float(safe_distance),
            float(stop_distance),
            float(brake_gain),
        )
        ray = 2 * np.pi * np.arange(e.n_rays) / max(e.n_rays, 1)
        self._ray_dirs = np.column_stack([np.cos(ray), np.sin(ray)])
        self._ranges = np.full(e.n_rays, e.ray_range)
        self._pos = np.zeros(3)
        # over the wrapper's life: how often the filter changed the command, and its horizontal part (the steering)
        self.steps = self.interventions = self.horizontal_interventions = 0

    def _remember(self, obs, info) -> None:
        e = self.env.unwrapped
        state = obs["state"] if isinstance(obs, dict) else obs
        if e.n_rays and state is not None:
            self._ranges = np.asarray(state[e.obs_slices["ranges"]], np.float64) * e.ray_range
        self._pos = np.asarray(info["position"], np.float64)

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        e = self.env.unwrapped
        if e.n_rays and isinstance(obs, dict) and "state" not in obs:
            raise ValueError("SafetyFilter needs the range finders in the observation: use image_state=True")
        self._remember(obs, info)
        return obs, info

    def filter(self, action) -> np.ndarray:
        """The filtered action in [-1, 1]^3 for ``action`` (3,), from the newest readings and position."""
        from seeklib.envs.baselines import avoid_obstacles

        e = self.env.unwrapped
        a = np.clip(np.asarray(action, np.float64), -1.0, 1.0)
        if a.shape != (3,):
            raise ValueError(f"action must have shape (3,), got {a.shape}")
        n = float(np.hypot(a[0], a[1]))
        v = a[:2] * e.max_speed / max(n, 1.0)  # m/s, as the env flies it
        if e.n_rays:
            v = avoid_obstacles(v, self._ranges, self._ray_dirs, self.safe_distance, self.stop_distance,
                                self.brake_gain)  # fmt: skip
        if self.geofence:
            half = e.forest_size / 2
            for i in (0, 1):
                side = 1.0 if v[i] > 0 else -1.0
                allowed = self.brake_gain * (half - side * self._pos[i] - self.border_margin)
                if side * v[i] > allowed:
                    v[i] = side * allowed
        vz = a[2] * e.max_vertical_speed
        z = self._pos[2]
        vz = min(vz, self.brake_gain * (e.ceiling - self.floor - z))  # toward the ceiling
        vz = max(vz, -self.brake_gain * (z - self.floor))  # toward the ground
        out = np.array([v[0] / e.max_speed, v[1] / e.max_speed, vz / e.max_vertical_speed])
        return np.clip(out, -1.0, 1.0).astype(np.float32)

    def step(self, action):
        a = np.clip(np.asarray(action, np.float64), -1.0, 1.0)
        applied = self.filter(action)
        obs, reward, terminated, truncated, info = self.env.step(applied)
        n = max(float(np.hypot(a[0], a[1])), 1.0)
        change = np.abs(applied - np.array([a[0] / n, a[1] / n, a[2]]))
        info["filtered"] = bool(change.max() > 1e-6)
        info["filtered_horizontal"] = bool(change[:2].max() > 1e-6)
        self.steps += 1
        self.interventions += info["filtered"]
        self.horizontal_interventions += info["filtered_horizontal"]
        self._remember(obs, info)
        return obs, reward, terminated, truncated, info


class PositionFeature(gym.Wrapper):
    """Append the drone's horizontal position in the area, ``(x, y) / (forest_size / 2)`` in [-1, 1], to a vector
    observation: the GPS fix that ``SafetyFilter``'s geofence reads, given to the policy instead.

    The area is centred on the origin, so the feature says how far each border is (1 or -1: on it). It holds
    nothing about the person: the source is drawn anew, anywhere in the area, in every forest.
    """

    def __init__(self, env: gym.Env):
        super().__init__(env)
        space = env.observation_space
        if not isinstance(space, gym.spaces.Box) or len(space.shape) != 1:
            raise ValueError("PositionFeature needs a vector observation (obs_mode='state' or CameraVector)")
        self.half = env.unwrapped.forest_size / 2
        low = np.concatenate([space.low, -np.ones(2, np.float32)])
        high = np.concatenate([space.high, np.ones(2, np.float32)])
        self.observation_space = gym.spaces.Box(low, high, dtype=np.float32)

    def _append(self, obs, info):
        xy = np.clip(np.asarray(info["position"][:2], np.float32) / self.half, -1.0, 1.0)
        return np.concatenate([obs, xy]).astype(np.float32)

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        return self._append(obs, info), info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        return self._append(obs, info), reward, terminated, truncated, info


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


def env_factory(obs_mode: str = "state", reward: str = "shaped", record: list | None = None, **env_kwargs):
    """A ``make_env(train: bool) -> gym.Env`` for ``seeklib.train.train``.

    Args:
        obs_mode: ``"state"`` or ``"image"``.
        reward: ``"eq6"``, ``"eq16"``, ``"eq17"`` or ``"shaped"``.
        record: if a list, the training env is wrapped in ``VisitRecorder`` and appended to it.
        env_kwargs: passed to ``gymnasium.make`` (``image_size``, ``forest_size``, ...); ``grad_feature=True``
            wraps the state observation in ``GradientFeature``; ``camera_vector=True`` (with ``obs_mode="image"``)
            gives the ``CameraVector`` observation (options ``camera_pool``, ``camera_gray``, and ``camera_rays``
            to keep the range finders); ``safety_filter=True`` (or a dict of its options) puts ``SafetyFilter``
            between the policy and the drone; ``gps=True`` appends ``PositionFeature`` (last).
    """

    register_envs()  # idempotent; also covers an install where ``import seeklib`` did not run __init__

    def make_env(train: bool = True) -> gym.Env:
        kw = dict(env_kwargs)
        grad = kw.pop("grad_feature", False)
        camera = kw.pop("camera_vector", False)
        kw_camera = {k: kw.pop(k) for k in ("camera_pool", "camera_gray") if k in kw}
        kw_camera = {k.removeprefix("camera_"): v for k, v in kw_camera.items()}
        rays = kw.pop("camera_rays", False)
        shield = kw.pop("safety_filter", False)
        gps = kw.pop("gps", False)
        if camera:
            kw.update(image_state=True)
            if not rays:
                kw["n_rays"] = 0
        env = gym.make(SOURCE_SEEKING_ID, obs_mode=obs_mode, reward=reward, **kw)
        if shield:
            env = SafetyFilter(env, **(shield if isinstance(shield, dict) else {}))
        if grad:
            env = GradientFeature(env)
        if camera:
            env = CameraVector(env, pool=kw_camera.get("pool", 2), gray=kw_camera.get("gray", False))
        if gps:
            env = PositionFeature(env)
        if train and record is not None:
            env = VisitRecorder(env)
            record.append(env)
        return env

    return make_env


def make_agent(algo: str, env: gym.Env, config: dict | None, seed: int, device: str = "cpu"):
    """A DDPG (``seeklib.agents.ddpg``) or TD3 (``seeklib.agents.td3``, if present) agent for ``env``."""
    if algo == "ddpg":
        from seeklib.agents.ddpg import DDPGAgent, DDPGConfig

        return DDPGAgent(env.observation_space, env.action_space, DDPGConfig(**(config or {})), device, seed)
    if algo == "td3":
        from seeklib.agents.td3 import TD3Agent, TD3Config

        return TD3Agent(env.observation_space, env.action_space, TD3Config(**(config or {})), device, seed)
    raise ValueError(f"unknown algo {algo!r}; valid here: ddpg, td3")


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
) -> dict[str, Any]:
    """Train one agent; returns ``{"agent", "summary", "visits", "wall_time_s", "train_wall_s", "run_dir"}``.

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
    agent = make_agent(algo, probe, config, seed, device)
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

    The run lives in ``root/<name>_s<seed>``; the held-out result is cached in ``heldout.json`` there and the
    visits in ``visits.npy``, so re-executing a notebook reuses finished runs.

    ``select_every > 0`` adds *model selection*: training stops every ``select_every`` steps, the noise-free
    policy is scored on ``select_forests`` **validation** forests (``VALIDATION_SEED + i``, disjoint from the
    held-out ones), the best snapshot is kept as ``best.pt`` (loadable with ``seeklib.load_agent``), and the
    held-out measurement uses it. DDPG's policy quality swings during training; selecting on validation forests
    and testing on others keeps the held-out number honest.

    Returns ``train_run``'s dict plus ``heldout`` (``held_out_success``), ``q`` (``q_magnitudes``), ``selection``
    (``[(step, validation success, mean return)]``), ``name``, ``seed``.
    """
    import json

    from seeklib.checkpoint import load_checkpoint, save_checkpoint

    run_dir = Path(root) / f"{name}_s{seed}"
    kw = dict(config=config, run_dir=run_dir, seed=seed, obs_mode=obs_mode, reward=reward, algo=algo,
              record_visits=record_visits, env_kwargs=env_kwargs, resume=True, progress=progress)  # fmt: skip
    selection: list = []
    sel_path = run_dir / "selection.json"
    if select_every > 0:
        selection = json.loads(sel_path.read_text()) if sel_path.exists() else []
        done = {int(row[0]) for row in selection}
        visits, start = [], 0
        for end in [*range(select_every, total_steps, select_every), total_steps]:
            out = train_run(total_steps=end, **kw)
            if len(out["visits"]) > 1:
                out["visits"][:, 0] += start  # the recorder counts from 0 in every chunk
                visits.append(out["visits"])
            start = end
            if end in done:
                continue
            val = held_out_success(out["agent"], obs_mode=obs_mode, reward=reward, forests=select_forests,
                                   env_kwargs=env_kwargs, seed=VALIDATION_SEED)  # fmt: skip
            score = (val["success_rate"], val["eval_return_mean"])
            if not selection or score > max((r[1], r[2]) for r in selection):
                save_checkpoint(run_dir / "best.pt", {**out["agent"].checkpoint(), "train": {"step": end}})
            selection.append([end, *score])
            sel_path.write_text(json.dumps(selection))
        if visits:
            out["visits"] = np.concatenate(visits)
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
