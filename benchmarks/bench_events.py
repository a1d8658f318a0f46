"""Real-time factor of the start event, and the same closed loop through scipy's solve_ivp.

Target (issue 4): a 1.5 s start event in under 75 ms, i.e. 20x real time. The event is the
start of ``problems/paper-start-stop.toml`` (uncontrolled and compensation + feedback) with no
pre-roll, 1500 controller periods of 1 ms, each integrated by the compiled CasADi simulator
(RK4, ``substeps`` per period, chained with ``mapaccum``). Baseline in the same run: the same
plant right-hand side (:func:`hevopt.plant.event_plant`) and the same controller
(:func:`hevopt.simulate.event_controller`), sampled at 1 kHz with zero-order hold and one period
of delay, integrated period by period with ``scipy.integrate.solve_ivp`` (RK45 and LSODA). The
largest difference of a_x between the two is printed as an accuracy check.

Run: ``python benchmarks/bench_events.py [--repeat N]``.
"""

from __future__ import annotations

import argparse
import statistics
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _solve_ivp_run(setup, strategy, method: str) -> tuple[np.ndarray, float]:
    from scipy.integrate import solve_ivp

    from hevopt.plant import PLANT_OUTPUTS, event_plant, plant_param_vector
    from hevopt.simulate import controller_param_vector, event_controller

    spec, v = setup.spec, setup.vehicle
    plant = event_plant(v.engine.cylinders)
    ctrl = event_controller(v.engine.cylinders)
    p = plant_param_vector(v)
    cp = controller_param_vector(v, spec, strategy)
    Ts = spec.control_period_s
    x = setup.x0.copy()
    u = x[-2:].copy()
    integ = 0.0
    ia = PLANT_OUTPUTS.index("a_x")
    a = np.empty(setup.t_s.size)
    t0 = time.perf_counter()
    for k, tk in enumerate(setup.t_s):
        w = np.array([setup.fired[k], setup.T_road_nm])
        y = np.array(plant(x, u, w, p)[1]).ravel()
        a[k] = y[ia]
        sched = [setup.w_ref_rad_s[k], setup.alpha_ref_rad_s2[k], setup.fired[k],
                 setup.T_L_nm, 0.0, 0.0]
        u_new, integ_new, _ = ctrl(y, u, integ, sched, cp)

        def rhs(_t, xx, u=u, w=w):
            return np.array(plant(xx, u, w, p)[0]).ravel()

        sol = solve_ivp(rhs, (tk, tk + Ts), x, method=method, rtol=1e-8, atol=1e-10)
        if not sol.success:
            raise RuntimeError(sol.message)
        x = sol.y[:, -1]
        u = np.array(u_new).ravel()
        integ = float(integ_new)
    return a, time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=7)
    repeat = ap.parse_args().repeat
    from hevopt.problem import load_problem
    from hevopt.simulate import event_setup, event_simulator, run_event, simulate_arrays
    from hevopt.strategies import Strategy

    problem = load_problem(ROOT / "problems" / "paper-start-stop.toml")
    spec = replace(problem.spec.events["start"], pre_time_s=0.0, duration_s=1.5)
    setup = event_setup(spec, problem.vehicle)
    event_s = spec.samples * spec.control_period_s
    strategies = [Strategy("uncontrolled"),
                  Strategy("compensation_feedback", compensation=True, feedback_gain=150.0)]
    t0 = time.perf_counter()
    event_simulator(spec.samples, problem.vehicle.engine.cylinders, spec.substeps,
                    spec.delay_periods)
    build = time.perf_counter() - t0
    print(f"start event: {event_s:.2f} s, {spec.samples} periods of "
          f"{spec.control_period_s * 1e3:g} ms, RK4 x {spec.substeps} per period; "
          f"building the simulator once: {build * 1e3:.0f} ms")
    print(f"{'run':52s} {'median ms':>9s} {'min ms':>8s} {'x real time':>11s} {'target':>10s}")
    ours = {}
    for st in strategies:
        simulate_arrays(setup, st)  # warm
        times = [simulate_arrays(setup, st)[2]["wall_time_s"] for _ in range(repeat)]
        med = statistics.median(times)
        ok = "ok" if med < 0.075 else "MISS"
        print(f"{'hevopt (CasADi mapaccum) ' + st.name:52s} {med * 1e3:9.1f} "
              f"{min(times) * 1e3:8.1f} {event_s / med:11.1f} {'< 75 ms ' + ok:>10s}")
        ours[st.name] = (med, run_event(setup, st).signals["a_x"])
    for method in ("RK45", "LSODA"):
        for st in strategies:
            a, wall = _solve_ivp_run(setup, st, method)
            med, a_ours = ours[st.name]
            diff = float(np.max(np.abs(a - a_ours)))
            print(f"{'scipy solve_ivp ' + method + ' (same rhs) ' + st.name:52s} "
                  f"{wall * 1e3:9.1f} {'':8s} {event_s / wall:11.1f}   "
                  f"{wall / med:.0f}x slower; max |a_x diff| {diff:.1e} m/s^2")


if __name__ == "__main__":
    main()
