"""The gain by optimisation over the CasADi model: the cross-check of the exact analysis.

:func:`nlp_optimum` solves the tuning problem of :mod:`hevopt.tuning` independently, with IPOPT
over the symbolic two-mass model and the region conditions as smooth constraints, then polishes
IPOPT's solution with a CasADi Newton rootfinder on the active region-boundary conditions.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np

from .elastic import elastic_poly
from .errors import NoSolutionError
from .models.driveline import two_mass_char_poly, two_mass_freq, two_mass_param_vector
from .params import TwoMassParams
from .requirements import TIGHTEN_SLACK, Requirements

__all__ = ["NlpSolution", "nlp_optimum"]

TWO_PI = 2.0 * math.pi
Vertices = Sequence[tuple[str, TwoMassParams]]


@dataclass(frozen=True)
class NlpSolution:
    """IPOPT's solution, polished on the active region-boundary conditions.

    Attributes
    ----------
    f
        Optimal gain (N m s/rad) after polishing.
    f_ipopt
        IPOPT's own value before polishing.
    t
        Optimal margin (``max-margin``) or None.
    status
        IPOPT's return status.
    iterations
        IPOPT iterations (all stages).
    active
        Names of the conditions the rootfinder solved at the optimum.
    wall_time_s
        Time of the solves (s), excluding building the solvers.
    """

    f: float
    f_ipopt: float
    t: float | None
    status: str
    iterations: int
    active: tuple[str, ...]
    wall_time_s: float


def _conditions(p: ca.SX, f: ca.SX, t: ca.SX | float, req_p: ca.SX, has_disk: bool,
                label: str) -> list[tuple[str, ca.SX]]:
    """Normalised region conditions g >= 0 for one vertex (with a relative margin t)."""
    c = two_mass_char_poly()(p, f)
    a1, a0 = c[1], c[2]
    zeta, sigma, r = req_p[0], req_p[1], req_p[2]
    k = 1 + t
    wn = ca.sqrt(a0)
    sg = sigma * k
    out = [
        (f"max_overshoot{label}", a1 / wn - 2 * zeta * k),
        (f"max_settling_time_s (vertex){label}", (a1 - 2 * sg) / wn),
        (f"max_settling_time_s (slow pole){label}", (sg * sg - a1 * sg + a0) / a0),
    ]
    if has_disk:
        rr = r / k
        out.append((f"max_natural_hz{label}", (rr * rr - a1 * rr + a0) / a0))
        out.append((f"max_natural_hz (mode){label}", (rr * rr - a0) / a0))
    return out


@lru_cache(maxsize=64)
def _nlp(objective: str, n_vertices: int, has_disk: bool, has_fmax: bool, n_grid: int
         ) -> tuple[ca.Function, ca.Function, tuple[str, ...], int]:
    """Build (and cache) the IPOPT solver and the condition function of one problem shape.

    Decision variables: ``fh = f / fscale`` and, for ``max-margin`` the margin ``t``, for
    ``min-peak`` the epigraph level ``tau`` of ``|G(jw_k)|^2 / |G_open,peak|^2`` on a grid.
    Parameters: the vertices' two-mass vectors, the requirements ``(zeta, sigma, r, f_max)``,
    ``fscale``, and for ``min-peak`` each vertex's frequency grid and open-loop peak.
    """
    P = ca.SX.sym("p", 4 * n_vertices)
    R = ca.SX.sym("req", 4)
    fscale = ca.SX.sym("fscale")
    W = ca.SX.sym("w", n_vertices * n_grid)
    G0 = ca.SX.sym("g0", n_vertices)
    fh = ca.SX.sym("fh")
    f = fh * fscale
    extra = ca.SX.sym("e")
    t = extra if objective == "max-margin" else 0.0
    conds: list[tuple[str, ca.SX]] = []
    for i in range(n_vertices):
        conds += _conditions(P[4 * i:4 * i + 4], f, t, R, has_disk, f" #{i}")
    if has_fmax:
        conds.append(("max_gain", (R[3] - f * (1 + t)) / fscale))
    names = tuple(n for n, _ in conds)
    g = [e for _, e in conds]
    params = [P, R, fscale]
    if objective == "min-gain":
        x, obj = fh, fh
    elif objective == "max-margin":
        x, obj = ca.vertcat(fh, extra), -extra
    elif objective == "min-peak":
        x, obj = ca.vertcat(fh, extra), extra
        freq = two_mass_freq()
        for i in range(n_vertices):
            for k in range(n_grid):
                re, im = freq(P[4 * i:4 * i + 4], f, W[i * n_grid + k])
                g.append(extra - (re * re + im * im) / (G0[i] * G0[i]))
        params += [W, G0]
    else:
        raise ValueError(f"unknown objective {objective!r}")
    pvec = ca.vertcat(*params)
    nlp = {"x": x, "f": obj, "g": ca.vertcat(*g), "p": pvec}
    opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
            "ipopt.tol": 1e-12, "ipopt.acceptable_tol": 1e-10, "ipopt.max_iter": 500,
            "ipopt.bound_relax_factor": 0.0, "error_on_fail": False}
    solver = ca.nlpsol("gain_" + objective.replace("-", "_"), "ipopt", nlp, opts)
    xs = ca.SX.sym("xs", x.shape[0])
    gfun = ca.Function("conds", [xs, pvec], [ca.substitute(ca.vertcat(*g[:len(names)]), x, xs)])
    return solver, gfun, names, x.shape[0]


def _polish(gfun: ca.Function, x0: np.ndarray, pv: np.ndarray, idx: Sequence[int]
            ) -> np.ndarray | None:
    """Newton on the chosen conditions ``g_idx(x) = 0`` (as many as variables)."""
    xs = ca.SX.sym("x", x0.size)
    g = gfun(xs, pv)
    eqs = ca.vertcat(*[g[i] for i in idx])
    rf = ca.rootfinder("polish", "newton", ca.Function("eqs", [xs], [eqs]),
                       {"abstol": 1e-14, "max_iter": 50, "error_on_fail": False})
    try:
        sol = np.array(rf(x0), dtype=float).ravel()
    except RuntimeError:
        return None
    if not np.all(np.isfinite(sol)):
        return None
    res = np.array(ca.Function("r", [xs], [eqs])(sol), dtype=float).ravel()
    return sol if np.max(np.abs(res)) <= 1e-10 else None


def _param_vector(vertices: Vertices, req: Requirements, fscale: float) -> np.ndarray:
    zeta = req.zeta_min
    r = req.radius_max if req.radius_max is not None else 0.0
    fmax = req.max_gain if req.max_gain is not None else 0.0
    P = np.concatenate([two_mass_param_vector(tm) for _, tm in vertices])
    return np.concatenate([P, [zeta, req.sigma_min, r, fmax, fscale]])


def _solve_stage(objective: str, vertices: Vertices, req: Requirements, fscale: float,
                 x0: Sequence[float], grid: tuple[np.ndarray, np.ndarray] | None = None
                 ) -> tuple[np.ndarray, np.ndarray, str, int, ca.Function, tuple[str, ...]]:
    n_grid = 0 if grid is None else grid[0].size // len(vertices)
    solver, gfun, names, nx = _nlp(objective, len(vertices), req.radius_max is not None,
                                   req.max_gain is not None, n_grid)
    pv = _param_vector(vertices, req, fscale)
    if grid is not None:
        pv = np.concatenate([pv, grid[0], grid[1]])
    lbx = [0.0] + ([-0.99] if objective == "max-margin" else
                   [-np.inf] if objective == "min-peak" else [])
    sol = solver(x0=np.array(x0[:nx]), p=pv, lbx=lbx, ubx=[np.inf] * nx, lbg=0.0, ubg=np.inf)
    st = solver.stats()
    x = np.array(sol["x"], dtype=float).ravel()
    return x, pv, st["return_status"], int(st.get("iter_count", 0)), gfun, names


_OK_STATUS = ("Solve_Succeeded", "Solved_To_Acceptable_Level")


def nlp_optimum(vertices: Vertices, req: Requirements, objective: str = "min-gain",
                *, f_guess: float | None = None) -> NlpSolution:
    """The optimal gain by IPOPT over the CasADi model, polished by a Newton rootfinder.

    ``min-gain`` minimises f under the region conditions; ``max-margin`` maximises a common
    relative margin t (requirements scaled by 1 + t) and then minimises f at that margin;
    ``min-peak`` minimises the worst grid value of ``|G(jw)|^2`` (epigraph form). The active
    conditions at IPOPT's solution are then solved exactly with ``casadi.rootfinder``.

    Raises
    ------
    NoSolutionError
        When IPOPT does not converge.
    """
    t0 = time.perf_counter()
    ep = elastic_poly(vertices[0][1])
    fscale = vertices[0][1].J_d * ep.wn
    g0 = 0.0 if f_guess is None else f_guess / fscale
    iters = 0
    t_opt: float | None = None
    grid = None
    if objective == "min-peak":
        from .analysis import peak_band, resonance_peak

        ws, gs = [], []
        for _, tm in vertices:
            lo, hi = peak_band(tm)
            ws.append(TWO_PI * np.geomspace(lo, hi, 160))
            gs.append(resonance_peak(tm, 0.0, band_hz=(lo, hi)).gain)
        grid = (np.concatenate(ws), np.array(gs))
    stage_req = req
    if objective == "max-margin":
        x, pv, status, it, gfun, names = _solve_stage("max-margin", vertices, req, fscale,
                                                      [g0, 0.0])
        iters += it
        if status not in _OK_STATUS:
            raise NoSolutionError("the max-margin optimisation did not converge", status)
        g = np.array(gfun(x, pv), dtype=float).ravel()
        act = list(np.argsort(np.abs(g))[:2])
        pol = _polish(gfun, x, pv, act) if np.all(np.abs(g[act]) < 1e-6) else None
        t_opt = float(pol[1]) if pol is not None else float(x[1])
        stage_req = req.tightened(t_opt - TIGHTEN_SLACK * max(1.0, abs(t_opt)))
        g0 = float(x[0])
    stage_obj = "min-peak" if objective == "min-peak" else "min-gain"
    x, pv, status, it, gfun, names = _solve_stage(stage_obj, vertices, stage_req, fscale,
                                                  [g0, 1.0], grid)
    iters += it
    if status not in _OK_STATUS:
        raise NoSolutionError(f"the {objective} optimisation did not converge", status)
    f_ipopt = float(x[0]) * fscale
    g = np.array(gfun(x, pv), dtype=float).ravel()
    active: tuple[str, ...] = ()
    f_final = f_ipopt
    k = int(np.argmin(np.abs(g)))
    if abs(x[0]) < 1e-9 and (g.size == 0 or abs(g[k]) > 1e-6):
        f_final, active = 0.0, ("f >= 0",)
    elif g.size and abs(g[k]) < 1e-6:
        # one active condition in f; extra variables (tau) stay where IPOPT put them
        xs = ca.SX.sym("fh")
        full = ca.vertcat(xs, *[float(v) for v in x[1:]])
        gi = gfun(full, pv)[k]
        pol = _polish(ca.Function("gk", [xs, ca.SX.sym("dummy", 0)], [gi]),
                      np.array([x[0]]), np.zeros(0), [0])
        if pol is not None:
            f_final, active = float(pol[0]) * fscale, (names[k],)
    elif objective == "min-peak" and len(vertices) == 1:
        pol = _stationary_peak(vertices[0][1], f_ipopt)
        if pol is not None:
            f_final, active = pol, ("d|G|^2/dw = 0", "d|G|^2/df = 0")
    return NlpSolution(f=f_final, f_ipopt=f_ipopt, t=t_opt, status=status, iterations=iters,
                       active=active, wall_time_s=time.perf_counter() - t0)


def _stationary_peak(tm: TwoMassParams, f0: float) -> float | None:
    """An interior min over f of max over w of |G|^2: both partial derivatives vanish."""
    from .analysis import resonance_peak

    pk = resonance_peak(tm, f0)
    if pk.freq_hz is None:
        return None
    fw = ca.SX.sym("fw", 2)
    re, im = two_mass_freq()(two_mass_param_vector(tm), fw[0], fw[1])
    g2 = re * re + im * im
    eqs = ca.gradient(g2, fw) / (g2 + 1e-300)
    rf = ca.rootfinder("peak", "newton", ca.Function("e", [fw], [eqs]),
                       {"abstol": 1e-12, "max_iter": 50, "error_on_fail": False})
    try:
        sol = np.array(rf([f0, TWO_PI * pk.freq_hz]), dtype=float).ravel()
    except RuntimeError:
        return None
    return float(sol[0]) if np.all(np.isfinite(sol)) and sol[0] >= 0 else None

