"""Run profiles: the one place where every notebook's budget lives.

| profile    | who runs it                         | budget per notebook (2-core CPU) |
|------------|-------------------------------------|----------------------------------|
| ``smoke``    | CI through nbval                    | <= 60 s; proves every cell runs  |
| ``tutorial`` | a reader running the notebook       | <= 10 min; learning is visible   |
| ``report``   | ``make report PROFILE=report``      | <= 2 h; regenerates ``figures/`` |
| ``paper``    | a GPU machine; the seeds' budgets   | --                               |

Notebooks call ``budget("01_experience_replay", profile)`` and never type a budget themselves.
Each notebook owns one section of ``BUDGETS`` below.
"""

from __future__ import annotations

import os
from typing import Any

PROFILES: tuple[str, ...] = ("smoke", "tutorial", "report", "paper")
DEFAULT_PROFILE = "tutorial"


def check_profile(name: str) -> str:
    """Return ``name`` if it is a known profile, else raise ``ValueError`` listing the valid ones."""
    if name not in PROFILES:
        raise ValueError(f"unknown profile {name!r}; valid profiles: {', '.join(PROFILES)}")
    return name


def current_profile() -> str:
    """The profile named by ``$SEEKLIB_PROFILE`` (default ``tutorial``), checked."""
    return check_profile(os.environ.get("SEEKLIB_PROFILE", DEFAULT_PROFILE))


# --------------------------------------------------------------------------------------------------
# Budgets, one section per notebook. Keys are notebook stems; values map profile -> parameters.
# --------------------------------------------------------------------------------------------------
BUDGETS: dict[str, dict[str, dict[str, Any]]] = {}

# ---- 00_source_seeking_env ----------------------------------------------------------------------
BUDGETS["00_source_seeking_env"] = {
    "smoke": {"eval_forests": 3},
    "tutorial": {"eval_forests": 100},
    "report": {"eval_forests": 100},
    "paper": {"eval_forests": 100},
}

# ---- 01_experience_replay -----------------------------------------------------------------------
BUDGETS["01_experience_replay"] = {
    "smoke": {"total_steps": 600, "seeds": [0], "buffer_sizes": [100, 500], "eval_episodes": 2},
    "tutorial": {"total_steps": 15_000, "seeds": [0, 1, 2], "buffer_sizes": [500, 50_000], "eval_episodes": 5},
    "report": {
        "total_steps": 40_000,
        "seeds": [0, 1, 2, 3, 4],
        "buffer_sizes": [1_000, 10_000, 100_000],
        "eval_episodes": 10,
    },
    "paper": {
        "total_steps": 100_000,
        "seeds": list(range(10)),
        "buffer_sizes": [1_000, 10_000, 100_000],
        "eval_episodes": 10,
    },
}

# ---- 02_target_networks -------------------------------------------------------------------------
BUDGETS["02_target_networks"] = {
    "smoke": {"total_steps": 600, "seeds": [0], "eval_episodes": 2, "divergence_updates": 200},
    "tutorial": {"total_steps": 15_000, "seeds": [0, 1, 2], "eval_episodes": 5, "divergence_updates": 3_000},
    "report": {"total_steps": 40_000, "seeds": [0, 1, 2, 3, 4], "eval_episodes": 10, "divergence_updates": 10_000},
    "paper": {"total_steps": 100_000, "seeds": list(range(10)), "eval_episodes": 10, "divergence_updates": 10_000},
}

