"""The counting tools of CONTRIBUTING.md: code lines leave out blanks, comments and docstrings; D3QN's and TD3's
updates stay within issue 41's reading budgets, and the core within its 4,000 code lines."""

from __future__ import annotations

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _tool(name: str):
    spec = importlib.util.spec_from_file_location(name, ROOT / "tools" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_code_lines_leave_out_blank_comment_and_docstring_lines(tmp_path):
    src = '''"""Module docstring,
over two lines."""

# a comment
X = 1  # code with a comment counts


class A:
    """Class docstring."""

    field: int = 0
    """A field's docstring."""

    def f(self):
        """Function docstring."""
        return (1 +
                2)
'''
    path = tmp_path / "m.py"
    path.write_text(src)
    raw, code = _tool("count_lines").count(path)
    assert raw == len(src.splitlines()) == 17
    assert code == 6  # X = 1, class A:, field, def f, and the two lines of the return


def test_d3qn_update_opens_at_most_4_files_and_220_lines(capsys):
    tool = _tool("update_lines")
    assert tool.main(["d3qn"]) == 0
    last = capsys.readouterr().out.strip().splitlines()[-1]  # "<lines>  lines in <files> files: ..."
    lines, files = int(last.split()[0]), int(last.split("lines in ")[1].split()[0])
    assert files <= 4 and lines <= 220, last


def test_the_core_stays_within_4000_code_lines_and_td3_update_within_4_files_and_150_lines(capsys):
    """Issue 41's size budget: seeklib/ outside course/ and lessons/ (what a learner reads) holds <= 4,000 code
    lines, counted as CONTRIBUTING.md's command counts them; TD3's update path <= 4 files and <= 150 lines."""
    counter = _tool("count_lines")
    core = [p for p in (ROOT / "seeklib").rglob("*.py") if not {"course", "lessons"} & set(p.relative_to(ROOT).parts)]
    code = sum(counter.count(p)[1] for p in core)
    assert code <= 4000, f"the core holds {code} code lines (budget 4,000)"
    assert _tool("update_lines").main(["td3"]) == 0
    last = capsys.readouterr().out.strip().splitlines()[-1]
    lines, files = int(last.split()[0]), int(last.split("lines in ")[1].split()[0])
    assert files <= 4 and lines <= 150, last
