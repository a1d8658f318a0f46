"""Speed of the torque OCP (issue 5), printed, never asserted.

Run: ``python benchmarks/bench_ocp.py [--repeats 5] [--quick] [--json out.json]``

1. The reference cranking OCP (``problems/crank-ocp.toml`` with the cranking time given,
   0.5 s, so every solve is the same problem, and without its robustness terms, the
   nominal objective the issue's figures refer to) at 1 ms intervals, N = 1000: NLP build time
   (transcription, stage derivatives, solver set-up; with the compiled stage functions from
   the on-disk cache, and once more compiled from scratch into an empty cache) and the
   median solve time over ``--repeats`` solves from the same warm start. IPOPT and fatrop;
   the stage derivatives lifted (hevopt's) against CasADi's AD straight through the engine
   torque (the baseline, same run); once more with the file's robustness terms.
2. The same NLP written as a user first writes it: CasADi ``Opti`` (MX), a loop over the
   intervals calling the same stage expressions, default options; its build and solve time
   and hevopt's speed-up.
3. Solve time for N = 250, 500, 1000, 2000, 4000 over the same 1 s horizon, and the growth
   exponent fitted to ``t = c N^p`` (least squares in log-log, over the N that converged); the
   repeats go round the Ns, so that the machine's load drifting weighs on every N alike.
4. The same with the file's robustness terms in the objective (``ripple_robust``,
   ``crank_robust``).

The machine has 2 cores shared with other work: timings are noisy; medians help. MUMPS's
OpenBLAS runs on one thread unless ``OPENBLAS_NUM_THREADS`` / ``OMP_NUM_THREADS`` say otherwise
(``blas_threads`` in the JSON).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import casadi as ca
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from hevopt.ocp import (  # noqa: E402
    TorqueOCP,
    Transcription,
    build_event_nlp,
    solve_event_ocp,
)
from hevopt.problem import load_problem  # noqa: E402
from hevopt.simulate import event_setup  # noqa: E402

T_CRANK = 0.5


def reference(N: int = 1000, solver: str = "ipopt", robust: bool = False):
    problem = load_problem(ROOT / "problems" / "crank-ocp.toml")
    spec = problem.spec
    setup = event_setup(spec.event, problem.vehicle)
    ocp = replace(spec.planned_ocp(), crank_time_s=(T_CRANK, T_CRANK))
    if not robust:
        ocp = replace(ocp, weights=replace(ocp.weights, ripple_robust=0.0, crank_robust=0.0),
                      feedback_gain=None)
    tr = replace(spec.transcription, N=N, solver=solver)
    return ocp, setup, tr


def timed_solves(ocp: TorqueOCP, setup, tr: Transcription, repeats: int, *,
                 lifted: bool = True) -> dict:
    t0 = time.perf_counter()
    nlp = build_event_nlp(ocp, setup, tr, lifted=lifted)
    build = time.perf_counter() - t0
    times, its, status, obj = [], [], [], []
    for _ in range(repeats):
        try:
            s = solve_event_ocp(ocp, setup, tr, nlp=nlp)
            times.append(s.stats["first_solve"]["solve_time_s"])
            its.append(s.iterations)
            status.append(s.status)
            obj.append(s.objective)
        except Exception as exc:  # noqa: BLE001 - a failed solve is a result here
            status.append(f"failed: {getattr(exc, 'solver_status', exc)}")
            break
    st = nlp.solver.stats()
    per_call = {k[len("t_wall_"):]: st[k] / st["n_call_" + k[len("t_wall_"):]]
                for k in st if k.startswith("t_wall_nlp") and st.get("n_call_" + k[7:])}
    # where an iteration's time goes (the last solve): the NLP's function evaluations, and the
    # rest (KKT factorisations and solves, the solver's own work)
    n_it = max(int(st.get("iter_count", 0)), 1)
    evals = sum(st[k] for k in st if k.startswith("t_wall_nlp"))
    budget = {"evaluations_s": evals / n_it,
              "rest_s": (times[-1] - evals) / n_it if times else None}
    if "fatrop" in st:  # fatrop's own split: search directions (its Riccati KKT solves)
        budget["fatrop_search_direction_s"] = st["fatrop"]["compute_sd_time"] / n_it
    return {"N": nlp.N, "solver": tr.solver, "build_time_s": build, "lifted": lifted,
            "eval_time_per_call_s": per_call, "per_iteration_s": budget,
            "jit": nlp._stage_nlp.jit_info, "blas_threads": nlp.blas_threads,
            "solve_times_s": times,
            "median_solve_s": statistics.median(times) if times else None,
            "iterations": its, "status": status, "objective": obj}


def _instructions(ocp: TorqueOCP, setup, tr: Transcription, lifted: bool) -> dict:
    """Operations of the (uncompiled) stage functions: what one interval costs."""
    snlp = build_event_nlp(ocp, setup, replace(tr, jit=False), lifted=lifted)._stage_nlp
    return {n: getattr(snlp, n).n_instructions() for n in ("f_eval", "f_grad", "f_jac",
                                                            "f_hess")}


def _reference_start(nlp, setup) -> tuple[dict, np.ndarray, np.ndarray, dict]:
    """Grid, NLP parameters, warm start and bounds of the reference (cranking time 0.5 s
    given), exactly as hevopt's solve makes them (the compensation strategy's trajectory)."""
    from hevopt.ocp.solve import _warm_start  # noqa: PLC0415
    from hevopt.ocp.transcription import _interp_rows  # noqa: PLC0415

    grid = nlp.grid(T_CRANK, False)
    pg = nlp.global_params()
    xs, t_sim, u_sim = _warm_start(nlp, T_CRANK)
    t = nlp.node_times(grid, T_CRANK)
    U0 = _interp_rows(t[:-1], t_sim[:-1], u_sim)
    X0 = nlp.to_ocp_state(_interp_rows(t, t_sim, xs), np.vstack([setup.x0[-2:], U0]), T_CRANK)
    x0o = nlp.to_ocp_state(setup.x0, setup.x0[-2:], T_CRANK)
    X0[0, :13] = x0o[:13]
    b = nlp.bounds(grid, (T_CRANK, T_CRANK), x0o, setup.x0[-2:], None)
    return grid, pg, nlp.pack(X0, U0), b


def hpipm_step(ocp: TorqueOCP, setup, tr: Transcription, iterations: int = 30) -> dict:
    """A Riccati-based QP solver's interior-point iteration on the reference's KKT structure,
    for scale: HPIPM (CasADi's ``conic``) on the QP at the warm start (Gauss-Newton Hessian,
    exact constraint Jacobian, the NLP's bounds; equal bounds widened by 1e-6, the repeated
    T_c and u_prev bounds left to the dynamics), a fixed number of its iterations timed."""
    from hevopt.ocp import OCP_STATES  # noqa: PLC0415

    nlp = build_event_nlp(ocp, setup, replace(tr, hessian="gauss-newton"))
    grid, pg, v0, b = _reference_start(nlp, setup)
    p = np.concatenate([pg, grid["Q"].T.ravel()])
    S = nlp.solver
    _, gf = S.get_function("nlp_grad_f")(v0, p)
    gv, J = S.get_function("nlp_jac_g")(v0, p)
    Hu = S.get_function("nlp_hess_l")(v0, p, 1.0, np.zeros(b["lbg"].size))
    H = Hu + Hu.T - ca.diag(ca.diag(Hu))
    N, nx, nv, nc = nlp.N, nlp.nx, nlp.nv, nlp._stage_nlp.nc
    lbx, ubx = b["lbx"] - v0, b["ubx"] - v0
    for n in ("T_c", "u1_prev", "u2_prev"):
        idx = np.arange(1, N + 1) * (nx + nv) + OCP_STATES.index(n)
        lbx[idx], ubx[idx] = -np.inf, np.inf
    eq = ubx - lbx < 1e-9
    lbx[eq] -= 1e-6
    ubx[eq] += 1e-6
    gv = np.array(gv).ravel()
    opts = {"N": N, "nx": [nx] * (N + 1), "nu": [nv] * N + [0], "ng": [nc] * N + [0],
            "error_on_fail": False, "print_problem": False, "print_time": False,
            "hpipm": {"iter_max": iterations}}
    t0 = time.perf_counter()
    qp = ca.conic("qp", "hpipm", {"h": H.sparsity(), "a": J.sparsity()}, opts)
    setup_s = time.perf_counter() - t0
    walls = []
    for _ in range(3):
        t0 = time.perf_counter()
        qp(h=H, g=gf, a=J, lbx=lbx, ubx=ubx, lba=b["lbg"] - gv, uba=b["ubg"] - gv)
        walls.append(time.perf_counter() - t0)
    its = int(qp.stats().get("iter_count", iterations)) or iterations
    return {"setup_s": setup_s, "iterations": its, "wall_s": statistics.median(walls),
            "per_iteration_s": statistics.median(walls) / its,
            "status": str(qp.stats().get("return_status"))}


def opti_baseline(ocp: TorqueOCP, setup, tr: Transcription) -> dict:
    """The same NLP in CasADi Opti (MX), a loop over intervals, default options."""
    nlp = build_event_nlp(ocp, setup, replace(tr, jit=False))
    N, nx, nv = nlp.N, nlp.nx, nlp.nv
    # bounds and warm start exactly as hevopt uses them
    grid, pg, v0, b = _reference_start(nlp, setup)
    t0 = time.perf_counter()
    opti = ca.Opti()
    Z = opti.variable(nx + nv, N)
    XN = opti.variable(nx)
    P = opti.parameter(pg.size)
    J = 0
    for k in range(N):
        xn, c, l, _ = nlp._stage(Z[:, k], P, ca.DM(grid["Q"][:, k]), nlp.plant.engine)
        nxt = Z[:nx, k + 1] if k + 1 < N else XN
        opti.subject_to(nxt == xn)
        lo = b["lbg"][k * (nx + 6) + nx: (k + 1) * (nx + 6)]
        hi = b["ubg"][k * (nx + 6) + nx: (k + 1) * (nx + 6)]
        opti.subject_to(opti.bounded(lo, c, hi))
        J = J + l
    V = ca.vertcat(ca.vec(Z), XN)
    lbx, ubx = b["lbx"], b["ubx"]
    fin = np.isfinite(lbx) | np.isfinite(ubx)
    idx = np.nonzero(fin)[0].tolist()
    opti.subject_to(opti.bounded(lbx[idx], V[idx], ubx[idx]))
    opti.minimize(J)
    opti.set_value(P, pg)
    opti.set_initial(V, v0)
    opti.solver("ipopt", {}, {"print_level": 0, "sb": "yes"})
    build = time.perf_counter() - t0
    t1 = time.perf_counter()
    try:
        sol = opti.solve()
        status = sol.stats()["return_status"]
        obj = float(sol.value(J))
        its = sol.stats()["iter_count"]
    except RuntimeError:
        status = opti.stats()["return_status"]
        obj = float(opti.debug.value(J))
        its = opti.stats()["iter_count"]
    solve = time.perf_counter() - t1
    return {"build_time_s": build, "solve_time_s": solve, "status": status, "objective": obj,
            "iterations": its}


def growth(Ns: list[int], repeats: int, robust: bool = False) -> dict:
    """Solve time against N. The repeats go round the Ns (N = 250, 500, ..., then again), so
    that a change of the machine's load over the minutes of the run weighs on every N alike
    instead of on the last ones."""
    built = []
    for N in Ns:
        ocp, setup, tr = reference(N, robust=robust)
        t0 = time.perf_counter()
        nlp = build_event_nlp(ocp, setup, tr)
        built.append((ocp, setup, tr, nlp, time.perf_counter() - t0))
    rows = [{"N": N, "build_time_s": b[4], "solve_times_s": [], "iterations": [],
             "status": [], "objective": []} for N, b in zip(Ns, built, strict=True)]
    for _ in range(repeats):
        for (ocp, setup, tr, nlp, _b), r in zip(built, rows, strict=True):
            if r["status"] and r["status"][-1].startswith("failed"):
                continue
            try:
                s = solve_event_ocp(ocp, setup, tr, nlp=nlp)
                r["solve_times_s"].append(s.stats["first_solve"]["solve_time_s"])
                r["iterations"].append(s.iterations)
                r["status"].append(s.status)
                r["objective"].append(s.objective)
            except Exception as exc:  # noqa: BLE001 - a failed solve is a result here
                r["status"].append(f"failed: {getattr(exc, 'solver_status', exc)}")
    for r in rows:
        r["median_solve_s"] = statistics.median(r["solve_times_s"]) if r["solve_times_s"] \
            else None
        print(f"  N = {r['N']:5d}: build {r['build_time_s']:.2f} s, median solve "
              f"{_f(r['median_solve_s'])} s, iterations {r['iterations']}, {r['status'][-1]}",
              flush=True)
    ok = [(r["N"], r["median_solve_s"]) for r in rows if r["median_solve_s"]]
    p = None
    if len(ok) >= 2:
        x = np.log([n for n, _ in ok])
        y = np.log([t for _, t in ok])
        p = float(np.polyfit(x, y, 1)[0])
    per_it = [(r["N"], r["median_solve_s"] / statistics.median(r["iterations"]))
              for r in rows if r["median_solve_s"] and r["iterations"]]
    p_it = None
    if len(per_it) >= 2:
        p_it = float(np.polyfit(np.log([a for a, _ in per_it]), np.log([b for _, b in per_it]),
                                1)[0])
    return {"rows": rows, "exponent": p, "exponent_per_iteration": p_it,
            "converged": [r["N"] for r in rows if r["median_solve_s"]]}


def _f(x: float | None) -> str:
    return "-" if x is None else f"{x:.3f}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--quick", action="store_true", help="skip N = 4000 and the Opti run")
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--opti-timeout", type=float, default=900.0,
                    help="seconds after which the Opti baseline is stopped (reported as more)")
    ap.add_argument("--opti-only", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.opti_only:  # child process of the Opti baseline: print its result as JSON
        ocp, setup, tr = reference(1000)
        print("OPTI " + json.dumps(opti_baseline(ocp, setup, tr)), flush=True)
        return
    out: dict = {"machine": {"cpus": os.cpu_count()}, "casadi": ca.__version__}
    print("1. reference cranking OCP, N = 1000 at 1 ms, cranking time 0.5 s")
    ocp, setup, tr = reference(1000)
    for lifted, key in ((True, "cold_build_time_s"), (False, "cold_build_time_s_direct")):
        with tempfile.TemporaryDirectory() as d:
            old = os.environ.get("HEVOPT_JIT_CACHE")
            os.environ["HEVOPT_JIT_CACHE"] = d
            t0 = time.perf_counter()
            cold = build_event_nlp(ocp, setup, tr, lifted=lifted)
            out[key] = time.perf_counter() - t0
            if old is None:
                del os.environ["HEVOPT_JIT_CACHE"]
            else:
                os.environ["HEVOPT_JIT_CACHE"] = old
        print(f"  cold build (compiling the stage functions), derivatives "
              f"{'lifted' if lifted else 'direct'}: {out[key]:.2f} s "
              f"({cold._stage_nlp.jit_info})")
    build_event_nlp(ocp, setup, tr)  # make sure the default cache is warm
    for solver, hess in (("ipopt", "exact"), ("fatrop", "exact"), ("ipopt", "gauss-newton"),
                         ("fatrop", "gauss-newton")):
        o, s, t = reference(1000, solver)
        t = replace(t, hessian=hess)
        r = timed_solves(o, s, t, args.repeats if (solver, hess) == ("ipopt", "exact") else 1)
        key = solver if hess == "exact" else f"{solver}_gauss_newton"
        out[key] = r
        print(f"  {solver:6s} ({hess:12s}): build {r['build_time_s']:.2f} s, median solve "
              f"{_f(r['median_solve_s'])} s over {len(r['solve_times_s'])}, iterations "
              f"{r['iterations']}, status {r['status']}", flush=True)
        b = r["per_iteration_s"]
        if b["rest_s"] is not None:
            extra = (f", of which fatrop's search directions "
                     f"{1e3 * b['fatrop_search_direction_s']:.1f} ms"
                     if "fatrop_search_direction_s" in b else "")
            print(f"    per iteration: evaluations {1e3 * b['evaluations_s']:.1f} ms, the rest "
                  f"(KKT, solver) {1e3 * b['rest_s']:.1f} ms{extra}", flush=True)
    print("  stage derivatives through the engine torque, lifted (hevopt) against CasADi's AD "
          "straight through it (the baseline), IPOPT:")
    direct = timed_solves(ocp, setup, tr, args.repeats, lifted=False)
    out["ipopt_direct_derivatives"] = direct
    for name, r in (("lifted", out["ipopt"]), ("direct", direct)):
        r["stage_instructions"] = _instructions(ocp, setup, tr, r["lifted"])
        ins, pc = r["stage_instructions"], r["eval_time_per_call_s"]
        print(f"    {name}: instructions per interval jac {ins['f_jac']}, hess {ins['f_hess']}; "
              f"per NLP call jac_g {1e3 * pc.get('nlp_jac_g', math.nan):.2f} ms, hess_l "
              f"{1e3 * pc.get('nlp_hess_l', math.nan):.2f} ms; median solve "
              f"{_f(r['median_solve_s'])} s, iterations {r['iterations']}", flush=True)
    o, s, t = reference(1000, "ipopt", robust=True)
    rob = timed_solves(o, s, t, 1)
    out["ipopt_ripple_robust"] = rob
    print(f"  ipopt with the file's robustness terms (ripple_robust = {o.weights.ripple_robust:g}, "
          f"crank_robust = {o.weights.crank_robust:g}): build {rob['build_time_s']:.2f} s, "
          f"solve {_f(rob['median_solve_s'])} s, iterations "
          f"{rob['iterations']}, status {rob['status']}", flush=True)
    hp = hpipm_step(ocp, setup, tr)
    out["hpipm_step"] = hp
    print(f"  HPIPM (Riccati) on the reference's QP, for scale: {1e3 * hp['per_iteration_s']:.1f} "
          f"ms an interior-point iteration ({hp['iterations']} iterations in "
          f"{hp['wall_s']:.3f} s, {hp['status']}; set-up {hp['setup_s']:.1f} s)", flush=True)
    nojit = timed_solves(ocp, setup, replace(tr, jit=False), 1)
    out["ipopt_virtual_machine"] = nojit
    print(f"  ipopt without compiled stage functions: build {nojit['build_time_s']:.2f} s, "
          f"solve {_f(nojit['median_solve_s'])} s", flush=True)
    if not args.quick:
        print("2. the same NLP in CasADi Opti (MX, default options)", flush=True)
        import subprocess  # noqa: PLC0415

        t0 = time.perf_counter()
        try:
            proc = subprocess.run([sys.executable, __file__, "--opti-only"], capture_output=True,
                                  text=True, timeout=args.opti_timeout)
            line = [ln for ln in proc.stdout.splitlines() if ln.startswith("OPTI ")]
            ob = json.loads(line[-1][5:]) if line else {"error": proc.stderr[-500:]}
        except subprocess.TimeoutExpired:
            ob = {"timeout_s": time.perf_counter() - t0}
        out["opti"] = ob
        ours = out["ipopt"]["build_time_s"] + (out["ipopt"]["median_solve_s"] or math.inf)
        if "solve_time_s" in ob:
            theirs = ob["build_time_s"] + ob["solve_time_s"]
            out["speedup_build_plus_solve"] = theirs / ours
            out["speedup_solve"] = ob["solve_time_s"] / (out["ipopt"]["median_solve_s"]
                                                         or math.inf)
            print(f"  Opti: build {ob['build_time_s']:.2f} s, solve {ob['solve_time_s']:.2f} s "
                  f"({ob['iterations']} iterations, {ob['status']}, objective "
                  f"{ob['objective']:.6g})")
            print(f"  speed-up of hevopt: {out['speedup_build_plus_solve']:.1f}x (build + "
                  f"solve), {out['speedup_solve']:.1f}x (solve)")
        elif "timeout_s" in ob:
            out["speedup_build_plus_solve_at_least"] = ob["timeout_s"] / ours
            print(f"  Opti: not done after {ob['timeout_s']:.0f} s (stopped); speed-up of "
                  f"hevopt more than {out['speedup_build_plus_solve_at_least']:.0f}x")
        else:
            print(f"  Opti failed: {ob.get('error')}")
    print("3. growth with N (same 1 s horizon)")
    Ns = [250, 500, 1000, 2000] + ([] if args.quick else [4000])
    g = growth(Ns, max(1, min(args.repeats, 3)))
    out["growth"] = g
    print(f"  fitted exponent t ~ N^p: p = {_f(g['exponent'])} (per iteration "
          f"{_f(g['exponent_per_iteration'])}), over the N that converged: {g['converged']}")
    print("4. growth with N, with the file's robustness terms (one solve each)")
    gr = growth(Ns, 1, robust=True)
    out["growth_robust"] = gr
    print(f"  fitted exponent t ~ N^p: p = {_f(gr['exponent'])} (per iteration "
          f"{_f(gr['exponent_per_iteration'])}), over the N that converged: {gr['converged']}")
    if args.json is not None:
        args.json.write_text(json.dumps(out, indent=2, default=str))


if __name__ == "__main__":
    main()
