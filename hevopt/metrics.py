"""Ride-comfort and actuator metrics of a start or stop event.

Frequency weighting W_d (ISO 2631-1:1997, Annex A, Table A.2; the same parameters in
ISO 8041:2005, Table 3.1), for horizontal (x, y) whole-body vibration, seated, standing or
recumbent: the product of

* band-limiting: a 2nd-order Butterworth high-pass at ``f1 = 0.4 Hz`` and low-pass at
  ``f2 = 100 Hz`` (``Q1 = Q2 = 1/sqrt(2)``),
  ``H_h = s^2 / (s^2 + w1 s / Q1 + w1^2)``, ``H_l = w2^2 / (s^2 + w2 s / Q2 + w2^2)``;
* acceleration-velocity transition ``H_t = (1 + s / w3) / (1 + s / (Q4 w4) + s^2 / w4^2)``
  with ``f3 = f4 = 2 Hz``, ``Q4 = 0.63``;
* upward step ``H_s = (1 + s / (Q5 w5) + s^2 / w5^2) / (1 + s / (Q6 w6) + s^2 / w6^2)``: for W_d
  ``f5 = f6 = infinity``, so ``H_s = 1`` (the step exists for W_k and W_b, not for W_d);
* gain ``K = 1``.

The digital filter applies each section's bilinear transform, pre-warped at its own corner
frequency, to the 1 kHz samples. VDV (ISO 2631-1, Eq. 8) is ``(int a_w^4 dt)^(1/4)`` in
m/s^1.75 over the event's window.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from .pathmetrics import path_metrics
from .records import Record, omit_none

__all__ = [
    "METRIC_UNITS",
    "WD_PARAMETERS",
    "GOAL_HOLD_S",
    "IDLE_BAND",
    "EventGoal",
    "EventMetrics",
    "Target",
    "event_goal",
    "event_metrics",
    "sosfilt",
    "vdv",
    "wd_filter",
    "wd_response",
    "wd_sos",
]

WD_PARAMETERS: Mapping[str, float] = {
    "f1_hz": 0.4, "Q1": 1 / math.sqrt(2), "f2_hz": 100.0, "Q2": 1 / math.sqrt(2),
    "f3_hz": 2.0, "f4_hz": 2.0, "Q4": 0.63, "f5_hz": math.inf, "Q5": 1.0,
    "f6_hz": math.inf, "Q6": 1.0, "K": 1.0,
}
"""W_d parameters of ISO 2631-1:1997 Table A.2 (Hz; Q dimensionless)."""


def _sections() -> list[tuple[tuple[float, float, float], tuple[float, float, float], float]]:
    """Analog sections ``(b[s^2, s, 1], a[s^2, s, 1], prewarp w)`` of W_d."""
    P = WD_PARAMETERS
    w1, w2 = 2 * math.pi * P["f1_hz"], 2 * math.pi * P["f2_hz"]
    w3, w4 = 2 * math.pi * P["f3_hz"], 2 * math.pi * P["f4_hz"]
    out = [
        ((1.0, 0.0, 0.0), (1.0, w1 / P["Q1"], w1 * w1), w1),
        ((0.0, 0.0, w2 * w2), (1.0, w2 / P["Q2"], w2 * w2), w2),
        ((0.0, 1 / w3, 1.0), (1 / w4**2, 1 / (P["Q4"] * w4), 1.0), w4),
    ]
    if math.isfinite(P["f5_hz"]) or math.isfinite(P["f6_hz"]):  # pragma: no cover - not W_d
        w5, w6 = 2 * math.pi * P["f5_hz"], 2 * math.pi * P["f6_hz"]
        out.append(((1 / w5**2, 1 / (P["Q5"] * w5), 1.0),
                    (1 / w6**2, 1 / (P["Q6"] * w6), 1.0), w6))
    return out


def wd_response(freq_hz: np.ndarray) -> np.ndarray:
    """Complex analog W_d response at ``freq_hz`` (K included)."""
    s = 2j * math.pi * np.asarray(freq_hz, dtype=float)
    h = np.full(s.shape, WD_PARAMETERS["K"], dtype=complex)
    for b, a, _ in _sections():
        h *= (b[0] * s**2 + b[1] * s + b[2]) / (a[0] * s**2 + a[1] * s + a[2])
    return h


def _bilinear(c: tuple[float, float, float], k: float) -> np.ndarray:
    """``c2 s^2 + c1 s + c0`` with ``s = k (z - 1)/(z + 1)``, times ``(z + 1)^2``: the
    coefficients of ``z^2, z, 1``."""
    c2, c1, c0 = c
    return np.array([c2 * k * k + c1 * k + c0, -2 * c2 * k * k + 2 * c0,
                     c2 * k * k - c1 * k + c0])


def wd_sos(fs_hz: float) -> np.ndarray:
    """Second-order sections ``[b0, b1, b2, 1, a1, a2]`` of the digital W_d at ``fs_hz``."""
    T = 1.0 / fs_hz
    rows = []
    for b, a, wp in _sections():
        if wp * T / 2 >= math.pi / 2:
            raise ValueError(f"sampling at {fs_hz:g} Hz is too slow for W_d")
        k = wp / math.tan(wp * T / 2)  # s = k (z - 1) / (z + 1), exact at wp
        bz, az = _bilinear(b, k), _bilinear(a, k)
        rows.append(np.concatenate([bz / az[0], az / az[0]]))
    sos = np.array(rows)
    sos[0, :3] *= WD_PARAMETERS["K"]
    return sos


def sosfilt(sos: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Filter ``x`` through second-order sections (direct form II transposed, zero state)."""
    try:
        from scipy.signal import sosfilt as _scipy_sosfilt
    except ImportError:  # scipy is optional: the same recursion in Python
        y = np.asarray(x, dtype=float).copy()
        for b0, b1, b2, _, a1, a2 in sos:
            z1 = z2 = 0.0
            out = np.empty_like(y)
            for i, xi in enumerate(y):
                yi = b0 * xi + z1
                z1 = b1 * xi - a1 * yi + z2
                z2 = b2 * xi - a2 * yi
                out[i] = yi
            y = out
        return y
    return _scipy_sosfilt(sos, np.asarray(x, dtype=float))


