"""Ride-comfort metrics: the ISO 2631-1 W_d weighting, VDV, event metrics on known signals."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hevopt.metrics import event_metrics, sosfilt, vdv, wd_filter, wd_response, wd_sos

# ISO 2631-1:1997, Table 3, principal weighting W_d (factor x 1000) at one-third-octave
# band centres, and ISO 8041's reference value at 100 rad/s (15.915 Hz).
TABLE_3_WD = {1.0: 1011, 2.0: 890, 4.0: 512, 8.0: 253, 16.0: 125}


@pytest.mark.parametrize("freq, tabulated", sorted(TABLE_3_WD.items()))
def test_wd_matches_the_standards_table(freq, tabulated):
    assert abs(wd_response(np.array([freq]))[0]) == pytest.approx(tabulated / 1000, rel=0.015)


def test_wd_reference_value_and_shape():
    assert abs(wd_response(np.array([100 / (2 * math.pi)]))[0]) == pytest.approx(0.1261,
                                                                                 rel=2e-3)
    f = np.geomspace(0.05, 400, 400)
    g = np.abs(wd_response(f))
    assert np.argmax(g) in range(np.searchsorted(f, 0.8), np.searchsorted(f, 1.6))
    assert g[0] < 0.05 and g[-1] < 0.02  # band-limited at both ends


@pytest.mark.parametrize("freq", [0.8, 5.44, 30.0])
def test_digital_wd_matches_the_analog_gain(freq):
    fs = 1000.0
    t = np.arange(0, 20.0, 1 / fs)
    x = np.sin(2 * math.pi * freq * t)
    y = wd_filter(x, fs)
    tail = t > 15.0
    gain = math.sqrt(2 * np.mean(y[tail] ** 2))
    assert gain == pytest.approx(abs(wd_response(np.array([freq]))[0]), rel=0.01)


def test_python_fallback_filter_matches(monkeypatch):
    import builtins

    rng = np.random.default_rng(0)
    x = rng.normal(size=500)
    sos = wd_sos(1000.0)
    fast = sosfilt(sos, x)
    real_import = builtins.__import__

    def no_scipy(name, *args, **kwargs):
        if name.startswith("scipy"):
            raise ImportError(name)
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_scipy)
    slow = sosfilt(sos, x)
    assert np.allclose(fast, slow, atol=1e-12)


def test_vdv_of_a_sine():
    """VDV = (3/8)^(1/4) A T^(1/4) for a sine of amplitude A over T (mean of sin^4 is 3/8)."""
    fs, T, A = 1000.0, 8.0, 0.7
    t = np.arange(0, T, 1 / fs)
    a = A * np.sin(2 * math.pi * 4.0 * t)
    assert vdv(a, 1 / fs) == pytest.approx((3 / 8) ** 0.25 * A * T**0.25, rel=1e-3)


def _signals(t, a, w_e, P1, P2):
    z = np.zeros_like(t)
    return {"a_x": a, "jerk": np.gradient(a, t), "w_e": w_e, "w_ref": w_e, "T_shaft": z + 100,
            "P_mg1": P1, "P_mg2": P2, "T_mg1": z + 10, "T_mg2": z - 20, "T1_limited": z,
            "T2_limited": (t > 0.9).astype(float), "battery_limited": (t > 0.75).astype(float)}


def test_event_metrics_on_known_signals():
    t = np.arange(-0.1, 1.0, 1e-3)
    a = np.where(t >= 0, 0.5 * np.sin(2 * math.pi * 5 * t), 0.0)
    idle = 100.0
    w_e = np.clip(t / 0.5, 0, 1) * idle
    P1 = np.where(t >= 0, 1000.0, 0.0)
    P2 = np.where(t >= 0, -1000.0, 0.0)
    m = event_metrics(t, _signals(t, a, w_e, P1, P2), event="start", idle_speed_rad_s=idle,
                      efficiency=(0.9, 0.8))
    assert m.peak_abs_accel == pytest.approx(0.5, rel=1e-3)
    assert m.p2p_accel == pytest.approx(1.0, rel=1e-3)
    assert m.rms_accel == pytest.approx(0.5 / math.sqrt(2), rel=0.01)
    assert m.peak_jerk == pytest.approx(0.5 * 2 * math.pi * 5, rel=0.01)
    assert m.duration_s == pytest.approx(0.49, abs=2e-3)  # 98 % of idle on a 0.5 s ramp
    window = 1.0 - 1e-3
    assert m.mg1_energy_j == pytest.approx(1000 / 0.9 * window, rel=2e-3)  # motoring draws more
    assert m.mg2_energy_j == pytest.approx(-1000 * 0.8 * window, rel=2e-3)  # generating less
    assert m.peak_shaft_torque == 100.0 and m.mg2_peak_torque_nm == 20.0
    assert 0 < m.vdv and 0 < m.rms_weighted_accel < m.rms_accel
    assert m.limited_fraction == pytest.approx(0.1, abs=2e-3)  # of the window t >= 0
    assert m.battery_limited_fraction == pytest.approx(0.25, abs=2e-3)
    assert m.battery_peak_power_w == pytest.approx(1000 / 0.9 - 1000 * 0.8)


def test_stop_duration_is_time_to_rest():
    t = np.arange(0.0, 2.0, 1e-3)
    idle = 100.0
    w_e = np.clip(1 - t / 0.8, 0, 1) * idle
    z = np.zeros_like(t)
    m = event_metrics(t, _signals(t, z, w_e, z, z), event="stop", idle_speed_rad_s=idle,
                      efficiency=(0.9, 0.9))
    assert m.duration_s == pytest.approx(0.8 * (1 - 0.03), abs=2e-3)
    never = event_metrics(t, _signals(t, z, z + idle, z, z), event="stop",
                          idle_speed_rad_s=idle, efficiency=(0.9, 0.9))
    assert never.duration_s is None


def test_every_metric_has_its_unit():
    from dataclasses import fields

    from hevopt.metrics import METRIC_UNITS, EventMetrics

    assert {f.name for f in fields(EventMetrics)} == set(METRIC_UNITS)
