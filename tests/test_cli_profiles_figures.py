"""The command line, profiles and the figure helper fail clearly and write what DESIGN.md says."""

import json
import subprocess
import sys

import matplotlib.pyplot as plt
import pytest

from seeklib.course import figures
from seeklib.profiles import BUDGETS, PROFILES, budget, check_profile


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "seeklib.run", *args], capture_output=True, text=True, timeout=600)


@pytest.mark.parametrize(
    "args, message",
    [
        (["--env_name", "NoSuchEnv-v9"], "unknown environment 'NoSuchEnv-v9'"),
        (["--env_name", "CartPole-v1", "--algo", "ppo"], "invalid choice: 'ppo'"),
        (["--env_name", "CartPole-v1", "--algo", "dqn", "--set", "lrr=1"], "valid fields:"),
        (["--env_name", "CartPole-v1", "--total_steps", "-5"], "--total_steps must be a positive"),
        (["--env_name", "CartPole-v1", "--eval_every", "-1"], "--eval_every must be 0 (no periodic evaluation)"),
        (["--env_name", "CartPole-v1", "--checkpoint_every", "-1"], "--checkpoint_every must be a positive"),
        (["--env_name", "CartPole-v1", "--eval_episodes", "-1"], "--eval_episodes must be 0"),
        (["--env_name", "Pendulum-v1", "--seed", "1", "--seeds", "1", "2"], "not both"),  # --seed was dropped
        (["--env_name", "MinAtar/Breakout-v1", "--env_kwargs", "sticky_action_prob=0.0"], "does not reach d3qn"),
    ],
)
def test_cli_bad_input_one_line_exit_2(args, message):
    out = run_cli(*args)
    assert out.returncode == 2
    assert message in out.stderr and len(out.stderr.strip().splitlines()) == 1, out.stderr


def test_cli_trains_and_resumes(tmp_path):
    base = [
        "--env_name",
        "CartPole-v1",
        "--algo",
        "dqn",
        "--run_dir",
        str(tmp_path),
        "--eval_every",
        "300",
        "--eval_episodes",
        "1",
        "--no_progress",
    ]
    out = run_cli(*base, "--total_steps", "600", "--resume")  # nothing to resume yet: a fresh run, said in words
    assert out.returncode == 0 and "(--resume: no checkpoint there yet; starting a fresh run)" in out.stdout
    first = (tmp_path / "progress.csv").read_text().splitlines()
    out = run_cli(*base, "--total_steps", "900", "--resume")
    assert out.returncode == 0, out.stderr
    assert f"run directory: {tmp_path.resolve()} (resuming)" in out.stdout
    assert "900 steps" in out.stdout
    assert (tmp_path / "eval.csv").read_text().count("\n") == 4  # header + 300, 600, 900
    # it continued at step 600: the rows up to 600 are the first run's, and the first episode after it began at 600
    # (in the first run no episode ended at 600, so a run that started over would log one that began before it)
    rows = (tmp_path / "progress.csv").read_text().splitlines()
    assert rows[: len(first)] == first and all(int(r.split(",")[0]) < 600 for r in first[1:])
    step, _, length = rows[len(first)].split(",")[:3]
    assert int(step) - int(length) == 600


def test_cli_trains_lessons_05_06s_best_setting_with_its_wrappers(tmp_path):
    """``--env_kwargs`` reaches the observation and filter wrappers of lessons 05-06: the best setting runs."""
    # gymnasium's "module:env_id": the module that registers the wrapper options is imported by gymnasium.make
    env_name = "seeklib.lessons.wrappers:seeklib/SourceSeeking-v0"
    out = run_cli("--env_name", env_name, "--algo", "td3", "--run_dir", str(tmp_path),
                  "--total_steps", "60", "--set", "learning_starts=30", "--eval_every", "60", "--eval_episodes", "1",
                  "--no_progress", "--env_kwargs", "obs_mode=image", "camera_vector=True", "camera_rays=True",
                  "image_size=32", "camera_pool=4", "camera_gray=True", "safety_filter=True")  # fmt: skip
    assert out.returncode == 0, out.stderr
    config = json.loads((tmp_path / "config.json").read_text())
    assert config["env_kwargs"]["safety_filter"] is True
    from seeklib.envs import make_env

    env = make_env(config["env_name"], **config["env_kwargs"])
    assert env.observation_space.shape == (23 + 16 + 3 + 64,)
    env.close()
    bad = run_cli("--env_name", env_name, "--env_kwargs", "safety_filter={'brake_gain': 0}")
    assert bad.returncode == 2 and "brake_gain" in bad.stderr, bad.stderr


def test_profiles():
    assert PROFILES == ("smoke", "tutorial", "report", "paper")
    with pytest.raises(ValueError, match="valid profiles: smoke, tutorial, report, paper"):
        check_profile("fast")
    with pytest.raises(ValueError, match="valid notebooks"):
        budget("99_nothing", "smoke")
    for notebook, per_profile in BUDGETS.items():
        assert set(per_profile) == set(PROFILES), notebook


