"""Lesson 08's composition: its grid of TD3 runs and the overestimation curve measured by a callback."""

import math

import numpy as np
import pytest
import torch

from seeklib.lessons import mujoco as xp
from seeklib.profiles import budget

torch.set_num_threads(1)


def test_main_specs_one_run_per_env_and_seed_at_the_profile_budget():
    b = budget("08_td3_mujoco", "report")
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


@pytest.mark.timeout(300)
def test_bias_curve_is_cached_by_everything_it_computes(tmp_path, monkeypatch):
    """Asked again, the curve is read from its file (training nothing); any other setting computes a new one."""
    kw = dict(seed=0, total_steps=200, every=100, episodes=1, learning_starts=100, hidden=(8,), batch_size=16)
    first = xp.bias_curve(xp.BIAS_VARIANTS["td3"], cache_dir=tmp_path, **kw)
    assert len(list(tmp_path.glob("bias_s0-*.csv"))) == 1

    import seeklib.train

    monkeypatch.setattr(seeklib.train, "train", lambda *a, **k: pytest.fail("a cached curve was trained again"))
    again = xp.bias_curve(xp.BIAS_VARIANTS["td3"], cache_dir=tmp_path, **kw)
    assert again.equals(first) or (again.to_numpy() == first.to_numpy()).all()
    # cached_only: the curve on disk, and None for one never computed (nothing is trained either way)
    assert xp.bias_curve(xp.BIAS_VARIANTS["td3"], cache_dir=tmp_path, cached_only=True, **kw).equals(again)
    assert xp.bias_curve(xp.BIAS_VARIANTS["ddpg"], cache_dir=tmp_path, cached_only=True, **kw) is None
    with pytest.raises(ValueError, match="needs the cache_dir"):
        xp.bias_curve(xp.BIAS_VARIANTS["ddpg"], cached_only=True, **kw)
    monkeypatch.undo()
    xp.bias_curve(xp.BIAS_VARIANTS["ddpg"], cache_dir=tmp_path, **kw)
    assert len(list(tmp_path.glob("bias_s0-*.csv"))) == 2


@pytest.mark.timeout(300)
def test_a_bias_curve_stopped_by_a_signal_is_not_cached(tmp_path, monkeypatch):
    """SIGTERM part-way (a stopped notebook, the end of a session): the loop returns early, and the shorter curve
    was once written to the cache as if it were the whole one. Now it raises ``RunStopped`` and keeps no file."""
    import os
    import signal

    from seeklib.runs import RunStopped

    real = xp.value_estimate_bias

    def measure_then_terminate(*a, **k):
        os.kill(os.getpid(), signal.SIGTERM)
        return real(*a, **k)

    monkeypatch.setattr(xp, "value_estimate_bias", measure_then_terminate)
    kw = dict(seed=0, total_steps=300, every=100, episodes=1, learning_starts=100, hidden=(8,), batch_size=16)
    with pytest.raises(RunStopped, match="stopped at step 100 of 300"):
        xp.bias_curve(xp.BIAS_VARIANTS["td3"], cache_dir=tmp_path, **kw)
    assert not list(tmp_path.glob("bias_s0-*"))


