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
  it): ``problems/crank-ocp.toml``'s OCP (N = 1000, or ``--ocp-N``; both robustness terms, free
  cranking time) on vehicles drawn from the ``vehicle.*`` ranges of ``problems/fleet-ocp.toml``
  (its ``plant.*`` keys are the simulated plant's, not the OCP's), re-solved as a study's
  worker does (:class:`hevopt.ocp.warm.OCPResolver`: one parametric NLP, each vehicle from the
  solution and multipliers of its nearest anchor). The same cars in the same run three ways:
  from the nearest anchor, from the nominal alone (the resolver without anchors) and cold on the
  same NLP from the compensation strategy (the first ``--ocp-cold``, default all). Printed:
  per car its iterations (every solver run, failed warm starts included) and time, the medians
  of each way (targets: median at most 1.0 s and 12 iterations), the anchors solved and what
  they cost (once per worker, apart), and the resident memory after each re-solve over
  ``--ocp-rounds`` rounds of the cars (first, middle and last: must stay flat).

Run: ``python benchmarks/bench_study.py [--samples N] [--overhead-samples M]
[--ocp-vehicles K] [--ocp-cold C] [--ocp-N N] [--ocp-rounds R] [--ocp-anchor-keys KEYS]
[--ocp-only]``.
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


def _ocp_cars(n: int, tr_N: int | None):
    """crank-ocp.toml's OCP and transcription (``N`` replaced when given), its nominal setup,
    and ``n`` vehicles drawn from fleet-ocp.toml's ``vehicle.*`` ranges."""
    from hevopt.kinds.tuned_gain import resolve_tunings
    from hevopt.params import parse_vehicle
    from hevopt.problem import load_problem
    from hevopt.simulate import event_setup
    from hevopt.study.apply import apply_sample
    from hevopt.study.sampling import design

    base = load_problem(ROOT / "problems" / "crank-ocp.toml")
    spec = dataclasses.replace(base.spec,
                               strategy_options=resolve_tunings(base.spec.strategy_options))
    ocp, tr = spec.planned_ocp(), spec.transcription
    if tr_N is not None:
        tr = dataclasses.replace(tr, N=tr_N)
    fleet = load_problem(ROOT / "problems" / "fleet-ocp.toml").spec
    params = tuple(p for p in fleet.parameters if p.key.startswith("vehicle."))
    rows = design(params, n, fleet.sampler, fleet.seed)
    vdata = fleet.vehicle_data
    setups = [event_setup(spec.event, parse_vehicle(apply_sample({}, vdata, r)[1], "bench"))
              for r in rows]
    return ocp, tr, event_setup(spec.event, base.vehicle), setups, params


def _resolve_all(resolver, setups, rounds: int, label: str, show: bool) -> dict:
    """Every car re-solved ``rounds`` times in turn; medians of the first round, RSS after
    each re-solve."""
    times, iters, modes, rss, objs = [], [], [], [], []
    anchor_its = 0
    for r in range(rounds):
        for st in setups:
            t = time.perf_counter()
            sol, _ = resolver.solve(st)
            wall = time.perf_counter() - t
            info = sol.stats["resolve"]
            rss.append(_rss() / 2**20)
            anchor_its += info.get("anchor_iterations", 0)
            if r:
                continue
            times.append(wall - _anchor_time(info))
            iters.append(info["iterations"])
            modes.append(info["mode"])
            objs.append(sol.objective)
            if show:
                v = st.vehicle
                a = dict(info.get("anchor") or {})
                a.pop("index", None)
                frm = " from " + ", ".join(f"{k} {x:.0f}" for k, x in a.items()) if a else ""
                print(f"    {label}: {v.inertia.mass_kg:6.0f} kg, k_Ds {v.compliance.k_Ds:5.0f}:"
                      f" {modes[-1]}{frm}, {iters[-1]} iterations, {times[-1]:.2f} s, "
                      f"objective {sol.objective:.5g}", flush=True)
    return {"times": times, "iters": iters, "modes": modes, "rss": rss, "objs": objs,
            "anchor_iterations": anchor_its}


def _anchor_time(info: dict) -> float:
    return float(info.get("anchor_wall_time_s", 0.0))


