"""Properties of the compound planetary gear set, derived with CasADi (Eqs. 10-20)."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hevopt.models.gearset import (
    gearset_dynamics,
    gearset_inverse_dynamics,
    gearset_inverse_kinematics,
    gearset_kinematics,
    ripple_compensation,
    ripple_split,
)

ratios = st.tuples(st.floats(1.2, 6.0), st.floats(-6.0, -1.2))
finite = st.floats(-500.0, 500.0)
inertia = st.floats(1e-3, 0.5)


@settings(max_examples=60, deadline=None)
@given(ratios, finite, finite, finite, finite)
def test_massless_set_conserves_power(r, w_pc, w_r, T_s1, T_s2):
    """With Eq. (13)'s balance and Eq. (14)'s kinematics, the shaft powers sum to zero."""
    i01, i02 = r
    w_s1, w_s2 = (float(v) for v in gearset_kinematics()(i01, i02, w_pc, w_r))
    T_R = -(i01 * T_s1 + i02 * T_s2)           # Eq. (13), second line
    T_PC = -(T_s1 + T_s2 + T_R)                 # Eq. (13), first line
    power = T_s1 * w_s1 + T_s2 * w_s2 + T_PC * w_pc + T_R * w_r
    scale = sum(abs(x) for x in (T_s1 * w_s1, T_s2 * w_s2, T_PC * w_pc, T_R * w_r)) + 1.0
    assert abs(power) <= 1e-12 * scale


def test_eqs_10_11_follow_from_eq_14():
    """Solving Eq. (14) for carrier and ring gives Eqs. (10) and (11) (with i1 - i2 = i01 - i02)."""
    i01, i02, n1, n2 = (ca.SX.sym(n) for n in ("i01", "i02", "n_s1", "n_s2"))
    n_pc, n_r = gearset_inverse_kinematics()(i01, i02, n1, n2)
    eq10 = (i02 * n1 - i01 * n2) / (i02 - i01)
    eq11 = ((1 - i02) * n1 - (1 - i01) * n2) / (i01 - i02)
    f = ca.Function("d", [i01, i02, n1, n2], [n_pc - eq10, n_r - eq11])
    rng = np.random.default_rng(0)
    for _ in range(50):
        a, b = rng.uniform(1.2, 6), rng.uniform(-6, -1.2)
        x, y = rng.uniform(-800, 800, 2)
        d10, d11 = (float(v) for v in f(a, b, x, y))
        assert abs(d10) < 1e-9 * (abs(x) + abs(y))
        assert abs(d11) < 1e-9 * (abs(x) + abs(y))
        # and back through Eq. (14)
        s1, s2 = gearset_kinematics()(a, b, float(eq10_num(a, b, x, y)), float(eq11_num(a, b, x, y)))
        assert float(s1) == pytest.approx(x, rel=1e-12, abs=1e-9)
        assert float(s2) == pytest.approx(y, rel=1e-12, abs=1e-9)


def eq10_num(i01, i02, n1, n2):
    return (i02 * n1 - i01 * n2) / (i02 - i01)


def eq11_num(i01, i02, n1, n2):
    return ((1 - i02) * n1 - (1 - i01) * n2) / (i01 - i02)


@settings(max_examples=60, deadline=None)
@given(ratios, inertia, inertia, inertia, inertia, finite, finite, finite, finite,
       st.floats(-200, 200))
def test_derived_compensation_keeps_ripple_off_the_ring(r, J1, J2, JR, JPC, T1, T2, Teng, TL, dT):
    """A carrier ripple dT with the derived dT_E1, dT_E2 leaves both accelerations unchanged."""
    i01, i02 = r
    k1, k2 = (float(v) for v in ripple_split()(i01, i02))
    dyn = gearset_dynamics()
    a0 = np.array([float(v) for v in dyn(i01, i02, J1, J2, JR, JPC, T1, T2, Teng, TL)])
    a1 = np.array([float(v) for v in dyn(i01, i02, J1, J2, JR, JPC, T1 + k1 * dT,
                                         T2 + k2 * dT, Teng + dT, TL)])
    scale = np.abs(a0).max() + abs(dT) / min(J1, J2, JR, JPC) + 1.0
    assert np.all(np.abs(a1 - a0) <= 1e-10 * scale)


def test_ripple_split_closed_form_and_printed_eq19_fails(vehicle):
    """k1 = i02/(i01 - i02), k2 = -i01/(i01 - i02); the printed Eq. (19) i01/(i01 - i02) leaks."""
    g, j = vehicle.gear_set, vehicle.inertia
    i01, i02 = g.i01, g.i02
    k1, k2 = (float(v) for v in ripple_split()(i01, i02))
    assert k1 == pytest.approx(i02 / (i01 - i02), rel=1e-14)
    assert k2 == pytest.approx(-i01 / (i01 - i02), rel=1e-14)
    dyn = gearset_dynamics()
    args = (i01, i02, j.J_S1, j.J_S2, j.J_R, j.J_PC)
    base = float(dyn(*args, 0.0, 0.0, 0.0, 0.0)[1])
    printed = float(dyn(*args, i01 / (i01 - i02) * 10.0, k2 * 10.0, 10.0, 0.0)[1])
    assert abs(printed - base) > 1.0  # rad/s^2 of ring acceleration from a 10 N m ripple


def test_inverse_dynamics_matches_corrected_eq15(vehicle):
    """Eq. (15) solved as printed, with row 3 as Eq. (12) defines T_R (= -T_L - J_R alpha_R)."""
    g, j = vehicle.gear_set, vehicle.inertia
    i01, i02 = g.i01, g.i02
    rng = np.random.default_rng(1)
    for _ in range(20):
        a_r, a_pc, T_eng, T_L = rng.uniform(-100, 100, 4)
        A = np.array([
            [1, 0, -1, 0, 0, 0, -j.J_S1, 0],
            [0, 1, 0, -1, 0, 0, 0, -j.J_S2],
            [0, 0, 0, 0, 0, 1, 0, 0],
            [0, 0, 0, 0, 1, 0, 0, 0],
            [0, 0, 1, 1, 1, 1, 0, 0],
            [0, 0, i01, i02, 0, 1, 0, 0],
            [0, 0, 0, 0, 0, 0, 1, 0],
            [0, 0, 0, 0, 0, 0, 0, 1]], dtype=float)
        b = np.array([0, 0, -T_L - j.J_R * a_r, T_eng - j.J_PC * a_pc, 0, 0,
                      a_r * i01 + a_pc * (1 - i01), a_r * i02 + a_pc * (1 - i02)])
        x = np.linalg.solve(A, b)
        T1, T2 = (float(v) for v in gearset_inverse_dynamics()(
            i01, i02, j.J_S1, j.J_S2, j.J_R, j.J_PC, a_pc, a_r, T_eng, T_L))
        assert T1 == pytest.approx(x[0], rel=1e-10, abs=1e-9)
        assert T2 == pytest.approx(x[1], rel=1e-10, abs=1e-9)


def test_compensation_t_r_term_is_the_output_torque(vehicle):
    """Eq. (19)'s T_R coefficient (1 - i02)/(i01 - i02) multiplies the output torque T_L."""
    g, j = vehicle.gear_set, vehicle.inertia
    i01, i02 = g.i01, g.i02
    f = ripple_compensation()
    args = (i01, i02, j.J_S1, j.J_S2, j.J_R, j.J_PC)
    r0 = [float(v) for v in f(*args, 0.0, 0.0, 0.0, 0.0, 0.0)]
    r1 = [float(v) for v in f(*args, 0.0, 0.0, 0.0, 0.0, 1.0)]
    assert r1[0] - r0[0] == pytest.approx((1 - i02) / (i01 - i02), rel=1e-12)
    assert r1[1] - r0[1] == pytest.approx(-(1 - i01) / (i01 - i02), rel=1e-12)
    # alpha_R coefficient of Eq. (19): (1 - i02)/(i01 - i02) J_R + i01 J_S1
    ra = [float(v) for v in f(*args, 0.0, 1.0, 0.0, 0.0, 0.0)]
    assert ra[0] == pytest.approx((1 - i02) / (i01 - i02) * j.J_R + i01 * j.J_S1, rel=1e-12)
    assert ra[1] == pytest.approx(i02 * j.J_S2 - (1 - i01) / (i01 - i02) * j.J_R, rel=1e-12)


def test_compensation_alpha_pc_terms_match_printed_eqs_19_20(vehicle):
    """The printed J_PC alpha_PC terms are consistent with k1 = i02/(i01 - i02) (not i01/...)."""
    g, j = vehicle.gear_set, vehicle.inertia
    i01, i02 = g.i01, g.i02
    f = ripple_compensation()
    r = [float(v) for v in f(i01, i02, j.J_S1, j.J_S2, j.J_R, j.J_PC, 1.0, 0.0, 0.0, 0.0, 0.0)]
    assert r[0] == pytest.approx(i02 / (i02 - i01) * j.J_PC + (1 - i01) * j.J_S1, rel=1e-12)
    assert r[1] == pytest.approx(i01 / (i01 - i02) * j.J_PC + (1 - i02) * j.J_S2, rel=1e-12)
