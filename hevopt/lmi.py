"""Regional pole placement by state feedback with LMIs (Chilali & Gahinet), cvxpy + Clarabel.

Relative (rigid-body-free) models
---------------------------------
Both driveline models carry rigid-body motion that feedback must leave alone: the vehicle's
rolling (two-mass and chain) and, in the chain with both motors torque-controlled, the engine
and carrier turning against the ring through the gear set, plus the crank angle ``theta_e``, an
integrator nothing depends on. State feedback on absolute speeds would fight the driver's torque
request, and those modes are not stabilisable by relative-speed feedback anyway. So the design
uses the *relative* coordinates ``z = P x``: the spring twists and their rates (two-mass:
``[w_d - w_b, theta_d - theta_b]``; chain: ``[phi_Dp, phi_Ds, phi_Ti]`` and their rates). The
rigid motions span ``ker P``, which the dynamics leave invariant (no spring acts on them), so the
twist dynamics are closed: ``P A = A_r P``, ``A_r = P A P^+`` and ``B_r = P B``;
:func:`relative_model` checks the invariance numerically. Every eigenvalue of ``A_r`` is elastic;
``u = K z`` never feeds back an absolute speed.

LMI regions
-----------
With ``X = X^T > 0``, ``Y = K X`` and ``M_i = A_i X + B_i Y`` at vertex i, the closed-loop poles
of every ``A_i + B_i K`` lie in

* the half-plane ``Re s <= h``      if ``M + M^T - 2 h X <= 0``;
* the sector of damping ``>= zeta``  if ``[[sin(t)(M + M^T), cos(t)(M - M^T)],
  [cos(t)(M^T - M), sin(t)(M + M^T)]] <= 0``, ``t = acos(zeta)``;
* the disk ``|s - c| <= r``          if ``[[-r X, M - c X], [M^T - c X, -r X]] <= 0``.

One ``X`` for all vertices (a common Lyapunov matrix) gives a robust gain. The regions are
tightened by a small relative amount so that the non-strict LMIs a conic solver returns put the
poles strictly inside the requested regions, and the result is always verified afterwards by
the eigenvalues of ``A_i + B_i K`` (numpy) at every vertex.

Gain bound
----------
In weighted coordinates ``z = W zw`` (``Kw = K W = Y X^-1``), ``X >= I`` and
``[[mu I, Y], [Y^T, X]] >= 0`` give ``Kw Kw^T = Y X^-2 Y^T <= Y X^-1 Y^T <= mu I``, so
``||K W||_2^2 <= mu``; ``W = diag(1 for rates, 1/w_i for twists)`` with ``w_i`` the
twist's own stiffness/inertia frequency, so every entry of ``K W`` has the units of f
(N m s/rad) and the paper's ``K = [-f, 0]`` has ``||K W|| = f``. ``mu`` is minimised.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

import casadi as ca
import numpy as np

from .errors import NoSolutionError
from .models.driveline import (
    CHAIN_INPUTS,
    CHAIN_OUTPUTS,
    CHAIN_PARAMS,
    CHAIN_STATES,
    chain_model,
    chain_param_vector,
    two_mass_model,
    two_mass_param_vector,
)
from .models.gearset import ring_torque_split, ripple_split
from .params import TwoMassParams, VehicleParams
from .requirements import RegionSpec, region_violation

__all__ = [
    "LmiResult",
    "RelativeModel",
    "chain_relative",
    "region_label",
    "regional_state_feedback",
    "relative_model",
    "ripple_coefficients",
    "two_mass_relative",
]


# ---------------------------------------------------------------------------------------------
# the pure ring-torque split and the ripple split

def ripple_coefficients(i01: float, i02: float) -> tuple[float, float]:
    """``(k1, k2)`` of Eqs. (19)-(20) from :func:`hevopt.models.gearset.ripple_split`."""
    k1, k2 = ripple_split()(i01, i02)
    return float(k1), float(k2)


def _ring_split_numbers(v: VehicleParams) -> tuple[float, float]:
    s1, s2 = ring_torque_split()(v.gear_set.i01, v.gear_set.i02)
    return float(s1), float(s2)


# ---------------------------------------------------------------------------------------------
# relative models

@dataclass(frozen=True)
class RelativeModel:
    """Linear twist dynamics ``z' = A z + B u`` with the rigid-body motions removed.

    Attributes
    ----------
    name
        ``"two-mass"`` or ``"torsional-chain"``.
    A, B
        Relative dynamics and control inputs.
    B_T
        Input of a torque T at the differential (N m), through the pure ring split for the
        chain.
    C_rel
        ``w_d - w_b`` (rad/s), the relative speed of Eq. (31), as a row.
    C_acc, D_acc, D_acc_u
        The differential's angular acceleration (rad/s^2): ``C_acc z + D_acc T + D_acc_u u``;
        with the loop closed this is G_a of Eq. (35) (see :meth:`outputs`).
    C_body, D_body, D_body_u
        The body's angular acceleration at the wheels (rad/s^2), likewise.
    P
        Projection from the full model's states to ``z``.
    states, state_units, inputs, input_units
        Names and units.
    weights
        ``W`` of the gain bound (see the module docstring).
    """

    name: str
    A: np.ndarray
    B: np.ndarray
    B_T: np.ndarray
    C_rel: np.ndarray
    C_acc: np.ndarray
    D_acc: np.ndarray
    D_acc_u: np.ndarray
    C_body: np.ndarray
    D_body: np.ndarray
    D_body_u: np.ndarray
    P: np.ndarray
    states: tuple[str, ...]
    state_units: tuple[str, ...]
    inputs: tuple[str, ...]
    input_units: tuple[str, ...]
    weights: np.ndarray

    def closed_loop(self, K: np.ndarray) -> np.ndarray:
        """``A + B K``."""
        return self.A + self.B @ K

    def step_system(self, K: np.ndarray, output: str = "differential", *, on_T: bool = False
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(A_cl, B_T, C_cl, D)`` from a torque T at the differential to an acceleration.

        ``K`` feeds back on the control inputs ``B`` (``on_T=True``: on ``B_T``, as the paper's
        scalar feedback, whose output is itself a torque at the differential); ``output`` is
        ``"differential"`` (G_a) or ``"body"``.
        """
        B = self.B_T if on_T else self.B
        A = self.A + B @ K
        if output == "differential":
            C, D, Du = self.C_acc, self.D_acc, (self.D_acc if on_T else self.D_acc_u)
        elif output == "body":
            C, D, Du = self.C_body, self.D_body, (self.D_body if on_T else self.D_body_u)
        else:
            raise ValueError(f"output must be 'differential' or 'body', not {output!r}")
        return A, self.B_T, C + Du @ K, D

    def relative_speed_gain(self, f: float) -> np.ndarray:
        """The paper's feedback ``T = -f (w_d - w_b)`` as a state-feedback matrix on ``B_T``."""
        return -f * self.C_rel

    def closed_loop_f(self, f: float) -> np.ndarray:
        """``A - f B_T C_rel``: the relative-speed feedback of Eq. (31) on this model."""
        return self.A - f * self.B_T @ self.C_rel