def wd_filter(a: np.ndarray, fs_hz: float) -> np.ndarray:
    """W_d-weighted acceleration (m/s^2) of samples ``a`` at ``fs_hz`` (zero initial state)."""
    return sosfilt(wd_sos(fs_hz), a)


def vdv(a_w: np.ndarray, dt_s: float) -> float:
    """Fourth-power vibration dose value ``(sum a_w^4 dt)^(1/4)`` (m/s^1.75)."""
    return float(np.sum(np.asarray(a_w) ** 4) * dt_s) ** 0.25


METRIC_UNITS: Mapping[str, str] = {
    "peak_abs_accel": "m/s^2", "p2p_accel": "m/s^2", "rms_accel": "m/s^2",
    "rms_weighted_accel": "m/s^2", "peak_weighted_accel": "m/s^2", "vdv": "m/s^1.75",
    "peak_jerk": "m/s^3", "duration_s": "s", "peak_shaft_torque": "N m",
    "shaft_torque_swing": "N m", "mg1_peak_power_w": "W", "mg2_peak_power_w": "W",
    "mg1_energy_j": "J", "mg2_energy_j": "J", "battery_peak_power_w": "W",
    "mg1_peak_torque_nm": "N m", "mg2_peak_torque_nm": "N m", "limited_fraction": "-",
    "battery_limited_fraction": "-", "engine_speed_error_rpm": "rpm",
    "peak_engine_rpm": "rpm", "peak_time_s": "s",
    "speed_fluctuation_rpm": "rpm", "speed_fluctuation_engine_rpm": "rpm",
    "peak_abs_accel_driveline": "m/s^2", "peak_abs_accel_mounts": "m/s^2",
    "peak_share_driveline": "-", "peak_share_mounts": "-", "peak_path": "-",
    "seat_peak_abs_ax": "m/s^2", "seat_peak_abs_az": "m/s^2", "peak_abs_az": "m/s^2",
    "peak_abs_pitch_accel_rad_s2": "rad/s^2",
}


