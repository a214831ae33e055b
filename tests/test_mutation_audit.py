"""The mutation audit (``tests/mutation_audit.py``, run by hand after changing an agent) stays runnable: every
mutation's text still stands exactly once in its file, and the tests it names exist. A refactor that moves a line
the audit mutates fails here, in the suite, instead of when someone next runs the audit."""

from __future__ import annotations

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _mutations():
    spec = importlib.util.spec_from_file_location("mutation_audit", ROOT / "tests" / "mutation_audit.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.M


def test_every_mutation_applies_to_exactly_one_place_and_names_existing_tests():
    mutations = _mutations()
    assert len({m[0].split()[0] for m in mutations}) == len(mutations), "mutation ids must be unique"
    for name, path, old, new, tests in mutations:
        assert old != new, name
        assert (ROOT / path).read_text().count(old) == 1, f"{name}: its text does not stand once in {path}"
        for test in tests.split():
            assert (ROOT / test.split("::")[0]).exists(), f"{name}: no test file {test}"
