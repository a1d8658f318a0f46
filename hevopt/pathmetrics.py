"""Where an event's shake comes from: the engine speed at the peak and, on the vehicle plant,
the transfer paths and the seat.

The body's fore-aft acceleration on the vehicle plant is the sum of the driveline path (the
tyres' longitudinal forces), the mount path (the engine mounts' forces) and a small rest (the
road load and the wheels' pitch coupling), see :data:`hevopt.models.vehicle.VEHICLE_OUTPUTS`.
:func:`path_metrics` reports each path's own peak over the event and each one's share at the
instant of the body's peak, so a result can say which path carries the peak; and the engine
speed at that instant. The paper's "around 400 rpm" is where the stop's *crank speed*
fluctuates most (its Fig. 9), which :func:`speed_fluctuation` measures: the crank speed's
swing about its mean over each firing interval the crank completes.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

__all__ = ["PathMetrics", "path_metrics", "speed_fluctuation"]

RPM_PER_RAD_S = 30.0 / np.pi

FLUCTUATION_FLOOR_RPM = 100.0
"""Firing intervals whose mean crank speed is below this are not measured: near rest the crank
rocks on the compressed cylinders' gas springs instead of turning through the intervals."""


@dataclass(frozen=True)
class PathMetrics:
    """Peak location and, on the vehicle plant, the paths and the seat (t >= 0).

    Attributes
    ----------
    peak_engine_rpm
        Engine speed (rpm, relative to the block) when ``|a_x|`` is largest.
    peak_time_s
        When that is (s from the event's start).
    peak_abs_accel_driveline, peak_abs_accel_mounts
        Peak ``|a_x|`` of each path's part alone (m/s^2), less its value in the steady cruise
        before the event (the tyres' share of the road load); ``None`` on the driveline plant.
    peak_share_driveline, peak_share_mounts
        Each path's part at the instant of the body's peak, over the peak (signed: a negative
        share opposes it; with the rest they add up to 1).
    peak_path
        ``"driveline"`` or ``"mounts"``: the larger share at the peak.
    seat_peak_abs_ax, seat_peak_abs_az
        Peak fore-aft and vertical acceleration at the seat point (m/s^2).
    peak_abs_az, peak_abs_pitch_accel_rad_s2
        Body's vertical (m/s^2) and pitch (rad/s^2) acceleration peaks at its centre of gravity.
    speed_fluctuation_rpm, speed_fluctuation_engine_rpm
        The largest swing of the crank speed about its mean over a firing interval (half peak
        to peak, rpm) and the mean crank speed of that interval (rpm): see
        :func:`speed_fluctuation`. ``None`` when the crank completes no interval above
        :data:`FLUCTUATION_FLOOR_RPM`.
    """

    peak_engine_rpm: float
    peak_time_s: float
    speed_fluctuation_rpm: float | None = None
    speed_fluctuation_engine_rpm: float | None = None
    peak_abs_accel_driveline: float | None = None
    peak_abs_accel_mounts: float | None = None
    peak_share_driveline: float | None = None
    peak_share_mounts: float | None = None
    peak_path: str | None = None
    seat_peak_abs_ax: float | None = None
    seat_peak_abs_az: float | None = None
    peak_abs_az: float | None = None
    peak_abs_pitch_accel_rad_s2: float | None = None