def test_budgets_toml_rows_columns_and_shorthands_resolve_and_bad_tables_fail_clearly(tmp_path):
    """A row is one entry per column or one shared value; a sub-table is a table-valued parameter read the same
    way; a repeated profile and ``inherit`` resolve; a row of the wrong length or a missing profile is refused."""
    from seeklib.profiles import load_budgets

    data = tmp_path / "budgets.toml"
    data.write_text(
        '[a]\npaper = "report"\nprofiles = ["smoke", "tutorial", "report"]\nn = [1, 2, 3]\nshared = [7, 8, 9]\n'
        'seeds = [[0], [0, 1], [0, 1, 2]]\nall = 5\n[a.games]\nPong = [10, 20, 30]\nkind = "atari"\n'
        '[b]\ninherit = {from = "a", keys = ["shared"]}\npaper = "smoke"\nprofiles = ["smoke", "tutorial", "report"]\n'
        "m = [1, 2, 3]\n"
    )
    got = load_budgets(data)
    assert got["a"]["tutorial"] == {"n": 2, "shared": 8, "seeds": [0, 1], "all": 5,
                                    "games": {"Pong": 20, "kind": "atari"}}  # fmt: skip
    assert got["a"]["paper"] == got["a"]["report"] == {"n": 3, "shared": 9, "seeds": [0, 1, 2], "all": 5,
                                                       "games": {"Pong": 30, "kind": "atari"}}  # fmt: skip
    assert got["b"]["tutorial"] == {"shared": 8, "m": 2} and got["b"]["paper"] == {"shared": 9, "m": 1}
    got["a"]["paper"]["seeds"].append(9)
    assert got["a"]["report"]["seeds"] == [0, 1, 2]  # copies, not shared objects
    good = data.read_text()
    data.write_text(good.replace("n = [1, 2, 3]", "n = [1, 2]"))
    with pytest.raises(ValueError, match=r"a.n has 2 entries; it needs one per profile \(smoke, tutorial, report\)"):
        load_budgets(data)
    data.write_text(good.replace('paper = "report"', 'paper = "fast"'))
    with pytest.raises(ValueError, match=r"a must name each profile \(smoke, tutorial, report, paper\) once"):
        load_budgets(data)


def test_savefig_writes_sidecar_outside_figures_unless_report(tmp_path, monkeypatch):
    monkeypatch.setenv("SEEKLIB_ROOT", str(tmp_path))
    fig, ax = plt.subplots()
    ax.plot([0, 1], [0, 1])
    png = figures.savefig(
        fig,
        "01_demo",
        notebook="02_experience_replay",
        profile="smoke",
        seeds=[0, 1],
        metrics={"final": 1.5},
        started=0.0,
    )
    assert png == tmp_path / "build" / "figures" / "smoke" / "01_demo.png" and png.exists()
    side = json.loads(png.with_suffix(".json").read_text())
    assert set(side) == {"notebook", "profile", "git_commit", "seeds", "wall_time_s", "machine", "metrics"}
    assert side["profile"] == "smoke" and side["seeds"] == [0, 1] and side["metrics"]["final"] == 1.5
    res = figures.write_results("02_experience_replay", profile="report", seeds=[0], metrics={"x": 1})
    assert res == tmp_path / "figures" / "02_experience_replay.json"
    with pytest.raises(ValueError, match="valid profiles"):
        figures.savefig(fig, "x", notebook="n", profile="fast")


def test_save_gif_writes_gif_and_sidecar_atomically(tmp_path, monkeypatch):
    import imageio.v2 as imageio
    import numpy as np

    monkeypatch.setenv("SEEKLIB_ROOT", str(tmp_path))
    frames = [np.full((8, 10, 3), 40 * i, np.uint8) for i in range(3)]
    gif = figures.save_gif(frames, "06_demo", notebook="08_td3_mujoco", profile="smoke", seeds=[0], metrics={"r": 2})
    out = tmp_path / "build" / "figures" / "smoke"
    assert gif == out / "06_demo.gif"
    read = imageio.mimread(gif)
    assert len(read) == 3 and read[0].shape[:2] == (8, 10)
    side = json.loads((out / "06_demo.json").read_text())
    assert side["notebook"] == "08_td3_mujoco" and side["metrics"] == {"r": 2}
    assert sorted(p.name for p in out.iterdir()) == ["06_demo.gif", "06_demo.json"]  # no temporary file left
    with pytest.raises(ValueError, match="no frames"):
        figures.save_gif([], "06_empty", notebook="n", profile="smoke")


def test_default_algo_by_action_space():
    import gymnasium as gym

    import seeklib  # noqa: F401
    from seeklib.run import default_algo

    assert default_algo("CartPole-v1", gym.make("CartPole-v1")) == "dqn"
    assert default_algo("Pendulum-v1", gym.make("Pendulum-v1")) == "td3"
    assert default_algo("PongNoFrameskip-v4", gym.make("PongNoFrameskip-v4")) == "d3qn"
    assert default_algo("seeklib/SourceSeeking-v0", None) == "ddpg"


def test_the_readmes_command_lines_name_real_settings():
    """Every ``python -m seeklib.run`` and ``seeklib.course.sweep`` line of README.md parses, and each ``--set`` names a
    field of its agent's config with a valid value (an unknown one ends the command with status 2: the README's
    sweep once set ``lr``, which TD3 does not have); a sweep line builds its runs."""
    import shlex
    from pathlib import Path

    import seeklib  # noqa: F401  (registers the environments)
    from seeklib import run
    from seeklib.agents import agent_classes
    from seeklib.agents.base import config_from_overrides
    from seeklib.course import sweep
    from seeklib.envs import make_env

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    commands = ("python -m seeklib.run ", "python -m seeklib.course.sweep ")
    lines = [line.split("#")[0] for line in readme.splitlines() if line.startswith(commands)]
    assert any("seeklib.course.sweep" in line for line in lines) and any("--set" in line for line in lines)
    for line in lines:
        argv = shlex.split(line)[3:]
        if "seeklib.course.sweep" in line:
            parser = sweep.build_parser()
            assert sweep.build_specs(parser.parse_args(argv), parser), line
            continue
        args = run.build_parser().parse_args(argv)
        probe = make_env(args.env_name, train=True)
        algo = args.algo or run.default_algo(args.env_name, probe)
        probe.close()
        config_from_overrides(agent_classes(algo)[1], run.parse_overrides(args.set))
