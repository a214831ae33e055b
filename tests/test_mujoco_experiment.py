"""Lesson 06's composition: its grid of TD3 runs and the overestimation curve measured by a callback."""

import math

import pytest
import torch

from seeklib.experiments import mujoco as xp
from seeklib.profiles import budget

torch.set_num_threads(1)


def test_main_specs_one_run_per_env_and_seed_at_the_profile_budget():
    b = budget("06_td3_mujoco", "report")
    specs = xp.main_specs(b)
    assert {(s.env_id, s.seed) for s in specs} == {(e, k) for e in b["envs"] for k in b["seeds"]}
    assert all(s.algo == "td3" and s.total_steps == 1_000_000 and s.eval_every == 5_000 for s in specs)
    assert all(s.overrides["learning_starts"] == b["learning_starts"] for s in specs)
    assert len(b["seeds"]) >= 3 and len(b["bias_seeds"]) >= 3  # every comparison over >= 3 training seeds
    assert specs[0].run_name == "Hopper-v5__td3__seed0"


@pytest.mark.timeout(300)
def test_bias_curve_measures_every_interval_once_the_critic_has_learned():
    rows = xp.bias_curve(xp.BIAS_VARIANTS["ddpg"], seed=0, total_steps=300, every=100, episodes=1,
                         learning_starts=150, hidden=(8,), batch_size=16)  # fmt: skip
    assert list(rows["step"]) == [200, 300]  # none at 100: no update yet, the critic is its initialisation
    assert all(math.isfinite(v) for v in rows[["q_estimate", "mc_return", "bias"]].to_numpy().ravel())
    assert (rows["bias"] - (rows["q_estimate"] - rows["mc_return"])).abs().max() < 1e-6
