"""Where long runs stand: one line per run, read from the files the runs write and from the queues that list them.

``python -m seeklib.course.status [ROOT ...] [--queue FILE ...]`` (default root: the run root,
``$SEEKLIB_RUN_ROOT``) prints, for every run directory below each root (a folder holding a ``config.json``): its
state, the step of its last checkpoint against its budget, its last evaluation, its mean training speed and the
time it still needs at that speed. It reads ``config.json``, ``spec.json``, ``provenance.json``, ``eval.csv``,
``done.json``, ``.lock`` and Linux's lock table ``/proc/locks`` only, so it is safe beside the runs it describes
and costs nothing.

A queue (``--queue FILE``, repeatable) is a JSON-lines file, one run a line: ``{"root": DIR, "spec": {RunSpec
fields}, ...}``; the run's directory is ``DIR / RunSpec(**spec).run_name``. A queued run with a directory is
listed once, as above; one without is listed as ``queued`` with its budget, and with the time it will need at the
speed measured by the listed runs of the same spec name (the other seeds), where there are any.

States: ``done`` (``done.json``, a grid's finished run, or its checkpoint at the budget); ``training`` (the
run's ``.lock`` is flocked by a process of this machine, ``seeklib.runs.exclusive_run_dir``; without a lock table,
its pid names a live Python process); ``elsewhere`` (the lock
names another host, which this machine cannot check); ``stopped`` (resumable from its checkpoint); ``queued`` (in
a queue, no directory yet).
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import platform
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any


def _json(path: Path) -> dict:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return {}


def _last_eval(run_dir: Path) -> tuple[int, float] | None:
    try:
        with (run_dir / "eval.csv").open(newline="") as f:
            rows = list(csv.DictReader(f))
        return (int(float(rows[-1]["step"])), float(rows[-1]["eval_return_mean"])) if rows else None
    except (OSError, KeyError, ValueError, IndexError):
        return None


def _holder(run_dir: Path) -> tuple[str, str] | None:
    """``(state, who)`` from the lock file's ``pid N on HOST``: a live process of this machine, or another host."""
    try:
        words = (run_dir / ".lock").read_text().split()
    except OSError:
        return None
    if len(words) != 4 or words[0] != "pid" or words[2] != "on" or not words[1].isdigit():
        return None
    pid, host = int(words[1]), words[3]
    if host != platform.node():
        return "elsewhere", f"pid {pid} on {host}"
    holders = _flock_holders(run_dir / ".lock")
    if holders is not None:  # the kernel's word: a stale file naming a reused pid does not count
        return ("training", f"pid {holders[0]}") if holders else None
    try:
        cmdline = Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:  # no such process (or no /proc): nothing holds it
        return None
    return ("training", f"pid {pid}") if b"python" in cmdline else None


def _flock_holders(lock: Path, table: Path = Path("/proc/locks")) -> list[int] | None:
    """The pids holding a ``flock`` on ``lock``, read from Linux's lock table without taking a lock (``None``
    where there is no such table). ``exclusive_run_dir`` writes its pid into ``.lock`` but the flock is what
    holds the run: after a SIGKILL the file still names the dead pid, which the system may give to another
    Python process."""
    try:
        st, lines = lock.stat(), table.read_text().splitlines()
    except OSError:
        return None
    where = f"{os.major(st.st_dev):02x}:{os.minor(st.st_dev):02x}:{st.st_ino}"
    # "1: FLOCK  ADVISORY  WRITE 21029 fe:00:5317716 0 EOF" (a blocked waiter's line starts "1: -> FLOCK")
    rows = [line.split() for line in lines]
    return [int(r[4]) for r in rows if len(r) >= 6 and r[1] == "FLOCK" and r[5] == where]


def _spec_name(run_dir: Path) -> str:
    """The configuration label of a run: ``spec.json``'s ``name`` (a grid's run), else its folder's name without
    the ``__seedN`` that ``RunSpec.run_name`` appends."""
    name = _json(run_dir / "spec.json").get("name")
    return name if isinstance(name, str) else run_dir.name.rsplit("__seed", 1)[0]


