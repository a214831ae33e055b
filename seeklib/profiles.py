"""Run profiles: the one place where every notebook's budget lives.

| profile    | who runs it                         | budget per notebook (2-core CPU) |
|------------|-------------------------------------|----------------------------------|
| ``smoke``    | CI through nbval                    | <= 60 s; proves every cell runs  |
| ``tutorial`` | a reader running the notebook       | <= 10 min; learning is visible   |
| ``report``   | ``make report PROFILE=report``      | <= 2 h; regenerates ``figures/`` |
| ``paper``    | a GPU machine; the seeds' budgets   | --                               |

Notebooks call ``budget("02_experience_replay", profile)`` and never type a budget themselves.
Each notebook owns one commented section of ``budgets.toml`` beside this module (data, not code): a table of its
hyperparameters, one row per parameter and one column per profile.
"""

from __future__ import annotations

import copy
import os
from pathlib import Path
from typing import Any

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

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


def _columns(table: dict, columns: list[str], where: str) -> list[dict[str, Any]]:
    """One parameter dict per column of ``table``: a list row holds one entry per column, a sub-table is a
    parameter whose value is a table (read the same way), any other value is shared by every column."""
    per_column: list[dict[str, Any]] = [{} for _ in columns]
    for key, row in table.items():
        if isinstance(row, dict):
            row = _columns(row, columns, f"{where}.{key}")
        elif not isinstance(row, list):
            row = [row] * len(columns)
        elif len(row) != len(columns):
            raise ValueError(f"{where}.{key} has {len(row)} entries; it needs one per profile "
                             f"({', '.join(columns)}), or a single value that every profile shares")  # fmt: skip
        for params, value in zip(per_column, row):
            params[key] = value
    return per_column


def load_budgets(path: Path | None = None) -> dict[str, dict[str, dict[str, Any]]]:
    """``{notebook: {profile: parameters}}`` from ``budgets.toml`` beside this module (the data of every lesson's
    budget, commented there): per notebook a table whose ``profiles`` names its columns; a profile that is not a
    column is written as the name of the column it repeats; ``inherit = {from, keys}`` copies those keys of an
    earlier notebook's same profile."""
    path = Path(path or Path(__file__).with_name("budgets.toml"))
    budgets: dict[str, dict[str, dict[str, Any]]] = {}
    for notebook, table in tomllib.loads(path.read_text()).items():
        inherit, columns = table.pop("inherit", {}), table.pop("profiles", None)
        repeats = {p: table.pop(p) for p in PROFILES if isinstance(table.get(p), str)}
        if not isinstance(columns, list) or sorted([*columns, *repeats]) != sorted(PROFILES) or not set(
                repeats.values()) <= set(columns):  # fmt: skip
            raise ValueError(f"{path}: {notebook} must name each profile ({', '.join(PROFILES)}) once, as a column "
                             f"of `profiles` or as `name = \"column it repeats\"`; got profiles = {columns!r}, "
                             f"repeats = {repeats!r}")  # fmt: skip
        per_column = dict(zip(columns, _columns(table, columns, f"{path.name}: {notebook}")))
        shared = {p: {k: budgets[inherit["from"]][p][k] for k in inherit.get("keys", [])} for p in PROFILES}
        budgets[notebook] = {p: copy.deepcopy({**shared[p], **per_column[repeats.get(p, p)]}) for p in PROFILES}
    return budgets


#: Every notebook's budget per profile; keys are notebook stems. Lessons read it through ``budget``.
BUDGETS: dict[str, dict[str, dict[str, Any]]] = load_budgets()


def budget(notebook: str, profile: str) -> dict[str, Any]:
    """The parameters of ``notebook`` under ``profile`` (an independent deep copy; unknown names fail clearly)."""
    check_profile(profile)
    if notebook not in BUDGETS:
        raise ValueError(f"unknown notebook {notebook!r}; valid notebooks: {', '.join(sorted(BUDGETS))}")
    return copy.deepcopy(BUDGETS[notebook][profile])  # a notebook may edit its copy, nested dicts included
