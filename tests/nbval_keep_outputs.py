"""A pytest plugin for the nbval run in ``tests/test_notebooks.py``: one execution serves CI twice.

nbval executes a lesson cell by cell and keeps each cell's outputs only to compare them. This plugin puts
those outputs back into the notebook and, when every cell of a lesson passed, writes the executed copy to
``$SEEKLIB_KEEP_EXECUTED/<name>.ipynb`` (written to a temporary file, then renamed), where the book expects
the course runner's copies (``build/notebooks/<profile>/``). The smoke book is then built from it instead of
executing every lesson a second time. Without ``$SEEKLIB_KEEP_EXECUTED`` the plugin does nothing.
"""

import itertools
import os
from pathlib import Path

import nbformat
import pytest

_notebooks: dict[str, object] = {}  # nbval's file item per notebook path, in the order they ran
_failed: set[str] = set()
_counter = itertools.count(1)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    report = outcome.get_result()
    cell = getattr(item, "cell", None)
    if cell is None or report.when != "call":
        return
    key = str(item.parent.fspath)
    _notebooks[key] = item.parent
    if report.failed:
        _failed.add(key)
    outputs = getattr(item, "test_outputs", None) or []
    cell.outputs = [nbformat.from_dict(dict(o)) for o in outputs]
    cell.execution_count = next(_counter)
    for out in cell.outputs:
        if out.get("output_type") == "execute_result":
            out["execution_count"] = cell.execution_count
    # papermill --prepare-only marks every cell pending; this one has run
    cell.metadata.get("papermill", {}).update(status="completed")


def pytest_sessionfinish(session, exitstatus):
    target = os.environ.get("SEEKLIB_KEEP_EXECUTED")
    if not target:
        return
    for key, parent in _notebooks.items():
        if key in _failed:
            continue
        out = Path(target) / Path(key).name
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = out.with_suffix(".ipynb.tmp")
        nbformat.write(parent.nb, tmp)
        os.replace(tmp, out)
