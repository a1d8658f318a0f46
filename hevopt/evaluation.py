"""Closed-loop evaluation of a tuned gain: poles, requirements, step, Bode, discrete time.

What a gain-tuning result reports about a gain, whichever method found it: the closed-loop poles
against the requirement regions (:func:`pole_summary`, :func:`requirement_table`), the measured
step and frequency responses (:func:`step_block`, :func:`bode_block`), the gain run at the sample
time with its delay (:func:`discrete_block`), the eigenvalue check on a grid of a robust design's
parameter box (:func:`robust_grid`) and the scalar gain on the full torsional chain
(:func:`chain_check`). For the loop transfer at the sample time see
:func:`hevopt.discrete.discrete_loop`.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from .discrete import discrete_check
from .requirements import (
    RegionSpec,
    Requirements,
    damping_to_overshoot,
    pole_damping,
    region_violation,
    regions_met,
)
from .response import model_step, response_peak, speed_response, step_metrics
from .results import to_jsonable

__all__ = [
    "BOUNDARY_RTOL",
    "bode_block",
    "chain_check",
    "discrete_block",
    "pole_list",
    "pole_summary",
    "requirement_table",
    "robust_grid",
    "step_block",
]

TWO_PI = 2.0 * math.pi


def pole_list(p: Any) -> list[list[float]]:
    """Poles as ``[re, im]`` pairs (JSON)."""
    return [[float(complex(z).real), float(complex(z).imag)] for z in p]


BOUNDARY_RTOL = 1e-9
"""A pole on a region's boundary (as min-gain puts it) counts as inside within 1e-9 |s|."""


def pole_summary(poles: np.ndarray, regions: tuple[RegionSpec, ...]) -> dict[str, Any]:
    """Least damping, settling time (4/sigma of the slowest pole), largest |s| and regions met."""
    sig = float(-np.max(poles.real))
    return {"poles": pole_list(poles),
            "min_damping": float(min(pole_damping(complex(s)) for s in poles)),
            "settling_time_s": 4.0 / sig if sig > 0 else None,
            "max_natural_hz": float(np.max(np.abs(poles))) / (2 * math.pi),
            "requirements_met": bool(regions_met(poles, regions, rtol=BOUNDARY_RTOL))}


def requirement_table(req: Requirements, zeta: float, pole_zeta: float, sigma: float,
                      modulus: float, f: float | None) -> dict[str, Any]:
    """Each requirement: required, achieved, met.

    ``zeta`` is the damping the sector requirement is judged on (the elastic mode's for the
    scalar gain, the least pole damping for state feedback), ``pole_zeta`` the least damping of
    any pole, ``sigma`` the slowest decay rate (1/s), ``modulus`` the largest |s| (rad/s) and
    ``f`` the scalar gain (N m s/rad) or None.
    """

    rows: dict[str, Any] = {
        "max_overshoot": {"required": req.max_overshoot,
                          "achieved": damping_to_overshoot(zeta),
                          "met": zeta >= req.zeta_overshoot * (1 - 1e-12)},
        "max_settling_time_s": {"required": req.max_settling_time_s,
                                "achieved": 4.0 / sigma if sigma > 0 else None,
                                "met": sigma >= req.sigma_min * (1 - 1e-12)},
    }
    if req.min_damping is not None:
        rows["min_damping"] = {"required": req.min_damping, "achieved": zeta,
                               "met": zeta >= req.min_damping * (1 - 1e-12)}
    if req.max_natural_hz is not None:
        hz = modulus / (2 * math.pi)
        rows["max_natural_hz"] = {"required": req.max_natural_hz, "achieved": hz,
                                  "met": hz <= req.max_natural_hz * (1 + 1e-12)}
    if req.max_gain is not None and f is not None:
        rows["max_gain"] = {"required": req.max_gain, "achieved": f,
                            "met": f <= req.max_gain * (1 + 1e-12)}
    rows["mapping"] = {"overshoot_to_damping": req.zeta_overshoot, "zeta_min": req.zeta_min,
                       "sigma_min": req.sigma_min, "pole_damping_min": pole_zeta,
                       "note": "requirements are met by the elastic poles' regions (overshoot "
                               "-> damping sector, settling -> 4/t_s half-plane); the step "
                               "metrics below are measured, not the criterion"}
    return rows


