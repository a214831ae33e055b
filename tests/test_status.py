"""``python -m seeklib.status``: where the runs under a root stand, read from the files they write."""

import json
import os
import platform

import pytest

from seeklib.status import format_status, main, run_dirs, run_status


def _run(root, name, step, total, wall, evals=(), lock=None, done=False):
    d = root / name
    d.mkdir(parents=True)
    (d / "config.json").write_text(json.dumps({"total_steps": total, "agent": {}}))
    (d / "provenance.json").write_text(json.dumps({"step": step, "wall_time_s": wall}))
    if evals:
        rows = "".join(f"{s},{r},0.0,10\n" for s, r in evals)
        (d / "eval.csv").write_text("step,eval_return_mean,eval_return_std,eval_length_mean\n" + rows)
    if lock is not None:
        (d / ".lock").write_text(lock)
    if done:
        (d / "done.json").write_text("{}")
    return d


def test_each_state_its_step_last_evaluation_speed_and_time_to_go(tmp_path):
    # a live python process of this machine holds the lock: this test's own
    training = _run(
        tmp_path, "a", 5_000, 20_000, 100.0, [(5_000, 12.5)], lock=f"pid {os.getpid()} on {platform.node()}\n"
    )
    stopped = _run(tmp_path, "b", 2_000, 10_000, 40.0, lock="pid 99999999 on " + platform.node() + "\n")  # dead pid
    done = _run(tmp_path, "c", 10_000, 10_000, 50.0, [(5_000, 1.0), (10_000, 3.0)], done=True)
    far = _run(tmp_path, "d", 1_000, 10_000, 10.0, lock="pid 1 on some-other-host\n")
    by_name = {r["name"]: r for r in map(run_status, run_dirs(tmp_path))}
    assert [d.name for d in run_dirs(tmp_path)] == ["a", "b", "c", "d"]
    a = by_name["a"]
    assert (a["state"], a["step"], a["total_steps"], a["last_eval"]) == ("training", 5_000, 20_000, (5_000, 12.5))
    assert a["steps_per_s"] == pytest.approx(50.0) and a["eta_s"] == pytest.approx(300.0)  # 15,000 steps at 50/s
    assert by_name["b"]["state"] == "stopped" and by_name["b"]["last_eval"] is None
    assert by_name["b"]["eta_s"] == pytest.approx(160.0)
    assert (
        by_name["c"]["state"] == "done" and by_name["c"]["eta_s"] == 0.0 and by_name["c"]["last_eval"] == (10_000, 3.0)
    )
    assert by_name["d"]["state"] == "elsewhere" and by_name["d"]["holder"] == "pid 1 on some-other-host"
    table = format_status([run_status(d) for d in (training, stopped, done, far)]).splitlines()
    assert len(table) == 6 and table[1].split()[:3] == ["a", "training", "5,000/20,000"] and "0:05" in table[1]
    # 300 s + 160 s + 90 s (d: 9,000 steps at 100/s) = 550 s, about 0:09
    assert table[5].startswith("3 run(s) not done: 0:09 of training to go added up")
    assert len(format_status([run_status(done)]).splitlines()) == 2  # nothing left: no such line


def test_the_command_names_a_missing_folder(tmp_path, capsys):
    with pytest.raises(SystemExit):
        main([str(tmp_path / "nowhere")])
    assert "no such folder" in capsys.readouterr().err
    assert main([str(tmp_path)]) == 0
    assert "no run directories" in capsys.readouterr().out
