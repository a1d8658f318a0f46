"""Two-mass driveline (Fig. 19) and the torsional chain (Fig. 18), as CasADi models.

Both are built symbolically with the physical parameters as inputs, so a sweep over a
parameter re-evaluates one ``casadi.Function`` instead of rebuilding the graph.

Two-mass model, Eqs. (25)-(35), states ``x = [w_d, w_b, theta_d - theta_b]`` (rad/s, rad/s, rad),
input the torque ``T`` at the differential (N m). ``B = [1/J_d, 0, 0]^T`` (the paper's Eq. (26)
prints ``[1, 0, 0]^T``, but its Eq. (30) follows from ``1/J_d``). The feedback of Eq. (31),
``dT = f (w_d - w_b)``, enters through Eq. (32) as ``T' = T - dT``.

Torsional chain, generalised coordinates ``q = [theta_e, theta_pc, theta_r, theta_w, theta_b]``:
engine - damper (k_Dp, c_Dp) - carrier - rigid gear set (S1/MG1, S2/MG2, ring) - counter gear
and reducer - differential (``theta_d = theta_r / eta``) - half-shafts (k_Ds, c_Ds) - wheels
(J_Ti) - tyres (k_Ti, c_Ti) - body (J_Bd = m r_w^2, ``theta_b = x / r_w``). The mass matrix
follows from the kinetic energy; its carrier-ring coupling through the sun rotors is what the
two-mass model drops.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np

from ..params import TwoMassParams, VehicleParams

__all__ = [
    "CHAIN_INPUTS",
    "CHAIN_OUTPUTS",
    "CHAIN_PARAMS",
    "CHAIN_STATES",
    "TWO_MASS_PARAMS",
    "ChainMatrices",
    "chain_matrices",
    "chain_model",
    "chain_param_vector",
    "two_mass_char_poly",
    "two_mass_freq",
    "two_mass_model",
    "two_mass_param_vector",
]

TWO_MASS_PARAMS = ("J_d", "J_b", "k_b", "c_b")

CHAIN_PARAMS = (
    "J_e", "J_PC", "J_S1", "J_S2", "J_R", "J_Rd", "J_Ti", "J_Bd",
    "k_Dp", "c_Dp", "k_Ds", "c_Ds", "k_Ti", "c_Ti",
    "i01", "i02", "eta", "eta_Rd", "r_w",
)
"""Order of the chain's parameter vector (SI units; ratios dimensionless)."""

CHAIN_STATES = (
    "theta_e",    # engine crank angle (rad); needed by the excitation, not by the linear modes
    "phi_Dp",     # damper twist theta_e - theta_pc (rad)
    "phi_Ds",     # half-shaft twist theta_r/eta - theta_w (rad)
    "phi_Ti",     # tyre twist theta_w - theta_b (rad)
    "w_e", "w_pc", "w_r", "w_w", "w_b",  # shaft speeds (rad/s)
)
CHAIN_INPUTS = ("T_MG1", "T_MG2", "T_eng", "T_road")
"""Motor torques on S1 and S2, engine torque on the crank, road load on the body at the
wheels (N m, resisting when positive)."""
CHAIN_OUTPUTS = ("a_x", "w_e", "w_mg1", "w_mg2", "T_shaft", "w_d")
"""Body acceleration (m/s^2), engine, MG1, MG2 speeds (rad/s), half-shaft torque (N m, both
shafts), differential speed (rad/s)."""


# ---------------------------------------------------------------------------------------------
# two-mass

def two_mass_param_vector(p: TwoMassParams) -> np.ndarray:
    return np.array([p.J_d, p.J_b, p.k_b, p.c_b])


@lru_cache(maxsize=1)
def two_mass_model() -> ca.Function:
    """``(p[4], f) -> (A[3x3], B[3x1], C[1x3], C_a[1x3], D_a)`` for the closed loop with gain f.

    ``C`` gives ``y = w_d`` (Eq. 29); ``C_a, D_a`` give the differential's acceleration, so
    ``G_a(s) = C_a (sI - A)^-1 B + D_a = s G(s)`` (Eq. 35). ``f = 0`` is the open loop.
    """
    p = ca.SX.sym("p", 4)
    f = ca.SX.sym("f")
    J_d, J_b, k_b, c_b = (p[i] for i in range(4))
    x = ca.SX.sym("x", 3)
    T = ca.SX.sym("T")
    w_d, w_b, phi = x[0], x[1], x[2]
    T_in = T - f * (w_d - w_b)  # Eq. (32)
    rhs = ca.vertcat(
        (T_in - c_b * (w_d - w_b) - k_b * phi) / J_d,
        (c_b * (w_d - w_b) + k_b * phi) / J_b,
        w_d - w_b,
    )
    A = ca.jacobian(rhs, x)
    B = ca.jacobian(rhs, T)
    C = ca.jacobian(w_d, x)
    C_a = ca.jacobian(rhs[0], x)
    D_a = ca.jacobian(rhs[0], T)
    return ca.Function("two_mass", [p, f], [A, B, C, C_a, D_a],
                       ["p", "f"], ["A", "B", "C", "C_a", "D_a"])


