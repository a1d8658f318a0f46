"""Optimal MG1/MG2 torque trajectories for engine cranking and shutdown.

What is solved (the OCP as data, :class:`TorqueOCP`) is kept apart from how it is solved
(:class:`Transcription`: multiple shooting with a fixed-step RK4 integrator or direct
collocation, the number of intervals ``N`` and the NLP solver, all chosen at solve time).

The plant is :func:`hevopt.plant.event_plant` (torsional chain, crank-angle-resolved engine
torque, first-order motor torque lags) with the nominal vehicle's parameters; its states are
re-coordinated so that the motor speeds are states (their limits become simple bounds).

States (:data:`OCP_STATES`)
    ``theta_e`` crank angle (rad), the damper, half-shaft and tyre twists (rad), ``w_e``,
    ``w_mg1``, ``w_mg2``, ``w_w``, ``w_b`` (rad/s), the actual motor torques ``T_mg1``,
    ``T_mg2`` (N m), the commands in force ``u1_prev``, ``u2_prev`` (N m, for the torque rate
    limit) and the cranking (or run-down) time ``T_c`` (s, constant along the horizon).
Controls
    The MG1 and MG2 torque commands (N m), held over each interval (the controller's
    zero-order hold).

Horizon. The event's whole simulated window ``[-pre_time, duration]`` (see
:mod:`hevopt.simulate`), in three phases: before ``t = 0`` (steady cruise, or idle before a
stop), the crank (rest to idle) or run-down (idle to rest) over ``[0, T_c]``, and what follows
up to ``duration`` (ignition and idle, or rest). ``T_c`` is given or a decision variable within
bounds (the middle and last phases are then time-scaled); a free ``T_c`` is afterwards rounded
to the controller's grid and the OCP solved again there ("polish") so that the torques replay
exactly at the controller's samples; the polish starts from the free-time solution and its
multipliers moved to that grid (IPOPT's warm start), so it refines that optimum.

Constraints (at every interval's start; ``h`` the interval)
    * each motor's torque envelope: ``|u| <= T_max`` (bounds) and ``|u w| <= P_max (1 - margin)``;
    * speed limit ``|w_mg| <= w_max`` (bounds);
    * torque rate ``|u_k - u_(k-1)| <= R h``;
    * battery: ``|P_el,1 + P_el,2| <= P_bat`` with ``P_el = P / eta`` when motoring and
      ``P eta`` when generating, on the actual torques and speeds (a smooth, conservative
      approximation of the kink, see :func:`_electrical_upper`);
    * the driver's wheel torque held within a band: ``|T_shaft - T_road| <= band``;
    * start: ``w_e >= 0`` throughout and ``w_e >= idle`` (within ``post_speed_band`` above it)
      from the end of cranking on; stop: ``w_e >= 0`` throughout (no reverse rotation), ``w_e = 0``
      at ``T_c`` and at rest (``w_e <= rest_speed_tol``) after it; optionally the crank angle at
      rest ``theta_e(T_c) = target + k 4 pi / cylinders`` (``k`` the nearest from the warm start).

Objective ``J = int_(-pre)^(duration) [w_a (a_x/a_ref)^2 + w_j (j/j_ref)^2
+ w_r sum_i ((du_i/dt)/r_ref)^2 + w_e P_bat/P_ref] dt / t_ref`` with ``a_ref = 1 m/s^2``,
``j_ref = 10 m/s^3``, ``r_ref = 10^4 N m/s``, ``P_ref = 10 kW``, ``t_ref = 1 s``; the weights
are dimensionless (problem file). Body acceleration and jerk are integrated along the RK4
stages (or the collocation quadrature), the rate term is ``sum (du)^2 / h``. With
``weights.ripple_robust = sigma^2 > 0`` the integrand also holds ``sigma^2 (|G(j n w_e)|
dT / a_ref)^2``: the body acceleration that an error ``sigma`` of the ripple model would cause,
``G`` the closed-loop path from the engine's ripple to ``a_x`` (:func:`ripple_path`, with the
feedback ``f`` the plan runs with) at the firing frequency. A plan that cancels the model ripple
exactly is otherwise free to linger where the firing frequency is low and the path gain high.
With ``weights.crank_robust = sigma^2 > 0`` (rad^2) it also holds ``sigma^2 (|G(j n w_e)|
d(dT)/d theta / a_ref)^2``: ``ocp_feedback`` compensates the ripple at the *measured* crank
angle, so an angle error ``sigma`` becomes a torque error ``sigma d(dT)/d theta`` at the
ripple's source; a plan that passes the steep compression flanks where the path gain is high is
exposed to it.

The stage functions are evaluated for all intervals with ``map`` on ``$HEVOPT_THREADS`` threads
(default: the machine's cores, at most 4).

NLP. Built from SX stage functions with exact first and second derivatives, derived once per
stage and evaluated for all stages with ``map``; the Jacobian and the (block-diagonal) Hessian of
the Lagrangian are assembled from the stage blocks and handed to the solver through its function
cache, so neither IPOPT nor fatrop differentiates the whole NLP. The stage derivatives go
through the engine torque (the plant's only crank-angle dependence, called at every RK4 stage)
by the chain rule with its own derivatives, taken once per call (:mod:`hevopt.lifted`): half
the instructions of CasADi's Hessian straight through it. The stage Jacobian's function also
returns the stage constraints and the gradient's the stage cost, so IPOPT's calls for a
derivative with its function's value cost one stage evaluation, not two. The plant's parameters are
numeric constants in the stage functions (folded at build time); the cruise load, limits,
weights, ignition schedule and time grid are NLP parameters, so a sweep over the cranking time
or a limit re-solves without rebuilding.
"""

from __future__ import annotations

import ctypes
import functools
import math
import os
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np

from .config import Table
from .errors import NoSolutionError, ProblemError
from .jitcache import compile_functions
from .lifted import LiftedDerivatives, Lifting
from .plant import PLANT_OUTPUTS, PLANT_STATES, event_plant, event_plant_parts
from .solvephases import OCPSolveError, solve_phases, total_iterations
from .strategies import FeedforwardTable, Strategy, StrategyKind, parse_feedback_gain

if TYPE_CHECKING:
    from .problem import ProblemContext
    from .simulate import EventSetup

__all__ = [
    "EVENT_STRATEGIES",
    "LOOKUP_COLUMNS",
    "OCP_STATES",
    "SOLVERS",
    "TRANSCRIPTIONS",
    "EventNLP",
    "OCPLimits",
    "OCPSolution",
    "OCPWeights",
    "Resimulation",
    "RipplePath",
    "TorqueOCP",
    "Transcription",
    "build_event_nlp",
    "feedforward_table",
    "ocp_feedback_strategy",
    "ocp_strategy",
    "parse_ocp_table",
    "parse_transcription",
    "resimulate",
    "ripple_path",
    "solve_event_ocp",
    "write_lookup_table",
]

OCP_STATES = ("theta_e", "phi_Dp", "phi_Ds", "phi_Ti", "w_e", "w_mg1", "w_mg2", "w_w", "w_b",
              "T_mg1", "T_mg2", "u1_prev", "u2_prev", "T_c")
"""OCP state coordinates (rad, rad/s, N m, s)."""

_XSCALE = np.array([10.0, 0.1, 0.01, 1e-3, 100.0, 100.0, 100.0, 10.0, 10.0,
                    100.0, 100.0, 100.0, 100.0, 1.0])
"""Typical magnitudes of the OCP states (the NLP's variables are divided by them)."""
_USCALE = np.array([100.0, 100.0])

TRANSCRIPTIONS = ("multiple-shooting", "collocation")
SOLVERS = ("ipopt", "fatrop")
HESSIANS = ("exact", "gauss-newton")

A_REF, J_REF, R_REF, P_REF = 1.0, 10.0, 1.0e4, 1.0e4
"""Reference scales of the objective's terms (m/s^2, m/s^3, N m/s, W)."""

_EL_SMOOTH_W = 100.0
"""Width (W) of the smooth |P| in the electrical power: an error of at most 0.11 x 100 W."""

# global NLP parameters
_PG = ("T_road", "fire_f0", "fire_f1", "fire_eT", "fire_t0", "fire_ramp", "P_bat", "band",
       "margin", "w_a", "w_j", "w_r", "w_e", "w_rip", "w_crk")
_PQ = ("a", "b", "c", "d")
"""Per-interval parameters: ``h = a + b T_c`` and start time ``t = c + d T_c``."""


def _threads() -> int:
    """``$HEVOPT_THREADS`` if it is a positive integer, else the machine's cores (at most 4)."""
    try:
        return max(1, int(os.environ["HEVOPT_THREADS"]))
    except (KeyError, ValueError):
        return min(os.cpu_count() or 1, 4)


_WARM_START: dict[str, Any] = {"warm_start_init_point": "yes", "warm_start_bound_push": 1e-4,
                               "warm_start_mult_bound_push": 1e-4, "mu_init": 1e-4}
"""IPOPT's options for a start from a solution and its multipliers (the polish). Measured on
crank-ocp.toml and the tests' small start: 1e-4 for the pushes and the first barrier
parameter took 2 and 4 iterations; 1e-6 took 8 and 9; 1e-8 took 2 and 77 (the small start then
left for another local optimum, as a start from the point alone does, 90 and 73)."""

_PAR = ("thread", _threads())
"""How the stage functions are mapped over the intervals (CasADi ``map`` with threads)."""

CONSTRAINTS = ("rate_mg1", "rate_mg2", "power_mg1", "power_mg2", "battery", "wheel_torque")
"""Path constraints per interval, each scaled to [-1, 1]."""


# ---------------------------------------------------------------------------------------------
# the problem as data

@dataclass(frozen=True)
class OCPWeights:
    """Dimensionless weights of the objective's terms (see the module docstring)."""

    accel: float = 1.0
    jerk: float = 1e-3
    torque_rate: float = 1e-3
    energy: float = 1e-4
    ripple_robust: float = 0.0
    """Weight ``sigma^2`` of the ripple-robustness term: the mean square body acceleration
    that an error ``sigma`` (relative) of the engine's ripple model would cause through the
    closed-loop ripple path (:func:`ripple_path`); 0 leaves the term out."""
    crank_robust: float = 0.0
    """Weight ``sigma^2`` (rad^2) of the crank-angle robustness term: the mean square body
    acceleration that an error ``sigma`` of the measured crank angle would cause through the
    ripple compensation of ``ocp_feedback`` (a torque error ``sigma d(dT)/d theta``) and the
    closed-loop ripple path; 0 leaves the term out."""

    @property
    def robust(self) -> bool:
        """Whether a robustness term (and so the ripple path) is in the objective."""
        return self.ripple_robust > 0 or self.crank_robust > 0