def relative_model(A: np.ndarray, B: np.ndarray, P: np.ndarray, rtol: float = 1e-9
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(A_r, B_r, P^+)`` with ``P A = A_r P``; checks that ``ker P`` is A-invariant.

    Raises
    ------
    RuntimeError
        When the dynamics do not close on the relative coordinates.
    """
    Pp = np.linalg.pinv(P)
    Ar = P @ A @ Pp
    err = float(np.max(np.abs(P @ A - Ar @ P)))
    if err > rtol * max(1.0, float(np.max(np.abs(P @ A)))):
        raise RuntimeError(f"the relative coordinates do not close (residual {err:.3g})")
    return Ar, P @ B, Pp


def _row_in_relative(c: np.ndarray, P: np.ndarray, Pp: np.ndarray) -> np.ndarray:
    """Express an output row of the full states in relative coordinates (checked)."""
    r = c @ Pp
    if np.max(np.abs(r @ P - c)) > 1e-9 * max(1.0, float(np.max(np.abs(c)))):
        raise RuntimeError("an output depends on the rigid-body motion")
    return r


def two_mass_relative(tm: TwoMassParams) -> RelativeModel:
    """The two-mass model in ``z = [w_d - w_b, theta_d - theta_b]`` (rad/s, rad), input T."""
    A, B, _, C_a, D_a = (np.array(m, dtype=float)
                         for m in two_mass_model()(two_mass_param_vector(tm), 0.0))
    P = np.array([[1.0, -1.0, 0.0], [0.0, 0.0, 1.0]])
    Ar, Br, Pp = relative_model(A, B, P)
    C_rel = _row_in_relative(np.array([[1.0, -1.0, 0.0]]), P, Pp)
    C_acc = _row_in_relative(C_a, P, Pp)
    C_body = _row_in_relative(A[1:2, :], P, Pp)
    w_twist = math.sqrt(abs(Ar[0, 1]))
    return RelativeModel(
        name="two-mass", A=Ar, B=Br, B_T=Br, C_rel=C_rel, C_acc=C_acc, D_acc=D_a, D_acc_u=D_a,
        C_body=C_body, D_body=B[1:2, :], D_body_u=B[1:2, :], P=P,
        states=("w_rel", "phi_b"), state_units=("rad/s", "rad"),
        inputs=("T_fb",), input_units=("N m",), weights=np.array([1.0, 1.0 / w_twist]))


@lru_cache(maxsize=1)  # one symbolic function, built once
def _chain_linear() -> ca.Function:
    p = ca.SX.sym("p", len(CHAIN_PARAMS))
    x = ca.SX.sym("x", len(CHAIN_STATES))
    u = ca.SX.sym("u", len(CHAIN_INPUTS))
    xdot, y, _ = chain_model()(x, u, p)
    # The model is linear in x and u: the Jacobians at the origin are the whole model.
    jac = ca.Function("chain_jacobians", [x, u, p], [ca.jacobian(xdot, x), ca.jacobian(xdot, u),
                                         ca.jacobian(y, x), ca.jacobian(y, u)])
    outs = jac(ca.DM.zeros(x.shape[0]), ca.DM.zeros(u.shape[0]), p)
    return ca.Function("chain_linear", [p], list(outs), ["p"], ["A", "B", "C", "D"])


CHAIN_RELATIVE_STATES = ("phi_Dp", "phi_Ds", "phi_Ti", "dphi_Dp", "dphi_Ds", "dphi_Ti")


def chain_relative(v: VehicleParams, inputs: str = "motors") -> RelativeModel:
    """The torsional chain in its twists and twist rates, motor torques as inputs.

    ``inputs="motors"``: ``u = [T_MG1, T_MG2]`` (N m, on the suns); ``"differential"``: one
    torque at the differential applied as a pure ring torque ``T_r = T/eta`` split between the
    motors (no generalised force on the carrier). Linearised from
    :func:`~hevopt.models.driveline.chain_model` by CasADi.
    """
    A, B, C, _ = (np.array(m, dtype=float) for m in _chain_linear()(chain_param_vector(v)))
    n_tw = 3
    P = np.vstack([np.eye(len(CHAIN_STATES))[1:1 + n_tw], A[1:1 + n_tw, :]])
    Ar, Br, Pp = relative_model(A, B, P)
    s1, s2 = _ring_split_numbers(v)
    eta = v.gear_set.eta
    split = np.array([s1, s2]) / eta  # motor torques per N m at the differential
    Bm = Br[:, :2]
    B_T = (Bm @ split).reshape(-1, 1)
    Bm_full = B[:, :2]
    iw_d = CHAIN_OUTPUTS.index("w_d")
    ib = CHAIN_STATES.index("w_b")
    C_rel = _row_in_relative(C[iw_d:iw_d + 1, :] - np.eye(len(CHAIN_STATES))[ib:ib + 1], P, Pp)
    # acceleration of the differential: d/dt (w_r / eta)
    ir = CHAIN_STATES.index("w_r")
    C_acc = _row_in_relative(A[ir:ir + 1, :] / eta, P, Pp)
    D_acc_m = Bm_full[ir:ir + 1, :] / eta
    D_acc = (D_acc_m @ split).reshape(1, 1)
    C_body = _row_in_relative(A[ib:ib + 1, :], P, Pp)
    D_body_m = Bm_full[ib:ib + 1, :]
    D_body = (D_body_m @ split).reshape(1, 1)
    w = np.array([math.sqrt(abs(Ar[n_tw + i, i])) for i in range(n_tw)])
    weights = np.concatenate([1.0 / w, np.ones(n_tw)])
    units = ("rad",) * n_tw + ("rad/s",) * n_tw
    if inputs == "motors":
        Bu, names, iu = Bm, ("T_MG1", "T_MG2"), ("N m", "N m")
        Dau, Dbu = D_acc_m, D_body_m
    elif inputs == "differential":
        Bu, names, iu = B_T, ("T_fb",), ("N m",)
        Dau, Dbu = D_acc, D_body
    else:
        raise ValueError(f"inputs must be 'motors' or 'differential', not {inputs!r}")
    return RelativeModel(
        name="torsional-chain", A=Ar, B=Bu, B_T=B_T, C_rel=C_rel, C_acc=C_acc, D_acc=D_acc,
        D_acc_u=Dau, C_body=C_body, D_body=D_body, D_body_u=Dbu, P=P,
        states=CHAIN_RELATIVE_STATES, state_units=units, inputs=names, input_units=iu,
        weights=weights)


# ---------------------------------------------------------------------------------------------
# LMI design

def region_label(r: RegionSpec) -> str:
    """A region in words, e.g. ``Re s <= -16``."""
    if r.type == "half-plane":
        return f"half-plane Re s <= {r.max_real_part:.6g}"
    if r.type == "sector":
        return f"sector zeta >= {r.min_damping:.6g}"
    return f"disk |s - ({r.center:.6g})| <= {r.radius:.6g}"


def _tighten(r: RegionSpec, eps: float) -> RegionSpec:
    if r.type == "half-plane":
        h = float(r.max_real_part)  # type: ignore[arg-type]
        return RegionSpec("half-plane", max_real_part=h - eps * max(abs(h), 1.0))
    if r.type == "sector":
        z = float(r.min_damping)  # type: ignore[arg-type]
        return RegionSpec("sector", min_damping=z + eps * (1.0 - z))
    return RegionSpec("disk", center=r.center, radius=float(r.radius) * (1.0 - eps))  # type: ignore[arg-type]


@dataclass(frozen=True)
class LmiResult:
    """A state-feedback gain from the regional LMIs, verified by eigenvalues.

    Attributes
    ----------
    K
        Gain, ``u = K z`` (inputs x relative states), SI units.
    X
        The common Lyapunov matrix (weighted coordinates).
    gain_bound
        ``sqrt(mu)``: the certified bound on ``||K W||_2`` (N m s/rad).
    gain_norm
        The actual ``||K W||_2``.
    regions
        The requested regions (not the tightened ones).
    labels
        Vertex labels.
    poles
        Closed-loop eigenvalues of each vertex (numpy).
    violation
        Largest region violation over all poles and vertices (<= 0: verified).
    status
        ``"verified"``.
    stats
        Solver name, status, times (s) and iterations.
    """

    K: np.ndarray
    X: np.ndarray
    gain_bound: float
    gain_norm: float
    regions: tuple[RegionSpec, ...]
    labels: tuple[str, ...]
    poles: tuple[np.ndarray, ...]
    violation: float
    status: str
    stats: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {"K": self.K, "gain_bound": self.gain_bound, "gain_norm": self.gain_norm,
                "regions": [r.to_dict() for r in self.regions],
                "vertices": [{"label": lb, "poles": p} for lb, p in
                             zip(self.labels, self.poles, strict=True)],
                "max_region_violation": self.violation, "status": self.status,
                "solver_status": self.stats.get("solver_status"), "stats": self.stats}


@dataclass
class _Template:
    """A compiled LMI problem of one shape; the models and regions enter as parameters."""

    prob: Any
    X: Any
    Y: Any
    mu: Any
    params: list[tuple[Any, Any]]  # (cvxpy parameter, function of (models, regions) -> value)


def _build_template(n: int, m: int, n_models: int, kinds: tuple[str, ...]) -> _Template:
    """cvxpy problem in DPP form: every product is parameter x variable, so cvxpy compiles it
    once and later solves only refill the parameters."""
    import cvxpy as cp

    X = cp.Variable((n, n), symmetric=True)
    Y = cp.Variable((m, n))
    mu = cp.Variable(nonneg=True)
    I_n, I_m = np.eye(n), np.eye(m)
    cons = [X >> I_n, cp.bmat([[mu * I_m, Y], [Y.T, X]]) >> 0]
    params: list[tuple[Any, Any]] = []

    def par(shape: tuple[int, ...], fn: Any) -> Any:
        q = cp.Parameter(shape)
        params.append((q, fn))
        return q

    for i in range(n_models):
        for j, kind in enumerate(kinds):
            if kind == "half-plane":
                Aw = par((n, n), lambda ms, rs, i=i: ms[i][0])
                Bw = par((n, m), lambda ms, rs, i=i: ms[i][1])
                h2 = par((), lambda ms, rs, j=j: 2.0 * float(rs[j].max_real_part))
                M = Aw @ X + Bw @ Y
                lmi = M + M.T - h2 * X
            elif kind == "sector":
                def scaled(ms: Any, rs: Any, i: int, j: int, k: int, trig: Any) -> Any:
                    return trig(math.acos(float(rs[j].min_damping))) * ms[i][k]
                sA = par((n, n), lambda ms, rs, i=i, j=j: scaled(ms, rs, i, j, 0, math.sin))
                sB = par((n, m), lambda ms, rs, i=i, j=j: scaled(ms, rs, i, j, 1, math.sin))
                cA = par((n, n), lambda ms, rs, i=i, j=j: scaled(ms, rs, i, j, 0, math.cos))
                cB = par((n, m), lambda ms, rs, i=i, j=j: scaled(ms, rs, i, j, 1, math.cos))
                sM = sA @ X + sB @ Y
                cM = cA @ X + cB @ Y
                S, D = sM + sM.T, cM - cM.T
                lmi = cp.bmat([[S, D], [-D, S]])
            elif kind == "disk":
                Aw = par((n, n), lambda ms, rs, i=i: ms[i][0])
                Bw = par((n, m), lambda ms, rs, i=i: ms[i][1])
                c = par((), lambda ms, rs, j=j: float(rs[j].center))
                rad = par((), lambda ms, rs, j=j: float(rs[j].radius))
                M = Aw @ X + Bw @ Y - c * X
                lmi = cp.bmat([[-rad * X, M], [M.T, -rad * X]])
            else:
                raise ValueError(f"unknown region type {kind!r}")
            cons.append(0.5 * (lmi + lmi.T) << 0)
    prob = cp.Problem(cp.Minimize(mu), cons)
    return _Template(prob=prob, X=X, Y=Y, mu=mu, params=params)


_TEMPLATES: dict[tuple[Any, ...], _Template] = {}


def _lmi_problem(models: Sequence[RelativeModel], regions: Sequence[RegionSpec],
                 W: np.ndarray) -> tuple[Any, Any, Any, Any]:
    """The LMI problem for these models and regions (a cached template, parameters set)."""
    n, m = models[0].A.shape[0], models[0].B.shape[1]
    kinds = tuple(r.type for r in regions)
    key = (n, m, len(models), kinds)
    tpl = _TEMPLATES.get(key)
    if tpl is None:
        tpl = _TEMPLATES.setdefault(key, _build_template(n, m, len(models), kinds))
    Wi, Wd = np.diag(1.0 / W), np.diag(W)
    weighted = [(Wi @ mod.A @ Wd, Wi @ mod.B) for mod in models]  # z = W zw
    for q, fn in tpl.params:
        q.value = fn(weighted, regions)
    return tpl.prob, tpl.X, tpl.Y, tpl.mu


def _solve(prob: Any, solver: str) -> str:
    """Solve; returns cvxpy's status. "optimal_inaccurate" is accepted by the caller because
    every gain is verified by eigenvalues afterwards (cvxpy's warning is silenced here)."""
    import warnings

    import cvxpy as cp

    retries = _CLARABEL_RETRIES if solver == "CLARABEL" else ()
    for options in ({}, *retries):
        try:
            with warnings.catch_warnings():
                warnings.filterwarnings("ignore", message="Solution may be inaccurate")
                # warm_start=False: re-using Clarabel's solver object after an "inaccurate"
                # solve makes cvxpy's next call fail (seen with cvxpy 1.9 + Clarabel 0.11)
                prob.solve(solver=solver, warm_start=False, **options)
        except cp.error.SolverError as exc:
            error = f"solver_error: {exc}"
            continue
        return str(prob.status)
    return error


_CLARABEL_RETRIES: tuple[dict[str, Any], ...] = (
    {"equilibrate_max_iter": 50}, {"direct_solve_method": "faer"})
"""Clarabel settings tried in turn when a solve stops with ``InsufficientProgress`` (a
numerical stall near the optimum; on some CPUs the chain's regional LMIs of ``lmi-chain.toml``
stall at a relative gap of 4e-6 with the defaults): more equilibration passes, then another
direct solver of the KKT system. Any gain found is verified by eigenvalues afterwards."""


def regional_state_feedback(models: Sequence[RelativeModel], regions: Sequence[RegionSpec],
                            *, labels: Sequence[str] | None = None, tighten: float = 1e-3,
                            weights: np.ndarray | None = None, solver: str = "CLARABEL"
                            ) -> LmiResult:
    """A state feedback ``u = K z`` placing the poles of every model in every region.

    Parameters
    ----------
    models
        The vertices (same states and inputs); one for a nominal design.
    regions
        Half-plane, sector and disk regions; the poles must lie in their intersection.
    labels
        Vertex labels for messages.
    tighten
        Relative tightening of each region for the solve (the check uses the requested ones).
    weights
        ``W`` of the gain-norm bound (default: the first model's); pass the nominal model's so
        that designs over different vertex sets minimise the same norm.
    solver
        cvxpy solver name (``"CLARABEL"``; ``"SCS"`` for comparison).

    Raises
    ------
    NoSolutionError
        When the LMIs are infeasible (naming which regions are infeasible on their own), when
        the solver fails, or when the eigenvalue check does not confirm the solver's answer.
    """
    t0 = time.perf_counter()
    if not models:
        raise ValueError("at least one model is needed")
    labels = tuple(labels) if labels is not None else tuple(f"#{i}" for i in range(len(models)))
    W = np.asarray(weights if weights is not None else models[0].weights, dtype=float)
    tight = [_tighten(r, tighten) for r in regions]
    prob, X, Y, mu = _lmi_problem(models, tight, W)
    t1 = time.perf_counter()
    status = _solve(prob, solver)
    t2 = time.perf_counter()
    stats: dict[str, Any] = {"solver": solver, "solver_status": status,
                             "setup_s": t1 - t0, "solve_call_s": t2 - t1,
                             "vertices": len(models), "states": models[0].A.shape[0],
                             "inputs": models[0].B.shape[1], "tighten": tighten}
    ss = getattr(prob, "solver_stats", None)
    if ss is not None:
        stats.update(solver_time_s=ss.solve_time, iterations=ss.num_iters)
    if status not in ("optimal", "optimal_inaccurate"):
        what = "; ".join(region_label(r) for r in regions)
        alone = []
        if status.startswith("infeasible") and len(regions) > 1:
            for r, rt in zip(regions, tight, strict=True):
                p1, *_ = _lmi_problem(models, [rt], W)
                if _solve(p1, solver).startswith("infeasible"):
                    alone.append(region_label(r))
        why = (f"; on its own infeasible: {', '.join(alone)}" if alone else
               "; each region alone is feasible, their intersection is not" if
               status.startswith("infeasible") and len(regions) > 1 else "")
        raise NoSolutionError(
            f"the regional pole-placement LMIs ({what}) have no solution with one state "
            f"feedback over {len(models)} vertex/vertices{why}", status)
    Wd = np.diag(W)
    Kw = np.asarray(Y.value) @ np.linalg.inv(np.asarray(X.value))
    K = Kw @ np.diag(1.0 / W)
    poles = tuple(np.linalg.eigvals(mod.closed_loop(K)) for mod in models)
    viol = max(region_violation(complex(s), r) for p in poles for s in p for r in regions)
    stats["wall_time_s"] = time.perf_counter() - t0
    if viol > 0:
        worst = max(((lb, complex(s), r) for lb, p in zip(labels, poles, strict=True)
                     for s in p for r in regions), key=lambda t: region_violation(t[1], t[2]))
        raise NoSolutionError(
            f"the LMI solver returned a gain but the eigenvalue check fails: at vertex "
            f"'{worst[0]}' the pole {worst[1]:.6g} lies outside the {region_label(worst[2])}",
            status)
    return LmiResult(K=K, X=np.asarray(X.value), gain_bound=math.sqrt(max(float(mu.value), 0.0)),
                     gain_norm=float(np.linalg.norm(K @ Wd, 2)), regions=tuple(regions),
                     labels=labels, poles=poles, violation=float(viol), status="verified",
                     stats=stats)
