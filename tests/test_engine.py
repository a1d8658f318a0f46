"""The crank-angle-resolved engine model and the event plant: properties, not golden numbers."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from hevopt.models.engine import (
    ENGINE_PARAMS,
    cylinder_kinematics,
    engine_param_vector,
    engine_torque,
    engine_torque_numeric,
    manifold_pressure,
)
from hevopt.plant import (
    PLANT_EXOGENOUS,
    PLANT_INPUTS,
    PLANT_OUTPUTS,
    PLANT_PARAMS,
    PLANT_STATES,
    event_plant,
    plant_param_vector,
)

CYCLE = np.linspace(0.0, 4 * math.pi, 4 * 1440, endpoint=False)


def test_param_vector_follows_the_names(vehicle):
    p = engine_param_vector(vehicle.engine)
    assert p.shape == (len(ENGINE_PARAMS),)
    e = vehicle.engine
    assert p[ENGINE_PARAMS.index("bore_m")] == e.bore_m
    assert p[ENGINE_PARAMS.index("ivc_rad_abdc")] == pytest.approx(math.radians(e.ivc_deg_abdc))
    fn = engine_torque()
    assert fn.name_in() == ["theta", "omega", "p", "fired"]
    assert fn.name_out()[:3] == ["T", "T_steady", "dT"]


@pytest.mark.parametrize("omega", [0.0, 3.0, 17.0, 60.0, 104.7])
@pytest.mark.parametrize("fired", [0.0, 1.0])
def test_steady_term_is_the_cycle_mean(vehicle, omega, fired):
    """Eq. (16): T_steady is the cycle mean at constant speed, so the ripple has zero mean."""
    out = engine_torque_numeric(vehicle.engine, CYCLE, omega, fired)
    assert np.allclose(out["T_steady"], out["T_steady"][0])
    assert np.mean(out["T"]) == pytest.approx(out["T_steady"][0], abs=1e-6)
    assert abs(np.mean(out["dT"])) < 1e-6
    assert np.allclose(out["T"], out["T_steady"] + out["dT"])
    assert abs(np.mean(out["T_gas"])) < 1e-6  # reversible motoring cycle


def test_gas_torque_vanishes_at_the_balanced_rest_angle(vehicle):
    out = engine_torque_numeric(vehicle.engine, np.array([math.pi / 2, 3 * math.pi / 2]), 0.0)
    assert np.allclose(out["T_gas"], 0.0, atol=1e-9)
    # and the rest there is stable: the gas torque falls with the crank angle
    d = engine_torque_numeric(vehicle.engine, np.array([math.pi / 2 - 0.01, math.pi / 2 + 0.01]),
                              0.0)["T_gas"]
    assert d[0] > 0 > d[1]


def test_second_order_gas_torque_in_the_documented_range(vehicle):
    """The reference set's slider-crank estimate: 41 (late IVC) to 90 (early IVC) N m."""
    for ivc, lo, hi in ((102.0, 35.0, 60.0), (61.0, 70.0, 95.0)):
        e = vehicle.with_changes(ivc_deg_abdc=ivc).engine
        g = engine_torque_numeric(e, CYCLE, 0.0)["T_gas"]
        c = np.fft.rfft(g) / g.size * 2
        amp2 = abs(c[4])  # 4 periods of the 2nd order per 720 deg cycle
        assert lo < amp2 < hi, (ivc, amp2)
    lo_ivc = engine_torque_numeric(vehicle.with_changes(ivc_deg_abdc=102.0).engine, CYCLE, 0.0)
    hi_ivc = engine_torque_numeric(vehicle.with_changes(ivc_deg_abdc=61.0).engine, CYCLE, 0.0)
    assert np.ptp(hi_ivc["T_gas"]) > np.ptp(lo_ivc["T_gas"])


def test_intake_pressure_scales_the_compression_torque(vehicle):
    base = engine_torque_numeric(vehicle.engine, CYCLE, 0.0)["T_gas"]
    half = engine_torque_numeric(
        vehicle.with_changes(intake_pressure_pa=0.5 * vehicle.engine.intake_pressure_pa).engine,
        CYCLE, 0.0)["T_gas"]
    assert 0.3 * np.ptp(base) < np.ptp(half) < 0.8 * np.ptp(base)