@dataclass(frozen=True)
class EventMetrics(Record):
    """Metrics of one event over ``t >= 0`` (units in :data:`METRIC_UNITS`); its JSON form is
    ``events.<event>.<strategy>`` of an event result.

    Attributes
    ----------
    peak_abs_accel, p2p_accel, rms_accel
        Peak |a_x|, peak-to-peak and RMS of the body's longitudinal acceleration.
    rms_weighted_accel, peak_weighted_accel, vdv
        RMS and peak of the W_d-weighted acceleration, and its vibration dose value.
    peak_jerk
        Peak |da_x/dt|.
    duration_s
        Start: first time the engine reaches 98 % of idle speed; stop: time after which the
        engine stays below 3 % of idle speed (30 rpm for a 1000 rpm idle). ``None`` if never.
    peak_shaft_torque, shaft_torque_swing
        Peak |T| of both half-shafts together, and its max - min.
    mg1_peak_power_w, mg2_peak_power_w, battery_peak_power_w
        Peak |mechanical power| of each motor; peak |electrical power| of both together.
    mg1_energy_j, mg2_energy_j
        Electrical energy drawn (positive) or returned (negative): ``P / efficiency`` when
        motoring, ``P x efficiency`` when generating.
    mg1_peak_torque_nm, mg2_peak_torque_nm
        Peak |actual torque|.
    limited_fraction
        Fraction of samples in which a motor limit (torque rate, torque, power, speed)
        changed the command.
    battery_limited_fraction
        Fraction of samples in which the battery's power limit scaled the command.
    engine_speed_error_rpm
        Peak |engine speed - planned speed|.
    peak_engine_rpm, peak_time_s
        The engine speed and the time at the peak |a_x|.
    speed_fluctuation_rpm, speed_fluctuation_engine_rpm
        The crank speed's largest swing over a firing interval and the mean speed there
        (:func:`hevopt.pathmetrics.speed_fluctuation`).
    peak_abs_accel_driveline, peak_abs_accel_mounts, peak_share_driveline, peak_share_mounts,
    peak_path, seat_peak_abs_ax, seat_peak_abs_az, peak_abs_az, peak_abs_pitch_accel_rad_s2
        Vehicle plant only: the transfer paths, the seat and the body's vertical and pitch
        peaks (:class:`hevopt.pathmetrics.PathMetrics`).
    """

    peak_abs_accel: float
    p2p_accel: float
    rms_accel: float
    rms_weighted_accel: float
    peak_weighted_accel: float
    vdv: float
    peak_jerk: float
    duration_s: float | None
    peak_shaft_torque: float
    shaft_torque_swing: float
    mg1_peak_power_w: float
    mg2_peak_power_w: float
    battery_peak_power_w: float
    mg1_energy_j: float
    mg2_energy_j: float
    mg1_peak_torque_nm: float
    mg2_peak_torque_nm: float
    limited_fraction: float
    battery_limited_fraction: float
    engine_speed_error_rpm: float
    peak_engine_rpm: float | None = omit_none()
    peak_time_s: float | None = omit_none()
    speed_fluctuation_rpm: float | None = omit_none()
    speed_fluctuation_engine_rpm: float | None = omit_none()
    peak_abs_accel_driveline: float | None = omit_none()
    peak_abs_accel_mounts: float | None = omit_none()
    peak_share_driveline: float | None = omit_none()
    peak_share_mounts: float | None = omit_none()
    peak_path: str | None = omit_none()
    seat_peak_abs_ax: float | None = omit_none()
    seat_peak_abs_az: float | None = omit_none()
    peak_abs_az: float | None = omit_none()
    peak_abs_pitch_accel_rad_s2: float | None = omit_none()


START_REACHED = 0.98
"""Fraction of idle speed that counts as reaching it (start's duration)."""
STOP_REST = 0.03
"""Fraction of idle speed below which the engine counts as at rest (stop's duration)."""


