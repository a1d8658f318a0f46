"""The accelerometer in the chain's Kalman filter: a measurement row (and two states) only when
the sensor set has one; the row is the sensor model's low-pass of the chain's body
acceleration; with it absent the filter and the runs are unchanged to the last bit."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from hevopt.estimation.chain import (
    ACCEL_MEASUREMENT,
    ACCEL_STATES,
    ESTIMATOR_MEASUREMENTS,
    ESTIMATOR_STATES,
    accel_output,
    chain_estimator,
)
from hevopt.sensors import AccelerometerSpec, SensorSet

TS = 1e-3
WITH_ACC = SensorSet(accelerometer=AccelerometerSpec(enabled=True))


def test_absent_or_disabled_the_filter_is_the_twelve_state_one(vehicle):
    plain = chain_estimator(vehicle, SensorSet(), TS)
    # a disabled accelerometer's settings do not reach the filter
    off = chain_estimator(vehicle, SensorSet(accelerometer=AccelerometerSpec(
        enabled=False, bandwidth_hz=20.0, noise_density=1e-2)), TS)
    assert plain.states == ESTIMATOR_STATES and plain.measurements == ESTIMATOR_MEASUREMENTS
    assert not plain.has_accelerometer
    for k in ("Phi", "Gamma", "C", "M", "Q", "R", "P"):
        assert np.array_equal(getattr(plain, k), getattr(off, k))


def test_present_it_adds_a_row_and_two_states(vehicle):
    plain = chain_estimator(vehicle, SensorSet(), TS)
    acc = chain_estimator(vehicle, WITH_ACC, TS)
    n, m = len(ESTIMATOR_STATES), len(ESTIMATOR_MEASUREMENTS)
    assert acc.states == (*ESTIMATOR_STATES, *ACCEL_STATES)
    assert acc.measurements == (*ESTIMATOR_MEASUREMENTS, ACCEL_MEASUREMENT)
    assert acc.Phi.shape == (n + 2, n + 2) and acc.C.shape == (m + 1, n + 2)
    # the chain's own model is untouched; the accelerometer's states feed nothing back
    assert np.array_equal(acc.Phi[:n, :n], plain.Phi)
    assert np.array_equal(acc.Gamma[:n], plain.Gamma)
    assert not np.any(acc.Phi[:n, n:])
    assert acc.spectral_radius < 1.0
    assert not np.allclose(acc.M[:n, :m], plain.M)  # the new row changes the gain
    assert acc.record().measurements[-1] == "a_x"


def test_the_row_is_the_sensors_low_pass_of_the_chains_acceleration(vehicle):
    """The filter's accelerometer row, fed with a simulated start's exact chain states,
    predicts the noiseless sensor's reading sample by sample."""
    from hevopt.sensors import measure
    from hevopt.simulate import EventSpec, event_setup, log_names, simulate_arrays
    from hevopt.strategies import Strategy

    setup = event_setup(EventSpec("start", ramp_time_s=0.6, duration_s=0.6), vehicle)
    log, z, _ = simulate_arrays(setup, Strategy("compensation", compensation=True))
    sig = {k: log[i] for i, k in enumerate(log_names())}
    nx = len(ESTIMATOR_STATES) - 1
    X = np.column_stack([setup.x0, z[:nx, :-1]])  # the state at each sample
    quiet = SensorSet(accelerometer=AccelerometerSpec(enabled=True, noise_density=0.0))
    g = vehicle.gear_set
    sig["w_w"] = X[ESTIMATOR_STATES.index("w_w")]
    m = measure(quiet, setup.t_s, sig, i01=g.i01, i02=g.i02, theta_pc0=float(X[0, 0] - X[1, 0]),
                engine_running=False)
    est = chain_estimator(vehicle, quiet, TS)
    Ca, Da = accel_output(vehicle)
    n = X.shape[1]
    xe = np.vstack([X, np.zeros((1, n))])  # d = 0: the chain's body does not see it
    a_model = Ca @ xe + Da[3] * setup.T_road_nm
    np.testing.assert_allclose(a_model, sig["a_x"], rtol=0, atol=1e-9)
    i = est.states.index("acc_lp")
    alpha = est.Phi[i, i + 1]
    pred = np.empty(n)
    acc = m["a_x"][0]
    for k in range(1, n):
        acc = (1 - alpha) * acc + alpha * a_model[k]
        pred[k] = acc
    np.testing.assert_allclose(pred[1:], m["a_x"][1:], rtol=0, atol=1e-9)


@pytest.fixture(scope="module")
def short_start(vehicle):
    from hevopt.simulate import EventSpec, event_setup

    return event_setup(EventSpec("start", ramp_time_s=0.6, duration_s=0.8), vehicle,
                       sensors=SensorSet())


def test_a_run_changes_only_with_the_accelerometer_present(short_start):
    from hevopt.observer_strategies import observer_for
    from hevopt.simulate import run_event
    from hevopt.strategies import Strategy

    def run(sensors: SensorSet) -> dict[str, np.ndarray]:
        setup = replace(short_start, sensors=sensors)
        st = Strategy("cof", compensation=True, feedback_gain=275.0, observer=observer_for(setup))
        r = run_event(setup, st)
        assert not r.failed
        return r.signals

    base = run(SensorSet())
    off = run(SensorSet(accelerometer=AccelerometerSpec(enabled=False, bandwidth_hz=20.0)))
    on = run(WITH_ACC)
    for k in ("a_x", "w_rel_ctrl", "d_eng_est", "T_mg1"):
        assert np.array_equal(base[k], off[k])
    assert not np.array_equal(base["w_rel_ctrl"], on["w_rel_ctrl"])
    sel = slice(100, None)
    assert np.sqrt(np.mean((on["w_pc_ctrl"] - on["w_pc"])[sel] ** 2)) < 0.1


def test_the_loops_take_the_accelerometers_filter(vehicle):
    from hevopt.estimation.loops import observer_loops, relative_speed_gain

    est = chain_estimator(vehicle, WITH_ACC, TS)
    loops = observer_loops(vehicle, est, relative_speed_gain(vehicle, 275.1))
    assert len(loops) == 2 and all(L.A.shape[0] > est.Phi.shape[0] for L in loops)
