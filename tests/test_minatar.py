"""MinAtar for lesson 07: the env's observations and episode ends, the MinAtar net, the same D3QN agent and loop on it
(through run_one, resumable), what each ablation variant really changes, and the lesson's statistics."""

from __future__ import annotations

import json
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pandas as pd
import pytest
import torch

from seeklib.agents.base import config_from_overrides
from seeklib.agents.d3qn import D3QNAgent, D3QNConfig
from seeklib.buffers.frame_buffer import FrameReplayBuffer, PrioritizedFrameReplayBuffer
from seeklib.envs import make_env
from seeklib.envs.minatar import MinAtarGames
from seeklib.lessons import minatar as mt
from seeklib.nets.atari import dueling_aggregate
from seeklib.nets.minatar import MinAtarQNetwork
from seeklib.profiles import budget

GAME = "MinAtar/Breakout-v1"
OBS = gym.spaces.Box(0, 1, (4, 10, 10), np.uint8)


# ---- the environment ------------------------------------------------------------------------------------------
def test_make_env_gives_channels_first_uint8_states_of_the_raw_game():
    env = make_env(GAME, train=True, seed=0)
    assert env.observation_space == gym.spaces.Box(0, 1, (4, 10, 10), np.uint8) and env.action_space.n == 3
    raw = gym.make(GAME, disable_env_checker=True)  # MinAtar's own env: bool (10, 10, 4)
    obs, _ = env.reset(seed=3)
    raw_obs, _ = raw.reset(seed=3)
    assert obs.dtype == np.uint8 and obs.shape == (4, 10, 10) and obs.flags.c_contiguous
    np.testing.assert_array_equal(obs, raw_obs.transpose(2, 0, 1))
    for t in range(200):  # the same seed and actions give the same game, channel for channel
        a = t % 3
        obs, r, te, tr, _ = env.step(a)
        raw_obs, raw_r, raw_te, raw_tr, _ = raw.step(a)
        np.testing.assert_array_equal(obs, raw_obs.transpose(2, 0, 1))
        assert (r, te, tr) == (raw_r, raw_te, raw_tr)
        if te:
            break
    assert te and not tr, "a lost ball ends Breakout: terminated, not truncated"


def test_the_time_limit_truncates_and_does_not_terminate():
    env = make_env(GAME, train=True, max_episode_steps=3)
    env.reset(seed=0)
    ends = [env.step(1)[2:4] for _ in range(3)]
    # Breakout needs more than 3 steps to lose the ball from its start: only the limit can end this episode
    assert ends[:2] == [(False, False), (False, False)] and ends[2] == (False, True)


def test_vector_games_restart_in_the_same_step_and_report_the_last_state():
    games = MinAtarGames(GAME, 3, train=True, seed=0)
    obs, _ = games.reset(seed=0)
    assert obs.shape == (3, 4, 10, 10) and obs.dtype == np.uint8
    ended = 0
    for _ in range(300):
        obs, r, te, tr, info = games.step(np.zeros(3, np.int64))
        np.testing.assert_array_equal(info["episode_done"], te | tr)
        np.testing.assert_array_equal(info["score"], r)
        for i in np.flatnonzero(info["_final_obs"]):
            ended += 1
            assert not np.array_equal(info["final_obs"][i], obs[i])  # the next game's first state is returned
    assert ended > 3
    games.close()
    capped = MinAtarGames(GAME, 2, train=True, seed=0, max_episode_steps=3)
    capped.reset(seed=0)
    ends = [capped.step(np.ones(2, np.int64))[2:4] for _ in range(3)]
    assert not np.any([te for te, _ in ends]) and ends[2][1].all()  # the time limit: truncated, never terminated


def test_importing_minatar_prints_nothing_even_without_seaborn():
    """minatar logs 'Cannot import seaborn ...' twice at import where seaborn is missing: never into a lesson."""
    code = ("import sys; sys.modules['seaborn'] = None\n"  # seaborn made unimportable
            "import logging, seeklib\nfrom seeklib.envs import make_env\n"
            "make_env('MinAtar/Breakout-v1').reset(seed=0)\n"
            "assert not logging.getLogger().handlers, 'the root logger was configured'\n")  # fmt: skip
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout == "" and out.stderr == ""


