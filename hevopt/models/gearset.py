"""Compound (Ravigneaux) planetary gear set, derived symbolically with CasADi.

Coordinates are the carrier (engine side) and the ring (output). With Eq. (14)'s conventions
the suns turn at ``w_S1 = i01 w_R + (1 - i01) w_PC`` and ``w_S2 = i02 w_R + (1 - i02) w_PC``.
The dynamics follow from the kinetic energy by Lagrange's equations (virtual work of each
shaft torque), not from the paper's printed Eq. (15); tests check that both agree.

Sign conventions (all torques in N m, acting *on* the gear set's shafts):
``T_E1``, ``T_E2`` motor torques on S1, S2; ``T_eng`` engine torque on the carrier;
``T_L`` the load torque the output shaft delivers to the driveline (so ``-T_L`` acts on the ring).
"""

from __future__ import annotations

from functools import lru_cache

import casadi as ca

__all__ = [
    "gearset_dynamics",
    "gearset_inverse_dynamics",
    "gearset_inverse_kinematics",
    "gearset_kinematics",
    "gearset_mass_matrix",
    "ring_torque_split",
    "ripple_compensation",
    "ripple_split",
]


def _sym(names: str) -> list[ca.SX]:
    return [ca.SX.sym(n) for n in names.split()]


def gearset_mass_matrix(i01, i02, J_S1, J_S2, J_R, J_PC):  # noqa: ANN001, ANN201 - CasADi types
    """Mass matrix of the rigid set in (carrier, ring) coordinates, from its kinetic energy."""
    w_pc, w_r = ca.SX.sym("w_pc"), ca.SX.sym("w_r")
    w_s1 = i01 * w_r + (1 - i01) * w_pc
    w_s2 = i02 * w_r + (1 - i02) * w_pc
    ke = 0.5 * (J_PC * w_pc**2 + J_S1 * w_s1**2 + J_S2 * w_s2**2 + J_R * w_r**2)
    w = ca.vertcat(w_pc, w_r)
    M = ca.hessian(ke, w)[0]
    # The energy is quadratic in w, so M holds no speed; substitute to drop the dependence.
    return ca.substitute(M, w, ca.DM.zeros(2))


@lru_cache(maxsize=1)
def gearset_kinematics() -> ca.Function:
    """``(i01, i02, w_pc, w_r) -> (w_s1, w_s2)``, Eq. (14) in speed form."""
    i01, i02, w_pc, w_r = _sym("i01 i02 w_pc w_r")
    w_s1 = i01 * w_r + (1 - i01) * w_pc
    w_s2 = i02 * w_r + (1 - i02) * w_pc
    return ca.Function("gearset_kinematics", [i01, i02, w_pc, w_r], [w_s1, w_s2],
                       ["i01", "i02", "w_pc", "w_r"], ["w_s1", "w_s2"])


@lru_cache(maxsize=1)
def gearset_inverse_kinematics() -> ca.Function:
    """``(i01, i02, w_s1, w_s2) -> (w_pc, w_r)``: Eqs. (10)-(11), solved from Eq. (14)."""
    i01, i02, w_s1, w_s2 = _sym("i01 i02 w_s1 w_s2")
    w_pc, w_r = ca.SX.sym("w_pc"), ca.SX.sym("w_r")
    fwd = gearset_kinematics()(i01, i02, w_pc, w_r)
    res = ca.vertcat(fwd[0] - w_s1, fwd[1] - w_s2)
    jac = ca.jacobian(res, ca.vertcat(w_pc, w_r))
    sol = -ca.solve(jac, ca.substitute(res, ca.vertcat(w_pc, w_r), ca.DM.zeros(2)))
    sol = ca.simplify(sol)
    return ca.Function("gearset_inverse_kinematics", [i01, i02, w_s1, w_s2], [sol[0], sol[1]],
                       ["i01", "i02", "w_s1", "w_s2"], ["w_pc", "w_r"])


def _generalised_forces(i01, i02, T_E1, T_E2, T_eng, T_L):  # noqa: ANN001, ANN202
    # Virtual work: T_E1 d(theta_S1) + T_E2 d(theta_S2) + T_eng d(theta_PC) - T_L d(theta_R).
    Q_pc = T_eng + (1 - i01) * T_E1 + (1 - i02) * T_E2
    Q_r = i01 * T_E1 + i02 * T_E2 - T_L
    return ca.vertcat(Q_pc, Q_r)


_GS_PARAMS = "i01 i02 J_S1 J_S2 J_R J_PC"


@lru_cache(maxsize=1)
def gearset_dynamics() -> ca.Function:
    """Forward dynamics of the rigid set, Eqs. (12)-(14).

    ``(i01, i02, J_S1, J_S2, J_R, J_PC, T_E1, T_E2, T_eng, T_L) -> (alpha_pc, alpha_r)``.
    """
    p = _sym(_GS_PARAMS)
    u = _sym("T_E1 T_E2 T_eng T_L")
    M = gearset_mass_matrix(*p)
    Q = _generalised_forces(p[0], p[1], *u)
    a = ca.solve(M, Q)
    return ca.Function("gearset_dynamics", [*p, *u], [a[0], a[1]],
                       [*_GS_PARAMS.split(), "T_E1", "T_E2", "T_eng", "T_L"],
                       ["alpha_pc", "alpha_r"])


