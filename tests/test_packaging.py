"""The declared Python range is the one the project runs on (issue 15, item 6)."""

import re
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _pyproject():
    return tomllib.loads((ROOT / "pyproject.toml").read_text())


def test_the_floor_is_3_11_everywhere_it_is_stated():
    # numpy 2.4 and scipy 1.17 (constraints.txt) publish no 3.10 builds, and the loader uses tomllib
    cfg = _pyproject()
    assert cfg["project"]["requires-python"] == ">=3.11"
    assert cfg["tool"]["ruff"]["target-version"] == "py311"
    assert "Python 3.11+" in (ROOT / "README.md").read_text()
    assert "(3, 11)" in (ROOT / "Makefile").read_text()  # make refuses an older interpreter in one line


def test_the_running_interpreter_is_inside_the_declared_range():
    floor = tuple(int(x) for x in re.match(r">=(\d+)\.(\d+)", _pyproject()["project"]["requires-python"]).groups())
    assert sys.version_info[:2] >= floor
