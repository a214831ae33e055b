"""The course's run store: where a lesson's runs live, how a run is named by its spec, and what trained them.

* ``lesson_runs(notebook, profile)``: ``<run root>/<notebook>/<profile>``, the one rule for a lesson's runs.
* ``spec_hash(spec)``: a short digest of a run's whole spec, so a changed setting trains a new run.
* ``training_provenance(run_dirs)``: what trained a lesson's runs (time, commits, CPUs, precisions), for sidecars.
* ``keep_logs(run_dir)`` / ``restore_logs(run_dir)``: a finished run's logs (``LOG_FILES``: its evaluations, its
  progress rows, config, provenance and the spec it finished) copied to ``<figures>/logs/<notebook>/<run name>/``
  and back. In the ``report`` profile that is ``figures/logs/``, committed as data: a lesson re-executes from them
  when its run directories are gone (a new machine), and any figure's curve can be redrawn without retraining.

A single run's own records (its provenance, config check, lock, graceful stop) are the core's ``seeklib.runs``.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from seeklib.profiles import check_profile
from seeklib.runs import run_root

REPO_ROOT = Path(__file__).resolve().parents[2]

#: what a finished run's log keeps: enough to redraw its curves and to know which spec it finished (``done.json``);
#: never its checkpoint or replay (the kept policies are ``figures/*.pt``)
LOG_FILES = ("eval.csv", "progress.csv", "config.json", "provenance.json", "done.json")
LOG_MAX_BYTES = 2_000_000  # a progress log larger than this is left out (the evaluations are always kept)


def figures_dir(profile: str, root: Path | None = None, create: bool = True) -> Path:
    """``figures/`` for the ``report`` profile, ``build/figures/<profile>/`` for every other one, under ``root``
    (default ``$SEEKLIB_ROOT``, else the repository); created unless ``create`` is false. The one rule for it."""
    check_profile(profile)
    root = Path(root or os.environ.get("SEEKLIB_ROOT", REPO_ROOT))
    out = root / "figures" if profile == "report" else root / "build" / "figures" / profile
    if create:
        out.mkdir(parents=True, exist_ok=True)
    return out


def lesson_runs(notebook: str, profile: str) -> Path:
    """``<run root>/<notebook>/<profile>``: where a lesson's trainings live (created)."""
    out = run_root() / notebook / profile
    out.mkdir(parents=True, exist_ok=True)
    return out


def training_provenance(run_dirs) -> dict[str, Any]:
    """What trained a lesson's runs, for its sidecar: ``{"runs", "wall_time_s", "commits", "cpus", "precisions"}``.

    ``wall_time_s`` is the sum over runs of each run's own training wall time (seconds, resumed attempts added up;
    from ``provenance.json``, or the checkpoint of a run written before it kept it there); ``commits`` and
    ``cpus`` count runs per training commit (``provenance.json``, rewritten at each start and each resume that trains:
    the last training attempt's) and per CPU, ``precisions`` per arithmetic it trained and acted in (``fp32`` |
    ``bf16``, ``recorded_precision``; ``unknown`` for an ``auto`` run written before it was recorded). Run
    directories that do not exist are skipped.
    """
    from seeklib.checkpoint import load_checkpoint

    out: dict[str, Any] = {"runs": 0, "wall_time_s": 0.0, "commits": {}, "cpus": {}, "precisions": {}}
    for run_dir in map(Path, run_dirs):
        if not run_dir.is_dir():
            continue
        try:
            prov = json.loads((run_dir / "provenance.json").read_text())
        except (OSError, ValueError):
            prov = {}
        wall = prov.get("wall_time_s")
        if wall is None and (run_dir / "checkpoint.pt").exists():
            wall = load_checkpoint(run_dir / "checkpoint.pt").get("train", {}).get("wall_time_s")
        out["runs"] += 1
        out["wall_time_s"] += float(wall or 0.0)
        for key, value in (("commits", prov.get("git_commit", "unknown")), ("cpus", prov.get("cpu", "unknown")),
                           ("precisions", recorded_precision(run_dir, default="unknown"))):  # fmt: skip
            out[key][value] = out[key].get(value, 0) + 1
    out["wall_time_s"] = round(out["wall_time_s"], 1)
    return out