@dataclass(frozen=True)
class OCPLimits:
    """Limits beyond the vehicle's motor and battery ratings.

    Attributes
    ----------
    wheel_torque_band_nm
        Half-width of the band the half-shaft torque (both shafts, N m) stays in around the
        road load the driver asks for.
    battery_power_w
        Battery power limit (W); ``None`` takes the vehicle's.
    limit_margin
        Fraction kept free below each motor's power envelope (the controller clips at the
        speed it measured one period earlier).
    post_speed_band
        Start: the engine stays in ``[idle, (1 + band) idle]`` after cranking.
    rest_speed_tol_rad_s
        Stop: the engine counts as at rest below this speed (rad/s) after ``T_c``.
    """

    wheel_torque_band_nm: float = 100.0
    battery_power_w: float | None = None
    limit_margin: float = 0.01
    post_speed_band: float = 0.2
    rest_speed_tol_rad_s: float = 0.1


@dataclass(frozen=True)
class TorqueOCP:
    """Optimal motor torques for one start or stop event.

    Attributes
    ----------
    event
        ``"start"`` or ``"stop"``.
    crank_time_s
        ``(lo, hi)``: time to reach idle (start) or rest (stop) from ``t = 0`` (s); given when
        ``lo == hi``, else free within the bounds.
    ignition
        Start only: ``"after-crank"`` fires ``fire_delay`` after ``T_c``; ``"scheduled"`` at the
        event spec's ``ramp_time + fire_delay`` (as the event simulator does), whatever ``T_c``.
    target_rest_crank_rad
        Stop only: crank angle at rest (rad from cylinder 1's firing TDC, modulo one firing
        interval), or ``None``.
    weights, limits
        Objective weights and extra limits.
    feedback_gain
        Transfer-path feedback ``f`` (N m s/rad) the plan will run with, for the closed-loop
        ripple path of the ripple-robustness term (``None``: the open-loop path).
    """

    event: str
    crank_time_s: tuple[float, float]
    ignition: str = "after-crank"
    target_rest_crank_rad: float | None = None
    weights: OCPWeights = field(default_factory=OCPWeights)
    limits: OCPLimits = field(default_factory=OCPLimits)
    feedback_gain: float | None = None

    @property
    def free_time(self) -> bool:
        return self.crank_time_s[1] > self.crank_time_s[0]

    def to_dict(self) -> dict[str, Any]:
        return {"event": self.event, "crank_time_s": list(self.crank_time_s),
                "free_time": self.free_time, "ignition": self.ignition,
                "target_rest_crank_deg": (None if self.target_rest_crank_rad is None
                                          else math.degrees(self.target_rest_crank_rad)),
                "weights": self.weights, "limits": self.limits,
                "feedback_gain": self.feedback_gain}


@dataclass(frozen=True)
class Transcription:
    """How the OCP becomes an NLP and which solver solves it.

    Attributes
    ----------
    method
        ``"multiple-shooting"`` (fixed-step RK4 over each interval) or ``"collocation"``
        (Legendre points, ``degree`` per interval).
    N
        Number of intervals over the whole horizon (``None``: one per controller period).
    rk4_steps
        RK4 steps per interval (multiple shooting).
    degree
        Collocation points per interval.
    solver
        ``"ipopt"`` or ``"fatrop"``.
    hessian
        ``"exact"`` (second derivatives of the Lagrangian) or ``"gauss-newton"`` (of the
        least-squares objective terms only; first derivatives stay exact).
    tol, max_iter
        Solver tolerance and iteration limit.
    jit
        Compile the stage functions to C with the system's C compiler (``gcc -O1``), cached
        on disk by the hash of the generated code, loaded only when the cache's manifest and
        permissions vouch for them (:func:`hevopt.jitcache.compile_functions`); without a
        compiler (or with ``HEVOPT_JIT=0``) CasADi's virtual machine evaluates them.
    """

    method: str = "multiple-shooting"
    N: int | None = None
    rk4_steps: int = 1
    degree: int = 3
    solver: str = "ipopt"
    hessian: str = "exact"
    tol: float = 1e-6
    max_iter: int = 300
    jit: bool = True


# ---------------------------------------------------------------------------------------------
# stage-wise NLP with custom exact derivatives

class _StageNLP:
    """An NLP over ``N`` intervals: ``z_k = [x_k, v_k]`` (state, interval variables), ``x_N``.

    ``stage(z, pg, q) -> (x_next, c, l, r)`` and ``term(x, pg) -> (c_N, l_N)`` are SX
    functions; ``q`` are per-interval parameters (a column per interval) and ``r`` residuals
    whose ``r^T r / 2`` is the quadratic part of ``l``. Constraints are ordered
    ``[x_1 - F(z_0), c_0, x_2 - F(z_1), c_1, ..., c_N]``, the structure fatrop expects. The
    first derivatives are those of the stage functions, assembled blockwise; the Hessian of the
    Lagrangian is exact (``hessian="exact"``) or the Gauss-Newton ``J_r^T J_r``
    (``"gauss-newton"``, which leaves out the curvature of the dynamics and constraints).
    ``stage`` takes a fourth argument, the function ``phi`` it calls for its nonlinearity (the
    engine torque); with ``lifted`` the stage Jacobian and Hessian are assembled by the chain
    rule through those calls (:mod:`hevopt.lifted`), else CasADi differentiates through them.
    """

    def __init__(self, nx: int, nv: int, npg: int, nq: int, N: int,
                 stage: Callable[..., tuple[ca.SX, ca.SX, ca.SX, ca.SX]],
                 term: Callable[..., tuple[ca.SX, ca.SX]], phi: ca.Function,
                 hessian: str = "exact", jit: bool = False, lifted: bool = True) -> None:
        self.nx, self.nv, self.N, self.npg, self.nq = nx, nv, N, npg, nq
        nz = nx + nv
        self.nz = nz
        z = ca.SX.sym("z", nz)
        xN = ca.SX.sym("xN", nx)
        pg = ca.SX.sym("pg", npg)
        q = ca.SX.sym("q", nq)
        xn, c, l, r = stage(z, pg, q, phi)
        cN, lN = term(xN, pg)
        self.nc, self.ncN = c.numel(), cN.numel()
        lam_f = ca.SX.sym("lam_f")
        lam = ca.SX.sym("lam", nx + self.nc)
        lamN = ca.SX.sym("lamN", self.ncN)
        gk = ca.vertcat(-xn, c)
        lag = lam_f * l + ca.dot(lam, gk)
        grad_l = ca.gradient(l, z)  # reverse mode on the direct graph: cheaper than lifted
        if lifted:
            # derivatives through phi by the chain rule, phi's taken once per call
            lift = Lifting(phi)
            xn_l, c_l, l_l, r_l = stage(z, pg, q, lift)
            d = LiftedDerivatives(z, lift)
            gk_l = ca.vertcat(-xn_l, c_l)
            gk_val, J = d.value_jacobian(gk_l)
            if hessian == "exact":
                grad_lag, H = d.gradient_hessian(lam_f * l_l + ca.dot(lam, gk_l))
            else:
                Jr = d.jacobian(r_l)
                H = lam_f * ca.mtimes(Jr.T, Jr)
                grad_lag = lam_f * grad_l + ca.mtimes(J.T, lam)
        else:
            gk_val, J = gk, ca.jacobian(gk, z)
            grad_lag = ca.gradient(lag, z)
            if hessian == "exact":
                H = ca.hessian(lag, z)[0]
            else:
                Jr = ca.jacobian(r, z)
                H = lam_f * ca.mtimes(Jr.T, Jr)
        Hu = ca.triu(H)
        JN = ca.jacobian(cN, xN)
        lagN = lam_f * lN + ca.dot(lamN, cN)
        HN = ca.hessian(lagN, xN)[0]
        HNu = ca.triu(HN)
        self.J_sp, self.H_sp, self.Hu_sp = J.sparsity(), H.sparsity(), Hu.sparsity()
        self.JN_sp, self.HN_sp, self.HNu_sp = JN.sparsity(), HN.sparsity(), HNu.sparsity()
        self.f_eval = ca.Function("stage_eval", [z, pg, q], [xn, c, l])
        self.f_grad = ca.Function("stage_grad", [z, pg, q], [l, grad_l])
        # the Jacobian's function returns the constraint values too (IPOPT asks for both at
        # once) and the gradient's the objective: one stage evaluation less per call each
        self.f_jac = ca.Function("stage_jac", [z, pg, q], [gk_val, J.nz[:]])
        self.f_hess = ca.Function("stage_hess", [z, pg, q, lam_f, lam],
                                  [H.nz[:], Hu.nz[:], grad_lag])
        self.t_eval = ca.Function("term_eval", [xN, pg], [cN, lN])
        self.t_grad = ca.Function("term_grad", [xN, pg], [lN, ca.gradient(lN, xN)])
        self.t_jac = ca.Function("term_jac", [xN, pg], [JN.nz[:]])
        self.t_hess = ca.Function("term_hess", [xN, pg, lam_f, lamN],
                                  [HN.nz[:], HNu.nz[:], ca.gradient(lagN, xN)])
        self.jit_info = "off"
        self.f_eval_fast = self.f_eval
        if jit:
            fs, self.jit_info = compile_functions([self.f_eval, self.f_grad, self.f_jac,
                                                   self.f_hess])
            self.f_eval_fast, self.f_grad, self.f_jac, self.f_hess = fs

    @property
    def n_var(self) -> int:
        return self.N * self.nz + self.nx

    @property
    def n_con(self) -> int:
        return self.N * (self.nx + self.nc) + self.ncN

    def _block_diag(self, sp: ca.Sparsity, spN: ca.Sparsity, vals: ca.MX, valN: ca.MX
                    ) -> ca.MX:
        N, nz, n = self.N, self.nz, self.n_var
        r, c = (np.array(a, dtype=np.int64) for a in sp.get_triplet())
        rN, cN = (np.array(a, dtype=np.int64) for a in spN.get_triplet())
        off = (np.arange(N, dtype=np.int64) * nz)[:, None]
        rows = np.concatenate([(r[None, :] + off).ravel(), rN + N * nz])
        cols = np.concatenate([(c[None, :] + off).ravel(), cN + N * nz])
        s = ca.Sparsity.triplet(n, n, rows.tolist(), cols.tolist())
        if s.nnz() != rows.size:
            raise RuntimeError("overlapping Hessian blocks")
        perm = np.lexsort((rows, cols))
        return ca.MX(s, ca.vertcat(ca.vec(vals), valN)[perm.tolist()])

    def nlp(self, solver: str, opts: Mapping[str, Any]) -> ca.Function:
        """An ``nlpsol`` for this NLP; parameters ``p = [pg, vec(Q)]``."""
        N, nx, nz, nc = self.N, self.nx, self.nz, self.nc
        nrk = nx + nc
        V = ca.MX.sym("V", self.n_var)
        P = ca.MX.sym("P", self.npg + self.nq * N)
        pg = P[: self.npg]
        Q = ca.reshape(P[self.npg:], self.nq, N)
        Z = ca.reshape(V[: N * nz], nz, N)
        XN = V[N * nz:]
        Xnext = ca.horzcat(Z[:nx, 1:], XN)
        def fg(fun: ca.Function) -> tuple[ca.MX, ca.MX]:
            xn, c, l = fun.map(N, *_PAR)(Z, pg, Q)
            cN, lN = self.t_eval(XN, pg)
            return (ca.sum2(l) + lN, ca.vertcat(ca.vec(ca.vertcat(Xnext - xn, c)), cN))

        f, g = fg(self.f_eval)  # the oracle (differentiable: CasADi derives nlp_grad from it)
        f_fast, g_fast = fg(self.f_eval_fast) if self.f_eval_fast is not self.f_eval else (f, g)
        lg, gl = self.f_grad.map(N, *_PAR)(Z, pg, Q)
        lgN, glN = self.t_grad(XN, pg)
        f_of_grad = ca.sum2(lg) + lgN
        grad_f = ca.vertcat(ca.vec(gl), glN)
        # constraint Jacobian: stage blocks, +I on the next state, terminal block
        Jr, Jc = (np.array(a, dtype=np.int64) for a in self.J_sp.get_triplet())
        JNr, JNc = (np.array(a, dtype=np.int64) for a in self.JN_sp.get_triplet())
        k = np.arange(N, dtype=np.int64)[:, None]
        ix = np.arange(nx, dtype=np.int64)[None, :]
        rows = np.concatenate([(Jr[None, :] + k * nrk).ravel(), (ix + k * nrk).ravel(),
                               JNr + N * nrk])
        cols = np.concatenate([(Jc[None, :] + k * nz).ravel(), (ix + (k + 1) * nz).ravel(),
                               JNc + N * nz])
        sp = ca.Sparsity.triplet(self.n_con, self.n_var, rows.tolist(), cols.tolist())
        if sp.nnz() != rows.size:
            raise RuntimeError("overlapping Jacobian entries")
        perm = np.lexsort((rows, cols))
        gkv, jk = self.f_jac.map(N, *_PAR)(Z, pg, Q)
        jv = ca.vertcat(ca.vec(jk), ca.DM.ones(N * nx), self.t_jac(XN, pg))
        jac_g = ca.MX(sp, jv[perm.tolist()])
        gkv = gkv + ca.vertcat(Xnext, ca.MX.zeros(nc, N))
        g_of_jac = ca.vertcat(ca.vec(gkv), self.t_eval(XN, pg)[0])
        lam_f = ca.MX.sym("lam_f")
        lam_g = ca.MX.sym("lam_g", self.n_con)
        Lk = ca.reshape(lam_g[: N * nrk], nrk, N)
        LN = lam_g[N * nrk:]
        Hm, Hum, gLm = self.f_hess.map(N, *_PAR)(Z, pg, Q, lam_f, Lk)
        HN, HNu, gLN = self.t_hess(XN, pg, lam_f, LN)
        # gradient of the Lagrangian: the +I of x_(k+1) in each gap-closing constraint
        lam_dyn = Lk[:nx, :]
        shift = ca.vertcat(ca.MX.zeros(nz, 1),
                           ca.vec(ca.vertcat(lam_dyn[:, : N - 1],
                                             ca.MX.zeros(nz - nx, N - 1))),
                           lam_dyn[:, N - 1])
        grad_lag = ca.vertcat(ca.vec(gLm), gLN) + shift
        nlp = {"x": V, "p": P, "f": f, "g": g}
        o = dict(opts)
        if solver == "ipopt":
            hess = self._block_diag(self.Hu_sp, self.HNu_sp, Hum, HNu)
            o["cache"] = {
                "nlp_f": ca.Function("nlp_f", [V, P], [f_fast]),
                "nlp_g": ca.Function("nlp_g", [V, P], [g_fast]),
                "nlp_grad_f": ca.Function("nlp_grad_f", [V, P], [f_of_grad, grad_f]),
                "nlp_jac_g": ca.Function("nlp_jac_g", [V, P], [g_of_jac, jac_g]),
                "nlp_hess_l": ca.Function("nlp_hess_l", [V, P, lam_f, lam_g], [hess]),
            }
        elif solver == "fatrop":
            hess = self._block_diag(self.H_sp, self.HN_sp, Hm, HN)
            o["cache"] = {
                "nlp_f": ca.Function("nlp_f", [V, P], [f_fast]),
                "nlp_g": ca.Function("nlp_g", [V, P], [g_fast]),
                "nlp_grad_f": ca.Function("nlp_grad_f", [V, P], [grad_f]),
                "nlp_jac_g": ca.Function("nlp_jac_g", [V, P], [g_of_jac, jac_g]),
                "nlp_hess_l": ca.Function("nlp_hess_l", [V, P, lam_f, lam_g],
                                          [grad_lag, hess]),
            }
            o.update(structure_detection="manual", N=N, nx=[nx] * (N + 1),
                     nu=[self.nv] * N + [0], ng=[nc] * N + [self.ncN])
        else:  # pragma: no cover - guarded by the parser
            raise ValueError(f"unknown solver {solver!r}")
        self.constraint_function = ca.Function("g", [V, P], [g_fast])
        return ca.nlpsol("torque_ocp", solver, nlp, o)


