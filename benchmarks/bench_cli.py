"""Start-up time of ``hevopt --help`` and end-to-end time of ``paper-two-mass.toml``.

Targets (issue 2): start-up under 0.5 s, the analysis under 2 s. Baselines measured in the same
run: a bare interpreter, and the eager import of python-control, cvxpy and matplotlib that the
CLI avoids. Run: ``python benchmarks/bench_cli.py [--repeat N]``.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _time(cmd: list[str], repeat: int) -> tuple[float, float]:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, capture_output=True, cwd=ROOT)
        times.append(time.perf_counter() - t0)
    return statistics.median(times), min(times)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=7)
    n = ap.parse_args().repeat
    py = sys.executable
    with tempfile.TemporaryDirectory() as tmp:
        rows = [
            ("python -c pass (interpreter baseline)", [py, "-c", "pass"], None),
            ("eager import control+cvxpy+matplotlib.pyplot (baseline)",
             [py, "-c", "import control, cvxpy, matplotlib.pyplot"], None),
            ("hevopt --help", [py, "-m", "hevopt.cli", "--help"], 0.5),
            ("hevopt solve problems/paper-two-mass.toml",
             [py, "-m", "hevopt.cli", "solve", "problems/paper-two-mass.toml", "--out",
              f"{tmp}/out", "--quiet"], 2.0),
        ]
        print(f"{'command':60s} {'median s':>9s} {'min s':>8s} {'target':>8s}")
        for name, cmd, target in rows:
            med, best = _time(cmd, n)
            flag = "" if target is None else (f"< {target:g}" + (" ok" if med < target else " MISS"))
            print(f"{name:60s} {med:9.3f} {best:8.3f} {flag:>8s}")


if __name__ == "__main__":
    main()
