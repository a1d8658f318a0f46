"""Redraw time of the interactive tuning panel and of the estimator panel, per control
(target: under 150 ms).

Baseline in the same run: the same update drawn the naive way (full layout and draw of the
whole figure, PNG by savefig, nothing cached), to show what the caching and blitting buy; and
for the estimator panel, what its live data would cost done the plain way (the margins by
loops.py on each move, the estimate by the sample-by-sample recursion).
Run: ``python benchmarks/bench_widgets.py [--repeat N]``.
"""

from __future__ import annotations

import argparse
import io
import statistics
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]


def _sweep(panel: Any, sweeps: dict[str, list[float]]) -> None:
    print(f"{'control':22s} {'median ms':>10s} {'max ms':>8s}  target < 150 ms")
    for name, values in sweeps.items():
        start = len(panel.redraw_times_s)
        for v in values:
            panel.set(**{name: v})
        times = [1e3 * t for t in panel.redraw_times_s[start:]]
        med = statistics.median(times)
        print(f"{name:22s} {med:10.1f} {max(times):8.1f}  {'ok' if med < 150 else 'MISS'}")


def tuning_panel(n: int) -> None:
    from hevopt.widgets import TuningPanel, TuningSession

    t0 = time.perf_counter()
    ses = TuningSession.from_files(ROOT / "problems" / "reference-vehicle.toml",
                                   ROOT / "problems" / "engine-start-event.toml")
    panel = TuningPanel(ses)
    print(f"panel start-up (first layout, two event simulations): "
          f"{time.perf_counter() - t0:.2f} s")
    _sweep(panel, {
        "f": [120.0 + 7.3 * i for i in range(n)],
        "max_overshoot": [0.03 + 0.011 * i for i in range(n)],
        "max_settling_time_s": [0.2 + 0.03 * i for i in range(n)],
        "mass_scale": [0.85 + 0.037 * i for i in range(n)],
        "k_b_scale": [0.7 + 0.07 * i for i in range(n)],
        "c_b_scale": [0.6 + 0.15 * i for i in range(n)],
    })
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


def estimator_panel(n: int) -> None:
    """The estimator panel: each control swept over ``n`` values, new each time (no cache
    hit), then the plain way's costs for comparison."""
    import numpy as np

    from hevopt.estimation.chain import run_chain_estimator
    from hevopt.estimation.loops import observer_loop_margins, relative_speed_gain
    from hevopt.widgets_estimator import EstimatorPanel, EstimatorSession

    t0 = time.perf_counter()
    ses = EstimatorSession(ROOT / "problems" / "observer-design.toml")
    panel = EstimatorPanel(ses)
    print(f"\nestimator panel start-up (first layout, one event simulation): "
          f"{time.perf_counter() - t0:.2f} s")
    sweeps = {
        "f": [120.0 + 7.3 * i for i in range(n)],
        "resolver_noise_rad": [1e-4 * 1.4**i for i in range(n)],
        "resolver_bits": [10 + i % 6 for i in range(n)],
        "tracking_bandwidth_hz": [100.0 + 20.0 * i for i in range(n)],
        "edge_timer_s": [2e-6 * 1.5**i for i in range(n)],
        "wheel_teeth": [30 + 6 * i for i in range(n)],
        "engine_torque_nm": [0.5 * 1.4**i for i in range(n)],
        "motor_torque_nm": [0.1 * 1.5**i for i in range(n)],
        "shaft_speed_rad_s": [5e-4 * 1.5**i for i in range(n)],
    }
    _sweep(panel, sweeps)
    print("the same without the estimate on the start (its checkbox off), new values:")
    panel.live_trace.value = False
    _sweep(panel, {k: [x * 1.07 if isinstance(x, float) else x + 1 for x in v]
                   for k, v in sweeps.items() if k != "f"})
    panel.live_trace.value = True
    est = ses.design_for(panel.state)
    t = time.perf_counter()
    observer_loop_margins(ses.vehicle, est, relative_speed_gain(ses.vehicle, panel.state.f))
    print(f"{'baseline: loops.py margins':26s} {1e3 * (time.perf_counter() - t):8.1f} ms"
          "  (the margins button, not on a slider)")
    setup, _ = ses.plant_run()
    u, y = ses.readings(panel.state.sensors(ses.base_sensors))
    t = time.perf_counter()
    run_chain_estimator(est, np.concatenate([setup.x0, [0.0]]), u, y)
    print(f"{'baseline: sample recursion':26s} {1e3 * (time.perf_counter() - t):8.1f} ms"
          "  (the panel filters in modal coordinates instead)")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=8)
    n = ap.parse_args().repeat
    tuning_panel(n)
    estimator_panel(n)


if __name__ == "__main__":
    main()
