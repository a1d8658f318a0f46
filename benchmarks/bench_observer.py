"""What the sensors and the estimators cost the event simulation.

The 1.6 s start of ``problems/observer-start-stop.toml`` on the reference vehicle, simulated
with the compiled period chained by ``mapaccum``: the baseline in the same run is
``compensation_feedback`` on ideal measurements (the simulator without sensors); then the same
law on the default sensors (the measurement model inside the period), and the observer-based
``compensation_observer_feedback`` and ``lmi_feedback`` (the sensors, the chain's Kalman filter
and, for the first, the ripple estimator inside the period). Each is timed after one warm-up
call (compilation of the period function), best of ``--repeat``.

Run: ``python benchmarks/bench_observer.py [--repeat N]``.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    from hevopt.observer_strategies import LmiOptions, _build_lmi, observer_for
    from hevopt.params import load_vehicle
    from hevopt.sensors import IDEAL, SensorSet
    from hevopt.simulate import EventSpec, event_setup, run_event
    from hevopt.strategies import Strategy

    v = load_vehicle(ROOT / "problems" / "reference-vehicle.toml")
    setup = event_setup(EventSpec("start"), v, sensors=SensorSet())
    ideal = replace(setup, sensors=IDEAL)
    f = 275.1
    cf = Strategy("compensation_feedback", compensation=True, feedback_gain=f)
    cases = [
        ("compensation_feedback, ideal (baseline)", ideal, cf),
        ("compensation_feedback, sensors", setup, cf),
        ("compensation_observer_feedback, sensors", setup,
         Strategy("cof", compensation=True, feedback_gain=f, observer=observer_for(setup))),
        ("lmi_feedback, sensors", setup,
         _build_lmi(LmiOptions(ROOT / "problems" / "lmi-chain.toml", "lmi-chain.toml"), setup)),
    ]
    base = None
    for label, s, st in cases:
        t0 = time.perf_counter()
        run_event(s, st)
        first = time.perf_counter() - t0
        walls = [run_event(s, st).stats["wall_time_s"] for _ in range(args.repeat)]
        wall = min(walls)
        base = base or wall
        rtf = s.t_s.size * s.spec.control_period_s / wall
        print(f"{label:42s} {1e3 * wall:8.1f} ms  {rtf:6.1f}x real time  "
              f"{wall / base:5.2f}x the baseline  (first call with compilation {first:.2f} s)")


if __name__ == "__main__":
    main()