GOAL_HOLD_S = 0.2
"""Length of the event's end over which its goal must hold (s)."""
IDLE_BAND = (0.97, 1.2)
"""Start goal: the engine's mean speed at the end lies within these fractions of idle speed.
The engine-speed loop holds idle within 3 %; a torque-OCP plan keeps it in ``[idle, (1 +
post_speed_band) idle]`` after cranking, ``post_speed_band = 0.2`` by default
(:class:`hevopt.ocp.OCPLimits`)."""


@dataclass(frozen=True)
class EventGoal:
    """Whether an event reached its goal (see :func:`event_goal`).

    Attributes
    ----------
    reached
        Start: idle reached and held; stop: the engine at rest.
    reason
        Why not (``None`` when reached), with the engine speeds seen.
    """

    reached: bool
    reason: str | None = None


def event_goal(t_s: np.ndarray, w_e: np.ndarray, *, event: str, idle_speed_rad_s: float,
               ramp_time_s: float, hold_s: float = GOAL_HOLD_S) -> EventGoal:
    """The one goal rule of a start or stop event.

    Over the event's last ``hold_s`` after the planned ramp (at least the last sample):

    * start, idle reached and held: the mean engine speed lies in :data:`IDLE_BAND` x idle
      (the mean, as a fired engine's speed swings with its firing pulses: a few per cent at
      idle) and the engine never stalls (its speed stays above :data:`STOP_REST` x idle);
    * stop, at rest: the engine speed stays below :data:`STOP_REST` x idle.

    Parameters
    ----------
    t_s, w_e
        Sample times (s from the event's start) and engine speed (rad/s).
    event
        ``"start"`` or ``"stop"``.
    idle_speed_rad_s
        Idle speed (rad/s).
    ramp_time_s
        End of the planned ramp (s from the event's start).
    """
    t = np.asarray(t_s, dtype=float)
    w = np.asarray(w_e, dtype=float)
    win = t >= max(t[-1] - hold_s + 1e-12, min(ramp_time_s, t[-1]))
    w_win = w[win]
    rpm = 60 / (2 * math.pi)
    lo_w, hi_w, mean_w = float(np.min(w_win)), float(np.max(w_win)), float(np.mean(w_win))
    seen = (f"engine speed {mean_w * rpm:.0f} rpm on average, {lo_w * rpm:.0f} to "
            f"{hi_w * rpm:.0f} rpm, over the last {t[-1] - t[win][0]:.2f} s")
    rest = STOP_REST * idle_speed_rad_s
    if event == "start":
        lo, hi = IDLE_BAND[0] * idle_speed_rad_s, IDLE_BAND[1] * idle_speed_rad_s
        if lo <= mean_w <= hi and lo_w > rest:
            return EventGoal(True)
        return EventGoal(False, f"the engine did not reach and hold idle: {seen}; idle band "
                                f"{lo * rpm:.0f}-{hi * rpm:.0f} rpm on average, never below "
                                f"{rest * rpm:.0f} rpm")
    if float(np.max(np.abs(w_win))) < rest:
        return EventGoal(True)
    return EventGoal(False, f"the engine did not come to rest: {seen}, rest below "
                            f"{rest * rpm:.0f} rpm")


def _electrical(p_mech: np.ndarray, eff: float) -> np.ndarray:
    return np.where(p_mech > 0, p_mech / eff, p_mech * eff)


