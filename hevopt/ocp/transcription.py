"""The torque OCP as an NLP: :class:`EventNLP`, multiple shooting (RK4) or collocation.

The plant's states are re-coordinated so that the motor speeds are states (their limits become
simple bounds) and scaled by their typical magnitudes; the horizon's three phases (before
``t = 0``, the crank or run-down over ``[0, T_c]``, what follows) are laid out on a grid of
``N`` intervals (:meth:`EventNLP.grid`), time-scaled with a free ``T_c``. The stage functions
(one interval: dynamics, path constraints, objective quadrature) are handed to the stage-wise
NLP of :mod:`hevopt.stagenlp`, which derives and assembles the exact derivatives.
"""

from __future__ import annotations

import copy
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np

from ..numerics import cubic_ramp, rk4
from ..plant import DRIVELINE
from ..stagenlp import Progress, StageNLP, single_thread_blas
from .constraints import _plant_data, path_bounds, path_constraints
from .objective import R_REF, _integrand, _residuals
from .plantparams import (
    PlantLayout,
    check_parameters,
    plant_layout,
    plant_parameters,
    structure,
    symbolic_plant,
)
from .problem import (
    _PG,
    _PQ,
    _USCALE,
    _XSCALE,
    CONSTRAINTS,
    OCP_STATES,
    OCPLimits,
    OCPWeights,
    TorqueOCP,
    Transcription,
    global_params,
)

if TYPE_CHECKING:
    from ..simulate import EventSetup

__all__ = ["EventNLP", "build_event_nlp"]

_WARM_START: dict[str, Any] = {"warm_start_init_point": "yes", "warm_start_bound_push": 1e-4,
                               "warm_start_mult_bound_push": 1e-4, "mu_init": 1e-4}
"""IPOPT's options for a start from a solution and its multipliers (the polish). Measured on
crank-ocp.toml and the tests' small start: 1e-4 for the pushes and the first barrier
parameter took 2 and 4 iterations; 1e-6 took 8 and 9; 1e-8 took 2 and 77 (the small start then
left for another local optimum, as a start from the point alone does, 90 and 73)."""


_RESOLVE_LINEAR: dict[str, Any] = {"mumps_permuting_scaling": 1, "mumps_pivot_order": 2}
"""MUMPS's options for a re-solve's IPOPT calls (first solve and polish). Its default
permutation (a weighted matching, MC64) and ordering cost 0.10-0.12 s in the symbolic
factorisation of every call at N = 1000, most of a few-iteration call; the structural matching
and AMF take 0.02 s and leave the iterations and objectives of the 8 benchmark cars as they
were (docs/speed.md). Cold solves keep MUMPS's defaults: the catalogue's baselines hold their
numbers, and the structural matching is sensitive to the ordering (with MUMPS's automatic one
it took a re-solve to its iteration limit, 15, where the defaults took 4). The price: the
re-solves' polish has an IPOPT instance of its own, 28 MB at N = 1000."""

_RESOLVE: tuple[dict[str, Any], ...] = (
    {"warm_start_init_point": "yes", "warm_start_bound_push": 1e-4,
     "warm_start_mult_bound_push": 1e-4, "mu_init": 1e-4, "max_iter": 15, **_RESOLVE_LINEAR},
    {"warm_start_init_point": "yes", "warm_start_bound_push": 1e-3,
     "warm_start_mult_bound_push": 1e-3, "mu_init": 1e-3, "max_iter": 25, **_RESOLVE_LINEAR},
)
"""IPOPT's options for a start from another vehicle's solution and multipliers (a study's
re-solve on a parametric NLP, :mod:`hevopt.ocp.warm`), tried in turn. Measured on
crank-ocp.toml at N = 1000 (first solve's iterations): 1450 kg, k_Ds 7800 took 2 with 1e-4 for
the pushes and the first barrier parameter, 46 with 1e-3, 42 with 1e-6, 28 with 1e-2;
1650 kg, 8600 took 88 with 1e-4 and 5 with 1e-3. A start that needs more than ``max_iter``
has left the nominal's neighbourhood: the next options, then the cold solve. (A continuation
through a vehicle half-way, tried second instead, rescued fewer: 4 of 8 fleet-ocp.toml cars
warm against 6.) From the nearest anchor (:mod:`hevopt.ocp.warm`) the first solves that
converged took 2-11 iterations (8 cars), so the first options stop at 15: a start that fails
costs 15 iterations, not 25."""