def run_status(run_dir: str | Path) -> dict[str, Any]:
    """One run's standing: ``name``, ``spec_name`` (its configuration label), ``state``, ``holder``, ``step``,
    ``total_steps``, ``last_eval`` (``(step, return)`` or ``None``), ``steps_per_s`` (its own training steps per
    wall second, resumes added up), ``speed_borrowed`` (``False``: the speed is its own) and ``eta_s`` (seconds to
    its budget at that speed; 0 when done, ``None`` when unknown)."""
    run_dir = Path(run_dir)
    config, prov = _json(run_dir / "config.json"), _json(run_dir / "provenance.json")
    total, step = int(config.get("total_steps") or 0), int(prov.get("step") or 0)
    wall = float(prov.get("wall_time_s") or 0.0)
    speed = step / wall if wall > 0 and step > 0 else None
    held = _holder(run_dir)
    if (run_dir / "done.json").exists() or (total and step >= total and held is None):
        state, who = "done", ""
    elif held is not None:
        state, who = held
    else:
        state, who = "stopped", ""
    eta = 0.0 if state == "done" else ((total - step) / speed if speed and total > step else None)
    return {"name": run_dir.name, "spec_name": _spec_name(run_dir), "state": state, "holder": who, "step": step,
            "total_steps": total, "last_eval": _last_eval(run_dir), "steps_per_s": speed, "speed_borrowed": False,
            "eta_s": eta}  # fmt: skip


def run_dirs(root: str | Path) -> list[Path]:
    """Every run directory below ``root`` (a folder with a ``config.json``), sorted by path."""
    return sorted(p.parent for p in Path(root).rglob("config.json"))


@dataclass(frozen=True)
class QueuedRun:
    """One line of a queue: the run ``directory`` it will train into (``root / RunSpec.run_name``), its
    ``spec_name`` (configuration label) and ``total_steps`` (its budget, environment steps)."""

    directory: Path
    spec_name: str
    total_steps: int


class QueueError(ValueError):
    """A queue file that cannot be read, or a line of it that is not a run (the message names file and line)."""


def read_queue(path: str | Path) -> list[QueuedRun]:
    """The runs of a JSON-lines queue, in its order; blank lines are skipped. Raises ``QueueError`` naming the file
    and line of the first line that is not JSON, has no ``root`` or no ``spec`` with a ``name``, or whose spec is
    not a ``seeklib.course.grid.RunSpec``."""
    from seeklib.course.grid import RunSpec  # imports torch: only when a queue is given

    path = Path(path)
    try:
        lines = path.read_text().splitlines()
    except OSError as e:
        raise QueueError(f"{path}: cannot read the queue ({e.strerror or e})") from None
    runs = []
    for number, line in enumerate(lines, start=1):
        if not line.strip():
            continue
        where = f"{path}, line {number}"
        try:
            entry = json.loads(line)
        except ValueError as e:
            raise QueueError(f"{where}: not JSON ({e})") from None
        spec = entry.get("spec") if isinstance(entry, dict) else None
        if not isinstance(spec, dict) or not isinstance(spec.get("name"), str):
            raise QueueError(f'{where}: no "spec" with a "name" (a queue line is {{"root": DIR, "spec": {{...}}}})')
        if not isinstance(entry.get("root"), str):
            raise QueueError(f'{where}: no "root" (the folder the run trains into)')
        try:
            run = RunSpec(**spec)
        except TypeError as e:  # a field RunSpec lacks, or one it needs missing
            raise QueueError(f"{where}: its spec is not a RunSpec ({e})") from None
        runs.append(QueuedRun(Path(entry["root"]) / run.run_name, run.name, int(run.total_steps)))
    return runs


def queued_status(run: QueuedRun, speeds: dict[str, list[float]]) -> dict[str, Any]:
    """A queued run with no directory yet, as a row of ``run_status``: state ``queued``, step 0 of its budget, and
    its time to go at the mean of ``speeds[run.spec_name]`` (the measured steps/s of the other seeds of its
    configuration; ``speed_borrowed`` is then ``True``), unknown (``None``) where there are none."""
    measured = speeds.get(run.spec_name) or []
    speed = sum(measured) / len(measured) if measured else None
    return {"name": run.directory.name, "spec_name": run.spec_name, "state": "queued", "holder": "", "step": 0,
            "total_steps": run.total_steps, "last_eval": None, "steps_per_s": speed, "speed_borrowed": bool(speed),
            "eta_s": run.total_steps / speed if speed else None}  # fmt: skip