# ---------------------------------------------------------------------------------------------
# the event OCP on the plant

def _cubic(s: ca.SX) -> ca.SX:
    s = ca.fmin(ca.fmax(s, 0.0), 1.0)
    return 3 * s**2 - 2 * s**3


def _electrical_upper(P: ca.SX, eff: float) -> ca.SX:
    """A smooth upper bound of the electrical power ``P/eff (P > 0), P eff (P < 0)``.

    ``a P + b sqrt(P^2 + w^2)`` with ``a = (1/eff + eff)/2``, ``b = (1/eff - eff)/2`` is the
    exact value plus at most ``b w`` (``w`` = :data:`_EL_SMOOTH_W`); subtracting ``b w`` gives
    a lower bound. The battery constraint uses the upper one for the discharge limit and the
    lower one for the charge limit, so the smooth constraint is conservative.
    """
    a, b = (1 / eff + eff) / 2, (1 / eff - eff) / 2
    return a * P + b * ca.sqrt(P * P + _EL_SMOOTH_W**2)


@dataclass(frozen=True)
class RipplePath:
    """The linear path from the engine's torque ripple to the body acceleration.

    The event plant with the engine torque as an input (the chain is linear; the engine's
    dependence on crank angle and speed left out), the motors torque-controlled through their
    lags and, when ``f`` is given, the transfer-path feedback ``u = (s1, s2) (-f/eta)
    (w_d - w_b)`` closed around it (continuous time, without the controller's sample delay).
    Kept as the dominant modes of its partial-fraction expansion
    ``G(s) = sum r_i / (s - p_i)`` (modal truncation: modes by ``|r_i| / |Re p_i|``, as many as
    keep ``|G(j w)|`` within ``fit_tol`` of the full model over 0.2-50 Hz).

    Attributes
    ----------
    poles, residues
        Kept poles (1/s) and residues ((m/s^2)/(N m s)); complex ones come in conjugate pairs.
    orders
        Firing frequency per crank speed (cylinders / 2 for a four-stroke engine).
    feedback_gain
        ``f`` of the closed loop (N m s/rad), ``None`` for the open loop.
    dc_gain, fit_error
        ``|G(0)|`` ((m/s^2)/(N m)) of the kept modes and their largest relative error on the
        grid.
    """

    poles: tuple[complex, ...]
    residues: tuple[complex, ...]
    orders: float
    feedback_gain: float | None
    dc_gain: float
    fit_error: float

    def gain(self, w: np.ndarray) -> np.ndarray:
        """``|G(j w)|`` of the kept modes at angular frequencies ``w`` (rad/s)."""
        jw = 1j * np.asarray(w, dtype=float)[..., None]
        return np.abs(np.sum(np.array(self.residues) / (jw - np.array(self.poles)), axis=-1))

    def to_dict(self) -> dict[str, Any]:
        return {"modes_hz": sorted({round(abs(p) / (2 * math.pi), 3) for p in self.poles}),
                "n_poles": len(self.poles), "feedback_gain": self.feedback_gain,
                "dc_gain_m_s2_per_nm": self.dc_gain, "fit_error": self.fit_error}


def ripple_path(setup: EventSetup, f: float | None, *, fit_tol: float = 0.02) -> RipplePath:
    """The ripple-to-body-acceleration path of the nominal plant (:class:`RipplePath`)."""
    from .models.gearset import ring_torque_split

    v = setup.vehicle
    xs = ca.SX.sym("x", len(PLANT_STATES))
    us = ca.SX.sym("u", 2)
    ws = ca.SX.sym("w", 2)
    # the ripple scale (the plant's last parameter) symbolic: xdot depends on theta_e and w_e
    # only through T_eng, and its sensitivity to the scale is b_e dT, b_e = d xdot / d T_eng
    scale = ca.SX.sym("scale")
    xdot, y, _ = event_plant(v.engine.cylinders)(xs, us, ws, ca.vertcat(setup.p[:-1], scale))
    Y = {n: y[i] for i, n in enumerate(PLANT_OUTPUTS)}
    jac = ca.Function("ripple_jac", [xs, us, ws, scale], [
        ca.jacobian(xdot, xs), ca.jacobian(xdot, us), ca.jacobian(Y["T_eng"], xs),
        ca.jacobian(xdot, scale), Y["dT_eng"], ca.jacobian(Y["a_x"], xs),
        ca.jacobian(Y["w_d"] - Y["w_b"], xs)])
    x0 = np.asarray(setup.x0, dtype=float).copy()
    x0[0] = 0.3  # a crank angle with ripple, so that b_e = (d xdot/d scale) / dT is defined
    A, B, dTe_dx, dx_ds, dT, c_a, c_db = (np.array(m, dtype=float) for m in jac(
        x0, x0[-2:], [0.0, setup.T_road_nm], 1.0))
    b_e = dx_ds.ravel() / dT.item()
    A0 = A - np.outer(b_e, dTe_dx.ravel())
    if f is not None:
        g = v.gear_set
        s1, s2 = (float(s) for s in ring_torque_split()(g.i01, g.i02))
        A0 = A0 + B @ np.outer([s1, s2], -f / g.eta * c_db.ravel())
    lam, V = np.linalg.eig(A0)
    r = (c_a.ravel() @ V) * np.linalg.solve(V, b_e)
    w = 2 * math.pi * np.geomspace(0.2, 50.0, 200)
    full = np.abs(np.sum(r / (1j * w[:, None] - lam), axis=1))
    order = np.argsort(-np.abs(r) / np.maximum(np.abs(lam.real), 1e-9))
    keep: list[int] = []
    err = np.inf
    for i in order:
        if i in keep or abs(lam[i]) < 1e-9 or abs(r[i]) < 1e-12 * np.max(np.abs(r)):
            continue  # kept with its conjugate, or a rigid-body mode a_x does not see
        keep.append(int(i))
        if lam[i].imag != 0:  # its conjugate
            j = int(np.argmin(np.abs(lam - np.conj(lam[i])) + (np.arange(lam.size) == i)))
            keep.append(j)
        part = np.abs(np.sum(r[keep] / (1j * w[:, None] - lam[keep]), axis=1))
        err = float(np.max(np.abs(part - full) / np.maximum(full, 1e-30)))
        if err <= fit_tol:
            break
    kp, kr = lam[keep], r[keep]
    dc = float(abs(np.sum(-kr / kp)))
    return RipplePath(poles=tuple(complex(z) for z in kp), residues=tuple(complex(z) for z in kr),
                      orders=v.engine.cylinders / 2, feedback_gain=f, dc_gain=dc,
                      fit_error=err)