@pytest.mark.parametrize("variant", ["td3", "ddpg"])
def test_bf16_update_error_compares_the_same_batch_in_both_precisions_and_leaves_the_agent_as_it_was(variant):
    """On a small TD3 (and DDPG) agent whose buffer holds random Pendulum transitions: the bf16 gradients of a
    batch point almost where the fp32 ones do (cosine near 1, bf16 keeps ~3 significant digits), every number is
    finite and in range, and the probe neither steps the networks nor advances the agent's own generators."""
    import gymnasium as gym
    import numpy as np

    from seeklib.agents.td3 import TD3Agent, TD3Config

    env = gym.make("Pendulum-v1")
    config = TD3Config(hidden=(32, 32), learning_starts=0, **xp.BIAS_VARIANTS[variant])
    agent = TD3Agent(env.observation_space, env.action_space, config, device="cpu")
    obs, _ = env.reset(seed=0)
    for _ in range(300):
        action = env.action_space.sample()
        next_obs, reward, terminated, truncated, _ = env.step(action)
        agent.buffer.add(obs, action, reward, next_obs, terminated, truncated)
        obs = next_obs
    before = [p.detach().clone() for p in agent.critic.parameters()]
    torch_state, buffer_state = agent.torch_gen.get_state(), agent.buffer.rng.bit_generator.state
    out = xp.bf16_update_error(agent, batches=4, batch_size=64)
    cosines = [f"{k}_{m}" for k in ("critic", "actor") for m in ("cos_bf16", "cos_batches", "error_corr")]
    assert set(out) == {*cosines, "q_offset_mean", "q_offset_sd", "reward_abs_mean"}
    assert all(np.isfinite(v) for v in out.values())
    assert out["critic_cos_bf16"] > 0.9 and out["actor_cos_bf16"] > 0.9
    assert all(-1 <= out[c] <= 1 for c in cosines)
    assert out["q_offset_sd"] >= 0 and out["reward_abs_mean"] > 0
    assert all(torch.equal(a, b) for a, b in zip(before, agent.critic.parameters()))
    assert torch.equal(torch_state, agent.torch_gen.get_state())
    assert agent.buffer.rng.bit_generator.state == buffer_state


def test_max_average_return_is_the_best_point_of_the_mean_curve_over_shared_steps():
    """By hand: seed A 100, 300, 200 and seed B 300, 100, 400 at steps 5k, 10k, 15k give the mean curve 200, 200,
    300, best 300 at 15k; up to 10k the best is 200, first reached at 5k. A seed that has not reached 15k yet
    leaves only the shared steps. The final evaluation (here 300 or 200) is a different, stricter number."""
    import pandas as pd

    def curve(steps, values):
        return pd.DataFrame({"step": steps, "eval_return_mean": values})

    a, b = curve([5_000, 10_000, 15_000], [100.0, 300.0, 200.0]), curve([5_000, 10_000, 15_000], [300.0, 100.0, 400.0])
    assert xp.max_average_return([a, b], up_to=1_000_000) == (300.0, 15_000)
    assert xp.max_average_return([a, b], up_to=10_000) == (200.0, 5_000)
    assert xp.max_average_return([a, curve([5_000, 10_000], [300.0, 100.0])], up_to=1_000_000) == (200.0, 5_000)
    value, step = xp.max_average_return([a], up_to=1_000)
    assert math.isnan(value) and step == -1


def test_recent_evaluations_summarise_a_seeds_last_evaluations():
    """By hand: evaluations 100, 500, 300, 700 at steps 5k-20k; the last 3 are 500, 300, 700: mean 500, sample sd
    sqrt(((0)^2 + (-200)^2 + 200^2) / 2) = 200, min 300, max 700, from step 10k. Unsorted rows count by step; a
    window longer than the run takes every row, one row has sd 0.

    Slope of the last 3, x = step / 100k = 0.10, 0.15, 0.20 (dx = -0.05, 0, 0.05; y - 500 = 0, -200, 200):
    (0.05 * 200) / 0.005 = 2,000 per 100k steps; residuals y - 500 - 2000 dx = 100, -200, 100, so se =
    sqrt(60,000 / 1 / 0.005) = 3,464.1: not rising beyond its noise. Below 3 rows there is no slope."""
    import pandas as pd

    curve = pd.DataFrame({"step": [20_000, 5_000, 15_000, 10_000], "eval_return_mean": [700.0, 100.0, 300.0, 500.0]})
    three = xp.recent_evaluations(curve, last=3)
    assert {k: three[k] for k in ("mean", "sd", "min", "max", "from_step", "n")} == {
        "mean": 500.0, "sd": 200.0, "min": 300.0, "max": 700.0, "from_step": 10_000, "n": 3}  # fmt: skip
    assert math.isclose(three["slope_per_100k"], 2_000.0) and math.isclose(three["slope_se"], 1.2e7**0.5)
    assert xp.trend(three) == "flat"
    whole = xp.recent_evaluations(curve, last=20)
    assert whole["n"] == 4 and whole["from_step"] == 5_000 and whole["mean"] == 400.0
    assert xp.recent_evaluations(curve, last=1) == {"mean": 700.0, "sd": 0.0, "min": 700.0, "max": 700.0,
                                                     "from_step": 20_000, "n": 1, "slope_per_100k": None,
                                                     "slope_se": None}  # fmt: skip
    assert xp.trend(xp.recent_evaluations(curve, last=2)) == "flat"


