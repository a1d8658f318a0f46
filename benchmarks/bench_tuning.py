"""Timings of the gain tuning: scalar f, two-mass LMI, robust LMI on the chain (8 vertices).

Run: ``python benchmarks/bench_tuning.py [--repeat N]``. Prints figures; asserts nothing.
Targets from the issue (after imports): scalar tuning < 50 ms, two-mass LMI < 100 ms, robust
chain LMI with 8 vertices < 2 s. Each line has a baseline measured in the same run:

* scalar: a naive brute-force root locus (numpy eigenvalues on a grid of f), its accuracy too;
* LMIs: formulating and compiling the cvxpy problem at every call (what a straightforward
  cvxpy script does), against the cached DPP template hevopt re-fills with new parameters.

"Cold" is the first call in the process (builds the CasADi/IPOPT solver or compiles the cvxpy
problem); "warm" is the median of the repeats. The machine is shared: expect noise.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def timed(fn: Callable[[], Any], repeat: int) -> tuple[float, float, Any]:
    """(cold s, warm median s, last result)."""
    t = time.perf_counter()
    out = fn()
    cold = time.perf_counter() - t
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return cold, statistics.median(times), out


def line(name: str, cold: float, warm: float, target: float | None, extra: str = "") -> None:
    tgt = f"target < {target * 1e3:.0f} ms: {'met' if warm < target else 'MISSED'}" \
        if target is not None else ""
    print(f"{name:<52} cold {cold * 1e3:9.1f} ms   warm {warm * 1e3:9.2f} ms   {tgt} {extra}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=10)
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    import numpy as np

    from hevopt.lmi import _TEMPLATES, chain_relative, regional_state_feedback, two_mass_relative
    from hevopt.params import TwoMassParams, load_vehicle
    from hevopt.tuning import Requirements, feasible_interval, regions_met, tune_gain

    import_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    import cvxpy  # noqa: F401  (its import is paid once, by the first LMI)

    cvx_import_s = time.perf_counter() - t0
    print(f"imports: hevopt tuning/lmi {import_s * 1e3:.0f} ms, cvxpy {cvx_import_s * 1e3:.0f} ms"
          f" (not in the timings below); repeats {args.repeat}")
    v = load_vehicle(ROOT / "problems" / "reference-vehicle.toml")
    tm = TwoMassParams.from_vehicle(v)
    req = Requirements(max_overshoot=0.05, max_settling_time_s=0.25)

    # --- scalar tuning --------------------------------------------------------------------
    cold, warm, g = timed(lambda: tune_gain(tm, req, "min-gain"), args.repeat)
    line("scalar f, min-gain (IPOPT + polish + exact check)", cold, warm, 0.050,
         f"f = {g.f:.6f}, agreement {g.agreement:.1e}")
    for obj in ("max-margin", "min-peak"):
        c, w, g2 = timed(lambda obj=obj: tune_gain(tm, req, obj), max(2, args.repeat // 5))
        line(f"scalar f, {obj}", c, w, None, f"f = {g2.f:.6f}, agreement {g2.agreement:.1e}")
    c, w, iv = timed(lambda: feasible_interval([("n", tm)], req), args.repeat)
    line("  exact interval alone (closed form from CasADi)", c, w, None,
         f"[{iv.f_min:.6f}, {iv.f_max:.6f}]")
    rm = two_mass_relative(tm)
    regions = req.regions()

    def brute(n: int = 20001) -> float:
        fs = np.linspace(0.0, 2000.0, n)
        for f in fs:
            if regions_met(np.linalg.eigvals(rm.closed_loop_f(float(f))), regions):
                return float(f)
        return float("nan")

    c, w, fb = timed(brute, max(1, args.repeat // 5))
    line("  baseline: brute-force locus, 20001 f values", c, w, None,
         f"f = {fb:.6f}, error {abs(fb - g.f) / g.f:.1e} (grid step 0.1)")

    # --- two-mass LMI ---------------------------------------------------------------------
    req2 = Requirements(0.05, 0.25, max_natural_hz=15.0)
    cold, warm, r2 = timed(lambda: regional_state_feedback([rm], req2.regions()), args.repeat)
    line("two-mass LMI (half-plane, sector, disk)", cold, warm, 0.100,
         f"||K W|| = {r2.gain_norm:.2f}, Clarabel {r2.stats['solver_time_s'] * 1e3:.1f} ms")

    def naive2() -> Any:
        _TEMPLATES.clear()
        return regional_state_feedback([rm], req2.regions())

    c, w, _ = timed(naive2, max(2, args.repeat // 2))
    line("  baseline: formulate + compile cvxpy every call", c, w, None)

    # --- robust LMI on the chain, 8 vertices ----------------------------------------------
    corners = [v.with_changes(mass_kg=m, k_Ds=v.compliance.k_Ds * a, k_Ti=v.compliance.k_Ti * b)
               for m in (1400.0, 1900.0) for a in (0.8, 1.2) for b in (0.8, 1.2)]
    reqc = Requirements(0.15, 0.4, max_natural_hz=50.0)
    t = time.perf_counter()
    models = [chain_relative(x) for x in corners]
    build_s = time.perf_counter() - t
    rep = max(2, args.repeat // 3)
    W = chain_relative(v).weights  # the nominal vehicle's gain-norm weights
    cold, warm, rc = timed(lambda: regional_state_feedback(models, reqc.regions(), weights=W),
                           rep)
    line("robust chain LMI, 8 vertices (6 states, 2 inputs)", cold, warm, 2.0,
         f"||K W|| = {rc.gain_norm:.1f}, Clarabel {rc.stats['solver_time_s'] * 1e3:.0f} ms, "
         f"{rc.stats.get('iterations')} it; models {build_s * 1e3:.1f} ms")

    def naivec() -> Any:
        _TEMPLATES.clear()
        return regional_state_feedback(models, reqc.regions(), weights=W)

    c, w, _ = timed(naivec, 2)
    line("  baseline: formulate + compile cvxpy every call", c, w, None)
    nominal = [models[0]]
    c, w, rn = timed(lambda: regional_state_feedback(nominal, reqc.regions(), weights=W), rep)
    ok = all(regions_met(np.linalg.eigvals(m.A + m.B @ rn.K), reqc.regions()) for m in models)
    line("  baseline: nominal-only LMI (1 vertex)", c, w, None,
         f"holds at all 8 vertices: {ok}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
