"""``kind = "analysis"``: the two-mass resonance peak, its attenuation by f, the chain's modes.

Tables::

    [two_mass]            # optional: override the parameters derived by Eqs. (21)-(24)
    J_d = 6.83            # kg m^2
    J_b = 139.0           # kg m^2
    k_b = 7588.0          # N m/rad
    c_b = 44.45           # N m s/rad

    [feedback]            # optional: the closed loop of Eqs. (31)-(35)
    f = 60.0              # N m s/rad
    sweep = [0, 20, 60]   # optional: more gains for a peak-versus-f table

    plant = "vehicle"     # optional, top level: also the vehicle plant's modes ("driveline")
    [vehicle_plant]       # optional, with plant = "vehicle"
    fixed = ["body_x"]    # coordinates held (the result's vehicle.dofs lists the names)
    identify = true       # fit the unknown numbers to the paper's Table 3 (default false)
    prior = "reference"   # start from the reference vehicle's priors ("vehicle": the file's)
    starts = 4            # starts of the fit (1-8)
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from ..analysis import chain_modes, resonance_peak, two_mass_poles
from ..config import MAX_LIST_LENGTH, Table
from ..models.driveline import chain_param_vector, two_mass_freq, two_mass_param_vector
from ..params import TwoMassParams, VehicleParams
from ..problem import Problem, ProblemContext
from ..records import Status, poles_of
from ..vehicle_analysis import VehicleModesRecord, VehiclePlantSpec, parse_plant, vehicle_modes
from .analysis_records import (
    AnalysisResult,
    BodeData,
    CarrierHeldModes,
    ChainModes,
    ClosedLoopSweepPoint,
    ModeShapes,
    PeakClosedLoop,
    TwoMassRecord,
)

__all__ = ["AnalysisResult", "AnalysisSpec", "parse", "solve", "summary", "write_outputs"]


MIN_TWO_MASS = 1e-12
"""Smallest two-mass parameter accepted (SI units), the mirror of the files' largest magnitude
(1e12, :data:`hevopt.config.MAX_MAGNITUDE`): within these bounds every quantity of the peak's
closed form (:class:`hevopt.analysis.TwoMassRational`) stays a normal floating-point number."""


@dataclass(frozen=True)
class AnalysisSpec:
    """Two-mass parameters (derived or overridden), an optional gain f and a sweep of gains."""

    two_mass: TwoMassParams
    two_mass_source: str
    f: float | None
    sweep: tuple[float, ...] = ()
    plant: str = "driveline"
    vehicle_plant: VehiclePlantSpec | None = None


def parse_two_mass(t: Table, vehicle: VehicleParams) -> tuple[TwoMassParams, str]:
    """The ``[two_mass]`` override table, if any, on top of Eqs. (21)-(24)."""
    derived = TwoMassParams.from_vehicle(vehicle)
    tm_t = t.table("two_mass", None)
    if tm_t is None:
        return derived, "derived from the vehicle (Eqs. 21-24)"
    over = {k: tm_t.number(k, positive=True, lo=MIN_TWO_MASS) for k in ("J_d", "J_b", "k_b", "c_b")
            if tm_t.has(k)}
    tm_t.done()
    if not over:
        raise t.error("two_mass", {}, "give at least one of J_d, J_b, k_b, c_b")
    return replace(derived, **over), "overridden in the problem file: " + ", ".join(sorted(over))


def parse(t: Table, ctx: ProblemContext) -> AnalysisSpec:
    tm, source = parse_two_mass(t, ctx.vehicle)
    fb = t.table("feedback", None)
    f = None
    sweep: tuple[float, ...] = ()
    if fb is not None:
        f = fb.number("f", nonnegative=True)
        sweep = fb.numbers("sweep", (), max_length=MAX_LIST_LENGTH)  # 1000 gains at most
        if any(x < 0 for x in sweep):
            raise fb.error("sweep", list(sweep), "gains f >= 0 are expected")
        fb.done()
    plant, vehicle_plant = parse_plant(t, ctx.vehicle, identify=True)
    return AnalysisSpec(two_mass=tm, two_mass_source=source, f=f, sweep=tuple(sorted(sweep)),
                        plant=plant, vehicle_plant=vehicle_plant)


def _bode(tm: TwoMassParams, f: float, freq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    w = 2 * math.pi * freq
    re, im = two_mass_freq().map(w.size)(two_mass_param_vector(tm), f, w.reshape(1, -1))
    g = np.array(re).ravel() + 1j * np.array(im).ravel()
    return np.abs(g), np.unwrap(np.angle(g)) * 180 / math.pi


def attenuation_db(open_gain: float, closed_gain: float) -> float:
    """How far (dB) the feedback lowers the resonance peak's gain: ``20 log10(open/closed)``."""
    return 20.0 * math.log10(open_gain / closed_gain)