def test_trend_needs_a_slope_beyond_its_noise():
    """A straight climb of 100 per 5,000 steps (2,000 per 100k) with small alternating noise is rising; a flat
    curve with the same noise is flat; the mirrored climb is falling."""
    import numpy as np
    import pandas as pd

    steps = np.arange(1, 21) * 5_000
    wiggle = np.where(np.arange(20) % 2, 30.0, -30.0)
    climb = xp.recent_evaluations(pd.DataFrame({"step": steps, "eval_return_mean": 1_000 + steps / 50 + wiggle}))
    assert math.isclose(climb["slope_per_100k"], 2_000.0, rel_tol=0.02) and xp.trend(climb) == "rising"
    flat = xp.recent_evaluations(pd.DataFrame({"step": steps, "eval_return_mean": 1_000 + wiggle}))
    assert abs(flat["slope_per_100k"]) < 2 * flat["slope_se"] and xp.trend(flat) == "flat"
    fall = xp.recent_evaluations(pd.DataFrame({"step": steps, "eval_return_mean": 3_000 - steps / 50 + wiggle}))
    assert xp.trend(fall) == "falling"


def test_paper_curves_are_the_td3_papers_table_1_runs():
    """The published Hopper-v1 curves of the TD3 paper: 10 trials, 201 evaluations from 0 to 1M every 5,000. The
    best point of their mean curve is Table 1's 3,564 +- 115 (at 970k; the spread is the trials' standard deviation
    there), which checks both the file and ``max_average_return`` against the paper."""
    import numpy as np

    curves = xp.paper_curves()
    assert len(curves) == 10 and all(list(c["step"]) == list(range(0, 1_000_001, 5_000)) for c in curves)
    value, step = xp.max_average_return(curves, up_to=1_000_000)
    assert round(value) == 3_564 and step == 970_000
    at_best = [float(c.loc[c["step"] == step, "eval_return_mean"].iloc[0]) for c in curves]
    assert round(float(np.std(at_best))) == 115


class _StandStill:
    """An 'agent' that sends zero torques: Hopper falls over within a few hundred steps."""

    def act(self, obs, explore=False):
        return np.zeros(3, np.float32)


def test_reward_breakdown_terms_add_up_to_the_return_and_distance_to_the_x_motion():
    import gymnasium as gym

    parts = xp.reward_breakdown(_StandStill(), "Hopper-v5", episodes=2)
    total = parts["survive"] + parts["forward"] + parts["ctrl"] + parts["contact"]
    assert math.isclose(total, parts["return"], rel_tol=1e-9, abs_tol=1e-9)
    assert parts["ctrl"] == 0.0 and parts["contact"] == 0.0 and 0 < parts["length"] < 1_000
    # Hopper's healthy reward is 1 per step it is up: every step of an episode but the last, on which it has fallen
    assert math.isclose(parts["survive"], parts["length"] - 1.0)
    # the distance is the hopper's x displacement: replay the first episode and measure it from x_position
    env = gym.make("Hopper-v5")
    xs = []
    for i in range(2):
        _, info = env.reset(seed=1_000_000 + i)  # seeklib.train.evaluate's starts
        x0, done = info["x_position"], False
        while not done:
            _, _, terminated, truncated, info = env.step(np.zeros(3, np.float32))
            done = terminated or truncated
        xs.append(info["x_position"] - x0)
    env.close()
    assert math.isclose(parts["distance"], float(np.mean(xs)), rel_tol=1e-6, abs_tol=1e-9)