@dataclass(frozen=True)
class _Plant:
    """Numeric plant data for the OCP: coordinates and limits of the nominal vehicle."""

    f: ca.Function        # (xp, u, w) -> (xdot, y) with the parameters folded in
    engine: ca.Function   # [theta_e, w_e, fired] -> [T_eng, dT(, d dT/d theta)]
    rest: ca.Function     # (xp, u, w, [T_eng, dT]) -> (xdot, y): f = rest(.., engine(..))
    to_plant: np.ndarray  # 11 x 11: plant state from the first 11 OCP states
    to_ocp: np.ndarray    # inverse
    T_max: np.ndarray
    P_max: np.ndarray
    w_max: np.ndarray
    rate: np.ndarray
    eff: tuple[float, float]
    idle: float
    interval: float       # firing interval (rad)
    ripple_path: RipplePath | None = None


def _plant_data(setup: EventSetup, ocp: TorqueOCP | None = None) -> _Plant:
    v = setup.vehicle
    g = v.gear_set
    xs = ca.SX.sym("x", len(PLANT_STATES))
    us = ca.SX.sym("u", 2)
    ws = ca.SX.sym("w", 2)
    eng_f, rest_f = event_plant_parts(v.engine.cylinders)
    a = ca.SX.sym("a", 3)
    e = ca.vertcat(*eng_f(a[0], a[1], a[2], setup.p))
    if ocp is not None and ocp.weights.crank_robust > 0:
        # the ripple's slope: a crank-angle error sigma shifts the compensation by sigma dT_theta
        e = ca.vertcat(e, ca.jacobian(e[1], a[0]))
    engine = ca.Function("engine_num", [a], [e])
    es = ca.SX.sym("e", 2)
    rest = ca.Function("plant_rest_num", [xs, us, ws, es], rest_f(xs, us, ws, setup.p, es)[:2])
    f = ca.Function("plant_num", [xs, us, ws],
                    rest(xs, us, ws, engine(ca.vertcat(xs[0], xs[4], ws[0]))[:2]))
    # OCP coordinates: motor speeds instead of carrier and ring speeds (Eq. 14)
    G = np.array([[1 - g.i01, g.i01], [1 - g.i02, g.i02]])
    to_plant = np.eye(11)
    to_plant[5:7, 5:7] = np.linalg.inv(G)
    to_ocp = np.eye(11)
    to_ocp[5:7, 5:7] = G
    path = None
    if ocp is not None and ocp.weights.robust:
        path = ripple_path(setup, ocp.feedback_gain)
    return _Plant(
        ripple_path=path, f=f, engine=engine, rest=rest, to_plant=to_plant, to_ocp=to_ocp,
        T_max=np.array([v.mg1.peak_torque_nm, v.mg2.peak_torque_nm]),
        P_max=np.array([v.mg1.peak_power_w, v.mg2.peak_power_w]),
        w_max=np.array([v.mg1.max_speed_rad_s, v.mg2.max_speed_rad_s]),
        rate=np.array([v.mg1.torque_rate_limit_nm_s, v.mg2.torque_rate_limit_nm_s]),
        eff=(v.mg1.efficiency, v.mg2.efficiency), idle=v.engine.idle_speed_rad_s,
        interval=4 * math.pi / v.engine.cylinders)


_Y = {n: i for i, n in enumerate(PLANT_OUTPUTS)}


def path_constraints(u: ca.SX, rate: ca.SX, y: ca.SX, pgd: Mapping[str, ca.SX], pl: _Plant
                     ) -> ca.SX:
    """The path constraints (:data:`CONSTRAINTS`, each scaled; bounds :func:`path_bounds`) at
    an interval's start: commands ``u`` (N m) changing at ``rate`` (N m/s, ``(u - u_prev) /
    h``), the plant's outputs ``y`` there, the global parameters ``pgd``.

    The battery row is the mid point of the conservative upper and lower bounds of the
    electrical power (:func:`_electrical_upper`); its bounds are tightened by the half-width.
    """
    w_mg = ca.vertcat(y[_Y["w_mg1"]], y[_Y["w_mg2"]])
    p_bat = (_electrical_upper(y[_Y["P_mg1"]], pl.eff[0])
             + _electrical_upper(y[_Y["P_mg2"]], pl.eff[1]))
    b1 = (1 / pl.eff[0] - pl.eff[0]) / 2 * _EL_SMOOTH_W
    b2 = (1 / pl.eff[1] - pl.eff[1]) / 2 * _EL_SMOOTH_W
    return ca.vertcat(
        rate / ca.DM(pl.rate),
        u * w_mg / (ca.DM(pl.P_max) * (1 - pgd["margin"])),
        (p_bat - 0.5 * (b1 + b2)) / pgd["P_bat"],
        (y[_Y["T_shaft"]] - pgd["T_road"]) / pgd["band"],
    )


def path_bounds(pl: _Plant, P_bat: float) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper bounds of :func:`path_constraints` for a battery limit ``P_bat`` (W)."""
    bat = 1.0 - 0.5 * sum((1 / e - e) / 2 * _EL_SMOOTH_W for e in pl.eff) / P_bat
    hi = np.array([1.0, 1.0, 1.0, 1.0, bat, 1.0])
    return -hi, hi


def _path_gain(y: ca.SX, path: RipplePath) -> ca.SX:
    """``|G(j n w_e)|`` ((m/s^2)/(N m)): the ripple path's gain at the firing frequency (``n``
    firings per crank revolution, the ripple's fundamental)."""
    w = path.orders * y[_Y["w_e"]]
    re = im = 0
    for lam, r in zip(path.poles, path.residues, strict=True):
        a, b, c, d = lam.real, lam.imag, r.real, r.imag
        den = a * a + (w - b) ** 2
        re = re + (-a * c + d * (w - b)) / den
        im = im + (-a * d - c * (w - b)) / den
    return ca.sqrt(re * re + im * im)


def _robust_accels(y: ca.SX, e: ca.SX, pgd: Mapping[str, ca.SX], pl: _Plant
                   ) -> list[tuple[ca.SX, ca.SX]]:
    """``(weight, a)`` of the robustness terms: the body acceleration (m/s^2) that a unit
    error would cause through the ripple path, ``|G| dT`` for the ripple model's scale and
    ``|G| d(dT)/d theta`` for the measured crank angle (rad) of the compensation."""
    if pl.ripple_path is None:
        return []
    gain = _path_gain(y, pl.ripple_path)
    out = [(pgd["w_rip"], gain * e[1])]
    if e.numel() > 2:
        out.append((pgd["w_crk"], gain * e[2]))
    return out


def _integrand(y: ca.SX, e: ca.SX, pgd: Mapping[str, ca.SX], pl: _Plant) -> ca.SX:
    """The objective's integrand (dimensionless per second); ``e`` the engine's torque terms
    (:attr:`_Plant.engine`)."""
    p_bat = (_electrical_upper(y[_Y["P_mg1"]], pl.eff[0])
             + _electrical_upper(y[_Y["P_mg2"]], pl.eff[1]))
    out = (pgd["w_a"] * (y[_Y["a_x"]] / A_REF) ** 2 + pgd["w_j"] * (y[_Y["jerk"]] / J_REF) ** 2
           + pgd["w_e"] * p_bat / P_REF)
    for wt, a in _robust_accels(y, e, pgd, pl):
        out = out + wt * (a / A_REF) ** 2
    return out


def _residuals(y: ca.SX, e: ca.SX, pgd: Mapping[str, ca.SX], weight: ca.SX, pl: _Plant
               ) -> list[ca.SX]:
    """Least-squares residuals ``r`` of the quadratic terms: ``r^T r / 2`` is their share of
    the quadrature with ``weight`` (for the Gauss-Newton Hessian)."""
    res = [ca.sqrt(2 * weight * pgd["w_a"]) * y[_Y["a_x"]] / A_REF,
           ca.sqrt(2 * weight * pgd["w_j"]) * y[_Y["jerk"]] / J_REF]
    res += [ca.sqrt(2 * weight * wt) * a / A_REF for wt, a in _robust_accels(y, e, pgd, pl)]
    return res