def peak_attenuation_db(tm: TwoMassParams, f: float) -> float:
    """The attenuation (dB) of the two-mass resonance peak by ``f`` (N m s/rad), as
    ``result.json``'s ``closed_loop.attenuation_db``: both peaks refined
    (:func:`hevopt.analysis.resonance_peak`), the closed one in the open one's band."""
    pk = resonance_peak(tm)
    return attenuation_db(pk.gain, resonance_peak(tm, f, band_hz=pk.band_hz).gain)


def solve(problem: Problem, *, progress: bool = False) -> AnalysisResult:
    t0 = time.perf_counter()
    spec: AnalysisSpec = problem.spec
    tm = spec.two_mass
    pk = resonance_peak(tm)
    if pk.freq_hz is None:
        from ..errors import NoSolutionError

        raise NoSolutionError(f"the open loop has no resonance peak in the band "
                              f"{pk.band_hz[0]:.3f}-{pk.band_hz[1]:.3f} Hz")
    anti = math.sqrt(tm.k_b / tm.J_b) / (2 * math.pi)
    mode = math.sqrt(tm.k_b * (1 / tm.J_d + 1 / tm.J_b)) / (2 * math.pi)
    two_mass = TwoMassRecord(
        J_d=tm.J_d, J_b=tm.J_b, k_b=tm.k_b, c_b=tm.c_b, source=spec.two_mass_source,
        peak_hz=pk.freq_hz, peak_gain=pk.gain, peak_band_hz=_pair(pk.band_hz),
        antiresonance_hz=anti, undamped_mode_hz=mode, poles=poles_of(two_mass_poles(tm)))
    closed = None
    if spec.f is not None:
        cl = resonance_peak(tm, spec.f, band_hz=pk.band_hz)
        sweep = []
        for fv in sorted(set(spec.sweep) | {0.0, spec.f}):
            s = resonance_peak(tm, fv, band_hz=pk.band_hz)
            sweep.append(ClosedLoopSweepPoint(f=fv, peak_hz=s.freq_hz, peak_gain=s.gain,
                                              attenuation_db=attenuation_db(pk.gain, s.gain)))
        closed = PeakClosedLoop(f=spec.f, peak_hz=cl.freq_hz, peak_gain=cl.gain,
                                attenuation_db=attenuation_db(pk.gain, cl.gain),
                                poles=poles_of(two_mass_poles(tm, spec.f)), sweep=tuple(sweep))
    p = chain_param_vector(problem.vehicle)
    try:
        free = chain_modes(p)
        held = chain_modes(p, carrier_held=True)
    except np.linalg.LinAlgError as exc:
        from ..errors import NoSolutionError

        raise NoSolutionError(f"the torsional chain's modal analysis failed: {exc}") from None
    chain = ChainModes(
        modes_hz=_floats(free.freq_hz), damping_ratios=_floats(free.damping_ratios),
        damped_modes_hz=_floats(free.damped_freq_hz),
        mode_shapes=ModeShapes(coordinates=tuple(free.coordinates),
                               columns=tuple(_floats(c) for c in free.shapes.T)),
        rigid_modes=int(free.rigid_modes),
        carrier_held=CarrierHeldModes(modes_hz=_floats(held.freq_hz),
                                      damping_ratios=_floats(held.damping_ratios)),
        lowest_vs_two_mass=float(free.freq_hz[0] / pk.freq_hz),
        note=("With both motors torque-controlled the carrier and engine are free to "
              "counter-rotate against the ring through the sun-rotor coupling of the mass "
              "matrix, which lowers the effective inertia the half-shafts see and raises the "
              "shuffle mode above the two-mass value. Holding the carrier (the assumption of "
              "Eq. 21's ratios) brings the chain's lowest mode back to the two-mass value."))
    freq = np.geomspace(0.3, 60.0, 500)
    mag, ph = _bode(tm, 0.0, freq)
    bode = BodeData(freq_hz=_floats(freq), open_gain=_floats(mag), open_phase_deg=_floats(ph))
    if spec.f is not None:
        cmag, cph = _bode(tm, spec.f, freq)
        bode = replace(bode, closed_gain=_floats(cmag), closed_phase_deg=_floats(cph), f=spec.f)
    vehicle = (None if spec.vehicle_plant is None
               else vehicle_modes(problem.vehicle, spec.vehicle_plant))
    stats = {"wall_time_s": time.perf_counter() - t0}
    return AnalysisResult(problem=problem.record(), status=Status.SOLVED, two_mass=two_mass,
                          closed_loop=closed, chain=chain, bode=bode, stats=stats,
                          plant=spec.plant, vehicle=vehicle, source=problem)


