"""Redraw time of the interactive tuning panel, per control (target: under 150 ms).

Baseline in the same run: the same update drawn the naive way (full layout and draw of the
whole figure, PNG by savefig, nothing cached), to show what the caching and blitting buy.
Run: ``python benchmarks/bench_widgets.py [--repeat N]``.
"""

from __future__ import annotations

import argparse
import io
import statistics
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=8)
    n = ap.parse_args().repeat
    from hevopt.widgets import TuningPanel, TuningSession

    t0 = time.perf_counter()
    ses = TuningSession.from_files(ROOT / "problems" / "reference-vehicle.toml",
                                   ROOT / "problems" / "engine-start-event.toml")
    panel = TuningPanel(ses)
    print(f"panel start-up (first layout, two event simulations): "
          f"{time.perf_counter() - t0:.2f} s")
    sweeps = {
        "f": [120.0 + 7.3 * i for i in range(n)],
        "max_overshoot": [0.03 + 0.011 * i for i in range(n)],
        "max_settling_time_s": [0.2 + 0.03 * i for i in range(n)],
        "mass_scale": [0.85 + 0.037 * i for i in range(n)],
        "k_b_scale": [0.7 + 0.07 * i for i in range(n)],
        "c_b_scale": [0.6 + 0.15 * i for i in range(n)],
    }
    print(f"{'control':22s} {'median ms':>10s} {'max ms':>8s}  target < 150 ms")
    for name, values in sweeps.items():
        start = len(panel.redraw_times_s)
        for v in values:
            panel.set(**{name: v})
        times = [1e3 * t for t in panel.redraw_times_s[start:]]
        med = statistics.median(times)
        print(f"{name:22s} {med:10.1f} {max(times):8.1f}  {'ok' if med < 150 else 'MISS'}")
    # baseline: full re-layout + draw + savefig for one f change
    fig = panel.fig
    naive = []
    for _ in range(max(3, n // 2)):
        t = time.perf_counter()
        fig.set_layout_engine("constrained")
        buf = io.BytesIO()
        fig.savefig(buf, format="png")
        fig.set_layout_engine("none")
        naive.append(1e3 * (time.perf_counter() - t))
    print(f"{'baseline: full redraw':22s} {statistics.median(naive):10.1f} {max(naive):8.1f}"
          "  (figure only, no computation)")


if __name__ == "__main__":
    main()