def status_rows(roots: Sequence[Path], queue: Sequence[QueuedRun] = ()) -> list[dict[str, Any]]:
    """The rows of every run directory below ``roots``, then of each run of ``queue`` not listed yet: its directory's
    row where it has one (a folder with a ``config.json``), else a ``queued`` row (``queued_status``)."""
    listed = {d.resolve(): d for root in roots for d in run_dirs(root)}
    rows = [run_status(d) for d in listed.values()]
    waiting = []
    for run in queue:
        key = run.directory.resolve()
        if key in listed:
            continue
        listed[key] = run.directory
        if (run.directory / "config.json").is_file():
            rows.append(run_status(run.directory))
        else:
            waiting.append(run)
    speeds: dict[str, list[float]] = {}
    for r in rows:
        if r["steps_per_s"]:
            speeds.setdefault(r["spec_name"], []).append(r["steps_per_s"])
    return rows + [queued_status(run, speeds) for run in waiting]


def _hours(seconds: float | None) -> str:
    if seconds is None:
        return "?"
    minutes = int(round(seconds / 60))
    return f"{minutes // 60}:{minutes % 60:02d}"


def format_status(rows: list[dict[str, Any]], queued: bool = False) -> str:
    """The rows of ``run_status`` / ``status_rows`` as a fixed-width table, one line per run (a speed borrowed from
    the other seeds is marked ``~``), and a line adding up the time to go. ``queued``: the rows include a queue's
    runs not started, so the closing line counts them and does not say that runs not started are left out."""
    width = max([34] + [len(r["name"]) for r in rows])  # whole names: seeds of one configuration differ at the end
    lines = [f"{'run':<{width}} {'state':<9} {'step':>19} {'last evaluation':>22} {'steps/s':>8} {'to go':>7}"]
    for r in rows:
        done = f"{r['step']:,}/{r['total_steps']:,}" if r["total_steps"] else f"{r['step']:,}"
        ev = f"{r['last_eval'][1]:,.1f} @ {r['last_eval'][0]:,}" if r["last_eval"] else "—"
        speed = f"{'~' if r.get('speed_borrowed') else ''}{r['steps_per_s']:.0f}" if r["steps_per_s"] else "?"
        lines.append(f"{r['name']:<{width}} {r['state']:<9} {done:>19} {ev:>22} {speed:>8} {_hours(r['eta_s']):>7}")
    left = [r for r in rows if r["state"] != "done"]
    if left:  # what is left in all, for planning the sittings
        known = [r["eta_s"] for r in left if r["eta_s"] is not None]
        unknown = f", {len(left) - len(known)} at an unknown speed" if len(known) < len(left) else ""
        n_queued = sum(r["state"] == "queued" for r in left)
        # without a queue, runs not started have no directory and this tool cannot see them
        scope = (f"{n_queued} of them queued" if queued else
                 "runs not started yet have no directory and are not counted; --queue FILE counts them")  # fmt: skip
        lines.append(f"{len(left)} run(s) not done{unknown}: {_hours(sum(known))} of training to go added up, one core "
                     f"each ({scope})")  # fmt: skip
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    from seeklib.runs import run_root

    p = argparse.ArgumentParser(prog="python -m seeklib.course.status", description=__doc__.split("\n\n")[0])
    p.add_argument("roots", nargs="*", help="run roots or lesson run folders (default: $SEEKLIB_RUN_ROOT)")
    p.add_argument("--queue", action="append", default=[], metavar="FILE",
                   help='a JSON-lines queue, one {"root": DIR, "spec": {RunSpec fields}} a line; its runs not '
                        "started are listed as queued (repeatable)")  # fmt: skip
    args = p.parse_args(argv)
    roots = [Path(r) for r in args.roots] or [run_root()]
    missing = [str(r) for r in roots if not r.is_dir()]
    if missing:
        p.error(f"no such folder: {', '.join(missing)} (give run roots or lesson run folders)")
    try:
        queue = [run for path in args.queue for run in read_queue(path)]
    except QueueError as e:
        p.error(str(e))
    rows = status_rows(roots, queue)
    print(
        format_status(rows, queued=bool(args.queue))
        if rows
        else f"no run directories under {', '.join(map(str, roots))}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
