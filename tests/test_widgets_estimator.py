"""The estimator panel: its controls move the Kalman design, the loops through it and the
estimate on the simulated start as the design says; the margins are loops.py's."""

from __future__ import annotations

import math

import numpy as np
import pytest

from conftest import PROBLEMS

pytest.importorskip("ipywidgets")

from hevopt.widgets_estimator import (  # noqa: E402
    EstimatorPanel,
    EstimatorSession,
    EstimatorState,
)


@pytest.fixture(scope="module")
def session():
    return EstimatorSession(PROBLEMS / "observer-design.toml")


@pytest.fixture(scope="module")
def shared_panel(session):
    return EstimatorPanel(session)


@pytest.fixture()
def panel(shared_panel, session):
    """One panel for the module (its first layout costs a second or two), reset to the
    problem's settings before each test."""
    shared_panel.live_trace.value = True
    shared_panel.set_state(session.initial)
    return shared_panel


def _changed(a, b):
    return any(x.shape != y.shape or not np.allclose(x, y) for x, y in zip(a, b, strict=True))


def _drawn_rate(data, Ts):
    """The mean decay rate (1/s) of the drawn eigenvalues: -Re s = zeta * 2 pi f_n."""
    fn, zeta = data["eig"]
    return float(np.mean(zeta * 2 * math.pi * fn))


def test_starts_at_the_problems_design(session):
    spec = session.problem.spec
    s = EstimatorPanel(session).state
    assert s.sensors(session.base_sensors) == spec.sensors
    assert s.noise() == spec.noise


def test_drawn_eigenvalues_are_the_kalman_designs(panel, session):
    from hevopt.estimation.chain import EstimatorNoise, chain_estimator

    panel.set(engine_torque_nm=6.0, resolver_bits=10)
    fn, zeta = panel.figure_data()["eig"]
    sensors = panel.state.sensors(session.base_sensors)
    assert sensors.mg1.bits == sensors.mg2.bits == 10
    est = chain_estimator(session.vehicle, sensors, session.sample_time_s,
                          EstimatorNoise(engine_torque_nm=6.0))
    s = np.log(est.eigenvalues.astype(complex)) / session.sample_time_s
    want = sorted(zip(np.abs(s) / (2 * math.pi), -s.real / np.abs(s), strict=True))
    got = sorted(zip(fn, zeta, strict=True))
    assert np.allclose(got, want, rtol=1e-9, atol=1e-12)


def test_process_noise_speeds_up_and_sensor_noise_slows_down_the_estimator(panel, session):
    """The Kalman design's direction: a larger process noise (a larger covariance P) shrinks
    |det| of the error dynamics, det R / det(C P C^T + R) |det Phi|, so the mean decay rate
    rises; noisier resolvers are trusted less, so it falls."""
    Ts = session.sample_time_s
    r0 = _drawn_rate(panel.figure_data(), Ts)
    panel.set(engine_torque_nm=10.0)
    r1 = _drawn_rate(panel.figure_data(), Ts)
    assert r1 > 1.05 * r0
    panel.set(engine_torque_nm=session.initial.engine_torque_nm, resolver_noise_rad=3e-3)
    r2 = _drawn_rate(panel.figure_data(), Ts)
    assert r2 < 0.95 * r0


def test_f_moves_the_loops_only(panel):
    before = panel.figure_data()
    panel.set(f=300.0)
    after = panel.figure_data()
    for name in ("nyq_est1", "nyq_exact1", "sens_est1", "sens_exact2"):
        assert _changed(before[name], after[name]), name
    for name in ("eig", "w_est", "track"):
        assert not _changed(before[name], after[name]), name


