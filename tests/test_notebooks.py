"""Every notebook runs top to bottom in the ``smoke`` profile, through papermill and nbval (DESIGN.md).

papermill ``--prepare-only`` injects ``profile = "smoke"`` into a copy under ``build/nbval/``, then
``pytest --nbval-lax`` executes that copy cell by cell (outputs are not compared, only errors fail).
"""

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
NOTEBOOKS = sorted((ROOT / "notebooks").glob("[0-9][0-9]_*.ipynb"))


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_runs_in_smoke(path, tmp_path):
    prepared = ROOT / "build" / "nbval" / path.name
    prepared.parent.mkdir(parents=True, exist_ok=True)
    env = {**os.environ, "SEEKLIB_PROFILE": "smoke", "MPLBACKEND": "Agg", "OMP_NUM_THREADS": "1"}
    subprocess.run(
        [sys.executable, "-m", "papermill", "--prepare-only", "-p", "profile", "smoke", str(path), str(prepared)],
        check=True,
        capture_output=True,
        env=env,
        cwd=ROOT / "notebooks",
    )
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "pytest",
            "-q",
            "-p",
            "no:cacheprovider",
            "--nbval-lax",
            "--nbval-cell-timeout=300",
            str(prepared),
        ],
        capture_output=True,
        text=True,
        env=env,
        cwd=ROOT / "notebooks",
        timeout=900,
    )
    assert out.returncode == 0, out.stdout[-4000:] + out.stderr[-2000:]


def test_report_builds_from_the_smoke_results():
    """The rest of the course pipeline in smoke: the report renders from what the notebooks above wrote."""
    out = subprocess.run(
        [sys.executable, "-m", "seeklib.report", "build", "--profile", "smoke"],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=300,
    )
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    assert (ROOT / "build" / "report" / "index.html").exists()
