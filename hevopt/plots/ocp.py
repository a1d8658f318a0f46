"""Figures of a torque-OCP result (no solving here): torques, powers against their limits,
engine speed and body acceleration with all strategies overlaid, the Pareto front."""

from __future__ import annotations

from typing import Any

import numpy as np

from .events import RPM_PER_RAD_S, _color, overlay_figure, time_label

__all__ = ["limits_figure", "pareto_figure", "strategies_figure", "torques_figure"]


def _xlabel(result: Any) -> str:
    return time_label(result.event)


def torques_figure(result: Any) -> Any:
    """MG1 and MG2 torques: the OCP's commands and actual torques, other strategies overlaid,
    with the peak-torque limits."""
    from matplotlib.figure import Figure

    v = result.source.vehicle
    fig = Figure(figsize=(8, 6), layout="constrained")
    axes = fig.subplots(2, 1, sharex=True)
    sol = result.solution
    for ax, key, cmd, lim, title in (
            (axes[0], "T_mg1", "T_MG1_cmd", v.mg1.peak_torque_nm, "MG1"),
            (axes[1], "T_mg2", "T_MG2_cmd", v.mg2.peak_torque_nm, "MG2")):
        for i, (name, run) in enumerate(result.runs.items()):
            ax.plot(run.t_s, run.signals[key], color=_color(name, i), lw=0.9, label=name)
        ax.step(sol.t_s[:-1], sol.controls[cmd], where="post", color="tab:purple", lw=0.6,
                ls="--", label="OCP command (plan)")
        for s in (-1, 1):
            ax.axhline(s * lim, color="0.5", ls=":", lw=0.8)
        ax.set_ylabel(f"{title} torque (N m)")
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc="best", fontsize=7)
    axes[1].set_xlabel(_xlabel(result))
    axes[0].set_title(f"Motor torques, engine {result.event} (dotted: peak torque)")
    return fig


def limits_figure(result: Any) -> Any:
    """The OCP's plan against its limits: motor powers, battery power, motor speeds and the
    wheel-torque band."""
    from matplotlib.figure import Figure

    v = result.source.vehicle
    sol = result.solution
    y = sol.outputs
    t = sol.t_s[:-1]
    lim = sol.ocp.limits
    P_bat = lim.battery_power_w or v.battery.power_limit_w
    fig = Figure(figsize=(8, 8), layout="constrained")
    ax_p, ax_b, ax_w, ax_s = fig.subplots(4, 1, sharex=True)
    ax_p.plot(t, y["P_mg1"] / 1e3, color="tab:blue", label="MG1")
    ax_p.plot(t, y["P_mg2"] / 1e3, color="tab:red", label="MG2")
    for s in (-1, 1):
        ax_p.axhline(s * v.mg1.peak_power_w / 1e3, color="tab:blue", ls=":", lw=0.8)
        ax_p.axhline(s * v.mg2.peak_power_w / 1e3, color="tab:red", ls=":", lw=0.8)
        ax_b.axhline(s * P_bat / 1e3, color="k", ls=":", lw=0.8)
    ax_p.set_ylabel("motor power (kW)")
    ax_p.legend(loc="best", fontsize=8)
    ax_b.plot(t, y["P_battery"] / 1e3, color="k")
    ax_b.set_ylabel("battery power (kW)")
    ax_w.plot(sol.t_s, sol.states["w_mg1"] * RPM_PER_RAD_S, color="tab:blue", label="MG1")
    ax_w.plot(sol.t_s, sol.states["w_mg2"] * RPM_PER_RAD_S, color="tab:red", label="MG2")
    ax_w.plot(sol.t_s, sol.states["w_e"] * RPM_PER_RAD_S, color="k", label="engine")
    for s in (-1, 1):
        ax_w.axhline(s * v.mg1.max_speed_rad_s * RPM_PER_RAD_S, color="0.5", ls=":", lw=0.8)
    ax_w.set_ylabel("speed (rpm)")
    ax_w.legend(loc="best", fontsize=8)
    T_road = result.setup.T_road_nm
    ax_s.plot(t, y["T_shaft"], color="tab:green")
    for s in (-1, 1):
        ax_s.axhline(T_road + s * lim.wheel_torque_band_nm, color="0.5", ls=":", lw=0.8)
    ax_s.axhline(T_road, color="0.7", lw=0.8)
    ax_s.set_ylabel("half-shaft torque (N m)")
    ax_s.set_xlabel(_xlabel(result))
    for ax in (ax_p, ax_b, ax_w, ax_s):
        ax.grid(True, alpha=0.3)
    ax_p.set_title("Optimal plan against its limits (dotted)")
    return fig


def strategies_figure(result: Any) -> Any:
    """Engine speed and body acceleration, all strategies overlaid (nominal plant)."""
    return overlay_figure(result.runs, result.event,
                          f"Engine {result.event}: all strategies, nominal plant",
                          planned=False, peak_format=".3f")


def pareto_figure(result: Any) -> Any:
    """Peak |a_x| of the replayed optimal torques against the cranking time, and below it MG1's
    and the battery's peak power.

    Both axes start at zero, so a front that barely moves looks flat (an axis fitted to the
    data would stretch a 0.1 % change over the whole height); the title gives the spread. The
    legends sit beside the axes, clear of every point.
    """
    from matplotlib.figure import Figure

    rows = [r for r in result.pareto if r.solved]
    bad = [r for r in result.pareto if not r.solved]
    fig = Figure(figsize=(8, 5.5), layout="constrained")
    ax, ax_p = fig.subplots(2, 1, sharex=True, height_ratios=[3, 2])
    T = np.array([r.crank_time_s for r in rows])
    peak = np.array([r.peak_abs_accel for r in rows])
    mg1 = np.array([r.mg1_peak_power_w / 1e3 for r in rows])
    bat = np.array([r.battery_peak_power_w / 1e3 for r in rows])
    ax.plot(T, peak, "o-", color="tab:purple", label="peak |a_x|,\nocp replayed")
    ax_p.plot(T, mg1, "s--", color="tab:blue", label="MG1")
    ax_p.plot(T, bat, "^--", color="0.4", label="battery")
    for a in (ax, ax_p):
        for r in bad:
            a.axvline(r.crank_time_s, color="tab:red", ls=":", lw=1.0,
                      label="no solution" if r is bad[0] and a is ax else None)
        a.grid(True, alpha=0.3)
        a.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    ax.set_ylabel("peak |a_x| (m/s^2)")
    ax.set_ylim(0.0, _top(peak))
    ax_p.set_ylabel("peak power (kW)")
    ax_p.set_ylim(0.0, _top(np.concatenate([mg1, bat])))
    what = "cranking" if result.event == "start" else "run-down"
    ax_p.set_xlabel(f"{what} time (s)")
    title = f"Pareto front: vibration against {what} time"
    if peak.size:
        lo, hi = float(peak.min()), float(peak.max())
        title += (f"\npeak |a_x| {lo:.3g} to {hi:.3g} m/s^2"
                  + (f" ({100 * (hi - lo) / hi:.2g} % apart)" if hi > 0 else ""))
    ax.set_title(title, fontsize=10)
    return fig


def _top(values: np.ndarray) -> float:
    """An axis top 15 % above the largest value (1 if there is none)."""
    m = float(np.max(values)) if values.size else 0.0
    return 1.15 * m if m > 0 else 1.0