def _collocation_coefficients(d: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Legendre collocation: ``C`` (derivative), ``D`` (end point), ``B`` (quadrature)."""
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


def global_params(ocp: TorqueOCP, setup: EventSetup, limits: OCPLimits | None = None,
                  weights: OCPWeights | None = None) -> np.ndarray:
    """The NLP's global parameters (:data:`_PG`) of ``ocp`` on ``setup``; ``limits`` and
    ``weights`` override the OCP's."""
    spec = setup.spec
    lim = limits or ocp.limits
    wt = weights or ocp.weights
    P_bat = lim.battery_power_w or setup.vehicle.battery.power_limit_w
    if ocp.event == "start":
        f0, f1 = 0.0, 1.0
        if ocp.ignition == "after-crank":
            eT, t0 = 1.0, spec.fire_delay_s
        else:
            eT, t0 = 0.0, spec.ramp_time_s + spec.fire_delay_s
    else:
        f0, f1, eT, t0 = 1.0, 0.0, 0.0, 0.0
    vals = dict(T_road=setup.T_road_nm, fire_f0=f0, fire_f1=f1, fire_eT=eT, fire_t0=t0,
                fire_ramp=spec.fire_ramp_s, P_bat=P_bat, band=lim.wheel_torque_band_nm,
                margin=lim.limit_margin, w_a=wt.accel, w_j=wt.jerk, w_r=wt.torque_rate,
                w_e=wt.energy, w_rip=wt.ripple_robust, w_crk=wt.crank_robust)
    return np.array([vals[k] for k in _PG], dtype=float)


CASADI_OPENBLAS = Path(ca.__file__).parent / "libcasadi-tp-openblas.so.0"
"""The OpenBLAS that CasADi bundles (MUMPS's BLAS)."""


@functools.cache
def _single_thread_blas() -> str:
    """Run the OpenBLAS that CasADi bundles for MUMPS on one thread (once); returns a note.

    MUMPS's fronts here are small (the KKT matrix is banded), so BLAS threads only compete
    with the stage functions' threads for the cores: one thread takes about 10 % off an IPOPT
    solve on two cores. ``OPENBLAS_NUM_THREADS`` or ``OMP_NUM_THREADS``, when set, are left to
    rule.
    """
    if os.environ.get("OPENBLAS_NUM_THREADS") or os.environ.get("OMP_NUM_THREADS"):
        return "as the environment sets"
    try:
        ctypes.CDLL(str(CASADI_OPENBLAS)).openblas_set_num_threads(1)
    except (OSError, AttributeError):
        return "left as it is (no bundled OpenBLAS found)"
    return "1 thread"


class EventNLP:
    """A built torque OCP for one event setup: the NLP, its layout and its bounds.

    Built once (:func:`build_event_nlp`); :meth:`solve` takes the cranking-time bounds, the
    time grid, the warm start and the limits as numbers, so sweeps and the polish re-use it.
    """

    def __init__(self, ocp: TorqueOCP, setup: EventSetup, tr: Transcription, *,
                 lifted: bool = True) -> None:
        t0 = time.perf_counter()
        self.ocp, self.setup, self.tr = ocp, setup, tr
        spec = setup.spec
        self.plant = _plant_data(setup, ocp)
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
        self._stage_nlp = _StageNLP(nx, nv, len(_PG), len(_PQ), N, self._stage, self._term,
                                    self.plant.engine, tr.hessian, tr.jit, lifted)
        opts = self._solver_options(progress=False)
        self.blas_threads = _single_thread_blas()
        self.solver = self._stage_nlp.nlp(tr.solver, opts)
        self.g_fun = self._stage_nlp.constraint_function
        self.build_time_s = time.perf_counter() - t0
        self._progress_solver: ca.Function | None = None
        self._warm_solvers: dict[bool, ca.Function] = {}

    # -- stage functions ----------------------------------------------------------------------
    def _unpack(self, z: ca.SX, pg: ca.SX, q: ca.SX
                ) -> tuple[ca.SX, ca.SX, dict[str, ca.SX], ca.SX, ca.SX, ca.SX]:
        x = z[: self.nx] * _XSCALE
        u = z[self.nx: self.nx + 2] * _USCALE
        pgd = {n: pg[i] for i, n in enumerate(_PG)}
        T_c = x[13]
        h = q[0] + q[1] * T_c
        t = q[2] + q[3] * T_c
        t_ev = pgd["fire_eT"] * T_c + pgd["fire_t0"]
        fired = pgd["fire_f0"] + (pgd["fire_f1"] - pgd["fire_f0"]) * _cubic(
            (t - t_ev) / pgd["fire_ramp"])
        return x, u, pgd, h, t, fired

    def _stage(self, z: ca.SX, pg: ca.SX, q: ca.SX, engine: Callable[[ca.SX], ca.SX]
               ) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX]:
        """One interval: ``(x_next, c, l, r)``; ``engine([theta_e, w_e, fired]) -> [T_eng,
        dT]`` is the plant's engine torque (or a :class:`~hevopt.lifted.Lifting` of it)."""
        pl = self.plant

        def f(xk: ca.SX, u: ca.SX, w: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX]:
            e = engine(ca.vertcat(xk[0], xk[4], w[0]))
            return (*pl.rest(xk, u, w, e[:2]), e)

        x, u, pgd, h, _, fired = self._unpack(z, pg, q)
        w = ca.vertcat(fired, pgd["T_road"])
        xp = ca.mtimes(ca.DM(pl.to_plant), x[:11])
        _, y0, _ = f(xp, u, w)
        if self.tr.method == "multiple-shooting":
            m = self.tr.rk4_steps
            dt = h / m
            quad = 0
            res: list[ca.SX] = []
            xk = xp
            for _ in range(m):
                k1, y1, e1 = f(xk, u, w)
                k2, y2, e2 = f(xk + dt / 2 * k1, u, w)
                k3, y3, e3 = f(xk + dt / 2 * k2, u, w)
                k4, y4, e4 = f(xk + dt * k3, u, w)
                for wq, yq, eq in ((1, y1, e1), (2, y2, e2), (2, y3, e3), (1, y4, e4)):
                    quad = quad + wq * dt / 6 * _integrand(yq, eq, pgd, pl)
                    res += _residuals(yq, eq, pgd, wq * dt / 6, pl)
                xk = xk + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            xp_next = xk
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
                cb = _Progress("ocp_progress", self._stage_nlp.n_var, self._stage_nlp.n_con,
                               len(_PG) + len(_PQ) * self.N)
                self._callback = cb
                opts = self._solver_options(progress=True)
                opts["iteration_callback"] = cb
                self._progress_solver = self._stage_nlp.nlp("ipopt", opts)
            else:
                self._progress_solver = self._stage_nlp.nlp(
                    "fatrop", self._solver_options(progress=True))
        return self._progress_solver

    # -- grid, parameters, bounds --------------------------------------------------------------
    def grid(self, T_c: float, free: bool) -> dict[str, Any]:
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
            raise ProblemError("", "ocp.crank_time_s", T_c, "a cranking time shorter than the "
                               "event's duration is expected")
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
        return {"Q": Q, "n_pre": n_pre, "n_a": n_a, "n_b": n_b,
                "T_c": n_a * h0 if not free else T_c}

    def node_times(self, grid: Mapping[str, Any], T_c: float) -> np.ndarray:
        """Times of the N + 1 nodes (s from the event's start)."""
        Q = grid["Q"]
        t = Q[2] + Q[3] * T_c
        h = Q[0] + Q[1] * T_c
        return np.append(t, t[-1] + h[-1])

    def global_params(self, limits: OCPLimits | None = None,
                      weights: OCPWeights | None = None) -> np.ndarray:
        return global_params(self.ocp, self.setup, limits, weights)

    def bounds(self, grid: Mapping[str, Any], crank: tuple[float, float], x0: np.ndarray,
               u0: np.ndarray | None, theta_rest: float | None,
               limits: OCPLimits | None = None) -> dict[str, np.ndarray]:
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
        k_end = grid["n_pre"] + grid["n_a"]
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
        return {"lbx": lbx_v, "ubx": ubx_v, "lbg": lbg, "ubg": ubg}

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

    def warm_solver(self, progress: bool = False) -> ca.Function:
        """The IPOPT solver for a start from a solution and its multipliers."""
        if progress not in self._warm_solvers:
            opts = self._solver_options(progress=progress)
            opts["ipopt"].update(_WARM_START)
            if progress:
                self.progress_solver()  # makes the progress callback
                opts["iteration_callback"] = self._callback
            self._warm_solvers[progress] = self._stage_nlp.nlp("ipopt", opts)
        return self._warm_solvers[progress]

    def solve(self, v0: np.ndarray, bounds: Mapping[str, np.ndarray], grid: Mapping[str, Any],
              pg: np.ndarray, *, progress: bool = False, lam: Mapping[str, np.ndarray] | None
              = None) -> dict[str, Any]:
        """Solve once; returns the raw solution, the solver's status and statistics.

        ``lam`` (``lam_x``, ``lam_g``): initial multipliers, from which (and ``v0``) IPOPT
        starts as they are (:meth:`warm_solver`).
        """
        solver = self.progress_solver() if progress else self.solver
        if lam is not None and self.tr.solver == "ipopt":
            solver = self.warm_solver(progress)
        p = np.concatenate([pg, grid["Q"].T.ravel()])
        args: dict[str, Any] = dict(x0=v0, p=p, **bounds)
        if lam is not None:
            args.update(lam_x0=lam["lam_x"], lam_g0=lam["lam_g"])
        if progress and self.tr.solver == "ipopt":
            self._callback.reset(bounds)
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

    def constraint_report(self, v: np.ndarray, bounds: Mapping[str, np.ndarray],
                          grid: Mapping[str, Any], pg: np.ndarray, T_c: float
                          ) -> list[dict[str, Any]]:
        """Constraints that are violated or at their limits at ``v``, worst first."""
        p = np.concatenate([pg, grid["Q"].T.ravel()])
        g = np.array(self.g_fun(v, p)).ravel()
        N, nx, nc = self.N, self.nx, self._stage_nlp.nc
        t = self.node_times(grid, T_c)
        G = g[: N * (nx + nc)].reshape(N, nx + nc)
        lbg = bounds["lbg"][: N * (nx + nc)].reshape(N, nx + nc)
        ubg = bounds["ubg"][: N * (nx + nc)].reshape(N, nx + nc)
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
        lbx, ubx = bounds["lbx"], bounds["ubx"]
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


class _Progress(ca.Callback):
    """IPOPT iteration callback: iteration, objective and constraint violation, one line each."""

    def __init__(self, name: str, nx: int, ng: int, npar: int) -> None:
        ca.Callback.__init__(self)
        self.nx, self.ng, self.npar = nx, ng, npar
        self.it = 0
        self.bounds: Mapping[str, np.ndarray] = {}
        self.construct(name, {})

    def reset(self, bounds: Mapping[str, np.ndarray]) -> None:
        self.it = 0
        self.bounds = bounds
        print("    iter   objective      constr. viol.", flush=True)

    def get_n_in(self) -> int:
        return ca.nlpsol_n_out()

    def get_n_out(self) -> int:
        return 1

    def get_name_in(self, i: int) -> str:
        return ca.nlpsol_out(i)

    def get_name_out(self, i: int) -> str:
        return "ret"

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        n = ca.nlpsol_out(i)
        if n == "f":
            return ca.Sparsity.scalar()
        if n in ("x", "lam_x"):
            return ca.Sparsity.dense(self.nx)
        if n in ("g", "lam_g"):
            return ca.Sparsity.dense(self.ng)
        if n == "lam_p":
            return ca.Sparsity.dense(self.npar)
        return ca.Sparsity(0, 0)

    def eval(self, arg: list[Any]) -> list[Any]:
        f = float(arg[1])
        g = np.array(arg[2]).ravel()
        b = self.bounds
        viol = 0.0
        if b:
            viol = float(max(np.max(np.maximum(g - b["ubg"], b["lbg"] - g), initial=0.0), 0.0))
        print(f"    {self.it:4d}  {f:13.6e}  {viol:11.3e}", flush=True)
        self.it += 1
        return [0]