def test_reward_breakdown_refuses_an_env_whose_info_does_not_hold_its_reward_terms():
    class _Zero:
        def act(self, obs, explore=False):
            return np.zeros(1, np.float32)

    with pytest.raises(ValueError, match="add up to 0, not to its return .*MuJoCo v5 locomotion envs"):
        xp.reward_breakdown(_Zero(), "Pendulum-v1", episodes=1)  # a reward, but no terms in info


def test_the_live_section_trains_pendulum_in_every_profile_and_the_tutorial_no_long_run():
    for profile in ("smoke", "tutorial", "report", "paper"):
        b = budget("08_td3_mujoco", profile)
        specs = xp.pendulum_specs(b)
        assert [s.seed for s in specs] == b["pendulum"]["seeds"] and specs[0].env_id == "Pendulum-v1"
        assert (
            specs[0].eval_every == b["pendulum"]["eval_every"] and specs[0].total_steps == b["pendulum"]["total_steps"]
        )
        assert b["pendulum"]["level"] == -200  # the figure's "swung up and held" line (a policy that holds: ~-150)
    assert budget("08_td3_mujoco", "tutorial")["envs"] == []  # Hopper and Humanoid take core-hours
    assert budget("08_td3_mujoco", "report")["envs"] == ["Hopper-v5", "Humanoid-v5"]  # the committed results' specs


def test_every_step_of_td3s_box_is_tied_to_a_line_of_the_update():
    from seeklib.agents.td3 import TD3Agent
    from seeklib.course.source import steps_in

    assert steps_in(TD3Agent.learn) == [1, 2, 3, 4, 5, 6, 7]  # lesson 04 maps DDPG's steps onto these numbers
    methods = (TD3Agent.learn, TD3Agent.target, TD3Agent.critic_loss, TD3Agent.actor_loss)
    table = xp.step_rows(methods, {k: f"step {k}" for k in range(1, 8)})
    assert "| (5) | step 5 |" in table and "cfg.policy_delay == 0:" in table
    assert "soft_update(self.critic_target, self.critic, cfg.tau)" in table.split("| (7) |")[1]
    with pytest.raises(ValueError, match=r"\[8\]"):
        xp.step_rows(methods, {k: "" for k in range(1, 9)})


def _bias_frames(final_biases):
    import pandas as pd

    return [pd.DataFrame({"step": [100, 200], "q_estimate": [0.0, b], "mc_return": [0.0, 0.0], "bias": [-1.0, b],
                          "states": [10, 10]}) for b in final_biases]  # fmt: skip


def test_three_seeds_against_three_in_order_are_worded_as_an_ordering_not_a_fact():
    from seeklib.lessons import mujoco_results as xr

    text, metrics = xr.bias_verdict({"ddpg": _bias_frames([5.0, 6.0, 7.0]), "td3": _bias_frames([1.0, 2.0, 3.0])},
                                    [0, 1, 2])  # fmt: skip
    assert "an ordering, not a measured fact" in text and "p = 0.10" in text
    assert "brings the error down" not in text and metrics["bias_rank_test"]["p_value"] == pytest.approx(0.1)
    assert metrics["ddpg_final_bias"] == pytest.approx(6.0) and metrics["bias_positive_from"]["td3"] == 200


def test_humanoid_standing_still_earns_five_per_step_and_the_summary_gives_each_seeds_speed():
    from seeklib.lessons import mujoco_results as xr

    assert xr.standing_level("Humanoid-v5") == 5_000.0 and xr.standing_level("Hopper-v5") == 1_000.0
    parts = {"return": 5100.0, "survive": 5000.0, "forward": 400.0, "length": 1000.0, "speed": 0.31}
    metrics = {"final_eval_per_seed": {"Humanoid-v5 seed 0": {"return": 5100.0}}, "steps": {"Humanoid-v5": 10},
               "reward_breakdown_per_seed": {"Humanoid-v5 seed 0": parts}}  # fmt: skip
    summary = xr.report_summary(metrics)
    assert "standing alone earns 5,000" in summary and "seed 0: 0.31 m/s" in summary