@lru_cache(maxsize=1)
def gearset_inverse_dynamics() -> ca.Function:
    """Torque distribution of Eq. (15): the motor torques that produce given accelerations.

    ``(i01, i02, J_S1, J_S2, J_R, J_PC, alpha_pc, alpha_r, T_eng, T_L) -> (T_E1, T_E2)``.
    Solved symbolically from the Lagrangian dynamics (two equations, two motor torques).
    """
    p = _sym(_GS_PARAMS)
    a_pc, a_r, T_eng, T_L = _sym("alpha_pc alpha_r T_eng T_L")
    T = ca.SX.sym("T", 2)
    M = gearset_mass_matrix(*p)
    res = M @ ca.vertcat(a_pc, a_r) - _generalised_forces(p[0], p[1], T[0], T[1], T_eng, T_L)
    jac = ca.jacobian(res, T)
    sol = -ca.solve(jac, ca.substitute(res, T, ca.DM.zeros(2)))
    return ca.Function("gearset_inverse_dynamics", [*p, a_pc, a_r, T_eng, T_L],
                       [sol[0], sol[1]],
                       [*_GS_PARAMS.split(), "alpha_pc", "alpha_r", "T_eng", "T_L"],
                       ["T_E1", "T_E2"])


def _torque_sensitivity(wrt: str, name: str) -> ca.Function:
    """``(i01, i02) -> (d T_E1, d T_E2)`` per unit of the inverse dynamics' input ``wrt``.

    The torque distribution is linear, so these sensitivities are constants; they must depend on
    the ratios alone (checked), not on the inertias or the operating point.
    """
    p = _sym(_GS_PARAMS)
    rest = _sym("alpha_pc alpha_r T_eng T_L")
    T = gearset_inverse_dynamics()(*p, *rest)
    var = rest[["alpha_pc", "alpha_r", "T_eng", "T_L"].index(wrt)]
    k = ca.simplify(ca.jacobian(ca.vertcat(*T), var))
    if ca.depends_on(k, ca.vertcat(*p[2:], *rest)):
        raise RuntimeError(f"{name} should depend on the ratios only")
    f = ca.Function(f"{name}_full", [*p, *rest], [k[0], k[1]])
    i01, i02 = p[0], p[1]
    k1, k2 = f(i01, i02, *([0.0] * 8))
    return ca.Function(name, [i01, i02], [k1, k2], ["i01", "i02"], ["k1", "k2"])


@lru_cache(maxsize=1)
def ripple_split() -> ca.Function:
    """Ripple coefficients of Eqs. (19)-(20): ``(i01, i02) -> (k1, k2)``.

    ``dT_E1 = k1 dT_E`` and ``dT_E2 = k2 dT_E`` cancel an engine ripple ``dT_E`` at the carrier
    without changing either acceleration. They are the sensitivities of the torque distribution
    to the engine torque; symbolically ``k1 = i02/(i01 - i02)`` (the paper prints
    ``i01/(i01 - i02)``) and ``k2 = -i01/(i01 - i02)``.
    """
    return _torque_sensitivity("T_eng", "ripple_split")


@lru_cache(maxsize=1)
def ring_torque_split() -> ca.Function:
    """``(i01, i02) -> (s1, s2)``: motor torques per unit of pure ring torque (Eq. 36's split).

    The sensitivities of the torque distribution to the output load: the motor torques that put
    a torque on the ring alone, with no generalised force on the carrier. Symbolically
    ``s1 = (1 - i02)/(i01 - i02)``, ``s2 = -(1 - i01)/(i01 - i02)`` (the ``T_R`` coefficients
    of Eqs. 19-20).
    """
    return _torque_sensitivity("T_L", "ring_torque_split")


@lru_cache(maxsize=1)
def ripple_compensation() -> ca.Function:
    """Motor torques of Eqs. (17)-(20) for a planned motion and a known engine ripple.

    ``(i01, i02, J_S1, J_S2, J_R, J_PC, alpha_pc, alpha_r, T_E_steady, dT_E, T_L)
    -> (T_E1_ref, T_E2_ref, dT_E1, dT_E2)``: the references balance the steady engine torque,
    the output torque and the inertial reaction of the planned accelerations; the deltas cancel
    the ripple.
    """
    p = _sym(_GS_PARAMS)
    a_pc, a_r, T_s, dT, T_L = _sym("alpha_pc alpha_r T_E_steady dT_E T_L")
    inv = gearset_inverse_dynamics()
    ref = inv(*p, a_pc, a_r, T_s, T_L)
    full = inv(*p, a_pc, a_r, T_s + dT, T_L)
    d1, d2 = full[0] - ref[0], full[1] - ref[1]
    return ca.Function(
        "ripple_compensation", [*p, a_pc, a_r, T_s, dT, T_L], [ref[0], ref[1], d1, d2],
        [*_GS_PARAMS.split(), "alpha_pc", "alpha_r", "T_E_steady", "dT_E", "T_L"],
        ["T_E1_ref", "T_E2_ref", "dT_E1", "dT_E2"])