def step_block(rm: Any, K: np.ndarray, on_T: bool) -> tuple[dict[str, Any], dict[str, Any]]:
    """Step metrics at the differential and the body, and their (thinned) responses to plot."""
    out, plot = {}, {}
    for name in ("differential", "body"):
        t, y, yf = model_step(*rm.step_system(K, name, on_T=on_T))
        sm = step_metrics(t, y, yf)
        out[name] = sm.to_dict()
        idx = np.unique(np.linspace(0, t.size - 1, 800).astype(int))
        plot[name] = {"t": t[idx], "y": y[idx], "y_final": yf}
    return out, plot


def bode_block(rm: Any, K: np.ndarray, on_T: bool, band: tuple[float, float]
               ) -> tuple[dict[str, Any], dict[str, Any]]:
    """Open- and closed-loop resonance peaks in ``band`` (Hz), and the Bode data to plot."""
    freq = np.geomspace(0.3, 60.0, 500)
    zero = np.zeros_like(K)
    op = rm.step_system(zero, "differential", on_T=on_T)
    cl = rm.step_system(K, "differential", on_T=on_T)
    g_open, g_closed = speed_response(*op, freq), speed_response(*cl, freq)
    pk_o = response_peak(*op, band)
    pk_c = response_peak(*cl, band)
    bode = {"freq_hz": freq, "open_gain": np.abs(g_open), "closed_gain": np.abs(g_closed),
            "open_phase_deg": np.unwrap(np.angle(g_open)) * 180 / math.pi,
            "closed_phase_deg": np.unwrap(np.angle(g_closed)) * 180 / math.pi}
    return {"open": pk_o, "closed": pk_c}, bode


def discrete_block(models: Sequence[Any], labels: Sequence[str], K: np.ndarray, C: np.ndarray,
                   on_T: bool, regions: tuple[RegionSpec, ...], Ts: float, delay: int
                   ) -> dict[str, Any]:
    """The gain at sample time ``Ts`` (s) with ``delay`` samples, at every vertex's model."""
    checks = []
    for lb, rm in zip(labels, models, strict=True):
        B = rm.B_T if on_T else rm.B
        s_cont = np.linalg.eigvals(rm.A + B @ K @ C)
        d = discrete_check(rm.A, B, K, C, s_cont, regions, Ts, delay)
        checks.append(to_jsonable({"vertex": lb, **d.to_dict(),
                                   "continuous_poles": pole_list(s_cont)}))
    nominal = checks[0]
    return {"sample_time_s": Ts, "delay_samples": delay,
            "poles_z": nominal["poles_z"], "poles_s": nominal["poles_s"],
            "extra_poles_z": nominal["extra_poles_z"],
            "stable": all(c["stable"] for c in checks),
            "requirements_met": all(c["requirements_met"] for c in checks),
            "method": "plant discretised exactly with a zero-order hold; the controller uses "
                      f"the measurement of {delay} sample(s) before; elastic poles matched to "
                      "the continuous ones, the rest come from the delay line",
            "vertices": checks}


def robust_grid(robust: Any, vehicle: Any, make_model: Any, K: np.ndarray, on_T: bool,
                C: np.ndarray, regions: tuple[RegionSpec, ...]) -> dict[str, Any] | None:
    """Eigenvalue check of the gain on the ``robust`` box's grid (None without a box).

    ``make_model(vehicle, two_mass_scales)`` gives a grid point's relative model.
    """
    if robust is None:
        return None
    worst, worst_label, met = -math.inf, "", True
    pts = robust.grid(vehicle)
    for vs in pts:
        rm = make_model(vehicle.with_changes(**vs.vehicle_changes), vs.two_mass_scales)
        B = rm.B_T if on_T else rm.B
        poles = np.linalg.eigvals(rm.A + B @ K @ C)
        viol = max(region_violation(complex(s), r) for s in poles for r in regions)
        if viol > worst:
            worst, worst_label = viol, vs.label
        met = met and viol <= 0
    return {"ranges": {k: list(v) for k, v in robust.ranges.items()},
            "scales": {k: list(v) for k, v in robust.scales.items()},
            "include_nominal": robust.include_nominal,
            "grid_points": len(pts), "grid_requirements_met": bool(met),
            "grid_worst_violation": worst, "grid_worst_point": worst_label,
            "note": "the design holds at the vertices by construction; the parameters enter "
                    "the model non-affinely, so the box interior is checked on a grid"}