def _collocation_coefficients(d: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Legendre collocation: ``C`` (derivative), ``D`` (end point), ``B`` (quadrature).

    ``casadi.collocation_coeff`` gives the same matrices (its ``C`` is ours without the first
    column, its ``B`` ours without ``B[0] = 0``) but rounded differently: up to 1.1e-14 apart
    at ``degree = 3``, 6e-13 at 5, 3e-10 at 9 (another order of the same polynomial
    arithmetic, neither exact). The coefficients are constants of the stage functions, so
    either change would change the generated code and the solver's path; these are kept.
    """
    tau = np.append(0.0, ca.collocation_points(d, "legendre"))
    C = np.zeros((d + 1, d + 1))
    D = np.zeros(d + 1)
    B = np.zeros(d + 1)
    for j in range(d + 1):
        coeff = np.array([1.0])
        for r in range(d + 1):
            if r != j:
                coeff = np.convolve(coeff, [1.0, -tau[r]]) / (tau[j] - tau[r])
        poly = np.poly1d(coeff)
        D[j] = poly(1.0)
        dp = np.polyder(poly)
        for r in range(d + 1):
            C[j, r] = dp(tau[r])
        B[j] = np.polyint(poly)(1.0)
    return C, D, B


def _interp_rows(t: np.ndarray, tp: np.ndarray, Y: np.ndarray) -> np.ndarray:
    return np.column_stack([np.interp(t, tp, Y[:, i]) for i in range(Y.shape[1])])


@dataclass(frozen=True)
class PhaseGrid:
    """The horizon's three phases on the NLP's ``N`` intervals, for one cranking time.

    Attributes
    ----------
    Q
        Per-interval parameters ``(4, N)``: interval length ``Q[0] + Q[1] T_c`` and start time
        ``Q[2] + Q[3] T_c`` (s), affine in the cranking time ``T_c`` (:meth:`EventNLP.grid`).
    n_pre, n_a, n_b
        Intervals before ``t = 0``, over the cranking (run-down) and after it.
    T_c
        The cranking time (s): the given one when ``free``, else rounded to the grid.
    free
        Whether ``T_c`` is a variable (the middle and last phases time-scaled).
    """

    Q: np.ndarray
    n_pre: int
    n_a: int
    n_b: int
    T_c: float
    free: bool

    @property
    def k_end(self) -> int:
        """The node where the cranking (run-down) ends."""
        return self.n_pre + self.n_a

    def fixed(self) -> PhaseGrid:
        """The same grid with its cranking time taken as given (after a solve)."""
        return replace(self, free=False)


@dataclass(frozen=True)
class NLPBounds:
    """Scaled bounds of the NLP's variables (``lbx``, ``ubx``) and constraints (``lbg``,
    ``ubg``) for a grid, a cranking-time range and an initial state (:meth:`EventNLP.bounds`)."""

    lbx: np.ndarray
    ubx: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray

    def args(self) -> dict[str, np.ndarray]:
        """As the solver's keyword arguments."""
        return {"lbx": self.lbx, "ubx": self.ubx, "lbg": self.lbg, "ubg": self.ubg}


