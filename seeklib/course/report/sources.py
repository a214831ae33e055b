"""Where a profile's results live, reading a results file or a sidecar, and which lesson a figure belongs to."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from seeklib.course import store
from seeklib.course.report.spec import REQUIRED_METRICS, SIDECAR_KEYS


def lesson_of(name: str, source: Path | None = None) -> str:
    """The lesson stem for ``"04"``, ``"04_ddpg_source_seeking"`` or a figure name ``"04_critic_loss"``.

    Every lesson has a number of its own, so a name's ``NN_`` prefix names its lesson. ``source`` is kept for
    callers that pass the figures folder; the number alone decides.
    """
    if name in REQUIRED_METRICS:
        return name
    prefix = name.split("_", 1)[0]
    for stem in REQUIRED_METRICS:
        if stem.split("_", 1)[0] == prefix:
            return stem
    raise KeyError(f"no lesson for {name!r}; lessons: {', '.join(REQUIRED_METRICS)}")


def figures_dir(profile: str, root: Path | None = None) -> Path:
    """Where ``profile`` writes (``seeklib.course.store.figures_dir``'s rule), without creating it."""
    return store.figures_dir(profile, root, create=False)


def read_json(path: Path) -> dict[str, Any] | None:
    """The JSON object in ``path``, or ``None`` when there is no such file; bad JSON raises naming the file."""
    if not path.exists():
        return None
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not valid JSON ({exc})") from exc
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a JSON object with keys {', '.join(SIDECAR_KEYS)}")
    return data


def gif_sidecar(source: Path, filename: str) -> dict | None:
    """A GIF's provenance: its own sidecar ``NN_name.json`` beside ``NN_name.gif`` when there is one, else the
    sidecar of a figure of its lesson whose metrics name it (``"gif": "04_episode.gif"``)."""
    own = Path(source) / (Path(filename).stem + ".json")
    try:
        if own.exists():
            return read_json(own)
    except ValueError:
        return None
    for path in sorted(Path(source).glob(f"{filename.split('_', 1)[0]}_*.json")):
        try:
            meta = read_json(path) or {}
        except ValueError:
            continue
        if filename in (str(v) for v in (meta.get("metrics") or {}).values()):
            return meta
    return None