# ---- 03_ddpg_source_seeking ---------------------------------------------------------------------
# The seed's setting with reward eq. 6 in state mode (seeklib.experiments.source_seeking.SEED_CONFIG).
# epoch_updates: gradient updates per "epoch", so that a run spans the seed's 300 epochs.
BUDGETS["03_ddpg_source_seeking"] = {
    "smoke": {
        "total_steps": 300,
        "learning_starts": 150,
        "seeds": [0],
        "eval_forests": 2,
        "epoch_updates": 1,
        "image_updates": 2,
        "image_size": 32,
        "gif_frames": 10,
    },
    "tutorial": {
        "total_steps": 5_000,
        "learning_starts": 1_000,
        "seeds": [0, 1, 2],
        "eval_forests": 10,
        "epoch_updates": 14,
        "image_updates": 10,
        "image_size": 64,
        "gif_frames": 120,
    },
    "report": {
        "total_steps": 30_000,
        "learning_starts": 2_000,
        "seeds": [0, 1, 2],
        "eval_forests": 100,
        "epoch_updates": 94,
        "image_updates": 30,
        "image_size": 64,
        "gif_frames": 300,
    },
    "paper": {
        "total_steps": 300_000,
        "learning_starts": 5_000,
        "seeds": [0, 1, 2, 3, 4],
        "eval_forests": 100,
        "epoch_updates": 984,
        "image_updates": 100,
        "image_size": 144,
        "gif_frames": 400,
    },
}

# ---- 04_reward_shaping --------------------------------------------------------------------------
# Every variant trains total_steps and is measured on variant_forests held-out forests; the best setting on
# eval_forests over all seeds. Image mode has its own, honestly small, budget (listing nets on one CPU core).
BUDGETS["04_reward_shaping"] = {
    "smoke": {
        "total_steps": 100,
        "learning_starts": 64,
        "seeds": [0],
        "variant_forests": 1,
        "eval_forests": 2,
        "lr_grid": [1e-3],
        "decomp_episodes": 1,
        "td3_seeds": [0],
        "image_seeds": [0],
        "image_steps": 70,
        "image_size": 32,
        "image_buffer": 1_000,
        "image_train_freq": 4,
        "image_forests": 1,
    },
    "tutorial": {
        "total_steps": 4_000,
        "learning_starts": 1_000,
        "seeds": [0],
        "variant_forests": 5,
        "eval_forests": 20,
        "lr_grid": [1e-4, 1e-3],
        "decomp_episodes": 5,
        "td3_seeds": [0],
        "image_seeds": [0],
        "image_steps": 300,
        "image_size": 32,
        "image_buffer": 5_000,
        "image_train_freq": 4,
        "image_forests": 2,
    },
    "report": {
        "total_steps": 30_000,
        "learning_starts": 2_000,
        "seeds": [0, 1, 2],
        "variant_forests": 20,
        "eval_forests": 100,
        "lr_grid": [1e-4, 1e-3],
        "decomp_episodes": 20,
        "td3_seeds": [0, 1, 2],
        "image_seeds": [0],
        "image_steps": 3_000,
        "image_size": 32,
        "image_buffer": 20_000,
        "image_train_freq": 4,
        "image_forests": 20,
    },
    "paper": {
        "total_steps": 200_000,
        "learning_starts": 5_000,
        "seeds": [0, 1, 2, 3, 4],
        "variant_forests": 100,
        "eval_forests": 100,
        "lr_grid": [1e-4, 3e-4, 1e-3, 3e-3],
        "decomp_episodes": 100,
        "td3_seeds": [0, 1, 2],
        "image_seeds": [0, 1, 2],
        "image_steps": 200_000,
        "image_size": 64,
        "image_buffer": 100_000,
        "image_train_freq": 1,
        "image_forests": 100,
    },
}

# ---- 05_d3qn_atari ------------------------------------------------------------------------------
BUDGETS["05_d3qn_atari"] = {
    "smoke": {},
    "tutorial": {},
    "report": {},
    "paper": {},
}

# ---- 06_td3_mujoco ------------------------------------------------------------------------------
BUDGETS["06_td3_mujoco"] = {
    "smoke": {},
    "tutorial": {},
    "report": {},
    "paper": {},
}


def budget(notebook: str, profile: str) -> dict[str, Any]:
    """The parameters of ``notebook`` under ``profile`` (a copy; unknown names fail clearly)."""
    check_profile(profile)
    if notebook not in BUDGETS:
        raise ValueError(f"unknown notebook {notebook!r}; valid notebooks: {', '.join(sorted(BUDGETS))}")
    return dict(BUDGETS[notebook][profile])