def _mode_words(poles: np.ndarray) -> str:
    """Poles in words: each complex pair as frequency and damping, real poles as decay rates."""
    modes: list[complex] = []  # one pole of each conjugate pair (an unpaired one as well)
    for s in sorted((complex(x) for x in poles if x.imag != 0), key=lambda x: -x.imag):
        if not any(abs(s - m.conjugate()) <= 1e-9 * abs(s) for m in modes):
            modes.append(s)
    real = sorted((float(x.real) for x in poles if x.imag == 0), reverse=True)
    words = [f"{abs(s) / TWO_PI:.4g} Hz (damping {pole_damping(s):.3g})"
             for s in sorted(modes, key=abs)]
    if real:
        words.append("real " + ", ".join(f"{x:.4g}" for x in real) + " 1/s")
    return "; ".join(words) if words else "none"


def chain_check(vehicle: Any, f: float, design_poles: np.ndarray,
                regions: tuple[RegionSpec, ...]) -> dict[str, Any]:
    """The scalar gain f applied to the torsional chain of ``vehicle`` as a pure ring torque.

    ``shuffle_mode`` is the chain's pole pair nearest the two-mass design's closed-loop poles
    ``design_poles``; ``other_poles`` are the rest, named in the note with this vehicle's own
    frequencies.
    """
    from .lmi import chain_relative

    ch = chain_relative(vehicle, inputs="differential")
    ch_poles = np.linalg.eigvals(ch.closed_loop_f(f))
    ch_open = np.linalg.eigvals(ch.A)
    order = sorted(range(ch_poles.size),
                   key=lambda i: min(abs(ch_poles[i] - p) for p in design_poles))
    shuffle = ch_poles[order[:2]]
    other = ch_poles[sorted(order[2:])]
    return {"open_loop_poles": pole_list(ch_open), **pole_summary(ch_poles, regions),
            "shuffle_mode": pole_summary(shuffle, regions),
            "other_poles": pole_list(other),
            "note": "the tuned f applied to the torsional chain (motors torque-controlled, "
                    "carrier free) as a pure ring torque; informative, the design model is the "
                    "two-mass model. shuffle_mode: the chain's pole pair nearest the two-mass "
                    "closed-loop poles; the chain's other closed-loop poles (other_poles): "
                    + _mode_words(other)}


def evaluate_scalar(req: Requirements, tm: Any, tms: Sequence[tuple[str, Any]], f: float,
                    Ts: float, delay: int) -> dict[str, Any]:
    """The relative-speed feedback f (N m s/rad) on the two-mass model: every reported block.

    ``tm`` is the nominal two-mass model, ``tms`` the design vertices ``(label, params)``
    (nominal first); the poles are numpy eigenvalues of each vertex's relative closed loop,
    independent of the CasADi path that tuned f. ``closed["elastic_zeta"]`` is the elastic
    mode's ``a1 / (2 sqrt(a0))`` (> 1 when overdamped), ``closed["pole_damping_min"]`` the least
    ``-Re s / |s|`` of the poles. Returns a dict with ``model``, ``K``, ``elastic``, ``poles``,
    ``vertices``, ``met``, ``closed``, ``open_loop``, ``discrete``, ``table``, ``step_plot`` and
    ``bode``.
    """
    from .analysis import peak_band, resonance_peak
    from .elastic import elastic_poly
    from .lmi import two_mass_relative

    regions = req.regions()
    rm = two_mass_relative(tm)
    K = rm.relative_speed_gain(f)  # 1 x 2 on B_T: T_fb = -f w_rel
    ep = elastic_poly(tm)
    poles = np.linalg.eigvals(rm.A + rm.B_T @ K)
    summ = pole_summary(poles, regions)
    vertex_rows, models = [], []
    for lb, tmv in tms:
        rmv = two_mass_relative(tmv)
        models.append(rmv)
        pv = np.linalg.eigvals(rmv.A + rmv.B_T @ K)
        vertex_rows.append({"label": lb, "two_mass": dataclasses.asdict(tmv),
                            **pole_summary(pv, regions), "elastic_zeta": elastic_poly(tmv).zeta(f)})
    band = peak_band(tm)
    pk_o = resonance_peak(tm, 0.0, band_hz=band)
    pk_c = resonance_peak(tm, f, band_hz=band)
    step, step_plot = step_block(rm, K, on_T=True)
    _, bode = bode_block(rm, K, True, band)
    disc = discrete_block(models, [lb for lb, _ in tms], np.array([[-f]]), rm.C_rel, True,
                          regions, Ts, delay)
    closed = {"f": f, "poles": summ["poles"], "elastic_zeta": ep.zeta(f),
              "pole_damping_min": summ["min_damping"],
              "settling_time_s": summ["settling_time_s"],
              "natural_hz": ep.wn / TWO_PI, "max_pole_hz": summ["max_natural_hz"],
              "step_overshoot": step["differential"]["overshoot"],
              "step_settling_time_s": step["differential"]["settling_time_s"],
              "step": step,
              "peak_hz": pk_c.freq_hz, "peak_gain": pk_c.gain,
              "attenuation_db": 20 * math.log10(pk_o.gain / pk_c.gain)}
    open_loop = {"poles": pole_list(ep.poles(0.0)), "elastic_zeta": ep.zeta(0.0),
                 "settling_time_s": 4.0 / ep.sigma_slow(0.0), "peak_hz": pk_o.freq_hz,
                 "peak_gain": pk_o.gain, "peak_band_hz": list(band),
                 "undamped_mode_hz": ep.wn / TWO_PI}
    eps = [elastic_poly(t) for _, t in tms]
    table = requirement_table(req, min(r["elastic_zeta"] for r in vertex_rows),
                              min(r["min_damping"] for r in vertex_rows),
                              min(e.sigma_slow(f) for e in eps),
                              max(e.modulus_max(f) for e in eps), f)
    return {"model": rm, "K": K, "elastic": ep, "poles": poles, "vertices": vertex_rows,
            "met": all(r["requirements_met"] for r in vertex_rows), "closed": closed,
            "open_loop": open_loop, "discrete": disc, "table": table, "step_plot": step_plot,
            "bode": bode}


