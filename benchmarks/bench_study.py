"""Design studies on Dask: samples a second with 1 and 2 workers, per-sample overhead, memory.

The study is ``problems/fleet-start-stop.toml`` (the start and the stop under the paper's three
strategies, over mass, half-shaft stiffness, ripple and crank error) cut to ``--samples``
(default 256) Sobol' points. Printed, never asserted:

- samples a second on a ``distributed.LocalCluster`` of 1 and of 2 single-threaded worker
  processes, in the same run (target: 2 workers at least 1.7 times one on 2 cores). The rate is
  taken from each worker's first finished sample to the last one, so the cluster's start-up
  and each worker's first compile of the simulator (a few seconds, once) are printed apart.
- hevopt's per-sample overhead against calling the simulation directly, in-process, on the
  same samples: ``run_event`` on the same plans, strategies and perturbed plants, without the
  study layer (applying the values, validating the sample's vehicle, collecting the metrics
  and the record). Target: at most 10 %.
- the resident memory of each worker over the 2-worker study (must stay flat).
- The warm-started torque-OCP re-solve across samples (``--ocp-vehicles``, default 8; 0 skips
  it): ``problems/crank-ocp.toml``'s OCP (N = 1000, both robustness terms, free cranking time)
  on vehicles drawn from the ``vehicle.*`` ranges of ``problems/fleet-ocp.toml`` (its
  ``plant.*`` keys are the simulated plant's, not the OCP's), re-solved as a study's worker
  does (:class:`hevopt.ocp.warm.OCPResolver`: one parametric NLP, each vehicle from the nominal
  solution and multipliers). Printed: the median re-solve time and iterations against cold
  solves of the first ``--ocp-cold`` vehicles (default 2) in the same run, on the same NLP
  from the compensation strategy (what a cold solve costs beyond its build), and the build of
  an NLP with one vehicle's numbers folded in (what each sample paid before: its stage
  functions compiled anew). Targets: median at most 1.0 s and 12 iterations, ten times faster
  than the cold solve. Also the resident memory over the re-solves (first against last: must
  stay flat) and the time spent outside IPOPT per re-solve (set-up, checks, the solution's
  outputs).

Run: ``python benchmarks/bench_study.py [--samples N] [--overhead-samples M]
[--ocp-vehicles K] [--ocp-cold C] [--ocp-only]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import statistics
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _problem(samples: int):
    from hevopt.problem import load_problem

    p = load_problem(ROOT / "problems" / "fleet-start-stop.toml")
    return dataclasses.replace(p, spec=dataclasses.replace(p.spec, samples=samples))


def _rss() -> int:
    import psutil

    return psutil.Process().memory_info().rss


def _cluster_run(problem, workers: int, memory: bool) -> dict:
    from hevopt.kinds.study import _task
    from hevopt.study.execute import open_executor
    from hevopt.study.run import run_sample
    from hevopt.study.sampling import design

    spec = problem.spec
    rows = design(spec.parameters, spec.samples, spec.sampler, spec.seed)
    items = [(i, (i, r)) for i, r in enumerate(rows)]
    t0 = time.perf_counter()
    task = _task(problem)
    with open_executor(workers=workers) as ex:
        t_up = time.perf_counter() - t0
        stamps: list[float] = []
        rss: list[dict] = []
        failed = 0
        for k, (_, rec) in enumerate(ex.map_unordered(run_sample, task, items)):
            stamps.append(time.perf_counter())
            failed += rec["status"] != "ok"  # a sample that missed its goal is a result too
            if memory and (k % 32 == 0 or k == len(items) - 1):
                rss.append(ex.client.run(_rss))
    warm = stamps[workers - 1]
    rate = (len(stamps) - workers) / (stamps[-1] - warm) if stamps[-1] > warm else math.nan
    return {"startup_s": t_up, "first_s": warm - t0, "rate": rate,
            "wall_s": stamps[-1] - t0, "rss": rss, "failed": failed}


def _overhead(problem, n: int) -> tuple[float, float]:
    """Seconds per sample through the study layer and calling ``run_event`` directly."""
    from hevopt.kinds.study import _task
    from hevopt.params import parse_vehicle
    from hevopt.simulate import run_event
    from hevopt.study.apply import apply_sample
    from hevopt.study.run import SampledPlant, run_sample
    from hevopt.study.sampling import design

    spec = problem.spec
    rows = design(spec.parameters, n, spec.sampler, spec.seed)
    task = _task(problem)
    ctx = task.nominal
    run_sample(task, (0, rows[0]))  # compile once
    # the same perturbed plants, built beforehand: only the simulations are timed
    plants = []
    for r in rows:
        _, vdata, pl = apply_sample(task.base_data, task.vehicle_data, r)
        plants.append(SampledPlant(label="sample", ripple_scale=pl["ripple_scale"],
                                   crank_error_rad=math.radians(pl["crank_error_deg"]),
                                   plant=parse_vehicle(vdata, "bench")))
    direct, study = [], []
    for _ in range(3):
        t0 = time.perf_counter()
        for pert in plants:
            for ev, setup in ctx.setups.items():
                for strategy in ctx.strategies[ev].values():
                    run_event(setup, strategy, pert)
        direct.append((time.perf_counter() - t0) / n)
        t0 = time.perf_counter()
        for i, r in enumerate(rows):
            run_sample(task, (i, r))
        study.append((time.perf_counter() - t0) / n)
    return min(study), min(direct)


def _ocp_resolves(n: int, n_cold: int) -> None:
    """The warm-started OCP re-solve against cold solves (see the module)."""
    from hevopt.kinds.tuned_gain import resolve_tunings
    from hevopt.ocp import build_event_nlp, solve_event_ocp
    from hevopt.ocp.warm import OCPResolver
    from hevopt.params import parse_vehicle
    from hevopt.problem import load_problem
    from hevopt.simulate import event_setup
    from hevopt.study.apply import apply_sample
    from hevopt.study.sampling import design

    base = load_problem(ROOT / "problems" / "crank-ocp.toml")
    spec = dataclasses.replace(base.spec,
                               strategy_options=resolve_tunings(base.spec.strategy_options))
    ocp, tr = spec.planned_ocp(), spec.transcription
    fleet = load_problem(ROOT / "problems" / "fleet-ocp.toml").spec
    params = tuple(p for p in fleet.parameters if p.key.startswith("vehicle."))
    rows = design(params, n, fleet.sampler, fleet.seed)
    vdata = fleet.vehicle_data
    setups = [event_setup(spec.event, parse_vehicle(apply_sample({}, vdata, r)[1], "bench"))
              for r in rows]
    print(f"torque OCP of crank-ocp.toml (N = {tr.N}, ripple_robust {ocp.weights.ripple_robust:g},"
          f" crank_robust {ocp.weights.crank_robust:g}) on {n} vehicles of fleet-ocp.toml's "
          f"ranges ({', '.join(p.key for p in params)})")
    t0 = time.perf_counter()
    resolver = OCPResolver.build(ocp, event_setup(spec.event, base.vehicle), tr)
    nom = resolver.nominal
    print(f"  parametric NLP built in {resolver.nlp.build_time_s:.1f} s; nominal solved cold in "
          f"{nom.solve_time_s:.1f} s, {nom.iterations} iterations "
          f"({time.perf_counter() - t0:.1f} s in all)")
    times, iters, outside, rss, modes = [], [], [], [], []
    for st in setups:
        t = time.perf_counter()
        sol, _ = resolver.solve(st)
        wall = time.perf_counter() - t
        times.append(wall)
        iters.append(sol.stats["resolve"]["iterations"])
        outside.append(wall - sol.solve_time_s)
        modes.append(sol.stats["resolve"]["mode"])
        rss.append(_rss() / 2**20)
        v = st.vehicle
        print(f"    {v.inertia.mass_kg:6.0f} kg, k_Ds {v.compliance.k_Ds:5.0f}: {modes[-1]}, "
              f"{iters[-1]} iterations, {wall:.2f} s, objective {sol.objective:.5g}", flush=True)
    cold_t, cold_it = [], []
    for st in setups[:n_cold]:
        nlp = resolver.nlp.for_setup(st)
        t = time.perf_counter()
        c = solve_event_ocp(ocp, st, tr, nlp=nlp)
        cold_t.append(time.perf_counter() - t)
        cold_it.append(c.iterations)
        print(f"    cold: {cold_it[-1]} iterations, {cold_t[-1]:.2f} s, objective "
              f"{c.objective:.5g}", flush=True)
    if n_cold:
        t = time.perf_counter()
        folded = build_event_nlp(ocp, setups[0], tr)
        print(f"  an NLP with vehicle 0's numbers folded in: built (stage functions compiled) in "
              f"{time.perf_counter() - t:.1f} s ({folded.build_time_s:.1f} s), once per sample "
              "before")
    med_t, med_it = statistics.median(times), statistics.median(iters)
    print(f"  warm re-solve: median {med_t:.2f} s, {med_it:.0f} iterations (targets <= 1.0 s, "
          f"<= 12); range {min(times):.2f}-{max(times):.2f} s, {min(iters)}-{max(iters)} "
          f"iterations; {modes.count('warm')}/{n} warm, {modes.count('cold')} cold after a "
          "failed warm start")
    if n_cold:
        ct, ci = statistics.median(cold_t), statistics.median(cold_it)
        print(f"  cold solve (same NLP, compensation strategy, {n_cold} vehicles): median "
              f"{ct:.2f} s, {ci:.0f} iterations; warm is {ct / med_t:.1f}x faster, "
              f"{ci / med_it:.1f}x fewer iterations (target >= 10x)")
    print(f"  outside IPOPT per re-solve: median {statistics.median(outside) * 1e3:.0f} ms "
          f"({statistics.median(outside) / med_t * 100:.1f} % of the re-solve)")
    print(f"  RSS over the re-solves: {rss[0]:.0f} MB after the first, {rss[-1]:.0f} MB after "
          f"the last ({(rss[-1] - rss[0]) / max(len(rss) - 1, 1):+.2f} MB per re-solve)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=256)
    ap.add_argument("--overhead-samples", type=int, default=16)
    ap.add_argument("--ocp-vehicles", type=int, default=8)
    ap.add_argument("--ocp-cold", type=int, default=2)
    ap.add_argument("--ocp-only", action="store_true", help="only the OCP re-solves")
    args = ap.parse_args()
    if args.ocp_vehicles > 0:
        _ocp_resolves(args.ocp_vehicles, min(args.ocp_cold, args.ocp_vehicles))
    if args.ocp_only:
        return
    problem = _problem(args.samples)
    print(f"study: fleet-start-stop.toml cut to {args.samples} Sobol' samples "
          f"(start and stop x 3 strategies = 6 simulations a sample)")
    study_s, direct_s = _overhead(problem, args.overhead_samples)
    print(f"per sample, in-process ({args.overhead_samples} samples, best of 3): study layer "
          f"{study_s * 1e3:.0f} ms, run_event directly {direct_s * 1e3:.0f} ms; overhead "
          f"{(study_s / direct_s - 1) * 100:+.1f} % (target <= 10 %)")
    runs = {}
    for w in (1, 2):
        r = _cluster_run(problem, w, memory=w == 2)
        runs[w] = r
        print(f"{w} worker{'s' if w > 1 else ''}: {r['rate']:.2f} samples/s after warm-up "
              f"(cluster start {r['startup_s']:.1f} s, first sample of every worker after "
              f"{r['first_s']:.1f} s, {args.samples} samples in {r['wall_s']:.1f} s, {r['failed']} failed)")
    print(f"speed-up of 2 workers over 1: {runs[2]['rate'] / runs[1]['rate']:.2f}x "
          "(target >= 1.7x on 2 cores)")
    rss = runs[2]["rss"]
    if rss:
        for addr in rss[0]:
            mb = [snap[addr] / 2**20 for snap in rss if addr in snap]
            growth = (mb[-1] - mb[1]) / max(len(mb) - 2, 1) if len(mb) > 2 else 0.0
            print(f"worker {addr}: RSS {mb[0]:.0f} MB at the start, {statistics.median(mb):.0f} "
                  f"MB median, {mb[-1]:.0f} MB at the end ({growth:+.2f} MB per 32 samples "
                  "after the first)")


if __name__ == "__main__":
    main()