def event_metrics(t_s: np.ndarray, signals: Mapping[str, np.ndarray], *, event: str,
                  idle_speed_rad_s: float, efficiency: tuple[float, float],
                  cylinders: int = 4) -> EventMetrics:
    """Metrics over ``t >= 0`` of an event's uniformly sampled time series.

    Parameters
    ----------
    t_s
        Sample times (s), uniform.
    signals
        At least ``a_x``, ``jerk``, ``w_e``, ``w_ref``, ``T_shaft``, ``P_mg1``, ``P_mg2``,
        ``T_mg1``, ``T_mg2``, ``T1_limited``, ``T2_limited``, ``battery_limited`` (SI
        units; the flags 0 or 1).
    event
        ``"start"`` or ``"stop"`` (how the duration is measured).
    idle_speed_rad_s
        Idle speed (rad/s).
    efficiency
        Mean motor + inverter efficiency of MG1 and MG2.
    cylinders
        The engine's cylinders (its firing interval, for the speed fluctuation).
    """
    t = np.asarray(t_s, dtype=float)
    dt = float(t[1] - t[0])
    win = t >= -1e-12
    a = np.asarray(signals["a_x"])
    a_w_all = wd_filter(a - a[0], 1.0 / dt)
    aw = a_w_all[win]
    ax = a[win]
    tw = t[win]
    w_e = np.asarray(signals["w_e"])[win]
    if event == "start":
        hit = np.nonzero(w_e >= START_REACHED * idle_speed_rad_s)[0]
        duration = float(tw[hit[0]] - tw[0]) if hit.size else None
    else:
        above = np.nonzero(np.abs(w_e) >= STOP_REST * idle_speed_rad_s)[0]
        if above.size == 0:
            duration = 0.0
        elif above[-1] == w_e.size - 1:
            duration = None
        else:
            duration = float(tw[above[-1] + 1] - tw[0])
    P1 = np.asarray(signals["P_mg1"])[win]
    P2 = np.asarray(signals["P_mg2"])[win]
    E1 = _electrical(P1, efficiency[0])
    E2 = _electrical(P2, efficiency[1])
    shaft = np.asarray(signals["T_shaft"])[win]
    limited = (np.asarray(signals["T1_limited"])[win] > 0.5) | (
        np.asarray(signals["T2_limited"])[win] > 0.5)
    return EventMetrics(
        peak_abs_accel=float(np.max(np.abs(ax))),
        p2p_accel=float(np.max(ax) - np.min(ax)),
        rms_accel=float(np.sqrt(np.mean(ax**2))),
        rms_weighted_accel=float(np.sqrt(np.mean(aw**2))),
        peak_weighted_accel=float(np.max(np.abs(aw))),
        vdv=vdv(aw, dt),
        peak_jerk=float(np.max(np.abs(np.asarray(signals["jerk"])[win]))),
        duration_s=duration,
        peak_shaft_torque=float(np.max(np.abs(shaft))),
        shaft_torque_swing=float(np.max(shaft) - np.min(shaft)),
        mg1_peak_power_w=float(np.max(np.abs(P1))),
        mg2_peak_power_w=float(np.max(np.abs(P2))),
        battery_peak_power_w=float(np.max(np.abs(E1 + E2))),
        mg1_energy_j=float(np.sum(E1) * dt),
        mg2_energy_j=float(np.sum(E2) * dt),
        mg1_peak_torque_nm=float(np.max(np.abs(np.asarray(signals["T_mg1"])[win]))),
        mg2_peak_torque_nm=float(np.max(np.abs(np.asarray(signals["T_mg2"])[win]))),
        limited_fraction=float(np.mean(limited)),
        battery_limited_fraction=float(np.mean(np.asarray(signals["battery_limited"])[win]
                                               > 0.5)),
        engine_speed_error_rpm=float(np.max(np.abs(
            w_e - np.asarray(signals["w_ref"])[win])) * 60 / (2 * math.pi)),
        **dataclasses.asdict(path_metrics(t, signals, cylinders=cylinders)),
    )


@dataclass(frozen=True)
class Target(Record):
    """One plant's target for ``ocp_feedback`` (see :mod:`hevopt.kinds.targets`).

    Attributes
    ----------
    ocp_feedback, compensation_feedback
        Peak |a_x| (m/s^2) of the two strategies on the plant.
    rule
        The target, in words.
    met
        Whether ``ocp_feedback`` meets it (and reached its event's goal).
    failed_goal
        The strategies that missed their event's goal on the plant (left out when none did).
    """

    ocp_feedback: float
    compensation_feedback: float | None
    rule: str
    met: bool
    failed_goal: tuple[str, ...] | None = omit_none()