def evaluate_state_feedback(req: Requirements, regions: tuple[RegionSpec, ...],
                            models: Sequence[Any], labels: Sequence[str], K: np.ndarray,
                            design_poles: Sequence[np.ndarray], band: tuple[float, float],
                            Ts: float, delay: int) -> dict[str, Any]:
    """A state feedback ``u = K z`` on relative models (one per vertex, nominal first).

    The poles are recomputed here on each vertex's own model (numpy eigenvalues) and must agree
    with the design's ``design_poles``. ``band`` (Hz) is where the resonance peak is sought.
    Returns a dict with ``vertices``, ``met``, ``closed``, ``open_loop``, ``open_poles``,
    ``discrete``, ``table``, ``step_plot`` and ``bode``.

    Raises
    ------
    RuntimeError
        When the recomputed poles disagree with the design's.
    """
    vertex_rows = []
    for lb, m, p in zip(labels, models, design_poles, strict=True):
        pv = np.linalg.eigvals(m.A + m.B @ K)
        if not np.allclose(np.sort_complex(pv), np.sort_complex(p)):
            raise RuntimeError(f"the LMI design's poles at vertex '{lb}' disagree with the "
                               "eigenvalues of that vertex's closed loop")
        vertex_rows.append({"label": lb, **pole_summary(pv, regions)})
    summ = vertex_rows[0]
    rm = models[0]
    pk, bode = bode_block(rm, K, False, band)
    step, step_plot = step_block(rm, K, on_T=False)
    disc = discrete_block(models, labels, K, np.eye(rm.A.shape[0]), False, regions, Ts, delay)
    open_poles = np.linalg.eigvals(rm.A)
    closed = {"poles": summ["poles"], "pole_damping_min": summ["min_damping"],
              "settling_time_s": summ["settling_time_s"], "max_pole_hz": summ["max_natural_hz"],
              "step_overshoot": step["differential"]["overshoot"],
              "step_settling_time_s": step["differential"]["settling_time_s"], "step": step,
              "peak_hz": pk["closed"][0], "peak_gain": pk["closed"][1],
              "attenuation_db": 20 * math.log10(pk["open"][1] / pk["closed"][1])}
    sig_o = float(-np.max(open_poles.real))
    open_loop = {"poles": pole_list(open_poles),
                 "pole_damping_min": float(min(pole_damping(complex(s)) for s in open_poles)),
                 "settling_time_s": 4.0 / sig_o, "peak_hz": pk["open"][0],
                 "peak_gain": pk["open"][1], "peak_band_hz": list(band)}
    table = requirement_table(
        req, min(r["min_damping"] for r in vertex_rows),
        min(r["min_damping"] for r in vertex_rows),
        min(4.0 / r["settling_time_s"] for r in vertex_rows),
        max(r["max_natural_hz"] for r in vertex_rows) * 2 * math.pi, None)
    return {"vertices": vertex_rows, "met": all(r["requirements_met"] for r in vertex_rows),
            "closed": closed, "open_loop": open_loop, "open_poles": open_poles,
            "discrete": disc, "table": table, "step_plot": step_plot, "bode": bode}
