"""Environments: ``seeklib/SourceSeeking-v0`` (pybullet), Atari (ale-py) and every gymnasium id.

``make_env(env_id, train=..., seed=...)`` is the one constructor the CLI and notebooks use: Atari ids get
the standard DQN preprocessing (training and evaluation variants differ, see ``seeklib.envs.atari``).
"""

from __future__ import annotations

import difflib

import gymnasium as gym

SOURCE_SEEKING_ID = "seeklib/SourceSeeking-v0"


def register_envs() -> None:
    """Register ``seeklib/SourceSeeking-v0`` (idempotent) and the ALE's environments."""
    if SOURCE_SEEKING_ID not in gym.registry:
        gym.register(id=SOURCE_SEEKING_ID, entry_point="seeklib.envs.source_seeking:SourceSeekingEnv")
    try:
        import ale_py

        gym.register_envs(ale_py)
    except ImportError:  # pragma: no cover - ale-py is a hard dependency, but keep import cheap
        pass


def is_atari(env_id: str) -> bool:
    """True for ALE ids (``PongNoFrameskip-v4``, ``ALE/Pong-v5``, ...)."""
    register_envs()
    spec = gym.registry.get(env_id)
    return spec is not None and "ale_py" in str(spec.entry_point)


def check_env_id(env_id: str) -> str:
    """Return ``env_id`` if gymnasium knows it, else raise ``ValueError`` with close matches."""
    register_envs()
    if env_id in gym.registry:
        return env_id
    close = difflib.get_close_matches(env_id, list(gym.registry), n=5, cutoff=0.5)
    hint = f" Did you mean: {', '.join(close)}?" if close else ""
    raise ValueError(
        f"unknown environment {env_id!r}.{hint} Valid: {SOURCE_SEEKING_ID}, any ALE id such as "
        "PongNoFrameskip-v4 or BreakoutNoFrameskip-v4, or any gymnasium id such as Hopper-v5, CartPole-v1"
    )


#: ``seeklib/SourceSeeking-v0`` options that are wrappers of lesson 04 (``seeklib.experiments.source_seeking``), not
#: arguments of the env itself: ``make_env`` builds them with ``env_factory``.
WRAPPER_KEYS = frozenset(
    {"grad_feature", "camera_vector", "camera_pool", "camera_gray", "camera_rays", "safety_filter", "gps"}
)


def make_env(env_id: str, *, train: bool = True, seed: int | None = None, **kwargs) -> gym.Env:
    """Build ``env_id``; ``train=False`` gives the evaluation variant (Atari: real score, no life loss).

    For ``seeklib/SourceSeeking-v0``, ``kwargs`` may also hold lesson 04's wrapper options (``WRAPPER_KEYS``:
    ``grad_feature``, ``camera_vector``, ``camera_*``, ``safety_filter``), so its best setting trains from the
    command line: ``--env_kwargs obs_mode=image camera_vector=True camera_rays=True safety_filter=True ...``.

    ``seed`` seeds the action space; the first ``reset(seed=...)`` seeds the dynamics.
    """
    check_env_id(env_id)
    if is_atari(env_id):
        from seeklib.envs.atari import make_atari

        env = make_atari(env_id, train=train, **kwargs)
    elif env_id == SOURCE_SEEKING_ID and WRAPPER_KEYS & set(kwargs):
        # lesson 04's observation and filter wrappers, exactly as the notebooks build them
        from seeklib.experiments.source_seeking import env_factory

        kw = dict(kwargs)
        env = env_factory(kw.pop("obs_mode", "state"), kw.pop("reward", "shaped"), **kw)(train=False)
    else:
        env = gym.make(env_id, **kwargs)
    if seed is not None:
        env.action_space.seed(seed)
    return env
