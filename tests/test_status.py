"""``python -m seeklib.course.status``: where the runs under a root and in a queue stand, read from the files they
write."""

import json
import os
import platform

import pytest

from seeklib.course.status import format_status, main, read_queue, run_dirs, run_status, status_rows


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
    from seeklib.runs import exclusive_run_dir

    training = _run(tmp_path, "a", 5_000, 20_000, 100.0, [(5_000, 12.5)])
    stopped = _run(tmp_path, "b", 2_000, 10_000, 40.0, lock="pid 99999999 on " + platform.node() + "\n")  # dead pid
    done = _run(tmp_path, "c", 10_000, 10_000, 50.0, [(5_000, 1.0), (10_000, 3.0)], done=True)
    far = _run(tmp_path, "d", 1_000, 10_000, 10.0, lock="pid 1 on some-other-host\n")
    # a stale lock file naming a live Python process (this test's own, as a reused pid would) that holds no flock
    stale = _run(tmp_path, "e", 1_000, 10_000, 10.0, lock=f"pid {os.getpid()} on {platform.node()}\n")
    with exclusive_run_dir(training):  # this process trains "a": the kernel's lock table says so
        by_name = {r["name"]: r for r in map(run_status, run_dirs(tmp_path))}
        rows = [run_status(d) for d in (training, stopped, done, far)]
    assert by_name["e"]["state"] == "stopped" and stale.name == "e"
    assert [d.name for d in run_dirs(tmp_path)] == ["a", "b", "c", "d", "e"]
    a = by_name["a"]
    assert (a["state"], a["step"], a["total_steps"], a["last_eval"]) == ("training", 5_000, 20_000, (5_000, 12.5))
    assert a["steps_per_s"] == pytest.approx(50.0) and a["eta_s"] == pytest.approx(300.0)  # 15,000 steps at 50/s
    assert by_name["b"]["state"] == "stopped" and by_name["b"]["last_eval"] is None
    assert by_name["b"]["eta_s"] == pytest.approx(160.0)
    assert (
        by_name["c"]["state"] == "done" and by_name["c"]["eta_s"] == 0.0 and by_name["c"]["last_eval"] == (10_000, 3.0)
    )
    assert by_name["d"]["state"] == "elsewhere" and by_name["d"]["holder"] == "pid 1 on some-other-host"
    table = format_status(rows).splitlines()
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


def _queue(path, root, *specs):
    """A queue file as ``/work/runs/queue.jsonl`` holds it: one ``{"root", "spec", ...}`` per line."""
    lines = [json.dumps({"worktree": "/elsewhere", "root": str(root), "spec": spec}) for spec in specs]
    path.write_text("\n".join(lines) + "\n")
    return path


def _spec(name, seed, total_steps):
    return {"name": name, "algo": "d3qn", "env_id": "CartPole-v1", "seed": seed, "total_steps": total_steps}


def test_a_queue_lists_its_runs_not_started_as_queued_and_counts_them(tmp_path, capsys):
    root = tmp_path / "lesson" / "report"
    # started: 5,000 of 20,000 steps at 50 steps/s, 300 s to go
    _run(root, "cfg__seed0", 5_000, 20_000, 100.0, [(5_000, 2.0)])
    queue = _queue(tmp_path / "queue.jsonl", root, _spec("cfg", 0, 20_000), _spec("cfg", 1, 30_000),
                   _spec("other", 0, 40_000))  # fmt: skip
    assert [r.directory for r in read_queue(queue)] == [root / "cfg__seed0", root / "cfg__seed1", root / "other__seed0"]
    rows = {r["name"]: r for r in status_rows([root], read_queue(queue))}
    assert list(rows) == ["cfg__seed0", "cfg__seed1", "other__seed0"]  # the started run once, from its directory
    assert rows["cfg__seed0"]["state"] == "stopped"
    assert [(rows[n]["state"], rows[n]["step"], rows[n]["total_steps"]) for n in ("cfg__seed1", "other__seed0")] == [
        ("queued", 0, 30_000), ("queued", 0, 40_000)]  # fmt: skip
    # cfg's seed 1 at seed 0's measured 50 steps/s: 600 s; "other" has no measured seed
    assert rows["cfg__seed1"]["eta_s"] == pytest.approx(600.0) and rows["cfg__seed1"]["speed_borrowed"]
    assert rows["other__seed0"]["eta_s"] is None and rows["other__seed0"]["steps_per_s"] is None

    assert main([str(root), "--queue", str(queue)]) == 0
    table = capsys.readouterr().out.splitlines()
    assert len(table) == 5
    assert table[2].split()[:3] == ["cfg__seed1", "queued", "0/30,000"] and "~50" in table[2] and "0:10" in table[2]
    assert table[3].split()[:3] == ["other__seed0", "queued", "0/40,000"] and table[3].split()[-2:] == ["?", "?"]
    # 300 s + 600 s = 0:15, the third run at an unknown speed
    assert table[4] == ("3 run(s) not done, 1 at an unknown speed: 0:15 of training to go added up, one core each "
                        "(2 of them queued)")  # fmt: skip

    # without the queue only the started run is seen, and the line says the others are not counted
    assert main([str(root)]) == 0
    table = capsys.readouterr().out.splitlines()
    assert len(table) == 3 and "are not counted" in table[2] and table[2].startswith("1 run(s) not done: 0:05")


BAD_LINES = [
    ("{not json", "line 2: not JSON"),
    (json.dumps({"root": "r", "spec": {"seed": 0}}), 'line 2: no "spec" with a "name"'),
    (json.dumps({"root": "r", "spec": {"name": "x", "seed": 0}}), "line 2: its spec is not a RunSpec"),
]


@pytest.mark.parametrize("bad_line, says", BAD_LINES, ids=["not_json", "no_name", "not_a_run_spec"])
def test_a_bad_queue_line_ends_with_one_error_naming_file_and_line(tmp_path, capsys, bad_line, says):
    queue = _queue(tmp_path / "queue.jsonl", tmp_path, _spec("cfg", 0, 1_000))
    queue.write_text(queue.read_text() + bad_line + "\n")
    with pytest.raises(SystemExit) as stop:
        main([str(tmp_path), "--queue", str(queue)])
    assert stop.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith(f"python -m seeklib.course.status: error: {queue}, {says}")  # one line, after the usage
    with pytest.raises(SystemExit):
        main([str(tmp_path), "--queue", str(tmp_path / "missing.jsonl")])
    assert "missing.jsonl: cannot read the queue" in capsys.readouterr().err