def test_drawn_loop_is_observer_loops_response(panel, session):
    """The Nyquist curve through the estimator is python-control's frequency response of
    loops.py's loop, at a few of the drawn frequencies."""
    from hevopt.estimation.loops import observer_loops, relative_speed_gain
    from hevopt.widgets_estimator import _LOOP_HZ

    panel.set(f=220.0, tracking_bandwidth_hz=120.0)
    x, y = panel.figure_data()["nyq_est1"]
    est = session.design_for(panel.state)
    L = observer_loops(session.vehicle, est, relative_speed_gain(session.vehicle, 220.0))[0]
    idx = [5, 40, 90, 115]
    want = np.array([complex(L(np.exp(2j * math.pi * _LOOP_HZ[i] * session.sample_time_s)))
                     for i in idx])
    assert np.allclose(x[idx] + 1j * y[idx], want, rtol=1e-8)


@pytest.mark.slow  # loops.py's margins take seconds
def test_margins_button_shows_loops_numbers(panel, session):
    from hevopt.estimation.chain import chain_estimator
    from hevopt.estimation.loops import observer_loop_margins, relative_speed_gain

    panel.set(f=180.0, resolver_noise_rad=5e-4)
    assert "press the button" in panel.margins_html.value
    through, exact = panel.compute_margins()
    est = chain_estimator(session.vehicle, panel.state.sensors(session.base_sensors),
                          session.sample_time_s, panel.state.noise())
    want = observer_loop_margins(session.vehicle, est, relative_speed_gain(session.vehicle,
                                                                           180.0))
    assert through == want
    html = panel.margins_html.value
    assert f"{want.gain_margin_db:.2f}" in html and f"{want.sensitivity_peak:.3f}" in html
    assert f"{exact.phase_margin_deg:.1f}" in html
    # the drawn sensitivity never exceeds loops.py's peak and comes close to it
    d = panel.figure_data()
    drawn = max(10 ** (np.max(d[f"sens_est{i}"][1]) / 20) for i in (1, 2))
    assert drawn <= want.sensitivity_peak * (1 + 1e-9)
    assert drawn >= 0.97 * want.sensitivity_peak
    # kept: moving away and back shows them without the button
    panel.set(f=200.0)
    assert "press the button" in panel.margins_html.value
    panel.set(f=180.0)
    assert f"{want.gain_margin_db:.2f}" in panel.margins_html.value


def test_trace_is_estimator_traces_on_the_new_sensors(panel, session):
    """The live estimate (the plant's run simulated once, the sensors and the filter re-run)
    is verify.estimator_traces' on the panel's sensors and design."""
    from hevopt.estimation.ripple import ripple_estimator
    from hevopt.estimation.verify import estimator_traces
    from hevopt.plant import PLANT_STATES
    from hevopt.simulate import EventSpec, PlantPerturbation, event_setup
    from hevopt.strategies import Strategy

    before = panel.figure_data()["w_est"]
    panel.set(wheel_teeth=30, edge_timer_s=2e-5, resolver_bits=10, motor_torque_nm=2.0)
    t, w = panel.figure_data()["w_est"]
    assert _changed(before, (t, w))
    v = session.vehicle
    ver = session.problem.spec.verification
    setup = event_setup(EventSpec(ver["event"], control_period_s=session.sample_time_s), v)
    tr = estimator_traces(setup, panel.state.sensors(session.base_sensors),
                          session.design_for(panel.state),
                          ripple_estimator(v.engine.cylinders, session.sample_time_s),
                          Strategy("compensation", compensation=True),
                          PlantPerturbation("r", ripple_scale=ver["ripple_scale"]))
    xh = tr["xh"]
    want = xh[PLANT_STATES.index("w_r")] / v.gear_set.eta - xh[PLANT_STATES.index("w_b")]
    assert np.allclose(t, tr["t_s"])
    assert np.allclose(w, want, rtol=1e-7, atol=1e-9)
    truth = panel.l_w_true.get_data()[1]
    assert np.allclose(truth, tr["sig_w_d"] - tr["sig_w_b"])


def test_reset_moves_every_control_back(panel, session):
    start = panel.figure_data()
    panel.set(f=400.0, resolver_bits=9, engine_torque_nm=8.0)
    n = len(panel.redraw_times_s)
    panel.reset_button.click()
    assert len(panel.redraw_times_s) == n + 1  # one redraw for all controls
    assert panel.state == session.initial
    assert {k: c.value for k, c in panel.controls.items()} == vars(session.initial)
    back = panel.figure_data()
    assert not any(_changed(start[k], back[k]) for k in start)


