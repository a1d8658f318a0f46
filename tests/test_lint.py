"""The code is ruff clean (the rules of ``pyproject.toml``), checked on every run rather than
left to whoever remembers to run it."""

from __future__ import annotations

import subprocess
import sys

from conftest import ROOT


def test_the_code_is_ruff_clean():
    out = subprocess.run([sys.executable, "-m", "ruff", "check", "--no-cache", "hevopt", "tests",
                          "benchmarks", "examples"], cwd=ROOT, capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stdout + out.stderr