class EventNLP:
    """A built torque OCP for one event setup: the NLP, its layout and its bounds.

    Built once (:func:`build_event_nlp`); :meth:`solve` takes the cranking-time bounds, the
    time grid, the warm start and the limits as numbers, so sweeps and the polish re-use it.
    """

    def __init__(self, ocp: TorqueOCP, setup: EventSetup, tr: Transcription, *,
                 lifted: bool = True, parametric: bool = False) -> None:
        t0 = time.perf_counter()
        if setup.plant_config.is_vehicle:
            # the OCP is posed on the driveline plant (its states, its warm-start simulation);
            # its torques are then evaluated on the vehicle plant by the caller's setup
            setup = replace(setup, plant_config=DRIVELINE)
        self.ocp, self.setup, self.tr = ocp, setup, tr
        spec = setup.spec
        self.plant = _plant_data(setup, ocp)
        self.parametric = parametric
        self.layout: PlantLayout | None = None
        self.theta = np.zeros(0)
        if parametric:
            # the vehicle's numbers as parameters (hevopt.ocp.plantparams): one NLP per worker
            self.layout = plant_layout(self.plant, setup.vehicle.engine.cylinders)
            self.theta = plant_parameters(self.plant, setup.p, self.layout)
            self.structure = structure(setup, self.plant)
        self.T_total = spec.pre_time_s + spec.duration_s
        N = tr.N if tr.N is not None else int(round(self.T_total / spec.control_period_s))
        self.N = N
        self.h0 = self.T_total / N
        nx, nu = len(OCP_STATES), 2
        self.nx = nx
        if tr.method == "multiple-shooting":
            nv = nu
        else:
            nv = nu + tr.degree * nx
        self.nv = nv
        self._stage_nlp = StageNLP(nx, nv, len(_PG) + self.theta.size, len(_PQ), N,
                                    self._stage, self._term,
                                    self.plant.engine, tr.hessian, tr.jit, lifted)
        opts = self._solver_options(progress=False)
        self.blas_threads = single_thread_blas()
        self.solver = self._stage_nlp.nlp(tr.solver, opts)
        self.g_fun = self._stage_nlp.constraint_function
        self.build_time_s = time.perf_counter() - t0
        self._progress_solver: ca.Function | None = None
        self._warm_solvers: dict[tuple[bool, str | int], ca.Function] = {}

    # -- stage functions ----------------------------------------------------------------------
    def _unpack(self, z: ca.SX, pg: ca.SX, q: ca.SX
                ) -> tuple[ca.SX, ca.SX, dict[str, ca.SX], ca.SX, ca.SX, ca.SX]:
        x = z[: self.nx] * _XSCALE
        u = z[self.nx: self.nx + 2] * _USCALE
        pgd = {n: pg[i] for i, n in enumerate(_PG)}  # (the plant's numbers follow them)
        T_c = x[13]
        h = q[0] + q[1] * T_c
        t = q[2] + q[3] * T_c
        t_ev = pgd["fire_eT"] * T_c + pgd["fire_t0"]
        fired = pgd["fire_f0"] + (pgd["fire_f1"] - pgd["fire_f0"]) * cubic_ramp(
            (t - t_ev) / pgd["fire_ramp"])
        return x, u, pgd, h, t, fired

    def _stage(self, z: ca.SX, pg: ca.SX, q: ca.SX, engine: Callable[[ca.SX], ca.SX]
               ) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX]:
        """One interval: ``(x_next, c, l, r)``; ``engine([theta_e, w_e, fired]) -> [T_eng,
        dT]`` is the plant's engine torque (or a :class:`~hevopt.lifted.Lifting` of it)."""
        pl = self.plant
        rest = pl.rest
        if self.layout is not None:
            pl, rest = symbolic_plant(pl, pg[len(_PG):], self.layout)

        def f(xk: ca.SX, u: ca.SX, w: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX]:
            e = engine(ca.vertcat(xk[0], xk[4], w[0]))
            return (*rest(xk, u, w, e[:2]), e)

        x, u, pgd, h, _, fired = self._unpack(z, pg, q)
        w = ca.vertcat(fired, pgd["T_road"])
        xp = ca.mtimes(ca.DM(pl.to_plant), x[:11])
        _, y0, _ = f(xp, u, w)
        if self.tr.method == "multiple-shooting":
            m = self.tr.rk4_steps
            dt = h / m
            acc: dict[str, Any] = {"quad": 0, "res": []}

            def stage(weight: ca.SX, yq: ca.SX, eq: ca.SX) -> None:
                # the integrand and residuals with RK4's own stage weights
                acc["quad"] = acc["quad"] + weight * _integrand(yq, eq, pgd, pl)
                acc["res"] += _residuals(yq, eq, pgd, weight, pl)

            xp_next = rk4(lambda xk: f(xk, u, w), xp, dt, m, stage=stage)
            quad, res = acc["quad"], acc["res"]
            coll = ca.DM(0, 1)
        else:
            d = self.tr.degree
            C, D, B = _collocation_coefficients(d)
            Xc = ca.reshape(z[self.nx + 2:], self.nx, d)
            pts = [xp] + [ca.mtimes(ca.DM(pl.to_plant), (Xc[:, j] * _XSCALE)[:11])
                          for j in range(d)]
            eqs = []
            quad = 0
            res = []
            xp_next = D[0] * pts[0]
            for j in range(1, d + 1):
                xd = sum(C[r, j] * pts[r] for r in range(d + 1))
                fj, yj, ej = f(pts[j], u, w)
                eqs.append((h * fj - xd) / _XSCALE[:11] * 1e-3 / self.h0)
                quad = quad + B[j] * h * _integrand(yj, ej, pgd, pl)
                res += _residuals(yj, ej, pgd, B[j] * h, pl)
                xp_next = xp_next + D[j] * pts[j]
            coll = ca.vertcat(*eqs)
        u_prev = x[11:13]
        x_next = ca.vertcat(ca.mtimes(ca.DM(pl.to_ocp), xp_next), u, x[13])
        rate = (u - u_prev) / h
        quad = quad + pgd["w_r"] * h * ca.sumsqr(rate / R_REF)
        res += [ca.sqrt(2 * pgd["w_r"] * h) * rate[i] / R_REF for i in range(2)]
        c = ca.vertcat(path_constraints(u, rate, y0, pgd, pl), coll)
        return x_next / _XSCALE, c, quad, ca.vertcat(*res)

    def _term(self, x: ca.SX, pg: ca.SX) -> tuple[ca.SX, ca.SX]:
        return ca.SX(0, 1), ca.SX(0)

    # -- solver set-up -------------------------------------------------------------------------
    def _solver_options(self, progress: bool) -> dict[str, Any]:
        tr = self.tr
        if tr.solver == "ipopt":
            return {"ipopt": {"print_level": 0, "sb": "yes", "tol": tr.tol,
                              "acceptable_tol": max(tr.tol * 100, 1e-4),
                              "mu_strategy": "adaptive", "max_iter": tr.max_iter,
                              "linear_solver": "mumps", "bound_relax_factor": 1e-9,
                              "nlp_scaling_method": "none",
                              # MUMPS's work space sized to its estimate (default: 11 times
                              # it, allocated at every factorisation): 5 % off the reference
                              # solve (benchmarks/bench_ocp.py). (Skipping the iterative
                              # refinement, min_refinement_steps = 0, took 5 % more off, but
                              # stop-ocp.toml no longer converged.)
                              "mumps_mem_percent": 5},
                    "print_time": False}
        return {"fatrop": {"print_level": 5 if progress else 0, "tol": tr.tol,
                           "max_iter": tr.max_iter, "mu_init": 1e-2},
                "print_time": False}

    def progress_solver(self) -> ca.Function:
        """The same solver with a one-line-per-iteration progress display."""
        if self._progress_solver is None:
            if self.tr.solver == "ipopt":
                cb = Progress("ocp_progress", self._stage_nlp.n_var, self._stage_nlp.n_con,
                               len(_PG) + self.theta.size + len(_PQ) * self.N)
                self._callback = cb
                opts = self._solver_options(progress=True)
                opts["iteration_callback"] = cb
                self._progress_solver = self._stage_nlp.nlp("ipopt", opts)
            else:
                self._progress_solver = self._stage_nlp.nlp(
                    "fatrop", self._solver_options(progress=True))
        return self._progress_solver

    # -- grid, parameters, bounds --------------------------------------------------------------
    def grid(self, T_c: float, free: bool) -> PhaseGrid:
        """Phase split and per-interval parameters for a cranking time ``T_c`` (s).

        With ``free`` the middle and last phases scale with the variable ``T_c``; otherwise
        every interval is ``h0`` long and ``T_c`` is rounded to the grid.
        """
        spec = self.setup.spec
        N, h0 = self.N, self.h0
        n_pre = int(round(spec.pre_time_s / h0))
        n_a = max(1, int(round(T_c / h0)))
        n_b = N - n_pre - n_a
        if n_b < 1:
            # the problem-file parsers reject such times with the file's name; here it is a call
            raise ValueError(f"crank time {T_c:g} s leaves no interval after the cranking "
                             f"(N = {N}, {h0 * 1e3:g} ms intervals)")
        Q = np.zeros((len(_PQ), N))
        k = np.arange(N)
        pre = k < n_pre
        A = (k >= n_pre) & (k < n_pre + n_a)
        B = k >= n_pre + n_a
        t_end = spec.duration_s
        Q[0, pre] = h0
        Q[2, pre] = -spec.pre_time_s + k[pre] * h0
        if free:
            j = k[A] - n_pre
            Q[1, A] = 1.0 / n_a
            Q[3, A] = j / n_a
            j = k[B] - n_pre - n_a
            Q[0, B] = t_end / n_b
            Q[1, B] = -1.0 / n_b
            Q[2, B] = j * t_end / n_b
            Q[3, B] = 1.0 - j / n_b
        else:
            Q[0, A | B] = h0
            Q[2, A | B] = (k[A | B] - n_pre) * h0
        return PhaseGrid(Q=Q, n_pre=n_pre, n_a=n_a, n_b=n_b,
                         T_c=n_a * h0 if not free else T_c, free=free)

    def node_times(self, grid: PhaseGrid, T_c: float) -> np.ndarray:
        """Times of the N + 1 nodes (s from the event's start)."""
        Q = grid.Q
        t = Q[2] + Q[3] * T_c
        h = Q[0] + Q[1] * T_c
        return np.append(t, t[-1] + h[-1])

    def global_params(self, limits: OCPLimits | None = None,
                      weights: OCPWeights | None = None) -> np.ndarray:
        return global_params(self.ocp, self.setup, limits, weights)

    def bounds(self, grid: PhaseGrid, crank: tuple[float, float], x0: np.ndarray,
               u0: np.ndarray | None, theta_rest: float | None,
               limits: OCPLimits | None = None) -> NLPBounds:
        """Variable and constraint bounds (scaled) for a grid and cranking-time bounds."""
        pl, ocp = self.plant, self.ocp
        lim = limits or ocp.limits
        N, nx, nv = self.N, self.nx, self.nv
        nz = nx + nv
        inf = np.inf
        lbx = np.full((N + 1, nz), -inf)
        ubx = np.full((N + 1, nz), inf)
        S = OCP_STATES.index
        lbx[:, S("w_e")] = 0.0
        lbx[:, S("w_mg1")], ubx[:, S("w_mg1")] = -pl.w_max[0], pl.w_max[0]
        lbx[:, S("w_mg2")], ubx[:, S("w_mg2")] = -pl.w_max[1], pl.w_max[1]
        for i, n in enumerate(("u1_prev", "u2_prev")):
            lbx[:, S(n)], ubx[:, S(n)] = -pl.T_max[i], pl.T_max[i]
        lbx[:, S("T_c")], ubx[:, S("T_c")] = crank
        lbx[:, nx:nx + 2] = -pl.T_max
        ubx[:, nx:nx + 2] = pl.T_max
        k_end = grid.k_end
        post = np.arange(N + 1) >= k_end
        if ocp.event == "start":
            lbx[post, S("w_e")] = pl.idle
            ubx[post, S("w_e")] = pl.idle * (1 + lim.post_speed_band)
        else:
            ubx[post, S("w_e")] = lim.rest_speed_tol_rad_s
            ubx[k_end, S("w_e")] = 0.0
            if theta_rest is not None:
                lbx[k_end, S("theta_e")] = ubx[k_end, S("theta_e")] = theta_rest
        if self.tr.solver == "fatrop":
            # fatrop makes equal bounds equality rows: T_c fixed at every node would repeat the
            # dynamics' x_(k+1)[T_c] = x_k[T_c] (a rank-deficient Jacobian, return flag 1 on the
            # reference), and u_prev's bounds repeat the previous interval's control bounds.
            # The dynamics carry both from node 0. (IPOPT removes fixed variables; its bounds
            # stay, its iteration path on the reference depends on them.)
            for n in ("T_c", "u1_prev", "u2_prev"):
                lbx[1:, S(n)], ubx[1:, S(n)] = -inf, inf
        lbx[0, :nx] = ubx[0, :nx] = x0
        lbx[0, S("T_c")], ubx[0, S("T_c")] = crank
        if u0 is not None:
            lbx[0, nx:nx + 2] = ubx[0, nx:nx + 2] = u0
        scale = np.concatenate([_XSCALE, _USCALE, np.tile(_XSCALE, (nv - 2) // nx)])
        lbx = lbx / scale
        ubx = ubx / scale
        lbx_v = np.concatenate([lbx[:N].ravel(), lbx[N, :nx]])
        ubx_v = np.concatenate([ubx[:N].ravel(), ubx[N, :nx]])
        nc = self._stage_nlp.nc
        lo, hi = path_bounds(pl, lim.battery_power_w or self.setup.vehicle.battery.power_limit_w)
        lc = np.concatenate([lo, np.zeros(nc - lo.size)])
        uc = np.concatenate([hi, np.zeros(nc - hi.size)])
        lbg = np.concatenate([np.tile(np.concatenate([np.zeros(nx), lc]), N)])
        ubg = np.concatenate([np.tile(np.concatenate([np.zeros(nx), uc]), N)])
        return NLPBounds(lbx=lbx_v, ubx=ubx_v, lbg=lbg, ubg=ubg)

    # -- layout helpers ------------------------------------------------------------------------
    def pack(self, X: np.ndarray, U: np.ndarray) -> np.ndarray:
        """NLP vector from node states ``X (N+1, 14)`` and controls ``U (N, 2)`` (unscaled)."""
        N, nx, nv = self.N, self.nx, self.nv
        Z = np.zeros((N, nx + nv))
        Z[:, :nx] = X[:N] / _XSCALE
        Z[:, nx:nx + 2] = U / _USCALE
        if nv > 2:  # collocation states: the interval's start state (a flat guess)
            for j in range((nv - 2) // nx):
                Z[:, nx + 2 + j * nx: nx + 2 + (j + 1) * nx] = (
                    X[:N] + (X[1:] - X[:N]) * (j + 1) / ((nv - 2) // nx + 1)) / _XSCALE
        return np.concatenate([Z.ravel(), X[N] / _XSCALE])

    def unpack(self, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        N, nx, nv = self.N, self.nx, self.nv
        v = np.asarray(v).ravel()
        Z = v[: N * (nx + nv)].reshape(N, nx + nv)
        X = np.vstack([Z[:, :nx], v[N * (nx + nv):][None, :]]) * _XSCALE
        U = Z[:, nx:nx + 2] * _USCALE
        return X, U

    def to_ocp_state(self, xp: np.ndarray, u_prev: np.ndarray, T_c: float) -> np.ndarray:
        """OCP states from plant states ``xp (..., 11)``."""
        xo = np.asarray(xp) @ self.plant.to_ocp.T
        n = xo.shape[0] if xo.ndim == 2 else None
        if n is None:
            return np.concatenate([xo, u_prev, [T_c]])
        return np.column_stack([xo, u_prev, np.full(n, T_c)])

    def to_plant_state(self, X: np.ndarray) -> np.ndarray:
        return np.asarray(X)[..., :11] @ self.plant.to_plant.T

    # -- another vehicle -----------------------------------------------------------------------
    def for_setup(self, setup: EventSetup) -> EventNLP:
        """This NLP for the same event on another vehicle: built solver shared, the vehicle's
        numbers as parameter values (a parametric NLP only).

        Raises
        ------
        ValueError
            When the NLP is not parametric, or ``setup`` differs in what it folds in (the
            engine, the gear ratios, the event's timing; see
            :func:`hevopt.ocp.plantparams.structure`), or its ripple path has more poles than
            the NLP's slots.
        """
        if self.layout is None:
            raise ValueError("the NLP folds its vehicle in (built without parametric=True)")
        if setup.plant_config.is_vehicle:
            setup = replace(setup, plant_config=DRIVELINE)
        pl = _plant_data(setup, self.ocp)
        if structure(setup, pl) != self.structure:
            raise ValueError("the vehicle differs from the NLP's in its engine, gear ratios or "
                             "event timing (built into the NLP)")
        theta = plant_parameters(pl, setup.p, self.layout)
        err = check_parameters(pl, theta, self.layout)
        if err > 1e-9:  # pragma: no cover - a guard on the quadratic form
            raise ValueError(f"the plant's parameter form is off by {err:.1e}")
        view = copy.copy(self)
        view.setup, view.plant, view.theta = setup, pl, theta
        view.build_time_s = 0.0
        return view

    # -- solving -------------------------------------------------------------------------------
    def interpolate_multipliers(self, raw: Mapping[str, Any], t_from: np.ndarray,
                                t_to: np.ndarray) -> dict[str, np.ndarray]:
        """A solution's multipliers moved to another grid of the same N (linear in time)."""
        N, nz, nx = self.N, self.nx + self.nv, self.nx
        nrk = nx + self._stage_nlp.nc
        lg = np.asarray(raw["lam_g"])
        lx = np.asarray(raw["lam_x"])
        G = _interp_rows(t_to[:-1], t_from[:-1], lg[: N * nrk].reshape(N, nrk))
        Xz = _interp_rows(t_to[:-1], t_from[:-1], lx[: N * nz].reshape(N, nz))
        return {"lam_g": np.concatenate([G.ravel(), lg[N * nrk:]]),
                "lam_x": np.concatenate([Xz.ravel(), lx[N * nz:]])}

    def warm_solver(self, progress: bool = False, resolve: int | None = None,
                    polish: bool = False) -> ca.Function:
        """The IPOPT solver for a start from a solution and its multipliers: of this problem
        on another grid (the polish, :data:`_WARM_START`), or of another vehicle with the
        options ``_RESOLVE[resolve]`` (:data:`_RESOLVE`; ``polish``: a re-solve's polish,
        :data:`_WARM_START` with :data:`_RESOLVE_LINEAR`)."""
        # three option sets: a cold solve's polish, a re-solve's first solve (by ``resolve``),
        # and a re-solve's polish (the same whatever its first solve's options: one solver)
        name: str | int = ("polish" if resolve is None else "resolve-polish" if polish
                           else resolve)
        key = (progress, name)
        if key not in self._warm_solvers:
            opts = self._solver_options(progress=progress)
            opts["ipopt"].update(_WARM_START if resolve is None else
                                 {**_WARM_START, **_RESOLVE_LINEAR} if polish else
                                 _RESOLVE[resolve])
            if progress:
                self.progress_solver()  # makes the progress callback
                opts["iteration_callback"] = self._callback
            self._warm_solvers[key] = self._stage_nlp.nlp("ipopt", opts)
        return self._warm_solvers[key]

    def solve(self, v0: np.ndarray, bounds: NLPBounds, grid: PhaseGrid,
              pg: np.ndarray, *, progress: bool = False, lam: Mapping[str, np.ndarray] | None
              = None, resolve: int | None = None, polish: bool = False) -> dict[str, Any]:
        """Solve once; returns the raw solution, the solver's status and statistics.

        ``lam`` (``lam_x``, ``lam_g``): initial multipliers, from which (and ``v0``) IPOPT
        starts as they are (:meth:`warm_solver`; ``resolve``: a re-solve, from another
        vehicle's solution with the options ``_RESOLVE[resolve]`` or, ``polish``, its polish).
        """
        solver = self.progress_solver() if progress else self.solver
        if lam is not None and self.tr.solver == "ipopt":
            solver = self.warm_solver(progress, resolve, polish)
        p = np.concatenate([pg, self.theta, grid.Q.T.ravel()])
        args: dict[str, Any] = dict(x0=v0, p=p, **bounds.args())
        if lam is not None:
            args.update(lam_x0=lam["lam_x"], lam_g0=lam["lam_g"])
        if progress and self.tr.solver == "ipopt":
            self._callback.reset(bounds.args())
        t0 = time.perf_counter()
        sol = solver(**args)
        wall = time.perf_counter() - t0
        st = solver.stats()
        status = str(st.get("return_status", "unknown"))
        ok = bool(st.get("success", False))
        if self.tr.solver == "fatrop":
            status = "Solve_Succeeded" if ok else f"fatrop_return_flag_{status}"
        return {"v": np.array(sol["x"]).ravel(), "f": float(sol["f"]),
                "lam_x": np.array(sol["lam_x"]).ravel(), "lam_g": np.array(sol["lam_g"]).ravel(),
                "g": np.array(sol["g"]).ravel(), "status": status, "success": ok,
                "iterations": int(st.get("iter_count", -1)), "solve_time_s": wall, "p": p}

    def constraint_report(self, v: np.ndarray, bounds: NLPBounds,
                          grid: PhaseGrid, pg: np.ndarray, T_c: float
                          ) -> list[dict[str, Any]]:
        """Constraints that are violated or at their limits at ``v``, worst first."""
        p = np.concatenate([pg, self.theta, grid.Q.T.ravel()])
        g = np.array(self.g_fun(v, p)).ravel()
        N, nx, nc = self.N, self.nx, self._stage_nlp.nc
        t = self.node_times(grid, T_c)
        G = g[: N * (nx + nc)].reshape(N, nx + nc)
        lbg = bounds.lbg[: N * (nx + nc)].reshape(N, nx + nc)
        ubg = bounds.ubg[: N * (nx + nc)].reshape(N, nx + nc)
        out = []
        dyn = np.max(np.abs(G[:, :nx]), axis=1)
        if dyn.max() > 1e-4:
            k = int(np.argmax(dyn))
            out.append({"constraint": "dynamics (infeasible trajectory)", "violation": dyn[k],
                        "t_s": t[k]})
        for i, name in enumerate(CONSTRAINTS):
            val = G[:, nx + i]
            viol = np.maximum(val - ubg[:, nx + i], lbg[:, nx + i] - val)
            k = int(np.argmax(viol))
            act = np.max(np.abs(val))
            if viol[k] > 1e-5 or act > 0.98:
                out.append({"constraint": name, "violation": float(max(viol[k], 0.0)),
                            "t_s": float(t[k]), "max_fraction_of_limit": float(act)})
        X, _ = self.unpack(v)
        lbx, ubx = bounds.lbx, bounds.ubx
        vs = np.asarray(v)
        bviol = np.maximum(vs - ubx, lbx - vs)
        nz = nx + self.nv
        idx = np.arange(vs.size)
        node = np.minimum(idx // nz, N)
        comp = np.where(idx < N * nz, idx % nz, idx - N * nz)
        names = list(OCP_STATES) + ["T_MG1_cmd", "T_MG2_cmd"] + [f"colloc{i}" for i in
                                                              range(self.nv - 2)]
        scale = np.concatenate([_XSCALE, _USCALE, np.tile(_XSCALE, (self.nv - 2) // nx)])
        for c_ in np.unique(comp[bviol > 1e-6]):
            m = comp == c_
            k = int(np.argmax(np.where(m, bviol, -np.inf)))
            out.append({"constraint": f"bound on {names[c_]}",
                        "violation": float(bviol[k] * scale[c_]), "t_s": float(t[node[k]])})
        out.sort(key=lambda r: -r["violation"])
        return out


def build_event_nlp(ocp: TorqueOCP, setup: EventSetup, tr: Transcription, *,
                    lifted: bool = True, parametric: bool = False) -> EventNLP:
    """Build the NLP of ``ocp`` on ``setup`` (nominal plant) with transcription ``tr``.

    ``lifted=False`` derives the stage Jacobian and Hessian by CasADi's AD straight through
    the engine torque instead of by the chain rule through it (:mod:`hevopt.lifted`): the same
    derivatives at about twice the cost, for comparisons.
    ``parametric=True`` takes the vehicle's numbers as NLP parameters
    (:mod:`hevopt.ocp.plantparams`), so that :meth:`EventNLP.for_setup` re-uses it for another
    vehicle of the same structure.
    """
    return EventNLP(ocp, setup, tr, lifted=lifted, parametric=parametric)