def recorded_precision(run_dir: str | Path, default: str = "fp32") -> str:
    """The arithmetic (``fp32`` | ``bf16``) a run trained and was evaluated in: its ``provenance.json``'s, else the
    precision its ``config.json`` fixes (``fp32`` or ``bf16``), else ``default`` -- a run of precision ``auto``
    written before 073bdd1, when runs began to record it (lesson 07's Atari runs, all trained on AVX2 CPUs, where
    ``auto`` is fp32). Rescoring a greedy policy in the same arithmetic makes the rescore comparable with the run's
    own evaluations (near-tied actions flip between fp32 and bf16)."""

    def read(name: str) -> dict:
        try:
            return json.loads((Path(run_dir) / name).read_text())
        except (OSError, ValueError):
            return {}

    recorded = read("provenance.json").get("precision")
    if recorded:
        return recorded
    configured = (read("config.json").get("agent") or {}).get("precision")
    return configured if configured in ("fp32", "bf16") else default


def spec_hash(spec: dict[str, Any], length: int = 10) -> str:
    """A short hex digest of a run's full spec (canonical JSON): two specs share it only if every part is equal.

    Lessons name run directories ``<name>-<hash>``, so changing any setting of a run (its agent config, env,
    seed, reward, selection rule, the algorithm's ``version``) trains a new run instead of reusing an old one.
    """
    import hashlib

    text = json.dumps(spec, sort_keys=True, default=str, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:length]


def log_dir(run_dir: str | Path) -> Path | None:
    """Where the log of ``run_dir`` is kept: ``<figures of its profile>/logs/<notebook>/<run name>``, for a run
    directory that follows ``lesson_runs``'s rule (``<run root>/<notebook>/<profile>/<run name>``); else ``None``."""
    from seeklib.profiles import PROFILES

    run_dir = Path(run_dir)
    profile, notebook = run_dir.parent.name, run_dir.parent.parent.name
    if profile not in PROFILES or run_dir.parent.parent.parent.resolve() != run_root().resolve():
        return None
    return figures_dir(profile) / "logs" / notebook / run_dir.name


def keep_logs(run_dir: str | Path) -> Path | None:
    """Copy a finished run's ``LOG_FILES`` to its ``log_dir`` (written whole in a temporary folder, then renamed,
    so a stopped copy never leaves half a log); returns that folder, or ``None`` where the run keeps no log."""
    import shutil

    run_dir, dest = Path(run_dir), log_dir(run_dir)
    if dest is None or not (run_dir / "done.json").exists():
        return None
    tmp = dest.with_name(dest.name + ".tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    for name in LOG_FILES:
        src = run_dir / name
        if src.exists() and (name != "progress.csv" or src.stat().st_size <= LOG_MAX_BYTES):
            shutil.copy2(src, tmp / name)
    shutil.rmtree(dest, ignore_errors=True)
    tmp.rename(dest)
    return dest


def restore_logs(run_dir: str | Path, key: str) -> bool:
    """Put a kept log back into ``run_dir`` when the run directory itself is gone (or never finished here) and the
    log finished the very spec ``key`` names; returns whether it did. The restored directory holds the logs only:
    it counts as finished for a grid (``done.json``), and a lesson acts with its kept policy, not a checkpoint."""
    import shutil

    run_dir, src = Path(run_dir), log_dir(run_dir)
    if src is None or (run_dir / "done.json").exists() or (run_dir / "checkpoint.pt").exists():
        return False
    marker = src / "done.json"
    if not marker.exists() or marker.read_text() != key:
        return False
    run_dir.mkdir(parents=True, exist_ok=True)
    for name in LOG_FILES:
        if (src / name).exists() and name != "done.json":
            shutil.copy2(src / name, run_dir / name)
    shutil.copy2(marker, run_dir / "done.json")  # last: a copy stopped half-way is not taken for a finished run
    return True