def build_event_nlp(ocp: TorqueOCP, setup: EventSetup, tr: Transcription, *,
                    lifted: bool = True) -> EventNLP:
    """Build the NLP of ``ocp`` on ``setup`` (nominal plant) with transcription ``tr``.

    ``lifted=False`` derives the stage Jacobian and Hessian by CasADi's AD straight through
    the engine torque instead of by the chain rule through it (:mod:`hevopt.lifted`): the same
    derivatives at about twice the cost, for comparisons.
    """
    return EventNLP(ocp, setup, tr, lifted=lifted)


# ---------------------------------------------------------------------------------------------
# solutions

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
        Optimal objective value (dimensionless, see the module docstring).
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

    def to_dict(self) -> dict[str, Any]:
        return {"status": self.status, "objective": self.objective,
                "iterations": self.iterations, "build_time_s": self.build_time_s,
                "solve_time_s": self.solve_time_s, "solver": self.solver, "N": self.N,
                "crank_time_s": self.crank_time_s, "problem": self.ocp.to_dict(),
                "transcription": self.transcription, "stats": dict(self.stats)}


_OK = ("Solve_Succeeded", "Solved_To_Acceptable_Level")


def _warm_start(nlp: EventNLP, T_c0: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Node states, controls and the plant state at t=-pre from the compensation strategy
    simulated with the event planned in ``T_c0``."""
    from .simulate import LOG_NAMES, simulate_arrays, with_spec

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


def _interp_rows(t: np.ndarray, tp: np.ndarray, Y: np.ndarray) -> np.ndarray:
    return np.column_stack([np.interp(t, tp, Y[:, i]) for i in range(Y.shape[1])])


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
    s = np.clip((t[:-1] - t_ev) / pgd["fire_ramp"], 0.0, 1.0)
    fired = pgd["fire_f0"] + (pgd["fire_f1"] - pgd["fire_f0"]) * (3 * s**2 - 2 * s**3)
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


def _solution(nlp: EventNLP, raw: Mapping[str, Any], grid: Mapping[str, Any], pg: np.ndarray,
              total_solve: float, stats: dict[str, Any]) -> OCPSolution:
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
        solver=nlp.tr.solver, N=nlp.N, crank_time_s=T_c if not grid.get("free") else T_c,
        t_s=t, states=states, controls=controls, outputs=outs, stats=stats)


def solve_event_ocp(ocp: TorqueOCP, setup: EventSetup, tr: Transcription, *,
                    progress: bool = False, nlp: EventNLP | None = None,
                    limits: OCPLimits | None = None, crank_time_s: tuple[float, float] | None
                    = None, warm: OCPSolution | None = None) -> OCPSolution:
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

    Raises
    ------
    NoSolutionError
        When the steady point the OCP starts from already breaks a limit (before any build,
        :mod:`hevopt.startlimits`), or the solver fails (infeasible limits, iteration limit):
        with its status and the constraints that bind.
    """
    from .startlimits import check_start_limits  # noqa: PLC0415 - it imports this module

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
    # warm start
    xs, t_sim, u_sim = _warm_start(nlp, T_c0 if warm is None else warm.crank_time_s)
    x0p = setup.x0
    u0 = x0p[-2:] if spec.delay_periods == 1 else None

    def guess(grid: Mapping[str, Any], T_c: float) -> np.ndarray:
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

    # first solve: given T_c on the grid, or T_c free (time-scaled phases)
    grid = nlp.grid(T_c0, free)
    if not free:
        T_c0 = grid["T_c"]
    v0 = guess(grid, T_c0)
    X0, _ = nlp.unpack(v0)
    th = theta_target(X0, grid["n_pre"] + grid["n_a"])
    x0o = nlp.to_ocp_state(x0p, x0p[-2:], T_c0)
    x0o[13] = T_c0
    crank = (lo, hi) if free else (T_c0, T_c0)
    b = nlp.bounds(grid, crank, x0o, u0, th, lim)
    if free:
        b["lbx"][13], b["ubx"][13] = lo, hi
    raw = nlp.solve(v0, b, grid, pg, progress=progress)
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
        T_c = grid2["T_c"]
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
        th = theta_target(X2, grid2["n_pre"] + grid2["n_a"])
        b2 = nlp.bounds(grid2, (T_c, T_c), x0o, u0, th, lim)
        # from the free-time solution and its multipliers, moved to the controller grid: the
        # polish refines that optimum in a few iterations (from the point alone IPOPT took
        # 90 on crank-ocp.toml, and ended in another local optimum)
        lam2 = nlp.interpolate_multipliers(raw, nlp.node_times(grid, T_free), t2)
        raw = nlp.solve(v2, b2, grid2, pg, progress=progress, lam=lam2)
        stats["polish"] = {"status": raw["status"], "iterations": raw["iterations"],
                           "solve_time_s": raw["solve_time_s"], "objective": raw["f"]}
        if raw["status"] not in _OK:
            _fail(nlp, raw, b2, grid2, pg, ocp, lim, False, stats)
        grid, b = grid2, b2
    grid = dict(grid, free=False)
    total = time.perf_counter() - t_start
    stats["warm_start"] = "compensation strategy" if warm is None else "previous solution"
    if nlp.plant.ripple_path is not None:
        stats["ripple_path"] = nlp.plant.ripple_path.to_dict()
    stats["phases"] = {"pre": grid["n_pre"], "crank": grid["n_a"], "post": grid["n_b"]}
    stats["wall_time_s"] = total
    stats["binding"] = nlp.constraint_report(raw["v"], b, grid, pg, float(grid["T_c"]))
    return _solution(nlp, raw, grid, pg, sum(s.get("solve_time_s", 0.0) for k, s in stats.items()
                                             if k in ("first_solve", "polish")), stats)


def _fail(nlp: EventNLP, raw: Mapping[str, Any], bounds: Mapping[str, np.ndarray],
          grid: Mapping[str, Any], pg: np.ndarray, ocp: TorqueOCP, lim: OCPLimits,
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


# ---------------------------------------------------------------------------------------------
# replay: feedforward tables and the lookup-table file

def feedforward_table(sol: OCPSolution, setup: EventSetup, *, compensation: bool = False,
                      feedback_gain: float | None = None, speed_loop: bool = False
                      ) -> FeedforwardTable:
    """The solution's torque commands as the event controller's feedforward table.

    The controller computes a command at sample ``t_k`` and applies it ``delay_periods``
    later, so the table holds at ``t_k`` the command planned for the period that starts at
    ``t_(k+delay)``. When the controller also runs its ripple compensation (at the measured
    crank angle), the transfer-path feedback ``f (w_d - w_b)`` and/or its engine-speed loop,
    what they would add along the planned trajectory is computed with the controller itself
    (:func:`hevopt.simulate.event_controller`) and taken off the table: on the nominal plant
    the command is then exactly the optimal one, and the controller's loops act only on
    deviations from the plan (the ripple compensation follows the measured crank angle, so
    the ripple's share of the plan stays in phase with the engine when its timing drifts).
    """
    from .simulate import CONTROLLER_LOG, controller_param_vector, event_controller

    spec, v = setup.spec, setup.vehicle
    d = spec.delay_periods
    ts = setup.t_s
    n = ts.size
    tn = sol.t_s[:-1]
    U = np.column_stack([sol.controls["T_MG1_cmd"], sol.controls["T_MG2_cmd"]])
    if tn.size == n and np.allclose(tn, ts, atol=1e-9):
        Us = U
        Y = np.vstack([sol.outputs[name] for name in PLANT_OUTPUTS])
    else:  # another grid: states linearly, commands held
        idx = np.clip(np.searchsorted(tn, ts + 1e-12, side="right") - 1, 0, tn.size - 1)
        Us = U[idx]
        Y = np.vstack([np.interp(ts, tn, sol.outputs[name]) for name in PLANT_OUTPUTS])
    target = np.vstack([Us[d:], np.repeat(Us[-1:], d, axis=0)])
    loops = np.zeros((n, 2))
    if compensation or feedback_gain or speed_loop:
        dummy = FeedforwardTable(t_s=np.array([0.0, 1.0]), T_mg1_nm=np.zeros(2),
                                 T_mg2_nm=np.zeros(2))
        template = Strategy("plan", compensation=compensation, feedback_gain=feedback_gain,
                            feedforward=dummy, speed_loop=speed_loop)
        cp = controller_param_vector(v, spec, template, 0.0)
        w_pc = Y[PLANT_OUTPUTS.index("w_pc")]
        err = setup.w_ref_rad_s - w_pc
        integ = np.concatenate([[0.0], np.cumsum(err)[:-1]]) * spec.control_period_s
        sched = np.vstack([setup.w_ref_rad_s, setup.alpha_ref_rad_s2, setup.fired,
                           np.full(n, setup.T_L_nm), np.zeros(n), np.zeros(n)])
        _, _, log = event_controller(v.engine.cylinders).map(n)(
            Y, Us.T, integ.reshape(1, -1), sched, cp)
        log = np.array(log)
        L = {name: log[i] for i, name in enumerate(CONTROLLER_LOG)}
        loops = np.column_stack([L["T1_ref"] + L["T1_comp"] + L["T1_fb"],
                                 L["T2_ref"] + L["T2_comp"] + L["T2_fb"]])
    table = target - loops
    parts = [p for p, on in (("ripple compensation", compensation),
                             (f"feedback f = {feedback_gain:g}" if feedback_gain else "", bool(
                                 feedback_gain)), ("speed loop", speed_loop)) if on]
    src = f"torque OCP ({sol.solver}, N = {sol.N}, {sol.transcription.method})"
    if parts:
        src += ", less the planned " + ", ".join(parts)
    return FeedforwardTable(t_s=ts.copy(), T_mg1_nm=table[:, 0], T_mg2_nm=table[:, 1],
                            source=src)


def ocp_strategy(sol: OCPSolution, setup: EventSetup) -> Strategy:
    """``ocp``: the optimal torques alone, as a time-indexed feedforward (open loop)."""
    return Strategy("ocp", feedforward=feedforward_table(sol, setup), speed_loop=False,
                    description=f"optimal torques (torque OCP, {sol.solver}) as feedforward "
                                "alone: no compensation, feedback or speed loop")


def ocp_feedback_strategy(sol: OCPSolution, setup: EventSetup, f: float) -> Strategy:
    """``ocp_feedback``: the optimal torques plus the controller's loops on deviations.

    The transfer-path feedback ``f``, the ripple compensation at the measured crank angle and
    the engine-speed loop run as in ``compensation_feedback``; what they would add along the
    plan is taken off the table (:func:`feedforward_table`).
    """
    table = feedforward_table(sol, setup, compensation=True, feedback_gain=f, speed_loop=True)
    return Strategy("ocp_feedback", compensation=True, feedback_gain=f, feedforward=table,
                    speed_loop=True,
                    description=f"optimal torques plus transfer-path feedback f = {f:g} N m "
                                "s/rad, ripple compensation at the measured crank angle and "
                                "the speed loop, all acting on deviations from the plan")


LOOKUP_COLUMNS: Mapping[str, str] = {
    "t_s": "s, from the event's start (crank start or fuel cut); the row holds from t_s until "
           "the next row (zero-order hold)",
    "T_MG1_cmd_nm": "MG1 torque command, N m (on the small sun S1)",
    "T_MG2_cmd_nm": "MG2 torque command, N m (on the large sun S2)",
    "theta_e_rad": "planned crank angle from cylinder 1's firing TDC, rad (unwrapped)",
    "w_e_rad_s": "planned engine speed, rad/s",
    "w_mg1_rad_s": "planned MG1 speed, rad/s",
    "w_mg2_rad_s": "planned MG2 speed, rad/s",
    "T_mg1_nm": "planned actual MG1 torque (after the 1st-order lag), N m",
    "T_mg2_nm": "planned actual MG2 torque, N m",
    "P_mg1_w": "planned MG1 shaft power T w, W (positive motoring)",
    "P_mg2_w": "planned MG2 shaft power, W",
    "P_battery_w": "planned battery power, sum of P / efficiency (motoring) or P x efficiency "
                   "(generating), W",
    "a_x_m_s2": "planned body longitudinal acceleration, m/s^2",
}
"""Columns of the lookup table (CSV) and their meaning."""


def write_lookup_table(sol: OCPSolution, setup: EventSetup, csv_path: Path, json_path: Path
                       ) -> list[Path]:
    """Write the trajectory as a replayable lookup table: CSV rows plus a JSON description.

    The CSV has a header line with the column names of :data:`LOOKUP_COLUMNS`, one row per
    interval (``N`` rows, the last node's values are in the JSON's ``final``). A runtime
    replays it by applying the row whose ``t_s`` is the latest not after the current time
    (zero-order hold); the commands are those that should act on the motors at ``t_s``, so a
    controller with a computation delay must look ``delay`` periods ahead.
    """
    from .results import atomic_write, write_json

    n = sol.t_s.size - 1
    y = sol.outputs
    cols = {
        "t_s": sol.t_s[:n], "T_MG1_cmd_nm": sol.controls["T_MG1_cmd"],
        "T_MG2_cmd_nm": sol.controls["T_MG2_cmd"], "theta_e_rad": sol.states["theta_e"][:n],
        "w_e_rad_s": sol.states["w_e"][:n], "w_mg1_rad_s": sol.states["w_mg1"][:n],
        "w_mg2_rad_s": sol.states["w_mg2"][:n], "T_mg1_nm": sol.states["T_mg1"][:n],
        "T_mg2_nm": sol.states["T_mg2"][:n], "P_mg1_w": y["P_mg1"], "P_mg2_w": y["P_mg2"],
        "P_battery_w": y["P_battery"], "a_x_m_s2": y["a_x"],
    }
    arr = np.column_stack([np.asarray(cols[k], dtype=float) for k in LOOKUP_COLUMNS])
    header = ",".join(LOOKUP_COLUMNS)

    def writer(tmp: Path) -> None:
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(header + "\n")
            for row in arr:
                fh.write(",".join(repr(float(v)) for v in row) + "\n")

    spec = setup.spec
    meta = {
        "format": "hevopt torque lookup table, version 1",
        "event": sol.ocp.event, "vehicle": setup.vehicle.name,
        "vehicle_digest": setup.vehicle.digest(), "csv": Path(csv_path).name,
        "rows": n, "interpolation": "zero-order hold: a row holds from its t_s to the next",
        "time_origin": "crank start (start) or fuel cut (stop); negative times are before it",
        "columns": dict(LOOKUP_COLUMNS),
        "controller": {"sample_period_s": spec.control_period_s,
                       "delay_periods": spec.delay_periods,
                       "replay": "at sample t, command the row at t + delay_periods x "
                                 "sample_period_s"},
        "crank_time_s": sol.crank_time_s, "speed_m_s": spec.speed_m_s,
        "final": {"t_s": float(sol.t_s[-1]),
                  **{k: float(v[-1]) for k, v in sol.states.items()}},
        "objective": sol.objective, "status": sol.status,
    }
    return [atomic_write(csv_path, writer), write_json(json_path, meta)]


def read_lookup_table(csv_path: Path) -> dict[str, np.ndarray]:
    """Columns of a lookup table written by :func:`write_lookup_table`."""
    with open(csv_path, encoding="utf-8") as fh:
        names = fh.readline().strip().split(",")
    data = np.loadtxt(csv_path, delimiter=",", skiprows=1, ndmin=2)
    return {n: data[:, i] for i, n in enumerate(names)}


# ---------------------------------------------------------------------------------------------
# re-simulation with another integrator

@dataclass(frozen=True)
class Resimulation:
    """The optimal torques re-simulated with CVODES (BDF, tight tolerances) from the start.

    Attributes
    ----------
    integrator
        The integrator used.
    objective
        The objective on the re-simulated trajectory.
    objective_rel_error
        ``|objective - OCP objective| / |OCP objective|``.
    max_state_error
        Largest node-state difference to the OCP's trajectory, scaled by the states' typical
        magnitudes.
    constraint_violation
        Largest violation of a path constraint or bound (in units of the limit, 0 = none).
    worst_constraint
        Which one.
    """

    integrator: str
    objective: float
    objective_rel_error: float
    max_state_error: float
    constraint_violation: float
    worst_constraint: str

    def to_dict(self) -> dict[str, Any]:
        return {"integrator": self.integrator, "objective": self.objective,
                "objective_rel_error": self.objective_rel_error,
                "max_state_error": self.max_state_error,
                "constraint_violation": self.constraint_violation,
                "worst_constraint": self.worst_constraint}


def resimulate(sol: OCPSolution, nlp: EventNLP, *, rtol: float = 1e-10, atol: float = 1e-10
               ) -> Resimulation:
    """Re-simulate the solution's torques on the plant with CVODES, interval by interval from
    the initial state (no restarts at the OCP's nodes), with the objective as a quadrature.

    The constraints and bounds of the OCP are checked at the re-simulated nodes.
    """
    pl = nlp.plant
    pg = nlp.global_params()
    pgd = dict(zip(_PG, pg, strict=True))
    x = ca.SX.sym("x", 11)
    u = ca.SX.sym("u", 2)
    w = ca.SX.sym("w", 2)
    h = ca.SX.sym("h")
    e = pl.engine(ca.vertcat(x[0], x[4], w[0]))
    xdot, y = pl.rest(x, u, w, e[:2])
    pgs = {k: ca.SX(v) for k, v in pgd.items()}
    L = _integrand(y, e, pgs, pl)
    dae = {"x": x, "p": ca.vertcat(u, w, h), "ode": h * xdot, "quad": h * L}
    F = ca.integrator("resim", "cvodes", dae, 0.0, 1.0,
                      {"abstol": atol, "reltol": rtol, "max_num_steps": 100000})
    t = sol.t_s
    n = t.size - 1
    U = np.column_stack([sol.controls["T_MG1_cmd"], sol.controls["T_MG2_cmd"]])
    fired = sol.outputs["fired"]
    hs = np.diff(t)
    P = np.vstack([U.T, fired, np.full(n, pgd["T_road"]), hs])
    sim = F.mapaccum("resim_acc", n)
    xp0 = nlp.to_plant_state(np.column_stack([sol.states[k] for k in OCP_STATES])[0])
    res = sim(x0=xp0, p=P)
    xf = np.array(res["xf"])
    Xp = np.vstack([xp0[None, :], xf.T])
    J = float(np.sum(np.array(res["qf"])))
    u_before = np.array([sol.states["u1_prev"][0], sol.states["u2_prev"][0]])
    up = np.vstack([u_before, U[:-1]])
    J += pgd["w_r"] * float(np.sum(((U - up) / hs[:, None] / R_REF) ** 2 * hs[:, None]))
    Xo_ocp = np.column_stack([sol.states[k] for k in OCP_STATES])
    Xo = Xp @ pl.to_ocp.T
    err = float(np.max(np.abs(Xo - Xo_ocp[:, :11]) / _XSCALE[:11]))
    # constraints at the re-simulated nodes
    X = np.column_stack([Xo, np.vstack([Xo_ocp[0, 11:13], U]), np.full(n + 1, Xo_ocp[0, 13])])
    outs = _node_outputs(nlp, X, U, t, pg)
    lim = nlp.ocp.limits
    P_bat = lim.battery_power_w or nlp.setup.vehicle.battery.power_limit_w
    checks = {
        "rate_mg1": np.abs(U[:, 0] - up[:, 0]) / (pl.rate[0] * hs) - 1,
        "rate_mg2": np.abs(U[:, 1] - up[:, 1]) / (pl.rate[1] * hs) - 1,
        "power_mg1": np.abs(U[:, 0] * outs["w_mg1"]) / pl.P_max[0] - 1,
        "power_mg2": np.abs(U[:, 1] * outs["w_mg2"]) / pl.P_max[1] - 1,
        "battery": np.abs(outs["P_battery"]) / P_bat - 1,
        "wheel_torque": np.abs(outs["T_shaft"] - pgd["T_road"]) / lim.wheel_torque_band_nm - 1,
        "torque_mg1": np.abs(U[:, 0]) / pl.T_max[0] - 1,
        "torque_mg2": np.abs(U[:, 1]) / pl.T_max[1] - 1,
        "speed_mg1": np.abs(Xo[:, 5]) / pl.w_max[0] - 1,
        "speed_mg2": np.abs(Xo[:, 6]) / pl.w_max[1] - 1,
        "no_reverse_rotation": -Xo[:, 4] / pl.idle,
    }
    k_end = int(round(sol.stats.get("phases", {}).get("pre", 0)
                      + sol.stats.get("phases", {}).get("crank", 0)))
    if nlp.ocp.event == "start":
        checks["engine_at_idle_after_cranking"] = (pl.idle - Xo[k_end:, 4]) / pl.idle
    else:
        checks["engine_at_rest_after_run_down"] = (Xo[k_end:, 4] - lim.rest_speed_tol_rad_s
                                                   ) / pl.idle
    worst = max(checks, key=lambda k: float(np.max(checks[k])))
    viol = max(float(np.max(checks[worst])), 0.0)
    rel = abs(J - sol.objective) / abs(sol.objective) if sol.objective else abs(J)
    return Resimulation(integrator=f"cvodes (BDF, rtol {rtol:.0e})", objective=J,
                        objective_rel_error=rel, max_state_error=err,
                        constraint_violation=viol, worst_constraint=worst)


# ---------------------------------------------------------------------------------------------
# parsing

def parse_transcription(t: Table | None) -> Transcription:
    """The ``[transcription]`` table (all keys optional)."""
    if t is None:
        return Transcription()
    N = t.integer("N", None, lo=20, hi=20000)
    out = Transcription(
        method=t.string("method", "multiple-shooting", choices=TRANSCRIPTIONS), N=N,
        rk4_steps=t.integer("rk4_steps", 1, lo=1, hi=16), degree=t.integer("degree", 3, lo=1,
                                                                            hi=9),
        solver=t.string("solver", "ipopt", choices=SOLVERS),
        hessian=t.string("hessian", "exact", choices=HESSIANS),
        tol=t.number("tol", 1e-6, positive=True, hi=1e-2),
        max_iter=t.integer("max_iter", 300, lo=1, hi=100000),
        jit=t.boolean("jit", True))
    t.done()
    return out


def _crank_time(t: Table, key: str) -> tuple[float, float] | None:
    if not t.has(key):
        return None
    v = t.raw(key)
    if isinstance(v, list):
        lo, hi = t.numbers(key, length=2, positive=True)
        if hi < lo:
            raise t.error(key, v, "[lo, hi] with lo <= hi (s) is expected")
        return (lo, hi)
    x = t.number(key, positive=True)
    return (x, x)


def parse_ocp_table(t: Table | None, event: str | None = None) -> dict[str, Any]:
    """Options of an OCP table (``[ocp]`` or ``[strategy.ocp]``): cranking time, ignition,
    rest angle, ``weights`` and ``limits`` sub-tables, ``transcription`` sub-table.

    Returns a dict of :class:`TorqueOCP` fields (without ``event``) and ``transcription``.
    """
    out: dict[str, Any] = {}
    if t is None:
        return {"transcription": Transcription()}
    ct = _crank_time(t, "crank_time_s")
    if ct is not None:
        out["crank_time_s"] = ct
    if t.has("ignition"):
        out["ignition"] = t.string("ignition", choices=("after-crank", "scheduled"))
    if t.has("target_rest_crank_deg"):
        if event == "start":
            raise t.error("target_rest_crank_deg", t.raw("target_rest_crank_deg"),
                          "a rest angle target applies to the stop event only")
        out["target_rest_crank_rad"] = math.radians(
            t.number("target_rest_crank_deg", lo=-720.0, hi=720.0))
    w = t.table("weights", None)
    if w is not None:
        d = OCPWeights()
        out["weights"] = OCPWeights(**{k: w.number(k, getattr(d, k), nonnegative=True)
                                       for k in ("accel", "jerk", "torque_rate", "energy",
                                                 "ripple_robust", "crank_robust")})
        if out["weights"].accel <= 0:
            raise w.error("accel", out["weights"].accel, "a positive weight is expected")
        w.done()
    lt = t.table("limits", None)
    if lt is not None:
        d = OCPLimits()
        out["limits"] = OCPLimits(
            wheel_torque_band_nm=lt.number("wheel_torque_band_nm", d.wheel_torque_band_nm,
                                           positive=True),
            battery_power_w=lt.number("battery_power_w", None, positive=True),
            limit_margin=lt.number("limit_margin", d.limit_margin, lo=0.0, hi=0.5),
            post_speed_band=lt.number("post_speed_band", d.post_speed_band, positive=True,
                                      hi=1.0),
            rest_speed_tol_rad_s=lt.number("rest_speed_tol_rad_s", d.rest_speed_tol_rad_s,
                                           positive=True))
        lt.done()
    out["transcription"] = parse_transcription(t.table("transcription", None))
    return out


# ---------------------------------------------------------------------------------------------
# the strategies `ocp` and `ocp_feedback` for the event and compare kinds

@dataclass(frozen=True)
class OCPStrategyOptions:
    """Options of the ``ocp`` / ``ocp_feedback`` strategies (``[strategy.<name>]``).

    ``crank_time_s`` defaults to the event's ramp time (given); ignition is ``scheduled`` (at
    the event spec's ramp time + fire delay, as the simulator fires).
    """

    fields: Mapping[str, Any]
    feedback: Any = None

    def __hash__(self) -> int:
        return hash(repr(sorted((k, repr(v)) for k, v in self.fields.items())))


_SOLVED: dict[Any, OCPSolution] = {}


def _strategy_job(opts: OCPStrategyOptions, setup: EventSetup,
                  feedback_gain: float | None = None
                  ) -> tuple[Any, TorqueOCP, Transcription]:
    """The memo key, the OCP and the transcription of a strategy's solve on one event."""
    f = dict(opts.fields)
    if feedback_gain is not None and f.get("weights", OCPWeights()).robust:
        f["feedback_gain"] = feedback_gain
    tr = f.pop("transcription", Transcription())
    key = (setup.spec, setup.vehicle.digest(), repr(sorted((k, repr(v)) for k, v in f.items())),
           tr)
    ev = setup.spec.event
    ramp = setup.spec.ramp_time_s
    ocp = TorqueOCP(event=ev, crank_time_s=f.pop("crank_time_s", (ramp, ramp)),
                    ignition=f.pop("ignition", "scheduled"), **f)
    if ocp.crank_time_s[1] > ramp + 1e-12 and ocp.ignition == "scheduled" and ev == "start":
        raise ProblemError("", "strategy.ocp.crank_time_s", list(ocp.crank_time_s),
                           f"with scheduled ignition the cranking must end by the event's "
                           f"ramp time ({ramp:g} s)")
    return key, ocp, tr


def _strategy_solution(opts: OCPStrategyOptions, setup: EventSetup,
                       feedback_gain: float | None = None) -> OCPSolution:
    key, ocp, tr = _strategy_job(opts, setup, feedback_gain)
    if key not in _SOLVED:
        _SOLVED[key] = solve_event_ocp(ocp, setup, tr)
    return _SOLVED[key]


def _prepare(items: Sequence[tuple[OCPStrategyOptions, EventSetup]]) -> dict[str, Any]:
    """Solve the OCPs that ``items`` will need (memoised by :func:`_strategy_solution`): on
    two or more cores about half of them in a second process (:mod:`hevopt.sweep`) while
    this one solves the rest. A failed solve is left for the strategy's build to report.
    Returns which events' OCPs were solved where."""
    from .sweep import SweepWorker, sweep_workers  # noqa: PLC0415

    jobs: dict[Any, tuple[TorqueOCP, EventSetup, Transcription]] = {}
    for opts, setup in items:
        f = opts.feedback.resolve() if opts.feedback is not None else None
        key, ocp, tr = _strategy_job(opts, setup, f)
        if key not in _SOLVED and ocp.crank_time_s[0] == ocp.crank_time_s[1]:
            jobs.setdefault(key, (ocp, setup, tr))
    keys = list(jobs)
    there = keys[len(keys) - len(keys) // 2:] if len(keys) >= 2 and sweep_workers() else []
    out: dict[str, Any] = {"second_process": [jobs[k][0].event for k in there],
                           "second_process_error": None}
    if not there:
        return out  # the builds solve them, one after the other
    worker = SweepWorker.start_tasks([(*jobs[k], (jobs[k][0].crank_time_s[0],)) for k in there])
    try:
        for k in keys[: len(keys) - len(there)]:
            try:
                _SOLVED[k] = solve_event_ocp(*jobs[k])
            except NoSolutionError:
                pass  # the build solves it again and reports it
        for row in worker.results() or []:
            if "solution" in row:
                _SOLVED[there[row["task"]]] = row["solution"]
        out["second_process_error"] = worker.error
    finally:
        worker.stop()
    return out


def _parse_ocp_strategy(t: Table | None, ctx: ProblemContext) -> OCPStrategyOptions:
    fields = parse_ocp_table(t) if t is not None else {"transcription": Transcription()}
    if t is not None:
        t.done()
    return OCPStrategyOptions(fields=fields)


def _parse_ocp_feedback_strategy(t: Table | None, ctx: ProblemContext) -> OCPStrategyOptions:
    if t is None:  # a clear error: the feedback needs its gain
        parse_feedback_gain(None, ctx, "ocp_feedback")
    assert t is not None
    gain_keys = ("gain_f", "gains", "tuning")
    sub = {k: t.data[k] for k in gain_keys if k in t.data}
    rest = {k: v for k, v in t.data.items() if k not in gain_keys}
    for k in t.data:
        t.raw(k)
    t.done()
    fb = parse_feedback_gain(Table(sub, ctx.file, t.prefix), ctx, "ocp_feedback")
    ot = Table(rest, ctx.file, t.prefix)
    fields = parse_ocp_table(ot)
    ot.done()
    return OCPStrategyOptions(fields=fields, feedback=fb)


def _build_ocp(opts: OCPStrategyOptions, setup: EventSetup) -> Strategy:
    return ocp_strategy(_strategy_solution(opts, setup), setup)


def _build_ocp_feedback(opts: OCPStrategyOptions, setup: EventSetup) -> Strategy:
    f = opts.feedback.resolve()
    return ocp_feedback_strategy(_strategy_solution(opts, setup, f), setup, f)


EVENT_STRATEGIES: dict[str, StrategyKind] = {
    "ocp": StrategyKind("ocp", _parse_ocp_strategy, _build_ocp,
                        "optimal motor torques (torque OCP) as feedforward", _prepare),
    "ocp_feedback": StrategyKind("ocp_feedback", _parse_ocp_feedback_strategy,
                                 _build_ocp_feedback,
                                 "optimal motor torques + transfer-path feedback", _prepare),
}
"""The strategies this module provides to :mod:`hevopt.strategies`."""


def with_limits(ocp: TorqueOCP, **changes: Any) -> TorqueOCP:
    """A copy of ``ocp`` with some limits changed."""
    return replace(ocp, limits=replace(ocp.limits, **changes))
