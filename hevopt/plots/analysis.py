"""Bode figures of the two-mass model (the paper's Figs. 20-21) and the vehicle plant's mode
shapes, from an analysis result."""

from __future__ import annotations

from typing import Any

import numpy as np
from matplotlib.figure import Figure

from ._bode import mark_peaks

__all__ = ["bode_figure", "vehicle_modes_figure"]


def bode_figure(result: Any, *, closed: bool) -> Figure:
    """Open-loop Bode of G(s) (as the paper's Fig. 20), or closed over open (Fig. 21), of an
    :class:`hevopt.kinds.analysis_records.AnalysisResult`, with the resonance peaks marked."""
    b = result.bode
    freq = np.asarray(b.freq_hz)
    fig = Figure(figsize=(7, 5.5), layout="constrained")
    ax_m, ax_p = fig.subplots(2, 1, sharex=True)
    ax_m.semilogx(freq, 20 * np.log10(np.asarray(b.open_gain)), label="open loop", color="k")
    ax_p.semilogx(freq, b.open_phase_deg, color="k")
    tm = result.two_mass
    title = "Bode diagram of G(s) = w_d / T (two-mass)"
    closed_peak = None
    if closed and b.closed_gain is not None:
        ax_m.semilogx(freq, 20 * np.log10(np.asarray(b.closed_gain)), color="tab:red",
                      label=f"closed loop, f = {b.f:g} N m s/rad")
        ax_p.semilogx(freq, b.closed_phase_deg, color="tab:red")
        cl = result.closed_loop
        closed_peak = (cl.peak_hz, cl.peak_gain)
        title = f"Closed loop, f = {b.f:g} N m s/rad: resonance attenuated {cl.attenuation_db:.1f} dB"
    mark_peaks(ax_m, (tm.peak_hz, tm.peak_gain), closed_peak)
    ax_m.set_ylabel("|G| (dB re 1 (rad/s)/(N m))")
    ax_p.set_ylabel("phase (deg)")
    ax_p.set_xlabel("frequency (Hz)")
    ax_m.grid(True, which="both", alpha=0.3)
    ax_p.grid(True, which="both", alpha=0.3)
    ax_m.legend(loc="best")
    ax_m.set_title(title)
    return fig


def vehicle_modes_figure(result: Any) -> Figure:
    """The vehicle plant's mode shapes as kinetic energy shares (coordinates x modes), and
    the 13-DOF configuration's frequencies against the paper's Table 3."""
    vm = result.vehicle
    share = np.clip(np.asarray(vm.mode_energy_share, dtype=float).T, 0.0, 1.0)
    fig = Figure(figsize=(10, 6.5), layout="constrained")
    ax, bx = fig.subplots(1, 2, width_ratios=[2.2, 1])
    im = ax.imshow(share, aspect="auto", cmap="Greys", vmin=0.0, vmax=1.0)
    ax.set_yticks(range(len(vm.free_dofs)), vm.free_dofs, fontsize=8)
    ax.set_xticks(range(len(vm.modes_hz)), [f"{f:.1f}" for f in vm.modes_hz], rotation=90,
                  fontsize=8)
    ax.set_xlabel("mode (natural frequency, Hz)")
    ax.set_title("Mode shapes: kinetic energy share of each coordinate")
    fig.colorbar(im, ax=ax, shrink=0.6, label="energy share")
    rows = [m for m in vm.paper_hz]
    y = np.arange(len(rows))
    bx.scatter([m.paper_hz for m in rows], y, marker="o", facecolors="none", edgecolors="k",
               label="paper, Table 3")
    model = [(m.model_hz, i) for i, m in enumerate(rows) if m.model_hz is not None]
    if model:
        bx.scatter([f for f, _ in model], [i for _, i in model], marker="x", color="tab:red",
                   label="model, 13-DOF configuration")
    bx.set_yticks(y, [m.label for m in rows], fontsize=8)
    bx.invert_yaxis()
    bx.set_xlabel("natural frequency (Hz)")
    bx.grid(True, axis="x", alpha=0.3)
    bx.legend(loc="upper center", bbox_to_anchor=(0.5, -0.09), fontsize=8, ncols=1)
    bx.set_title("Modes by name")
    return fig