# ---- the net --------------------------------------------------------------------------------------------------
def test_minatar_net_shapes_and_young_tian_size():
    x = torch.randint(0, 2, (5, 4, 10, 10), dtype=torch.uint8)
    plain = MinAtarQNetwork(3, 128, dueling=False)
    assert plain.torso(x).shape == (5, 1024) and plain(x).shape == (5, 3)
    # conv 4*16*9 + 16, dense 1024*128 + 128, output 128*3 + 3: Young & Tian's network exactly
    assert sum(p.numel() for p in plain.parameters()) == 592 + 131_200 + 387
    seaquest = MinAtarQNetwork(6, 128, dueling=True, in_channels=10)
    assert seaquest(torch.zeros(2, 10, 10, 10)).shape == (2, 6)
    # uint8 0/1 input is not rescaled (a 1/255 as on Atari would make every state look almost empty)
    conv = plain.torso.net[0]
    torch.testing.assert_close(plain.torso(x), torch.relu(conv(x.float())).flatten(1))


def test_minatar_dueling_head_is_v_plus_a_minus_mean_a_by_hand():
    torch.manual_seed(0)
    net = MinAtarQNetwork(3, 16, dueling=True)
    x = torch.randint(0, 2, (4, 4, 10, 10), dtype=torch.uint8)
    h = net.torso(x)
    v, a = net.value(h).detach().numpy(), net.advantage(h).detach().numpy()
    by_hand = v + a - a.mean(axis=1, keepdims=True)
    np.testing.assert_allclose(net(x).detach().numpy(), by_hand, rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(dueling_aggregate(torch.tensor([[2.0]]), torch.tensor([[1.0, 2.0, 6.0]])),
                               torch.tensor([[0.0, 1.0, 5.0]]))  # fmt: skip


# ---- the agent and its buffer ---------------------------------------------------------------------------------
def test_the_agent_picks_the_minatar_net_and_one_frame_stacks_and_leaves_atari_alone():
    agent = D3QNAgent(OBS, gym.spaces.Discrete(3), D3QNConfig(hidden=128, buffer_size=2_000), device="cpu")
    assert isinstance(agent.q, MinAtarQNetwork) and not agent.q.torso.channels_last
    buf = agent.make_replay(1)
    assert buf.stack == 1 and buf.obs_shape == (4, 10, 10) and buf._shape()["stack"] == 1
    atari = D3QNAgent(gym.spaces.Box(0, 255, (4, 84, 84), np.uint8), gym.spaces.Discrete(6),
                      D3QNConfig(buffer_size=2_000), device="cpu").make_replay(1)  # fmt: skip
    assert atari.stack == 4 and atari.obs_shape == (4, 84, 84) and "stack" not in atari._shape()  # old files load
    with pytest.raises(ValueError, match="uint8 frame stacks"):
        D3QNAgent(gym.spaces.Box(0, 1, (4, 10, 10), np.float32), gym.spaces.Discrete(3))


@pytest.mark.parametrize("prioritized", [False, True])
def test_one_frame_buffer_matches_a_naive_n_step_buffer(prioritized):
    """MinAtar states share nothing between steps: with ``stack=1`` every sampled transition is the naive one."""
    rng = np.random.default_rng(1)
    n_step, gamma = 3, 0.9
    cls = PrioritizedFrameReplayBuffer if prioritized else FrameReplayBuffer
    buf = cls(64, 1, n_step, gamma, frame_shape=(4, 10, 10), seed=0, stack=1)  # small: the ring wraps
    episode, where = [], {}
    obs = rng.integers(0, 2, (4, 10, 10), dtype=np.uint8)
    for t in range(300):
        nxt = rng.integers(0, 2, (4, 10, 10), dtype=np.uint8)
        te, tr = rng.random() < 0.08, rng.random() < 0.04
        episode.append((obs, t % 3, float(rng.integers(0, 2)), nxt, te, tr))
        slot = buf.add(obs, t % 3, episode[-1][2], nxt, te, tr)  # the slot it went to
        where[slot] = len(episode) - 1
        obs = rng.integers(0, 2, (4, 10, 10), dtype=np.uint8) if te or tr else nxt
        if len(buf) >= 8:
            b = buf.sample(8)
            for i, g in enumerate(b.indices):
                k = where[int(g)]
                ret, m, done = 0.0, 0, False
                for j in range(k, min(k + n_step, len(episode))):
                    ret, m = ret + gamma**m * episode[j][2], m + 1
                    if episode[j][4] or episode[j][5]:
                        done = episode[j][4]
                        break
                np.testing.assert_array_equal(b.obs[i], episode[k][0])
                np.testing.assert_array_equal(b.next_obs[i], episode[k + m - 1][3])
                assert (b.actions[i], b.n_steps[i], bool(b.terminated[i])) == (episode[k][1], m, done)
                assert b.rewards[i] == pytest.approx(ret) and b.discounts[i] == pytest.approx(gamma**m)


# ---- the ablation's variants change what they should ----------------------------------------------------------
def _variant_agent(variant: str) -> D3QNAgent:
    """The agent of the smoke ablation's spec for ``variant``, built from the spec's overrides as run_one does."""
    spec = next(s for s in mt.ablation_specs(budget("07_d3qn_atari", "smoke")["minatar"]) if s.name.endswith(variant))
    agent = D3QNAgent(OBS, gym.spaces.Discrete(3), config_from_overrides(D3QNConfig, spec.overrides), device="cpu")
    rng = np.random.default_rng(0)
    obs = rng.integers(0, 2, (4, 10, 10), dtype=np.uint8)
    for t in range(300):
        nxt = rng.integers(0, 2, (4, 10, 10), dtype=np.uint8)
        agent.observe(obs, t % 3, float(t % 2), nxt, t % 40 == 39, False)
        obs = nxt
    return agent


def test_every_variant_names_the_switches_it_should():
    assert mt.VARIANTS["dqn"] == {"double": False, "dueling": False, "prioritized": False, "n_step": 1}
    specs = {s.name.rsplit("__", 1)[1]: s for s in mt.ablation_specs(budget("07_d3qn_atari", "report")["minatar"])}
    assert set(specs) == {"d3qn", "no_double", "no_dueling", "no_per", "n_step_1", "dqn"}
    full = specs["d3qn"].overrides
    assert full["hidden"] == 128 and "precision" not in full  # fp32, D3QNConfig's default
    for name, switches in mt.VARIANTS.items():  # each variant differs from the full recipe in its switches only
        diff = {k: v for k, v in specs[name].overrides.items() if full.get(k) != v}
        assert diff == switches, name
    bf16 = [s for s in mt.precision_specs(budget("07_d3qn_atari", "report")["minatar"]) if s.name.endswith("bf16")]
    assert len(bf16) == 5 and all(s.overrides == {**full, "precision": "bf16"} for s in bf16)


def test_no_per_samples_uniformly_and_leaves_priorities_alone():
    full, no_per = _variant_agent("d3qn"), _variant_agent("no_per")
    assert full.replay.prioritized and not no_per.replay.prioritized
    before = no_per.replay.tree.leaves.copy()
    no_per.learn()
    np.testing.assert_array_equal(no_per.replay.tree.leaves, before)  # every sampleable slot keeps weight 1
    assert set(np.unique(before)) <= {0.0, 1.0}
    leaves = full.replay.tree.leaves.copy()
    full.learn()
    assert not np.array_equal(full.replay.tree.leaves, leaves)  # PER: the sampled slots get |delta| priorities


def test_n_step_1_samples_one_step_targets_and_the_full_recipe_three():
    full, one = _variant_agent("d3qn"), _variant_agent("n_step_1")
    assert set(one.replay.sample(256).n_steps.tolist()) == {1}
    assert 3 in set(full.replay.sample(256).n_steps.tolist())
    np.testing.assert_allclose(one.replay.sample(64).discounts, 0.99)


def test_no_double_and_no_dueling_change_the_target_and_the_head(monkeypatch):
    import seeklib.agents.d3qn as d3qn

    seen = []
    real = d3qn.double_dqn_targets
    monkeypatch.setattr(d3qn, "double_dqn_targets", lambda *a, **k: seen.append(a[-1]) or real(*a))
    _variant_agent("d3qn").learn()
    _variant_agent("no_double").learn()
    assert seen == [True, False]  # the learn step's target: online argmax (double) against the target net's max
    assert _variant_agent("no_dueling").q.value is None and _variant_agent("d3qn").q.value is not None
    dqn = _variant_agent("dqn")
    assert (dqn.q.value, dqn.replay.prioritized, dqn.replay.n_step, dqn.config.double) == (None, False, 1, False)


# ---- training through run_one ---------------------------------------------------------------------------------
def test_a_tiny_minatar_run_through_run_one_writes_eval_csv_and_resumes_after_a_stop(tmp_path):
    from seeklib.course.grid import run_one

    spec = mt.tutorial_spec(budget("07_d3qn_atari", "smoke")["minatar"])
    assert (spec.algo, spec.env_id, spec.loop_kwargs["eval_epsilon"]) == ("d3qn", GAME, 0.001)
    run_one(spec, tmp_path, until=200)  # stopped at step 200: a checkpoint, not finished
    assert not (tmp_path / "done.json").exists() and (tmp_path / "checkpoint.pt").exists()
    assert pd.read_csv(tmp_path / "eval.csv")["step"].tolist() == [200]
    run_one(spec, tmp_path)  # the same spec again: resumes from 200
    assert (tmp_path / "done.json").exists()
    ev = pd.read_csv(tmp_path / "eval.csv")
    assert ev["step"].tolist() == [200, 400] and set(ev.columns) >= {"eval_return_mean", "eval_return_std"}
    assert json.loads((tmp_path / "provenance.json").read_text())["resumes"] == 1
    cfg = json.loads((tmp_path / "config.json").read_text())
    assert cfg["algo"] == "d3qn" and cfg["env_id"] == GAME and cfg["agent"]["hidden"] == 128
    from seeklib import load_agent

    agent = load_agent(tmp_path, device="cpu")
    assert isinstance(agent.q, MinAtarQNetwork) and agent.env_steps == 400 and agent.updates > 0
    assert 0 <= agent.act(np.zeros((4, 10, 10), np.uint8), explore=False) < 3


def test_the_cli_picks_d3qn_with_the_minatar_recipe(tmp_path):
    from seeklib.run import main

    assert main(["--env_name", GAME, "--total_steps", "50", "--eval_episodes", "1", "--run_dir", str(tmp_path),
                 "--no_progress", "--set", "learning_starts=20", "batch_size=8", "buffer_size=2000"]) == 0  # fmt: skip
    cfg = json.loads((tmp_path / "config.json").read_text())
    from seeklib.train_atari import MINATAR_RECIPE

    assert cfg["algo"] == "d3qn" and cfg["agent"]["hidden"] == 128
    assert cfg["agent"]["train_freq"] == MINATAR_RECIPE["train_freq"] != D3QNConfig().train_freq
    assert cfg["agent"]["learning_starts"] == 20  # --set wins over the recipe


# ---- the lesson's statistics ----------------------------------------------------------------------------------
def _write_runs(root, per_variant: dict[str, list[list[float]]], every: int = 100) -> dict[str, list]:
    runs = {}
    for variant, seeds in per_variant.items():
        name = mt.run_name(GAME, variant)
        for seed, curve in enumerate(seeds):
            d = root / f"{name}__seed{seed}"
            d.mkdir(parents=True)
            steps = [every * (i + 1) for i in range(len(curve))]
            frame = pd.DataFrame({"step": steps, "eval_return_mean": curve, "eval_return_std": 0.0})
            frame.to_csv(d / "eval.csv", index=False)
            runs.setdefault(name, []).append(d)
    return runs


def test_scores_intervals_improvement_and_verdicts_on_hand_written_runs(tmp_path):
    ramp = lambda end: [0.0, end / 2, end, end, end]  # noqa: E731  (final score: the mean of the last 3 = end)
    runs = _write_runs(tmp_path, {
        "d3qn": [ramp(v) for v in (10, 11, 12, 13, 14)],
        "no_per": [ramp(v) for v in (4, 5, 6, 7, 8)],  # every seed below every full-recipe seed
        "no_double": [ramp(v) for v in (9, 11.5, 12.5, 13.5, 15)],  # mixed with it
        "dqn": [ramp(v) for v in (1, 2, 3)],  # still training: its evaluations stop short of the budget
    })  # fmt: skip
    runs[mt.run_name(GAME, "dqn")] = runs[mt.run_name(GAME, "dqn")][:2]
    for d in runs[mt.run_name(GAME, "dqn")]:
        pd.read_csv(d / "eval.csv").iloc[:3].to_csv(d / "eval.csv", index=False)
    table = mt.seed_table(runs, steps=500)
    assert table[table.variant == "d3qn"]["final"].tolist() == [10, 11, 12, 13, 14]
    scores = mt.score_matrix(table)
    assert set(scores) == {"d3qn", "no_per", "no_double"} and scores["d3qn"].shape == (5, 1)  # dqn not at 500 yet
    intervals = mt.interval_table(scores, games=[GAME], reps=2_000)
    full = intervals[intervals.variant == "d3qn"].iloc[0]
    assert full["mean"] == pytest.approx(12.0) and full["iqm"] == pytest.approx(12.0)
    assert full["iqm_low"] < 12 < full["iqm_high"]
    imp = mt.improvement_table(scores, reps=2_000).set_index("variant")
    assert imp.loc["no_per", "poi"] == 1.0 and imp.loc["no_per", "p_value"] == pytest.approx(2 / 252)
    assert imp.loc["no_double", "poi_low"] < 0.5 < imp.loc["no_double", "poi_high"]
    lines = dict(zip(imp.index, mt.verdicts(intervals, imp.reset_index(), steps=500)))
    assert "prioritized replay helps" in lines["no_per"] and "(5 seeds)" in lines["no_per"]
    assert "not shown apart at 5 against 5 seeds" in lines["no_double"]
    fig = mt.ablation_figure(intervals, imp.reset_index(), steps=500)
    assert [t.get_text() for t in fig.axes[0].get_yticklabels()][0] == "d3qn (n=5)"
    fig2 = mt.curves_figure(runs, steps=500, random=0.5)
    assert any("(n=5)" in t.get_text() for t in fig2.axes[0].get_legend().get_texts())
    first = runs[mt.run_name(GAME, "d3qn")][0]
    (first / "provenance.json").write_text(json.dumps({"wall_time_s": 12.5}))
    summary = mt.tutorial_summary(first, random=0.25)
    assert (summary["step"], summary["score"], summary["times_random"], summary["seconds"]) == (500, 10.0, 40.0, 12.5)


def test_the_benchmark_runs_end_to_end(tmp_path):
    """``benchmarks/bench_minatar.py`` in miniature (every measurement, a stack of 2): it must not rot."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_minatar.py"
    spec = importlib.util.spec_from_file_location("bench_minatar", path)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    out = tmp_path / "bench.txt"
    text = bench.main(["--steps", "20", "--updates", "2", "--stack", "2", "--learning_starts", "64", "--fill", "64",
                       "--out", str(out)])  # fmt: skip
    assert out.read_text().strip() == text and "train_freq=4" in text and "vmapped" in text


# ---- the lesson's wording and records -------------------------------------------------------------------------
def test_every_profile_has_one_spec_per_run_name():
    """The tutorial's run shares the ablation's directory layout: where the ablation has a run of the same name, the
    two specs are one (else one would restart the other's run from scratch each time)."""
    for profile in ("smoke", "tutorial", "report", "paper"):
        mb = budget("07_d3qn_atari", profile)["minatar"]
        tut = mt.tutorial_spec(mb)
        same = [s for s in mt.all_specs(mb) if s.run_name == tut.run_name]
        assert same in ([], [tut]), profile
    assert mt.tutorial_spec(budget("07_d3qn_atari", "report")["minatar"]).total_steps == 400_000


def test_unfinished_names_the_seeds_short_of_the_budget(tmp_path):
    specs = [s for s in mt.ablation_specs(budget("07_d3qn_atari", "smoke")["minatar"]) if s.name.endswith("__dqn")]
    assert len(specs) == 1 and specs[0].total_steps == 400
    runs = _write_runs(tmp_path, {"dqn": [[1.0, 2.0]]}, every=100)  # evaluated at 100 and 200 of 400
    table = mt.seed_table(runs, steps=400)
    assert mt.unfinished(table, specs) == [f"{specs[0].name}: 0 of 1 seeds at 400 steps (seed 0 at 200): not judged "
                                           "until every seed is done."]  # fmt: skip
    done = mt.seed_table(_write_runs(tmp_path / "b", {"dqn": [[1.0, 2.0, 3.0, 4.0]]}), steps=400)
    assert mt.unfinished(done, specs) == []


def test_ingredient_verdicts_name_revisiting_rainbow_and_precision_text_decides(tmp_path):
    ramp = lambda end: [0.0, end / 2, end, end, end]  # noqa: E731
    runs = _write_runs(tmp_path, {"d3qn": [ramp(v) for v in (10, 11, 12, 13, 14)],
                                  "n_step_1": [ramp(v) for v in (4, 5, 6, 7, 8)],
                                  mt.BF16: [ramp(v) for v in (9.5, 11.5, 12.5, 13.5, 14.5)]})  # fmt: skip
    table = mt.seed_table(runs, steps=500)
    scores = mt.score_matrix(table)
    intervals, imp = mt.interval_table(scores, games=[GAME], reps=2_000), mt.improvement_table(scores, reps=2_000)
    said = mt.ingredient_verdicts(intervals, imp, steps=500)
    assert "3-step returns helps" in said["n_step_1"] and "Revisiting Rainbow" in said["n_step_1"]
    assert "Revisiting Rainbow" not in said[mt.BF16]  # not an ingredient of theirs
    text = mt.precision_text(intervals, imp, steps=500)
    assert "not shown apart at 5 against 5 seeds" in text and "not a proof" in text
    record = mt.ablation_record(table, intervals, imp, said, 500, complete=True)
    assert record["per_seed"]["d3qn"]["final"] == {"0": 10.0, "1": 11.0, "2": 12.0, "3": 13.0, "4": 14.0}
    assert record["complete"] and record["verdicts"] == said and json.dumps(record)  # the results file takes it
    assert "not every run is done" in mt.precision_text(intervals, imp[imp.variant != mt.BF16], steps=500)
    # the other outcomes: bf16 behind beyond the noise, bf16 ahead beyond it, and one seed a side (not judged)
    behind, ahead = imp.copy(), imp.copy()
    behind.loc[behind.variant == mt.BF16, ["poi", "poi_low", "poi_high"]] = [0.9, 0.7, 1.0]
    ahead.loc[ahead.variant == mt.BF16, ["poi", "poi_low", "poi_high"]] = [0.1, 0.0, 0.3]
    assert "The choice it supports: fp32 (the default); bf16 autocast costs return" in mt.precision_text(
        intervals, behind, steps=500)  # fmt: skip
    assert "bf16 learns no worse here" in mt.precision_text(intervals, ahead, steps=500)
    one = intervals.copy()
    one["seeds"] = 1
    text = mt.precision_text(one, behind, steps=500)
    assert "not judged" in text and "fp32 stays the default until" in text and "costs return" not in text