def _manifold(e, omega):
    p = engine_param_vector(e)
    w = ca.SX.sym("w")
    fn = ca.Function("p_man", [w], [manifold_pressure(w, dict(zip(ENGINE_PARAMS, ca.vertsplit(
        ca.DM(p)), strict=True)))])
    return np.array([float(fn(x)) for x in np.atleast_1d(omega)])


def test_manifold_is_ambient_when_cranking_and_at_idle_pressure_when_idling(vehicle):
    """The choked-throttle balance: the cranking pressure at rest, the idle pressure at idle
    speed, falling monotonically in between; without an idle pressure, constant."""
    e = vehicle.engine
    assert e.idle_manifold_pressure_pa == pytest.approx(35000.0)
    w = np.linspace(0.0, 2 * e.idle_speed_rad_s, 201)
    p = _manifold(e, w)
    assert p[0] == pytest.approx(e.intake_pressure_pa, rel=1e-4)
    assert _manifold(e, e.idle_speed_rad_s)[0] == pytest.approx(35000.0, rel=1e-4)
    assert np.all(np.diff(p) < 0)
    # above idle the sharp balance p_idle * w_idle / w, within 1e-3
    hi = w > 1.2 * e.idle_speed_rad_s
    assert np.allclose(p[hi], 35000.0 * e.idle_speed_rad_s / w[hi], rtol=1e-3)
    assert np.allclose(_manifold(vehicle.with_changes(idle_manifold_pressure_pa=None).engine, w),
                       e.intake_pressure_pa)


def test_idle_compression_torque_follows_the_manifold(vehicle):
    """At idle the trapped charge is at the idle manifold pressure, so the closed-valve gas
    torque is that fraction of the cranking one (the gas-exchange term adds a little)."""
    e = vehicle.engine
    crank = engine_torque_numeric(e, CYCLE, 30.0)["T_gas"]
    idle = engine_torque_numeric(e, CYCLE, e.idle_speed_rad_s)["T_gas"]
    ratio = np.ptp(idle) / np.ptp(crank)
    assert 0.25 < ratio < 0.45, ratio   # 35 / 101.3 = 0.345


def test_cranking_compression_peak_matches_a_compression_test(vehicle):
    """At the intake valve closing where this engine cranks, the motoring peak pressure lies in
    a compression test's 10.5-14 bar at 200-300 rpm; at the early end of the timing range it
    would not (21.9 bar): the excitation is not inflated to reach the paper's peaks."""
    kin = cylinder_kinematics()
    def peak_bar(e):
        p = engine_param_vector(e)
        v_ivc = float(kin(math.pi + math.radians(e.ivc_deg_abdc), p)[0])
        v_tdc = float(kin(0.0, p)[0])
        return e.intake_pressure_pa * (v_ivc / v_tdc) ** e.polytropic_exponent / 1e5
    assert 10.5 <= peak_bar(vehicle.engine) <= 14.0
    assert peak_bar(vehicle.with_changes(ivc_deg_abdc=61.0).engine) > 20.0


def test_friction_is_odd_and_starts_at_breakaway(vehicle):
    e = vehicle.engine
    w = np.array([-50.0, -1.0, 1.0, 50.0])
    f = engine_torque_numeric(e, np.zeros(4), w)["T_friction"]
    assert np.allclose(f[:2], -f[::-1][:2])
    assert np.all(np.sign(f) == -np.sign(w))
    near = engine_torque_numeric(e, 0.0, 5 * e.friction_smoothing_rad_s)["T_friction"]
    assert -e.friction_breakaway_nm * 1.01 < float(near) < -0.8 * e.friction_coulomb_nm
    fast = engine_torque_numeric(e, 0.0, 100.0)["T_friction"]
    assert float(fast) == pytest.approx(-(e.friction_coulomb_nm + 100 * e.friction_viscous_nms),
                                        rel=1e-6)