def _char_poly_coeffs(A: ca.SX) -> list[ca.SX]:
    """Coefficients of det(sI - A), highest power first (Faddeev-LeVerrier, symbolic)."""
    n = A.shape[0]
    coeffs = [ca.SX(1)]
    Mk = ca.SX.zeros(n, n)
    eye = ca.SX.eye(n)
    for k in range(1, n + 1):
        Mk = A @ Mk + coeffs[-1] * eye
        coeffs.append(-ca.trace(A @ Mk) / k)
    return [ca.simplify(c) for c in coeffs]


@lru_cache(maxsize=1)
def two_mass_char_poly() -> ca.Function:
    """``(p[4], f) -> coeffs[4]``: det(sI - A'(f)) = s (s^2 + a1 s + a0), highest power first.

    Derived from the closed-loop A' symbolically; the rigid-body root s = 0 makes the last
    coefficient vanish identically.
    """
    p = ca.SX.sym("p", 4)
    f = ca.SX.sym("f")
    A = two_mass_model()(p, f)[0]
    c = _char_poly_coeffs(A)
    return ca.Function("two_mass_char_poly", [p, f], [ca.vertcat(*c)], ["p", "f"], ["coeffs"])


@lru_cache(maxsize=1)
def two_mass_freq() -> ca.Function:
    """``(p[4], f, w) -> (re, im)`` of G(jw) = w_d / T, evaluated symbolically in real arithmetic.

    ``(jw I - A) x = B`` is solved as the real system ``[[-A, -wI], [wI, -A]] [xr; xi] = [B; 0]``.
    """
    p = ca.SX.sym("p", 4)
    f = ca.SX.sym("f")
    w = ca.SX.sym("w")
    A, B, C, _, _ = two_mass_model()(p, f)
    n = 3
    I = ca.SX.eye(n)
    big = ca.vertcat(ca.horzcat(-A, -w * I), ca.horzcat(w * I, -A))
    rhs = ca.vertcat(B, ca.SX.zeros(n, 1))
    sol = ca.solve(big, rhs)
    re = C @ sol[:n]
    im = C @ sol[n:]
    return ca.Function("two_mass_freq", [p, f, w], [re, im], ["p", "f", "w"], ["re", "im"])


# ---------------------------------------------------------------------------------------------
# torsional chain

def chain_param_vector(v: VehicleParams) -> np.ndarray:
    g, j, c = v.gear_set, v.inertia, v.compliance
    values = dict(
        J_e=j.J_e, J_PC=j.J_PC, J_S1=j.J_S1, J_S2=j.J_S2, J_R=j.J_R, J_Rd=j.J_Rd, J_Ti=j.J_Ti,
        J_Bd=j.J_Bd, k_Dp=c.k_Dp, c_Dp=c.c_Dp, k_Ds=c.k_Ds, c_Ds=c.c_Ds, k_Ti=c.k_Ti,
        c_Ti=c.c_Ti, i01=g.i01, i02=g.i02, eta=g.eta, eta_Rd=g.eta_Rd, r_w=j.wheel_radius_m)
    return np.array([values[k] for k in CHAIN_PARAMS])


def _chain_symbols(p: ca.SX) -> dict[str, ca.SX]:
    return {name: p[i] for i, name in enumerate(CHAIN_PARAMS)}


def _chain_energy_terms(P: dict[str, ca.SX], wq: ca.SX):  # noqa: ANN202
    w_e, w_pc, w_r, w_w, w_b = (wq[i] for i in range(5))
    w_s1 = P["i01"] * w_r + (1 - P["i01"]) * w_pc
    w_s2 = P["i02"] * w_r + (1 - P["i02"]) * w_pc
    w_rd = w_r * P["eta_Rd"] / P["eta"]
    ke = 0.5 * (P["J_e"] * w_e**2 + P["J_PC"] * w_pc**2 + P["J_S1"] * w_s1**2
                + P["J_S2"] * w_s2**2 + P["J_R"] * w_r**2 + P["J_Rd"] * w_rd**2
                + P["J_Ti"] * w_w**2 + P["J_Bd"] * w_b**2)
    return ke, w_s1, w_s2


@dataclass(frozen=True)
class ChainMatrices:
    """Numeric second-order form ``M q'' + C q' + K q = F u`` of the chain (5 coordinates)."""

    M: np.ndarray
    C: np.ndarray
    K: np.ndarray
    F: np.ndarray


