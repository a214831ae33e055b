"""Where long runs stand: one line per run directory under a root, read from the files the runs write.

``python -m seeklib.status [ROOT ...]`` (default: the run root, ``$SEEKLIB_RUN_ROOT``) prints, for every run
directory below each root (a folder holding a ``config.json``): its state, the step of its last checkpoint
against its budget, its last evaluation, its mean training speed and the time it still needs at that speed.
It reads ``config.json``, ``provenance.json``, ``eval.csv``, ``done.json`` and ``.lock`` only, so it is safe
beside the runs it describes and costs nothing.

States: ``done`` (``done.json``, a grid's finished run, or its checkpoint at the budget); ``training`` (the
``.lock`` names a live process on this machine, ``seeklib.runs.exclusive_run_dir``); ``elsewhere`` (the lock
names another host, which this machine cannot check); ``stopped`` (resumable from its checkpoint).
"""

from __future__ import annotations

import argparse
import csv
import json
import platform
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
    try:
        cmdline = Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:  # no such process (or no /proc): nothing holds it
        return None
    return ("training", f"pid {pid}") if b"python" in cmdline else None


def run_status(run_dir: str | Path) -> dict[str, Any]:
    """One run's standing: ``name``, ``state``, ``step``, ``total_steps``, ``last_eval`` (``(step, return)`` or
    ``None``), ``steps_per_s`` (its own training steps per wall second, resumes added up) and ``eta_s`` (seconds
    to its budget at that speed; 0 when done, ``None`` when unknown)."""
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
    return {"name": run_dir.name, "state": state, "holder": who, "step": step, "total_steps": total,
            "last_eval": _last_eval(run_dir), "steps_per_s": speed, "eta_s": eta}  # fmt: skip


def run_dirs(root: str | Path) -> list[Path]:
    """Every run directory below ``root`` (a folder with a ``config.json``), sorted by path."""
    return sorted(p.parent for p in Path(root).rglob("config.json"))


def _hours(seconds: float | None) -> str:
    if seconds is None:
        return "?"
    minutes = int(round(seconds / 60))
    return f"{minutes // 60}:{minutes % 60:02d}"


def format_status(rows: list[dict[str, Any]]) -> str:
    """The rows of ``run_status`` as a fixed-width table, one line per run, and a line adding up the time to go."""
    lines = [f"{'run':<34} {'state':<9} {'step':>19} {'last evaluation':>22} {'steps/s':>8} {'to go':>7}"]
    for r in rows:
        done = f"{r['step']:,}/{r['total_steps']:,}" if r["total_steps"] else f"{r['step']:,}"
        ev = f"{r['last_eval'][1]:,.1f} @ {r['last_eval'][0]:,}" if r["last_eval"] else "—"
        speed = f"{r['steps_per_s']:.0f}" if r["steps_per_s"] else "?"
        lines.append(f"{r['name'][:34]:<34} {r['state']:<9} {done:>19} {ev:>22} {speed:>8} {_hours(r['eta_s']):>7}")
    left = [r for r in rows if r["state"] != "done"]
    if left:  # what is left in all, for planning the sittings: runs not started have no directory yet
        known = [r["eta_s"] for r in left if r["eta_s"] is not None]
        unknown = f", {len(left) - len(known)} at an unknown speed" if len(known) < len(left) else ""
        lines.append(f"{len(left)} run(s) not done{unknown}: {_hours(sum(known))} of training to go added up, one core "
                     "each (runs not started yet have no directory and are not counted)")  # fmt: skip
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    from seeklib.runs import run_root

    p = argparse.ArgumentParser(prog="python -m seeklib.status", description=__doc__.split("\n\n")[0])
    p.add_argument("roots", nargs="*", help="run roots or lesson run folders (default: $SEEKLIB_RUN_ROOT)")
    args = p.parse_args(argv)
    roots = [Path(r) for r in args.roots] or [run_root()]
    missing = [str(r) for r in roots if not r.is_dir()]
    if missing:
        p.error(f"no such folder: {', '.join(missing)} (give run roots or lesson run folders)")
    rows = [run_status(d) for root in roots for d in run_dirs(root)]
    print(format_status(rows) if rows else f"no run directories under {', '.join(map(str, roots))}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