def _floats(values: Any) -> tuple[float, ...]:
    return tuple(float(x) for x in values)


def _pair(values: Any) -> tuple[float, float]:
    lo, hi = values
    return float(lo), float(hi)


def write_outputs(result: AnalysisResult, out: Path, *, figures: bool = True) -> list[Path]:
    """``result.json``, the Bode figures and (vehicle plant) the mode shapes, as one set
    (:class:`hevopt.outputs.OutputSet`)."""
    from ..outputs import OutputSet

    with OutputSet(out) as s:
        s.result(result)
        if figures:
            from ..plots.analysis import bode_figure

            s.figure("bode_open.png", bode_figure(result, closed=False))
            if result.closed_loop is not None:
                s.figure("bode_closed.png", bode_figure(result, closed=True))
            if result.vehicle is not None:
                from ..plots.analysis import vehicle_modes_figure

                s.figure("vehicle_modes.png", vehicle_modes_figure(result))
    return s.written


def summary(result: AnalysisResult) -> str:
    tm = result.two_mass
    lines = [
        f"{result.problem.name}: analysis, {result.status}",
        f"  two-mass J_d={tm.J_d:.3f} kg m^2, J_b={tm.J_b:.1f} kg m^2, "
        f"k_b={tm.k_b:.0f} N m/rad, c_b={tm.c_b:.2f} N m s/rad",
        f"  open-loop peak {tm.peak_hz:.4f} Hz, |G| = {tm.peak_gain:.5f} (rad/s)/(N m); "
        f"anti-resonance {tm.antiresonance_hz:.3f} Hz",
    ]
    cl = result.closed_loop
    if cl is not None:
        where = f"{cl.peak_hz:.4f} Hz" if cl.peak_hz is not None else "none left"
        lines.append(f"  closed loop f={cl.f:g} N m s/rad: peak {where}, "
                     f"|G| = {cl.peak_gain:.5f}, attenuation {cl.attenuation_db:.2f} dB")
    ch = result.chain
    modes = ", ".join(f"{f:.2f} Hz (zeta {z:.3f})"
                      for f, z in zip(ch.modes_hz, ch.damping_ratios, strict=True))
    lines.append(f"  torsional chain elastic modes: {modes}")
    held = ch.carrier_held.modes_hz
    lines.append(f"  lowest chain mode / two-mass peak = {ch.lowest_vs_two_mass:.3f}; "
                 f"with the carrier held: {held[0]:.2f} Hz")
    if result.vehicle is not None:
        lines.extend(_vehicle_lines(result.vehicle))
    return "\n".join(lines)


def _vehicle_lines(vm: VehicleModesRecord) -> list[str]:
    held = f", {', '.join(vm.fixed)} held" if vm.fixed else ""
    modes = ", ".join(f"{f:.2f} ({d})" for f, d in zip(vm.modes_hz, vm.mode_labels, strict=True))
    out = [f"  vehicle plant ({len(vm.free_dofs)} coordinates{held}): modes in Hz (dominant "
           f"coordinate): {modes}"]
    worst = max((m for m in vm.paper_hz if m.error is not None), key=lambda m: abs(m.error or 0),
                default=None)
    within = sum(1 for m in vm.paper_hz if m.error is not None and abs(m.error) <= 0.05)
    line = f"  13-DOF configuration vs the paper's Table 3: {within} of {len(vm.paper_hz)} modes within 5 %"
    if worst is not None:
        line += (f"; worst {worst.label} {worst.model_hz:.2f} Hz against {worst.paper_hz:.1f} Hz "
                 f"({100 * (worst.error or 0):+.1f} %)")
    out.append(line)
    if vm.identification is not None:
        ident = vm.identification
        seen = sum(1 for p in ident.parameters if p.determined)
        bound = [p.name for p in ident.parameters if p.at_bound]
        out.append(f"  identification ({ident.solver_status}, {ident.iterations} iterations): "
                   f"{seen} of {len(ident.parameters)} parameters determined by Table 3, the rest "
                   f"held at their prior" + (f"; at a bound: {', '.join(bound)}" if bound else ""))
    for sr in vm.steady:
        table = "Table 4" if abs(sr.speed_rpm - 1000) < abs(sr.speed_rpm - 1400) else "Table 5"
        peaks = ", ".join(f"{pk.label} {pk.model_hz:.2f} ({100 * pk.relative_error:+.0f} %)"
                          for pk in sr.peaks)
        out.append(f"  steady {sr.speed_rpm:.0f} rpm, powertrain vertical acceleration, spectrum "
                   f"peaks nearest the paper's {table} (Hz): {peaks}")
    return out