def _ocp_resolves(n: int, n_cold: int, tr_N: int | None, rounds: int,
                  keys: tuple[str, ...]) -> None:
    """The warm-started OCP re-solve against cold solves (see the module)."""
    from hevopt.ocp import solve_event_ocp
    from hevopt.ocp.warm import ANCHOR_STEP, OCPResolver

    ocp, tr, nominal, setups, params = _ocp_cars(n, tr_N)
    print(f"torque OCP of crank-ocp.toml (N = {tr.N}, ripple_robust {ocp.weights.ripple_robust:g},"
          f" crank_robust {ocp.weights.crank_robust:g}) on {n} vehicles of fleet-ocp.toml's "
          f"ranges ({', '.join(p.key for p in params)})")
    t0 = time.perf_counter()
    resolver = OCPResolver.build(ocp, nominal, tr, anchor_keys=keys)
    nom = resolver.nominal
    print(f"  parametric NLP built in {resolver.nlp.build_time_s:.1f} s; nominal solved cold in "
          f"{nom.solve_time_s:.1f} s, {nom.iterations} iterations "
          f"({time.perf_counter() - t0:.1f} s in all)")
    # the same cars three ways, in this run: from the nominal alone (one anchor), from the
    # nearest anchor, and cold on the same NLP
    zero = (0,) * len(keys)
    alone = dataclasses.replace(resolver, anchor_step=0.0, anchors={zero: resolver.anchors[zero]},
                                solves=dict.fromkeys(resolver.solves, 0))
    old = _resolve_all(alone, setups, 1, "nominal only", True)
    t = time.perf_counter()
    new = _resolve_all(resolver, setups, rounds, "anchors", True)
    new_wall = time.perf_counter() - t
    anchors = sorted(resolver.anchors.values(), key=lambda a: a.index)
    print(f"  anchors (step {ANCHOR_STEP * 100:.1f} % in {', '.join(resolver.anchor_keys)}): "
          + ", ".join(f"{'/'.join(f'{x:.0f}' for x in a.values.values())} {a.mode} "
                      f"{a.iterations} it" for a in anchors)
        + f"; {new['anchor_iterations']} iterations in all, once per worker")
    cold_t, cold_it = [], []
    for st in setups[:n_cold]:
        nlp = resolver.nlp.for_setup(st)
        t = time.perf_counter()
        try:
            c = solve_event_ocp(ocp, st, tr, nlp=nlp)
        except Exception as exc:  # noqa: BLE001 - printed, the benchmark goes on
            print(f"    cold: no solution ({exc})")
            continue
        cold_t.append(time.perf_counter() - t)
        cold_it.append(c.iterations)
        print(f"    cold: {st.vehicle.inertia.mass_kg:6.0f} kg, {cold_it[-1]} iterations, "
              f"{cold_t[-1]:.2f} s, objective {c.objective:.5g}", flush=True)

    def line(name: str, r: dict) -> str:
        mt, mi = statistics.median(r["times"]), statistics.median(r["iters"])
        return (f"  {name}: median {mt:.2f} s, {mi:.1f} iterations; range "
                f"{min(r['times']):.2f}-{max(r['times']):.2f} s, {min(r['iters'])}-"
                f"{max(r['iters'])} iterations; {r['modes'].count('warm')}/{n} warm, "
                f"{r['modes'].count('cold')} cold after failed warm starts")
    print("  re-solves (targets: median <= 1.0 s and <= 12 iterations):")
    print(line("from the nearest anchor", new))
    print(line("from the nominal alone  ", old))
    if cold_t:
        ct, ci = statistics.median(cold_t), statistics.median(cold_it)
        print(f"  cold solve (same NLP, compensation strategy, {len(cold_t)} vehicles): median "
              f"{ct:.2f} s, {ci:.1f} iterations")
    anchor_s = new_wall - sum(new["times"]) if rounds == 1 else math.nan
    print(f"  anchors' cost in this run: {new['anchor_iterations']} iterations"
          + (f", {anchor_s:.1f} s" if rounds == 1 else ""))
    rss = new["rss"]
    half = len(rss) // 2
    print(f"  RSS over {len(rss)} re-solves ({rounds} rounds of {n} cars): {rss[0]:.1f} MB after "
          f"the first, {rss[half]:.1f} MB after re-solve {half + 1}, {rss[-1]:.1f} MB after the "
          f"last ({(rss[-1] - rss[half]) / max(len(rss) - 1 - half, 1) * 1024:+.0f} kB per "
          "re-solve over the second half)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=256)
    ap.add_argument("--overhead-samples", type=int, default=16)
    ap.add_argument("--ocp-vehicles", type=int, default=8)
    ap.add_argument("--ocp-cold", type=int, default=8, help="cars also solved cold")
    ap.add_argument("--ocp-N", type=int, default=None,
                    help="OCP intervals (default: crank-ocp.toml's 1000)")
    ap.add_argument("--ocp-rounds", type=int, default=1,
                    help="times every car is re-solved (memory over many re-solves)")
    ap.add_argument("--ocp-anchor-keys", default=None,
                    help="vehicle numbers the anchors span, comma-separated (default: "
                         "hevopt.ocp.warm.ANCHOR_KEYS)")
    ap.add_argument("--ocp-only", action="store_true", help="only the OCP re-solves")
    args = ap.parse_args()
    if args.ocp_vehicles > 0:
        from hevopt.ocp.warm import ANCHOR_KEYS

        keys = (tuple(args.ocp_anchor_keys.split(",")) if args.ocp_anchor_keys
                else ANCHOR_KEYS)
        _ocp_resolves(args.ocp_vehicles, min(args.ocp_cold, args.ocp_vehicles), args.ocp_N,
                      args.ocp_rounds, keys)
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
