"""Peak location and transfer-path split of an event's series (hevopt.pathmetrics)."""

from __future__ import annotations

import numpy as np
import pytest

from hevopt.pathmetrics import RPM_PER_RAD_S, path_metrics, speed_fluctuation


def _series(n=2001):
    t = np.linspace(-0.5, 1.5, n)
    w_e = np.clip(t, 0, None) * 100.0  # rad/s
    env = np.exp(-((t - 0.8) / 0.1) ** 2)
    dl = 0.2 + env * np.sin(2 * np.pi * 6 * t)      # steady 0.2: the road load's share
    mt = 0.3 * env * np.sin(2 * np.pi * 6 * t + 0.4) - 0.05
    rest = -0.15 + 0 * t
    a = (dl - 0.2) + (mt + 0.05) + (rest + 0.15)
    return t, {"a_x": a, "w_e": w_e, "a_x_driveline": dl, "a_x_mounts": mt,
               "seat_ax": 1.1 * a, "seat_az": 0.2 * env, "a_z": 0.4 * env, "a_pitch": -env}


def test_peak_engine_speed_and_time():
    t, s = _series()
    s = {"a_x": s["a_x"], "w_e": s["w_e"]}  # the driveline plant's series
    m = path_metrics(t, s)
    k = int(np.argmax(np.abs(s["a_x"])))
    assert m.peak_time_s == t[k]
    assert m.peak_engine_rpm == pytest.approx(s["w_e"][k] * 60 / (2 * np.pi))
    assert m.peak_abs_accel_driveline is None  # the driveline plant has no split


def test_paths_less_their_steady_values_share_the_peak():
    t, s = _series()
    m = path_metrics(t, s)
    k = int(np.argmax(np.abs(s["a_x"])))
    assert m.peak_abs_accel_driveline == pytest.approx(np.max(np.abs(s["a_x_driveline"] - 0.2)))
    assert m.peak_abs_accel_mounts == pytest.approx(np.max(np.abs(s["a_x_mounts"] + 0.05)))
    assert m.peak_share_driveline + m.peak_share_mounts == pytest.approx(1.0)
    assert m.peak_share_driveline == pytest.approx((s["a_x_driveline"][k] - 0.2) / s["a_x"][k])
    assert m.peak_path == "driveline"
    assert m.seat_peak_abs_ax == pytest.approx(1.1 * np.max(np.abs(s["a_x"])))
    assert m.peak_abs_pitch_accel_rad_s2 == pytest.approx(1.0, rel=1e-3)


def test_the_mounts_can_carry_the_peak():
    t, s = _series()
    s["a_x_driveline"], s["a_x_mounts"] = 0.3 * (s["a_x_driveline"] - 0.2), s["a_x_driveline"]
    s["a_x"] = s["a_x_driveline"] + s["a_x_mounts"] - 0.2
    assert path_metrics(t, s).peak_path == "mounts"


def _run_down(swing_rpm, cylinders=4, t_end=1.2, dt=1e-4):
    """A run-down from 1000 rpm to 0, mean speed linear in time, plus a firing-order ripple of
    half peak to peak ``swing_rpm(mean_rpm)``."""
    t = np.arange(-0.1, t_end, dt)
    mean = np.clip(1000.0 * (1 - np.clip(t, 0, None) / 1.0), 0, None) / RPM_PER_RAD_S
    theta = np.concatenate([[0.0], np.cumsum(0.5 * (mean[1:] + mean[:-1]) * dt)])
    w = mean + swing_rpm(mean * RPM_PER_RAD_S) / RPM_PER_RAD_S * np.sin(cylinders / 2 * theta)
    theta = np.concatenate([[0.0], np.cumsum(0.5 * (w[1:] + w[:-1]) * dt)])
    return t, w, theta


def test_speed_fluctuation_finds_the_largest_swing_and_its_speed():
    """A ripple whose swing peaks at 400 rpm (20 rpm there, 2 rpm far off): found there,
    with its size, though the mean speed falls by far more than that over each interval."""
    t, w, th = _run_down(lambda n: 2.0 + 18.0 * np.exp(-((n - 400.0) / 200.0) ** 2))
    swing, at = speed_fluctuation(t, w, th)
    assert swing == pytest.approx(20.0, rel=0.08)
    assert at == pytest.approx(400.0, abs=40.0)
    # a constant swing is measured as it is, whatever the trend
    t, w, th = _run_down(lambda n: 5.0 + 0 * n)
    assert speed_fluctuation(t, w, th)[0] == pytest.approx(5.0, rel=0.05)
    # the firing interval follows the cylinders: a six's third order
    t, w, th = _run_down(lambda n: 5.0 + 0 * n, cylinders=6)
    assert speed_fluctuation(t, w, th, cylinders=6)[0] == pytest.approx(5.0, rel=0.05)
    assert speed_fluctuation(t, w, th, cylinders=4)[0] > 5.5   # measured on the wrong interval


def test_speed_fluctuation_needs_whole_intervals_above_the_floor():
    t = np.arange(0.0, 0.5, 1e-3)
    w = np.full_like(t, 50.0 / RPM_PER_RAD_S)       # below the floor throughout
    assert speed_fluctuation(t, w, np.cumsum(w) * 1e-3) is None
    m = path_metrics(t, {"a_x": np.sin(t), "w_e": w, "theta_e": np.cumsum(w) * 1e-3})
    assert m.speed_fluctuation_rpm is None and m.speed_fluctuation_engine_rpm is None
