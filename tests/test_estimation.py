"""The estimators: the chain's Kalman filter (eigenvalues, a run beside a simulated event), the
ripple estimator (convergence, the CasADi step against numpy), the loops' margins."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hevopt.estimation.chain import (
    ESTIMATOR_STATES,
    EstimatorNoise,
    chain_estimator,
    run_chain_estimator,
)
from hevopt.estimation.ripple import (
    regressor,
    ripple_estimator,
    ripple_step,
    run_ripple_estimator,
)
from hevopt.sensors import IDEAL, SensorSet

TS = 1e-3


@pytest.fixture(scope="module")
def estimator(vehicle):
    return chain_estimator(vehicle, SensorSet(), TS, EstimatorNoise(engine_torque_nm=2.0))


def test_error_dynamics_are_stable_and_match_the_predictor(estimator):
    est = estimator
    n = len(ESTIMATOR_STATES)
    assert est.Phi.shape == (n, n) and est.M.shape == (n, 5)
    assert est.spectral_radius < 1.0
    # (I - M C) Phi and Phi (I - M C) = Phi - L C (dlqe's predictor, L = Phi M) share eigenvalues
    pred = np.linalg.eigvals(est.Phi @ (np.eye(n) - est.M @ est.C))
    assert np.allclose(np.sort_complex(pred), np.sort_complex(est.eigenvalues), atol=1e-9)
    rec = est.record()
    assert rec.spectral_radius == pytest.approx(est.spectral_radius)
    assert rec.slowest_time_constant_s == pytest.approx(-TS / math.log(est.spectral_radius))


def test_steady_state_is_a_fixed_point(estimator, vehicle):
    """A consistent state with consistent measurements stays put (no bias from the gain)."""
    est = estimator
    x = np.zeros(len(ESTIMATOR_STATES))
    u = np.zeros(4)
    y = est.C @ x
    for _ in range(5):
        x = est.step(x, u, y)
    assert np.allclose(x, 0.0, atol=1e-12)


def test_ideal_sensors_trust_the_measurements_more(vehicle):
    ideal = chain_estimator(vehicle, IDEAL, TS)
    real = chain_estimator(vehicle, SensorSet(), TS)
    # the gain on the crank angle is larger when the crank angle is exact
    i = ESTIMATOR_STATES.index("theta_e")
    assert ideal.M[i, 3] > real.M[i, 3]


def test_estimates_beside_a_simulated_start(vehicle, estimator):
    from hevopt.estimation.verify import estimator_traces, verification_errors
    from hevopt.simulate import EventSpec, PlantPerturbation, event_setup
    from hevopt.strategies import Strategy

    setup = event_setup(EventSpec("start", duration_s=1.0, ramp_time_s=0.8), vehicle)
    rip = ripple_estimator(vehicle.engine.cylinders, TS)
    tr = estimator_traces(setup, SensorSet(), estimator, rip,
                          Strategy("compensation", compensation=True),
                          PlantPerturbation("r", ripple_scale=1.2))
    err = verification_errors(tr, vehicle.gear_set.eta, 0.3)
    est, true = err["estimated"], err["signal_rms"]
    # the transfer-path feedback's signal, which no sensor measures, to within 20 %
    assert est["w_rel"] < 0.2 * true["w_rel"]
    # the damper twist far better than one tooth pitch (6 deg = 0.105 rad) gives
    assert est["phi_Dp"] < 0.1 * math.radians(6.0)
    # the engine torque the model misses: better than knowing nothing of it
    assert est["d_eng"] < true["d_eng"]
    # the estimate follows the plant's crank speed better than the tooth wheel alone
    assert est["w_e"] < err["measured"]["w_e"]


def test_run_corrects_the_first_sample(estimator):
    est = estimator
    n = len(ESTIMATOR_STATES)
    y = np.zeros((5, 3))
    y[3] = 0.01  # the crank angle reads 0.01 rad more than the prior says
    xh = run_chain_estimator(est, np.zeros(n), np.zeros((4, 3)), y)
    assert xh[0, 0] == pytest.approx(est.M[0] @ y[:, 0])


# --- the ripple estimator -------------------------------------------------------------------

def test_ripple_coefficients_converge_on_a_periodic_torque():
    rip = ripple_estimator(4, TS, coefficient_std_nm=0.05, observation_std_nm=5.0)
    assert rip.orders == (2.0, 4.0, 6.0)
    n = 3000
    theta = np.cumsum(np.full(n, 60.0 * TS))  # 60 rad/s
    truth = np.array([4.0, 3.0, -1.0, 0.0, 2.0, 0.5, 0.0])
    phi = np.array([regressor(rip.orders, th) for th in theta]).T
    rng = np.random.default_rng(0)
    d = truth @ phi + rng.normal(0.0, 2.0, n)
    c = run_ripple_estimator(rip, theta, d)
    assert np.allclose(c[:, -1], truth, atol=0.5)
    k, tau = rip.stationary()
    assert 0 < k < 1 and tau > 0


def test_casadi_step_matches_numpy():
    rip = ripple_estimator(4, TS)
    f = ripple_step(rip.orders)
    c, P = rip.initial()
    theta = np.linspace(0.0, 3.0, 50)
    d = 5.0 * np.cos(2 * theta)
    ref = run_ripple_estimator(rip, theta, d)
    Pv = P.reshape(-1, order="F")
    for k in range(theta.size):
        c, Pv, _ = (np.array(x).ravel() for x in f(c, Pv, theta[k], d[k], 1.0,
                                                  rip.coefficient_std_nm**2,
                                                  rip.observation_std_nm**2))
    assert np.allclose(c, ref[:, -1], rtol=1e-10, atol=1e-10)


# --- loops ----------------------------------------------------------------------------------

@pytest.mark.slow
def test_feedback_through_the_estimator_keeps_its_margins(vehicle, estimator):
    from hevopt.estimation.loops import observer_loop_margins, relative_speed_gain

    m = observer_loop_margins(vehicle, estimator, relative_speed_gain(vehicle, 275.1))
    assert m.closed_loop_stable
    assert m.phase_margin_deg > 45.0 and m.sensitivity_peak < 2.0
    # no feedback, no crossover
    zero = observer_loop_margins(vehicle, estimator, relative_speed_gain(vehicle, 0.0))
    assert zero.phase_margin_deg is None
