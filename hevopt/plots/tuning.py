"""Figures of a gain-tuning result: root locus with the M_p and t_s contours (Figs. 22-24),
closed-loop Bode (Fig. 21), step response of G_a with the requirement bounds, parameter loci
and the LMI pole map. Built from results only, with ``matplotlib.figure.Figure`` (no pyplot).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from ..requirements import overshoot_to_damping as _zeta
from ._bode import mark_peaks

__all__ = ["bode_figure", "lmi_poles_figure", "locus_figure", "root_locus_figure",
           "step_figure"]

_MP_CONTOURS = (0.01, 0.05, 0.1, 0.2, 0.3, 0.5)
_TS_CONTOURS = (0.1, 0.15, 0.25, 0.5, 1.0)


def _sector_line(ax: Any, zeta: float, radius: float, **kw: Any) -> None:
    th = math.acos(min(max(zeta, 0.0), 1.0))
    r = np.array([0.0, radius])
    ax.plot(-r * math.cos(th), r * math.sin(th), **kw)
    kw.pop("label", None)
    ax.plot(-r * math.cos(th), -r * math.sin(th), **kw)


def _draw_locus(ax: Any, loc: dict[str, Any]) -> None:
    P = np.asarray(loc["poles"])
    f = np.asarray(loc["f"])
    lo, hi = loc["interval"] if loc["interval"] is not None else (np.nan, np.nan)
    inside = (f >= lo) & (f <= hi)
    for j in range(P.shape[1]):
        ax.plot(P[:, j].real, P[:, j].imag, color="k", lw=1.0,
                label="root locus of f" if j == 0 else None)
        ax.plot(np.where(inside, P[:, j].real, np.nan), np.where(inside, P[:, j].imag, np.nan),
                color="tab:green", lw=3.0, alpha=0.6,
                label=f"feasible f in [{lo:.4g}, {hi:.4g}]" if j == 0 else None)
    ax.plot(P[0].real, P[0].imag, "x", color="k", ms=8, label="f = 0 (open loop)")
    pc = np.asarray(loc["poles_chosen"])
    ax.plot(pc.real, pc.imag, "o", color="tab:red", ms=7,
            label=f"chosen f = {loc['f_chosen']:.4g} N m s/rad")
    for vp in loc.get("vertex_poles", [])[1:]:
        vp = np.asarray(vp)
        ax.plot(vp[:, 0], vp[:, 1], ".", color="tab:red", ms=4, alpha=0.5)
    ax.axhline(0, color="0.7", lw=0.6)
    ax.axvline(0, color="0.7", lw=0.6)
    ax.set_xlabel("Re s (1/s)")
    ax.set_ylabel("Im s (rad/s)")
    ax.grid(True, alpha=0.3)


def root_locus_figure(result: Any) -> Figure:
    """Root locus of Eq. (35) in f (Fig. 22) with the M_p sector contours (Fig. 23) and the t_s
    half-plane contours (Fig. 24); the requirements bold, the chosen gain marked."""
    loc = result.plot["locus"]
    req = result.plot["requirements"]
    P = np.asarray(loc["poles"])
    f = np.asarray(loc["f"])
    hi = loc["interval"][1] if loc["interval"] is not None else loc["f_chosen"]
    near = P[(f <= hi) | (f <= loc["f_chosen"])]
    lim = 1.3 * max(float(np.max(np.abs(near))), float(np.max(np.abs(P[0]))), req.sigma_min)
    fig = Figure(figsize=(12, 6), layout="constrained")
    ax1, ax2 = fig.subplots(1, 2)
    _draw_locus(ax1, loc)
    for mp in _MP_CONTOURS:
        _sector_line(ax1, _zeta(mp), lim * 1.5, color="tab:blue", lw=0.6, ls=":")
        th = math.acos(_zeta(mp))
        # on the lower half: the legend takes the upper left
        ax1.annotate(f"Mp {mp:g}", (-0.9 * lim * math.cos(th), -0.9 * lim * math.sin(th)),
                     color="tab:blue", fontsize=7, va="top")
    _sector_line(ax1, req.zeta_min, lim * 1.5, color="tab:blue", lw=2.0,
                 label=f"requirement zeta >= {req.zeta_min:.3f} (Mp <= {req.max_overshoot:g})")
    ax1.set_title("Root locus of f and overshoot contours")
    _draw_locus(ax2, loc)
    for ts in _TS_CONTOURS:
        ax2.axvline(-4.0 / ts, color="tab:purple", lw=0.6, ls=":")
        if 4.0 / ts < lim:
            ax2.annotate(f"ts {ts:g} s", (-4.0 / ts, -0.95 * lim), color="tab:purple",
                         fontsize=7, rotation=90, ha="right", va="bottom")
    ax2.axvline(-req.sigma_min, color="tab:purple", lw=2.0,
                label=f"requirement Re s <= {-req.sigma_min:.4g} (ts <= "
                      f"{req.max_settling_time_s:g} s)")
    if req.radius_max is not None:
        th = np.linspace(math.pi / 2, 3 * math.pi / 2, 200)
        for ax in (ax1, ax2):
            ax.plot(req.radius_max * np.cos(th), req.radius_max * np.sin(th), color="tab:orange",
                    lw=1.5, label=f"|s| <= {req.radius_max:.4g} rad/s")
    ax2.set_title("Root locus of f and settling-time contours")
    for ax in (ax1, ax2):
        ax.set_xlim(-lim, 0.05 * lim)
        ax.set_ylim(-lim, lim)
        ax.legend(loc="upper left", fontsize=7)
    return fig


def bode_figure(result: Any) -> Figure:
    """Open- and closed-loop Bode of G(s) = w_d / T (as the paper's Fig. 21), the resonance
    peaks marked; beside it the sampled loop with its margins, where the result has one."""
    b = result.plot["bode"]
    freq = np.asarray(b["freq_hz"])
    loop = result.plot.get("loop")
    fig = Figure(figsize=(12.5, 5.5) if loop else (7, 5.5), layout="constrained")
    axes = fig.subplots(2, 2 if loop else 1, sharex="col", squeeze=False)
    ax_m, ax_p = axes[0, 0], axes[1, 0]
    if loop:
        _loop_bode(axes[0, 1], axes[1, 1], loop)
    ax_m.semilogx(freq, 20 * np.log10(b["open_gain"]), color="k", label="open loop")
    ax_p.semilogx(freq, b["open_phase_deg"], color="k")
    lab = (f"closed loop, f = {result.gain.f:.4g} N m s/rad" if result.method == "root-locus"
           else "closed loop, LMI state feedback")
    ax_m.semilogx(freq, 20 * np.log10(b["closed_gain"]), color="tab:red", label=lab)
    ax_p.semilogx(freq, b["closed_phase_deg"], color="tab:red")
    ol, cl = result.open_loop, result.closed_loop
    mark_peaks(ax_m, (ol.peak_hz, ol.peak_gain), (cl.peak_hz, cl.peak_gain))
    ax_m.set_ylabel("|G| (dB re 1 (rad/s)/(N m))")
    ax_p.set_ylabel("phase (deg)")
    ax_p.set_xlabel("frequency (Hz)")
    for ax in (ax_m, ax_p):
        ax.grid(True, which="both", alpha=0.3)
    ax_m.legend(loc="best")
    ax_m.set_title(f"Closed loop: resonance attenuated {cl.attenuation_db:.1f} dB")
    return fig


def _loop_bode(ax_m: Any, ax_p: Any, loop: dict[str, Any]) -> None:
    """The sampled loop(s) L(e^jwT) up to Nyquist, the crossovers marked with the margins."""
    freq = np.asarray(loop["freq_hz"])
    colours = iter(["tab:blue", "tab:green", "tab:purple", "tab:orange"])
    for name, d in loop["loops"].items():
        c = next(colours)
        L = np.asarray(d["L"])
        phase = np.degrees(np.unwrap(np.angle(L)))
        phase -= 360.0 * np.round(phase[0] / 360.0)  # start within (-180, 180]
        m = d["margins"]
        gm, pm = m.get("gain_margin_db"), m.get("phase_margin_deg")
        label = (f"{name}: GM {'-' if gm is None else f'{gm:.1f} dB'}, "
                 f"PM {'-' if pm is None else f'{pm:.1f} deg'}")
        ax_m.semilogx(freq, 20 * np.log10(np.abs(L)), color=c, label=label)
        ax_p.semilogx(freq, phase, color=c)
        if m.get("gain_crossover_hz") is not None and m.get("phase_margin_deg") is not None:
            fc = m["gain_crossover_hz"]
            ax_m.plot([fc], [0.0], "o", color=c, ms=5)
            ax_p.axvline(fc, color=c, lw=0.7, ls=":")
            ax_p.annotate(f"PM {m['phase_margin_deg']:.1f} deg", (fc, np.interp(fc, freq, phase)),
                          xytext=(6, 6), textcoords="offset points", color=c, fontsize=8)
        if m.get("phase_crossover_hz") is not None and m.get("gain_margin_db") is not None:
            fp = m["phase_crossover_hz"]
            ax_m.plot([fp], [-m["gain_margin_db"]], "s", color=c, ms=5)
            ax_m.annotate(f"GM {m['gain_margin_db']:.1f} dB", (fp, -m["gain_margin_db"]),
                          xytext=(-70, -14), textcoords="offset points", color=c, fontsize=8)
    ax_m.axhline(0.0, color="0.5", lw=0.8)
    for ph in (-180.0, 180.0):
        ax_p.axhline(ph, color="0.5", lw=0.8, ls="--")
    first = next(iter(loop["loops"].values()))["margins"]
    dm = first.get("delay_margin_s")
    ax_m.set_title("sampled loop L (hold, delay)"
                   + (f": delay margin {1e3 * dm:.1f} ms" if dm is not None else ""))
    ax_m.set_ylabel("|L| (dB)")
    ax_p.set_ylabel("phase of L (deg)")
    ax_p.set_xlabel("frequency (Hz), up to Nyquist")
    for ax in (ax_m, ax_p):
        ax.grid(True, which="both", alpha=0.3)
    ax_m.legend(loc="upper left", fontsize=8)  # below 0 dB are the margins' labels


def step_figure(result: Any) -> Figure:
    """Step response of G_a (differential acceleration) and of the body's acceleration,
    normalised from the value just after the step (0) to the final value (1), with the
    overshoot bound and the 2 % band after the required settling time."""
    st = result.plot["step"]
    req = result.plot["requirements"]
    cl = result.closed_loop
    fig = Figure(figsize=(8, 6.5), layout="constrained")
    ax_n, ax_a = fig.subplots(2, 1)
    colours = {"differential": "tab:red", "body": "tab:blue"}
    names = {"differential": "G_a: differential acceleration (Eq. 35)",
             "body": "body acceleration at the wheels"}
    t_max = 0.0
    for key in ("differential", "body"):
        d = st[key]
        t, y, yf = np.asarray(d["t"]), np.asarray(d["y"]), d["y_final"]
        y0 = y[0]
        yn = (y - y0) / (yf - y0) if yf != y0 else y
        ax_n.plot(t, yn, color=colours[key], label=names[key])
        ax_a.plot(t, y, color=colours[key], label=names[key])
        ax_a.axhline(yf, color=colours[key], lw=0.6, ls=":")
        t_max = max(t_max, float(t[-1]))
    ts = req.max_settling_time_s
    ax_n.axhline(1 + req.max_overshoot, color="k", lw=1.0, ls="--",
                 label=f"overshoot bound {req.max_overshoot:g}")
    ax_n.fill_between([ts, t_max], 0.98, 1.02, color="tab:green", alpha=0.25,
                      label=f"2 % band after t_s = {ts:g} s")
    ax_n.axvline(ts, color="tab:green", lw=0.8)
    ax_n.set_ylabel("normalised response (1)")
    ax_n.set_title(f"Step response: G_a overshoot {cl.step_overshoot:.3g}, "
                   f"body {cl.step.body.overshoot:.3g} (fraction of the swing)")
    ax_n.legend(loc="lower right", fontsize=8)
    ax_a.set_ylabel("acceleration per N m (rad/s^2 / (N m))")
    ax_a.set_xlabel("time (s)")
    ax_a.legend(loc="upper right", fontsize=8)
    for ax in (ax_n, ax_a):
        ax.grid(True, alpha=0.3)
        ax.set_xlim(0, t_max)
    return fig


def locus_figure(loc: Any) -> Figure:
    """Closed-loop elastic poles along a parameter sweep, coloured by the parameter."""
    P = np.asarray(loc.poles)
    vals = np.asarray(loc.values)
    fig = Figure(figsize=(7, 5.5), layout="constrained")
    ax = fig.subplots()
    for j in range(P.shape[1]):
        ax.plot(P[:, j].real, P[:, j].imag, color="0.5", lw=0.8)
        sc = ax.scatter(P[:, j].real, P[:, j].imag, c=vals, cmap="viridis", s=10)
    k = int(np.argmin(np.abs(vals - loc.nominal)))
    ax.plot(P[k].real, P[k].imag, "o", mfc="none", mec="tab:red", ms=10,
            label=f"nominal {loc.parameter} = {loc.nominal:.4g} {loc.units}")
    fig.colorbar(sc, ax=ax, label=f"{loc.parameter} ({loc.units})")
    ax.axvline(0, color="0.7", lw=0.6)
    ax.axhline(0, color="0.7", lw=0.6)
    ax.set_xlabel("Re s (1/s)")
    ax.set_ylabel("Im s (rad/s)")
    ax.set_title(f"Root locus over {loc.parameter} ({loc.model}); {loc.feedback}", fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="lower left", fontsize=8)
    return fig


def lmi_poles_figure(result: Any) -> Figure:
    """Closed-loop poles of every vertex of an LMI design, with the open loop and the regions."""
    fig = Figure(figsize=(8, 6.5), layout="constrained")
    ax = fig.subplots()
    op = np.asarray(result.plot["open_poles"])
    ax.plot(op.real, op.imag, "x", color="k", ms=8, label="open loop (nominal)")
    allp = [op]
    for i, (lb, p) in enumerate(result.plot["lmi_poles"]):
        p = np.asarray(p)
        allp.append(p)
        ax.plot(p.real, p.imag, "o" if i == 0 else ".", ms=7 if i == 0 else 5,
                color="tab:red" if i == 0 else "tab:orange", alpha=1.0 if i == 0 else 0.6,
                label=f"closed loop, {lb}" if i < 2 else None)
    pts = np.concatenate(allp)
    lim = 1.15 * float(np.max(np.abs(pts)))
    for r in result.plot["regions"]:
        if r.type == "half-plane":
            ax.axvline(r.max_real_part, color="tab:purple", lw=1.5,
                       label=f"Re s <= {r.max_real_part:.4g}")
        elif r.type == "sector":
            _sector_line(ax, r.min_damping, 2 * lim, color="tab:blue", lw=1.5,
                         label=f"zeta >= {r.min_damping:.3f}")
        else:
            th = np.linspace(0, 2 * math.pi, 300)
            ax.plot(r.center + r.radius * np.cos(th), r.radius * np.sin(th), color="tab:green",
                    lw=1.5, label=f"|s - ({r.center:.4g})| <= {r.radius:.4g}")
    ax.set_xlim(-lim, 0.1 * lim)
    ax.set_ylim(-lim, lim)
    ax.axvline(0, color="0.7", lw=0.6)
    ax.axhline(0, color="0.7", lw=0.6)
    ax.set_xlabel("Re s (1/s)")
    ax.set_ylabel("Im s (rad/s)")
    n = len(result.plot["lmi_poles"])
    ax.set_title(f"LMI regional pole placement on the {result.plot['model']} model "
                 f"({n} {'vertex' if n == 1 else 'vertices'})", fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="lower left", fontsize=7)
    return fig