@lru_cache(maxsize=1)
def _chain_matrix_function() -> ca.Function:
    p = ca.SX.sym("p", len(CHAIN_PARAMS))
    P = _chain_symbols(p)
    q = ca.SX.sym("q", 5)
    wq = ca.SX.sym("wq", 5)
    ke, _, _ = _chain_energy_terms(P, wq)
    M = ca.substitute(ca.hessian(ke, wq)[0], wq, ca.DM.zeros(5))
    th_e, th_pc, th_r, th_w, th_b = (q[i] for i in range(5))
    tw = ca.vertcat(th_e - th_pc, th_r / P["eta"] - th_w, th_w - th_b)
    tw_rate = ca.jacobian(tw, q) @ wq
    pe = 0.5 * (P["k_Dp"] * tw[0] ** 2 + P["k_Ds"] * tw[1] ** 2 + P["k_Ti"] * tw[2] ** 2)
    rd = 0.5 * (P["c_Dp"] * tw_rate[0] ** 2 + P["c_Ds"] * tw_rate[1] ** 2
                + P["c_Ti"] * tw_rate[2] ** 2)
    K = ca.substitute(ca.hessian(pe, q)[0], q, ca.DM.zeros(5))
    C = ca.substitute(ca.hessian(rd, wq)[0], wq, ca.DM.zeros(5))
    # Virtual work of the inputs: motors on the suns, engine on the crank, road on the body.
    i01, i02 = P["i01"], P["i02"]
    F = ca.SX.zeros(5, 4)
    F[1, 0] = 1 - i01
    F[2, 0] = i01
    F[1, 1] = 1 - i02
    F[2, 1] = i02
    F[0, 2] = 1
    F[4, 3] = -1
    return ca.Function("chain_matrices", [p], [M, C, K, F], ["p"], ["M", "C", "K", "F"])


def chain_matrices(p: np.ndarray) -> ChainMatrices:
    """Numeric M, C, K, F of the chain for a parameter vector (see :data:`CHAIN_PARAMS`)."""
    M, C, K, F = (np.array(m) for m in _chain_matrix_function()(p))
    return ChainMatrices(M=M, C=C, K=K, F=F)


@lru_cache(maxsize=1)
def chain_model() -> ca.Function:
    """The torsional chain as a first-order model.

    ``(x[9], u[4], p[19]) -> (xdot[9], y[6], energy)`` with states :data:`CHAIN_STATES`, inputs
    :data:`CHAIN_INPUTS`, outputs :data:`CHAIN_OUTPUTS` and parameters :data:`CHAIN_PARAMS`.
    ``energy`` is the stored kinetic plus elastic energy (J). The model is linear in x and u;
    the engine's crank-angle-dependent torque enters through ``T_eng``.
    """
    p = ca.SX.sym("p", len(CHAIN_PARAMS))
    P = _chain_symbols(p)
    x = ca.SX.sym("x", len(CHAIN_STATES))
    u = ca.SX.sym("u", len(CHAIN_INPUTS))
    tw = x[1:4]
    wq = x[4:9]
    M, C, K, F = _chain_matrix_function()(p)
    # Elastic and damping forces in generalised coordinates through the twist Jacobian.
    eta = P["eta"]
    Jt = ca.SX.zeros(3, 5)  # d(twist)/dq
    Jt[0, 0], Jt[0, 1] = 1, -1
    Jt[1, 2], Jt[1, 3] = 1 / eta, -1
    Jt[2, 3], Jt[2, 4] = 1, -1
    kt = ca.diag(ca.vertcat(P["k_Dp"], P["k_Ds"], P["k_Ti"]))
    ct = ca.diag(ca.vertcat(P["c_Dp"], P["c_Ds"], P["c_Ti"]))
    gen = F @ u - Jt.T @ (kt @ tw + ct @ (Jt @ wq))
    acc = ca.solve(M, gen)
    xdot = ca.vertcat(wq[0], Jt @ wq, acc)
    w_e, w_pc, w_r, w_w, w_b = (wq[i] for i in range(5))
    w_mg1 = P["i01"] * w_r + (1 - P["i01"]) * w_pc
    w_mg2 = P["i02"] * w_r + (1 - P["i02"]) * w_pc
    shaft = P["k_Ds"] * tw[1] + P["c_Ds"] * (w_r / eta - w_w)
    y = ca.vertcat(P["r_w"] * acc[4], w_e, w_mg1, w_mg2, shaft, w_r / eta)
    ke, _, _ = _chain_energy_terms(P, wq)
    energy = ke + 0.5 * ca.dot(tw, kt @ tw)
    return ca.Function("chain", [x, u, p], [xdot, y, energy], ["x", "u", "p"],
                       ["xdot", "y", "energy"])