def test_estimate_checkbox_leaves_the_start_out_and_back(panel):
    on = panel.figure_data()["w_est"]
    panel.live_trace.value = False
    panel.set(resolver_bits=11)
    assert panel.figure_data()["w_est"][0].size == 0
    assert "off" in panel.readout.value
    panel.set(resolver_bits=panel.session.initial.resolver_bits)
    panel.live_trace.value = True
    assert not _changed(on, panel.figure_data()["w_est"])


def test_state_round_trips_the_sensor_set(session):
    s = EstimatorState(resolver_noise_rad=1e-3, resolver_bits=14, tracking_bandwidth_hz=90.0,
                       edge_timer_s=5e-6, wheel_teeth=60)
    sensors = s.sensors(session.base_sensors)
    assert EstimatorState.of(sensors, s.noise(), f=s.f) == s
    assert sensors.crank.timer_resolution_s == sensors.wheel.timer_resolution_s == 5e-6
    assert sensors.crank.teeth == session.base_sensors.crank.teeth


def test_rejects_other_kinds():
    from hevopt.errors import ProblemError

    with pytest.raises(ProblemError, match="observer-design"):
        EstimatorSession(PROBLEMS / "paper-two-mass.toml")


def test_no_estimator_blanks_its_lines_and_says_why(panel, session, monkeypatch):
    """A setting without a stable design (chain_estimator's ValueError, which the session
    turns into its reason) draws no estimate but keeps the exact-state loop."""
    reason = "no stable estimator: the chain estimator's error dynamics are not stable"
    monkeypatch.setattr(session, "design", lambda sensors, noise: reason)
    try:
        _no_estimator_checks(panel, reason)
    finally:  # what was kept under the patched design must not outlive it
        monkeypatch.undo()
        session.loop_response.cache_clear()
        session.w_rel_estimate.cache_clear()
        session._margins_done.clear()


def _no_estimator_checks(panel, reason):
    panel.set(f=333.0)
    d = panel.figure_data()
    assert d["eig"][0].size == 0 and d["nyq_est1"][0].size == 0 and d["w_est"][0].size == 0
    assert d["nyq_exact1"][0].size > 0
    assert "not stable" in panel.status.value
    assert panel.compute_margins() == reason
    assert "not stable" in panel.margins_html.value


def test_estimate_with_an_accelerometer_is_estimator_traces(session):
    """With an accelerometer in the sensor set the filter takes its reading as a sixth
    measurement (two more states): the panel's estimate follows it as verify's does."""
    from dataclasses import replace

    from hevopt.estimation.ripple import ripple_estimator
    from hevopt.estimation.verify import estimator_traces
    from hevopt.plant import PLANT_STATES
    from hevopt.sensors import AccelerometerSpec
    from hevopt.simulate import EventSpec, PlantPerturbation, event_setup
    from hevopt.strategies import Strategy

    sensors = replace(session.base_sensors, accelerometer=AccelerometerSpec(enabled=True))
    noise = session.initial.noise()
    est = session.design(sensors, noise)
    assert len(est.measurements) == 6
    w = session.w_rel_estimate(sensors, noise)
    v = session.vehicle
    ver = session.problem.spec.verification
    setup = event_setup(EventSpec(ver["event"], control_period_s=session.sample_time_s), v)
    tr = estimator_traces(setup, sensors, est,
                          ripple_estimator(v.engine.cylinders, session.sample_time_s),
                          Strategy("compensation", compensation=True),
                          PlantPerturbation("r", ripple_scale=ver["ripple_scale"]))
    xh = tr["xh"]
    want = xh[PLANT_STATES.index("w_r")] / v.gear_set.eta - xh[PLANT_STATES.index("w_b")]
    assert np.allclose(w, want, rtol=1e-7, atol=1e-9)
