"""Solving the torque OCP: warm start, free-time solve and polish, failure report.

:func:`solve_event_ocp` checks the steady start against the limits
(:mod:`hevopt.ocp.startcheck`), starts from the compensation strategy simulated on the plan
(or a previous solution, its phases stretched), solves, and with a free cranking time rounds
it to the controller's grid and solves again there from the first solution and its
multipliers (the polish). A failed solve raises :class:`~hevopt.ocp.phases.OCPSolveError`
naming the constraints that bind; a solution is an :class:`OCPSolution`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from ..numerics import cubic_ramp
from ..plant import PLANT_OUTPUTS
from ..strategies import Strategy
from .phases import OCPSolveError, solve_phases, total_iterations
from .problem import _PG, _XSCALE, CONSTRAINTS, OCP_STATES, OCPLimits, TorqueOCP, Transcription
from .startcheck import check_start_limits
from .transcription import EventNLP, NLPBounds, PhaseGrid, _interp_rows, build_event_nlp

if TYPE_CHECKING:
    from ..simulate import EventSetup

__all__ = ["SOLVER_SUCCESS", "OCPSolution", "WarmStart", "solve_event_ocp"]


@dataclass(frozen=True)
class WarmStart:
    """A solve's primal and multipliers (scaled, as the NLP holds them), from which a
    parametric NLP's solve for another vehicle starts (:mod:`hevopt.ocp.warm`).

    ``free`` says which NLP layout they belong to. ``T_c``: set when they are a polished
    solution, on the controller grid of that cranking time (s)."""

    v: np.ndarray
    lam_x: np.ndarray
    lam_g: np.ndarray
    free: bool
    T_c: float | None = None


@dataclass(frozen=True)
class OCPSolution:
    """An optimal torque trajectory for one event.

    Attributes
    ----------
    ocp, transcription
        What was solved and how.
    status
        The solver's return status (``Solve_Succeeded`` ...).
    objective
        Optimal objective value (dimensionless, see :mod:`hevopt.ocp`).
    iterations, build_time_s, solve_time_s, solver, N
        Solver statistics: iterations (of the free-time solve and the polish together, each
        apart in ``stats``), NLP build and solve wall times (s; the solve time also adds the
        free-time solve and the polish), solver name, intervals.
    crank_time_s
        Cranking (start) or run-down (stop) time of the solution (s).
    t_s
        Node times (s from the event's start), ``N + 1``.
    states
        Node states by name (:data:`OCP_STATES`, SI units).
    controls
        ``T_MG1_cmd``, ``T_MG2_cmd`` (N m), one per interval (held from ``t_s[k]``).
    outputs
        Plant outputs at the nodes (:data:`hevopt.plant.PLANT_OUTPUTS`) and ``P_battery``.
    stats
        Free-time solve, polish, warm start and the binding constraints.
    start
        The first solve's primal and multipliers (:class:`WarmStart`; not in the JSON form).
    polished
        With a free cranking time, the polish's primal and multipliers on the controller grid
        (:class:`WarmStart` with its ``T_c``; not in the JSON form).
    """

    ocp: TorqueOCP
    transcription: Transcription
    status: str
    objective: float
    iterations: int
    build_time_s: float
    solve_time_s: float
    solver: str
    N: int
    crank_time_s: float
    t_s: np.ndarray
    states: Mapping[str, np.ndarray]
    controls: Mapping[str, np.ndarray]
    outputs: Mapping[str, np.ndarray]
    stats: Mapping[str, Any] = field(default_factory=dict)
    start: WarmStart | None = field(default=None, repr=False, compare=False)
    polished: WarmStart | None = field(default=None, repr=False, compare=False)

    def to_dict(self) -> dict[str, Any]:
        """The solution's outcome as a result states it: ``status`` the
        :class:`hevopt.records.Status` word, ``solver_status`` the solver's."""
        from ..records import Status

        ok = self.status in SOLVER_SUCCESS
        return {"status": Status.from_solver(self.status, ok).value,
                "solver_status": self.status, "objective": self.objective,
                "iterations": self.iterations, "build_time_s": self.build_time_s,
                "solve_time_s": self.solve_time_s, "solver": self.solver, "N": self.N,
                "crank_time_s": self.crank_time_s, "problem": self.ocp.to_dict(),
                "transcription": self.transcription, "stats": dict(self.stats)}


SOLVER_SUCCESS = ("Solve_Succeeded", "Solved_To_Acceptable_Level")
"""The solver's words for a solution (a result's ``solver_status``; its ``status`` is then
:attr:`hevopt.records.Status.SOLVED`)."""
_OK = SOLVER_SUCCESS


def _warm_start(nlp: EventNLP, T_c0: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Node states, controls and the plant state at t=-pre from the compensation strategy
    simulated with the event planned in ``T_c0``."""
    from ..simulate import LOG_NAMES, simulate_arrays, with_spec

    setup = nlp.setup
    spec = setup.spec
    if abs(spec.ramp_time_s - T_c0) > 1e-12:
        changes: dict[str, float] = {"ramp_time_s": T_c0}
        if spec.event == "start" and nlp.ocp.ignition == "scheduled":
            changes["fire_delay_s"] = max(spec.ramp_time_s + spec.fire_delay_s - T_c0, 0.0)
        setup = with_spec(setup, **changes)
    strat = Strategy("compensation", compensation=True)
    log, z, _ = simulate_arrays(setup, strat)
    ts = setup.t_s
    n = ts.size
    Ts = setup.spec.control_period_s
    xs = np.vstack([setup.x0[None, :], z[:11, :].T])  # state at t_k, k = 0..n
    t_nodes = np.append(ts, ts[-1] + Ts)
    u_app = np.column_stack([log[LOG_NAMES.index("T1_applied")],
                             log[LOG_NAMES.index("T2_applied")]])
    return xs, t_nodes, u_app[:n]


def _warp_time(t: np.ndarray, T_c: float, T_w: float, t_end: float) -> np.ndarray:
    """Times ``t`` of a plan with cranking time ``T_c`` on the clock of one with ``T_w``:
    the crank ``[0, T_c]`` maps onto ``[0, T_w]`` and what follows onto ``[T_w, t_end]``, so
    that a previous solution warm-starts another cranking time phase by phase."""
    t = np.asarray(t, dtype=float)
    after = T_w + (t - T_c) * (t_end - T_w) / max(t_end - T_c, 1e-12)
    return np.where(t <= 0, t, np.where(t <= T_c, t * T_w / T_c, after))


def _node_outputs(nlp: EventNLP, X: np.ndarray, U: np.ndarray, t: np.ndarray,
                  pg: np.ndarray) -> dict[str, np.ndarray]:
    pl = nlp.plant
    xp = nlp.to_plant_state(X[:-1])
    pgd = dict(zip(_PG, pg, strict=True))
    t_ev = pgd["fire_eT"] * X[0, 13] + pgd["fire_t0"]
    fired = pgd["fire_f0"] + (pgd["fire_f1"] - pgd["fire_f0"]) * cubic_ramp(
        (t[:-1] - t_ev) / pgd["fire_ramp"])
    n = xp.shape[0]
    w = np.vstack([fired, np.full(n, pgd["T_road"])])
    _, y = pl.f.map(n)(xp.T, U.T, w)
    y = np.array(y)
    out = {name: y[i] for i, name in enumerate(PLANT_OUTPUTS)}
    e1, e2 = pl.eff
    el = (np.where(out["P_mg1"] > 0, out["P_mg1"] / e1, out["P_mg1"] * e1)
          + np.where(out["P_mg2"] > 0, out["P_mg2"] / e2, out["P_mg2"] * e2))
    out["P_battery"] = el
    out["fired"] = fired
    return out


def _solution(nlp: EventNLP, raw: Mapping[str, Any], grid: PhaseGrid, pg: np.ndarray,
              total_solve: float, stats: dict[str, Any], start: WarmStart | None = None,
              polished: WarmStart | None = None) -> OCPSolution:
    X, U = nlp.unpack(raw["v"])
    T_c = float(X[0, 13])
    t = nlp.node_times(grid, T_c)
    outs = _node_outputs(nlp, X, U, t, pg)
    states = {n: X[:, i] for i, n in enumerate(OCP_STATES)}
    controls = {"T_MG1_cmd": U[:, 0], "T_MG2_cmd": U[:, 1]}
    phases = solve_phases(stats)
    return OCPSolution(
        ocp=nlp.ocp, transcription=nlp.tr, status=raw["status"], objective=raw["f"],
        iterations=total_iterations(phases) if phases else raw["iterations"],
        build_time_s=nlp.build_time_s, solve_time_s=total_solve,
        solver=nlp.tr.solver, N=nlp.N, crank_time_s=T_c,
        t_s=t, states=states, controls=controls, outputs=outs, stats=stats, start=start,
        polished=polished)


def solve_event_ocp(ocp: TorqueOCP, setup: EventSetup, tr: Transcription, *,
                    progress: bool = False, nlp: EventNLP | None = None,
                    limits: OCPLimits | None = None, crank_time_s: tuple[float, float] | None
                    = None, warm: OCPSolution | None = None, start: WarmStart | None = None,
                    resolve: int = 0) -> OCPSolution:
    """Solve the torque OCP of one event (warm start: the compensation strategy).

    Parameters
    ----------
    ocp, setup, tr
        The OCP, the event planned on the nominal vehicle, the transcription.
    progress
        Print one line per solver iteration.
    nlp
        A built NLP of the same ``ocp``, ``setup``, ``tr`` to re-use (sweeps).
    limits, crank_time_s
        Override the OCP's limits or cranking-time bounds without rebuilding.
    warm
        A previous solution to start from instead of the compensation strategy.
    start
        The first solve's primal and multipliers of another vehicle's solution on the same
        (parametric) NLP, :attr:`OCPSolution.start`: the first solve starts from them with
        IPOPT's warm start (the initial state set to this setup's), with the options
        ``resolve`` of :data:`hevopt.ocp.transcription._RESOLVE`.

    Raises
    ------
    NoSolutionError
        When the steady point the OCP starts from already breaks a limit (before any build,
        :mod:`hevopt.ocp.startcheck`), or the solver fails (infeasible limits, iteration limit):
        with its status and the constraints that bind.
    """
    lim = limits or ocp.limits
    # a steady start that breaks a limit has no solution: said at once, before a build
    check_start_limits(ocp, setup, limits=lim, plant=None if nlp is None else nlp.plant)
    nlp = nlp if nlp is not None else build_event_nlp(ocp, setup, tr)
    lo, hi = crank_time_s or ocp.crank_time_s
    free = hi > lo
    T_c0 = 0.5 * (lo + hi) if free else lo
    spec = setup.spec
    Ts = spec.control_period_s
    pg = nlp.global_params(lim)
    stats: dict[str, Any] = {"free_time": free, "blas_threads": nlp.blas_threads}
    t_start = time.perf_counter()
    if start is not None and (start.free != free or start.v.size != nlp._stage_nlp.n_var):
        raise ValueError("the warm start is of another NLP layout")
    # warm start (the compensation strategy simulated, unless a solution is given)
    if warm is None and start is None:
        xs, t_sim, u_sim = _warm_start(nlp, T_c0)
    x0p = setup.x0
    u0 = x0p[-2:] if spec.delay_periods == 1 else None

    def guess(grid: PhaseGrid, T_c: float) -> np.ndarray:
        t = nlp.node_times(grid, T_c)
        if warm is not None:
            Xw = np.column_stack([warm.states[n] for n in OCP_STATES])
            Uw = np.column_stack([warm.controls["T_MG1_cmd"], warm.controls["T_MG2_cmd"]])
            tw = _warp_time(t, T_c, warm.crank_time_s, spec.duration_s)
            X = _interp_rows(tw, warm.t_s, Xw)
            U = _interp_rows(tw[:-1], warm.t_s[:-1], Uw)
            X[:, 13] = T_c
        else:
            xp = _interp_rows(t, t_sim, xs)
            U = _interp_rows(t[:-1], t_sim[:-1], u_sim)
            up = np.vstack([x0p[-2:], U])
            X = nlp.to_ocp_state(xp, up, T_c)
            X = np.column_stack([X[:, :13], np.full(t.size, T_c)])
        X[0, :13] = nlp.to_ocp_state(x0p, x0p[-2:], T_c)[:13]
        return nlp.pack(X, U)

    def theta_target(X: np.ndarray, k_end: int) -> float | None:
        if ocp.event != "stop" or ocp.target_rest_crank_rad is None:
            return None
        th = X[k_end, 0]
        I = nlp.plant.interval
        return float(ocp.target_rest_crank_rad + I * np.round((th - ocp.target_rest_crank_rad)
                                                              / I))

    if start is not None and start.T_c is not None and free:
        # a polished solution: the free-time solve on the grid that its cranking time fills
        # with controller periods, where its nodes lie as they are (no move to another grid)
        T_c0 = start.T_c
    # first solve: given T_c on the grid, or T_c free (time-scaled phases)
    grid = nlp.grid(T_c0, free)
    if not free:
        T_c0 = grid.T_c
    lam0 = None
    if start is None:
        v0 = guess(grid, T_c0)
    else:
        v0 = start.v.copy()
        v0[:13] = nlp.to_ocp_state(x0p, x0p[-2:], T_c0)[:13] / _XSCALE[:13]
        lam0 = {"lam_x": start.lam_x, "lam_g": start.lam_g}
        stats["resolve_from"] = "another vehicle's solution and multipliers"
    X0, _ = nlp.unpack(v0)
    th = theta_target(X0, grid.k_end)
    x0o = nlp.to_ocp_state(x0p, x0p[-2:], T_c0)
    x0o[13] = T_c0
    crank = (lo, hi) if free else (T_c0, T_c0)
    b = nlp.bounds(grid, crank, x0o, u0, th, lim)
    if free:
        b.lbx[13], b.ubx[13] = lo, hi
    raw = nlp.solve(v0, b, grid, pg, progress=progress, lam=lam0,
                    resolve=None if start is None else resolve)
    first = WarmStart(v=raw["v"], lam_x=raw["lam_x"], lam_g=raw["lam_g"], free=free)
    stats["first_solve"] = {"status": raw["status"], "iterations": raw["iterations"],
                            "solve_time_s": raw["solve_time_s"], "objective": raw["f"]}
    if raw["status"] not in _OK:
        _fail(nlp, raw, b, grid, pg, ocp, lim, free, stats)
    if free:
        # polish: round T_c to the controller grid and solve there
        Xf, _ = nlp.unpack(raw["v"])
        T_free = float(Xf[0, 13])
        stats["free_crank_time_s"] = T_free
        stats["free_objective"] = raw["f"]
        prev = _solution(nlp, raw, grid, pg, 0.0, {})
        grid2 = nlp.grid(T_free, False)
        T_c = grid2.T_c
        if abs(nlp.h0 - Ts) > 1e-12:
            stats["note"] = "the OCP grid differs from the controller period: replay resamples"
        t2 = nlp.node_times(grid2, T_c)
        Xw = np.column_stack([prev.states[n] for n in OCP_STATES])
        Uw = np.column_stack([prev.controls["T_MG1_cmd"], prev.controls["T_MG2_cmd"]])
        X2 = _interp_rows(t2, prev.t_s, Xw)
        U2 = _interp_rows(t2[:-1], prev.t_s[:-1], Uw)
        X2[:, 13] = T_c
        v2 = nlp.pack(X2, U2)
        x0o[13] = T_c
        th = theta_target(X2, grid2.k_end)
        b2 = nlp.bounds(grid2, (T_c, T_c), x0o, u0, th, lim)
        # from the free-time solution and its multipliers, moved to the controller grid: the
        # polish refines that optimum in a few iterations (from the point alone IPOPT took
        # 90 on crank-ocp.toml, and ended in another local optimum)
        lam2 = nlp.interpolate_multipliers(raw, nlp.node_times(grid, T_free), t2)
        raw = nlp.solve(v2, b2, grid2, pg, progress=progress, lam=lam2,
                        resolve=None if start is None else resolve, polish=True)
        stats["polish"] = {"status": raw["status"], "iterations": raw["iterations"],
                           "solve_time_s": raw["solve_time_s"], "objective": raw["f"]}
        if raw["status"] not in _OK:
            _fail(nlp, raw, b2, grid2, pg, ocp, lim, False, stats)
        grid, b = grid2, b2
    polished = None
    if free:
        polished = WarmStart(v=raw["v"], lam_x=raw["lam_x"], lam_g=raw["lam_g"], free=True,
                             T_c=float(grid.T_c))
    grid = grid.fixed()
    total = time.perf_counter() - t_start
    stats["warm_start"] = ("compensation strategy" if warm is None and start is None else
                           "previous solution" if start is None else
                           "another vehicle's solution")
    if nlp.plant.ripple_path is not None:
        stats["ripple_path"] = nlp.plant.ripple_path.to_dict()
    stats["phases"] = {"pre": grid.n_pre, "crank": grid.n_a, "post": grid.n_b}
    stats["wall_time_s"] = total
    stats["binding"] = nlp.constraint_report(raw["v"], b, grid, pg, float(grid.T_c))
    return _solution(nlp, raw, grid, pg, sum(s.get("solve_time_s", 0.0) for k, s in stats.items()
                                             if k in ("first_solve", "polish")), stats, first,
                     polished)


def _fail(nlp: EventNLP, raw: Mapping[str, Any], bounds: NLPBounds,
          grid: PhaseGrid, pg: np.ndarray, ocp: TorqueOCP, lim: OCPLimits,
          free: bool, stats: Mapping[str, Any]) -> None:
    X, _ = nlp.unpack(raw["v"])
    rep = nlp.constraint_report(raw["v"], bounds, grid, pg, float(X[0, 13]))
    P_bat = lim.battery_power_w or nlp.setup.vehicle.battery.power_limit_w
    goal = (f"reach idle ({nlp.plant.idle * 30 / math.pi:.0f} rpm) within {_fmt_crank(ocp.crank_time_s)} s"
            if ocp.event == "start" else
            f"bring the engine to rest within {_fmt_crank(ocp.crank_time_s)} s")
    parts = []
    for r in rep[:4]:
        where = f" at t = {r['t_s']:.3f} s" if "t_s" in r else ""
        name = r["constraint"]
        if r["violation"] <= 0:
            parts.append(f"{name} (at its limit{where})")
        elif name in CONSTRAINTS:
            parts.append(f"{name} (exceeded by {100 * r['violation']:.3g} % of its limit{where})")
        else:
            parts.append(f"{name} (violated by {r['violation']:.3g}{where})")
    binding = "; ".join(parts) if parts else "no single constraint stands out"
    limits = (f"battery {P_bat / 1e3:.1f} kW, wheel-torque band "
              f"+/-{lim.wheel_torque_band_nm:g} N m")
    if "Infeasible" in raw["status"] or "Restoration" in raw["status"]:
        head = f"no {ocp.event} torque trajectory can {goal} under the limits ({limits})"
    else:
        head = (f"the solver stopped before finding a {ocp.event} torque trajectory that can "
                f"{goal} under the limits ({limits})")
    raise OCPSolveError(f"{head}; binding: {binding}", solver_status=raw["status"],
                        phases=solve_phases(stats))


def _fmt_crank(c: tuple[float, float]) -> str:
    return f"{c[0]:g}" if c[0] == c[1] else f"{c[0]:g}-{c[1]:g}"