def speed_fluctuation(t_s: np.ndarray, w_e: np.ndarray, theta_e: np.ndarray, *,
                      cylinders: int = 4) -> tuple[float, float] | None:
    """The largest crank speed fluctuation over the firing intervals of ``t >= 0``.

    The crank speed is resampled on a uniform grid of crank angle (64 points per firing
    interval, ``4 pi / cylinders``) over the longest stretch above
    :data:`FLUCTUATION_FLOOR_RPM`; its centred moving mean over one interval removes the
    firing order and its harmonics exactly and keeps the run-up or run-down's trend; in each
    complete interval the swing is half the residual's peak to peak.

    Returns
    -------
    (swing_rpm, mean_rpm) or None
        The largest swing (rpm) and the mean crank speed of its interval (rpm); ``None`` when
        fewer than three intervals are complete (the first and the last are not measured).
    """
    t = np.asarray(t_s, dtype=float)
    win = t >= -1e-12
    w = np.asarray(w_e, dtype=float)[win]
    th = np.asarray(theta_e, dtype=float)[win]
    above = np.flatnonzero(w * RPM_PER_RAD_S > FLUCTUATION_FLOOR_RPM)
    if above.size < 2:
        return None
    runs = np.split(above, np.flatnonzero(np.diff(above) > 1) + 1)
    run = max(runs, key=len)
    th_r, w_r = th[run], w[run]
    n = 64
    step = 4.0 * np.pi / cylinders / n
    grid = np.arange(th_r[0], th_r[-1], step)
    if grid.size < 3 * n:
        return None
    wg = np.interp(grid, th_r, w_r)
    mean = np.convolve(wg, np.ones(n) / n, mode="same")
    res = wg - mean
    best: tuple[float, float] | None = None
    for b in range(1, grid.size // n - 1):  # the first and last are cut by the stretch's ends
        seg = slice(b * n, (b + 1) * n)
        swing = 0.5 * float(res[seg].max() - res[seg].min()) * RPM_PER_RAD_S
        if best is None or swing > best[0]:
            best = (swing, float(mean[seg].mean()) * RPM_PER_RAD_S)
    return best


def path_metrics(t_s: np.ndarray, signals: Mapping[str, np.ndarray], *, cylinders: int = 4
                 ) -> PathMetrics:
    """:class:`PathMetrics` of an event's time series (``a_x``, ``w_e`` and ``theta_e``; on
    the vehicle plant also ``a_x_driveline``, ``a_x_mounts``, ``seat_ax``, ``seat_az``,
    ``a_z``, ``a_pitch``)."""
    t = np.asarray(t_s, dtype=float)
    win = t >= -1e-12
    a = np.asarray(signals["a_x"], dtype=float)[win]
    k = int(np.argmax(np.abs(a)))
    out: dict[str, object] = {
        "peak_engine_rpm": float(np.asarray(signals["w_e"])[win][k] * RPM_PER_RAD_S),
        "peak_time_s": float(t[win][k])}
    if "theta_e" in signals:
        fl = speed_fluctuation(t, signals["w_e"], signals["theta_e"], cylinders=cylinders)
        if fl is not None:
            out.update(speed_fluctuation_rpm=fl[0], speed_fluctuation_engine_rpm=fl[1])
    if "a_x_driveline" in signals:
        # each part less its value in the steady cruise before the event (the tyres then
        # carry the road load: a constant that is not vibration)
        dl_all = np.asarray(signals["a_x_driveline"], dtype=float)
        mt_all = np.asarray(signals["a_x_mounts"], dtype=float)
        dl = (dl_all - dl_all[0])[win]
        mt = (mt_all - mt_all[0])[win]
        peak = a[k] if a[k] != 0.0 else 1.0
        out.update(
            peak_abs_accel_driveline=float(np.max(np.abs(dl))),
            peak_abs_accel_mounts=float(np.max(np.abs(mt))),
            peak_share_driveline=float(dl[k] / peak), peak_share_mounts=float(mt[k] / peak),
            peak_path="driveline" if dl[k] / peak >= mt[k] / peak else "mounts",
            seat_peak_abs_ax=_peak(signals, "seat_ax", win),
            seat_peak_abs_az=_peak(signals, "seat_az", win),
            peak_abs_az=_peak(signals, "a_z", win),
            peak_abs_pitch_accel_rad_s2=_peak(signals, "a_pitch", win))
    return PathMetrics(**out)  # type: ignore[arg-type]


def _peak(signals: Mapping[str, np.ndarray], name: str, win: np.ndarray) -> float:
    return float(np.max(np.abs(np.asarray(signals[name], dtype=float)[win])))