def test_inertia_torque_grows_with_speed_squared(vehicle):
    a = engine_torque_numeric(vehicle.engine, CYCLE, 50.0)["T_inertia"]
    b = engine_torque_numeric(vehicle.engine, CYCLE, 100.0)["T_inertia"]
    assert np.allclose(b, 4 * a)
    assert abs(np.mean(a)) < 1e-9


def test_model_is_smooth_for_an_nlp(vehicle):
    """C1 at least: the crank-angle derivative is continuous (no jumps on a fine grid)."""
    th = ca.SX.sym("th")
    w = ca.SX.sym("w")
    p = engine_param_vector(vehicle.engine)
    T = engine_torque()(th, w, p, 0.5)[0]
    d = ca.Function("d", [th, w], [ca.jacobian(T, th), ca.jacobian(T, w)])
    grid = np.linspace(0, 4 * math.pi, 40001)
    dth, dw = (np.array(v).ravel() for v in d.map(grid.size)(grid, 30.0))
    assert np.all(np.isfinite(dth)) and np.all(np.isfinite(dw))
    step = np.max(np.abs(np.diff(dth)))
    assert step < 0.01 * np.max(np.abs(dth))
    wgrid = np.linspace(-5, 5, 20001)
    dw0 = np.array(d.map(wgrid.size)(0.3, wgrid)[1]).ravel()
    assert np.max(np.abs(np.diff(dw0))) < 0.01 * np.max(np.abs(dw0))


def test_plant_signature(vehicle):
    f = event_plant()
    assert f.name_in() == ["x", "u_cmd", "w", "p"]
    assert f.name_out() == ["xdot", "y", "energy"]
    assert f.size1_in(0) == len(PLANT_STATES)
    assert f.size1_in(1) == len(PLANT_INPUTS)
    assert f.size1_in(2) == len(PLANT_EXOGENOUS)
    assert f.size1_in(3) == len(PLANT_PARAMS)
    assert f.size1_out(1) == len(PLANT_OUTPUTS)
    assert plant_param_vector(vehicle).shape == (len(PLANT_PARAMS),)


def test_motor_lag_and_ripple_scale(vehicle):
    f = event_plant()
    x = np.zeros(len(PLANT_STATES))
    x[0] = 0.3  # crank angle with gas torque
    p = plant_param_vector(vehicle)
    xdot = np.array(f(x, [100.0, -50.0], [0.0, 0.0], p)[0]).ravel()
    tau = vehicle.mg1.torque_time_constant_s
    assert xdot[PLANT_STATES.index("T_mg1")] == pytest.approx(100.0 / tau)
    assert xdot[PLANT_STATES.index("T_mg2")] == pytest.approx(-50.0 / tau)
    y1 = np.array(f(x, [0, 0], [0, 0], p)[1]).ravel()
    y2 = np.array(f(x, [0, 0], [0, 0], plant_param_vector(vehicle, ripple_scale=1.2))[1]).ravel()
    i = PLANT_OUTPUTS.index("dT_eng")
    assert y2[i] == pytest.approx(1.2 * y1[i])
    assert y2[PLANT_OUTPUTS.index("T_eng_steady")] == pytest.approx(
        y1[PLANT_OUTPUTS.index("T_eng_steady")])


def test_jerk_output_is_the_derivative_of_a_x(vehicle):
    f = event_plant()
    rng = np.random.default_rng(1)
    x = rng.normal(size=len(PLANT_STATES)) * 0.01
    x[4:9] += [20.0, 20.0, 100.0, 25.0, 25.0]
    u, w, p = [30.0, 10.0], [0.0, 40.0], plant_param_vector(vehicle)
    xdot, y, _ = (np.array(v).ravel() for v in f(x, u, w, p))
    h = 1e-7
    y_next = np.array(f(x + h * xdot, u, w, p)[1]).ravel()
    ia, ij = PLANT_OUTPUTS.index("a_x"), PLANT_OUTPUTS.index("jerk")
    assert (y_next[ia] - y[ia]) / h == pytest.approx(y[ij], rel=1e-4, abs=1e-6)
