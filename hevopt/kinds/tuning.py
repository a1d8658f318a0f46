"""``kind = "gain-tuning"``: the feedback gain against transient requirements (Sec. 4.3.3).

Two methods share the requirements and the outputs:

``method = "root-locus"`` (default)
    The paper's relative-speed feedback ``dT = f (w_d - w_b)`` (Eq. 31) on the two-mass model:
    the feasible interval of f, the optimal f by the objective, found by an optimisation over the
    CasADi model and checked against the exact root-locus analysis (:mod:`hevopt.tuning`).
``method = "lmi"``
    State feedback ``u = K z`` on the twists and twist rates of the two-mass model or of the
    torsional chain (motor torques as inputs), by regional pole placement LMIs
    (:mod:`hevopt.lmi`), minimising a bound on the gain norm.

Tables::

    method = "root-locus"        # or "lmi"
    objective = "min-gain"       # "max-margin", "min-peak" (root-locus only), or "fixed":

    [gain]                       # objective = "fixed" only: evaluate and export this gain
    f = 180.0                    # N m s/rad; the requirements are checked, not imposed

    [requirements]               # for every elastic pole (the rigid-body s = 0 is left out)
    max_overshoot = 0.05         # fraction -> sector zeta >= -ln Mp / sqrt(pi^2 + ln^2 Mp)
    max_settling_time_s = 0.25   # 2 % -> Re s <= -4 / t_s
    min_damping = 0.5            # optional, (0, 1]
    max_natural_hz = 20.0        # optional: disk |s| <= 2 pi max_natural_hz
    max_gain = 600.0             # optional, N m s/rad (root-locus only)

    [two_mass]                   # optional overrides of Eqs. (21)-(24), as in kind "analysis"
    [discrete]                   # optional
    sample_time_s = 0.001        # default 1 ms
    delay_samples = 1            # default one period of computation delay

    [robust]                     # optional: one gain for every corner of a parameter box
    mass_kg = [1400.0, 1900.0]   # vehicle parameters (gear_set, inertia, compliance): [low, high]
    include_nominal = true       # the nominal vehicle is a design vertex too (default)
    check_points = 3             # eigenvalue check on a check_points^n grid of the box
    [robust.scale]               # factors on vehicle parameters, or on J_d, J_b, k_b, c_b
    k_Ds = [0.8, 1.2]

    [lmi]                        # method = "lmi" only
    model = "chain"              # or "two-mass" (default)
    inputs = "motors"            # chain: "motors" (T_MG1, T_MG2) or "differential"
    tighten = 1e-3               # relative tightening of the regions in the solve
    requirement_regions = true   # use the regions of [requirements]
    [[lmi.regions]]              # more regions: half-plane / sector / disk
    type = "disk"
    center = -60.0
    radius = 50.0               # the disk must lie in the left half-plane

    [[locus]]                    # optional root loci over named parameters, tuned loop closed
    parameter = "k_Dp"
    model = "chain"              # or "two-mass" (default)
    scale = [0.25, 4.0]          # or range = [low, high] (SI)
    points = 61
    spacing = "log"              # or "linear" (default)

Outputs: ``result.json``, ``gains.json`` (see :mod:`hevopt.gains`) and figures.

This module parses the tables, runs the design and writes and summarises the result; the
evaluation of a gain is :mod:`hevopt.evaluation`, the gains documents :mod:`hevopt.gainsdoc`,
the parameter box :mod:`hevopt.robustbox`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from ..config import Table
from ..errors import NoSolutionError
from ..params import TwoMassParams, VehicleParams
from ..problem import Problem, ProblemContext
from ..requirements import RegionSpec, Requirements
from ..robustbox import RobustSpec, VertexSpec, vehicle_leaves
from ..tuning import OBJECTIVES
from .tuning_records import (
    ClosedLoopRecord,
    FixedGainRecord,
    InputMarginsRecord,
    LoopMarginsRecord,
    TunedGainRecord,
    TuningResult,
)

__all__ = [
    "gains_for_gain",
    "LmiSpec",
    "LocusSpec",
    "TuningResult",
    "TuningSpec",
    "VertexSpec",
    "parse",
    "solve",
    "summary",
    "write_outputs",
]

METHODS = ("root-locus", "lmi")
_TWO_MASS_KEYS = ("J_d", "J_b", "k_b", "c_b")
_REGION_TYPES = ("half-plane", "sector", "disk")


# ---------------------------------------------------------------------------------------------
# specification

@dataclass(frozen=True)
class LmiSpec:
    """LMI method options."""

    model: str
    inputs: str
    tighten: float
    requirement_regions: bool
    regions: tuple[RegionSpec, ...]


@dataclass(frozen=True)
class LocusSpec:
    """A root locus over a named parameter with the tuned loop closed."""

    parameter: str
    model: str
    values: tuple[float, ...]
    spacing: str


@dataclass(frozen=True)
class TuningSpec:
    """A validated gain-tuning problem."""

    method: str
    objective: str
    requirements: Requirements
    two_mass: TwoMassParams
    two_mass_source: str
    two_mass_overrides: dict[str, float]
    sample_time_s: float
    delay_samples: int
    robust: RobustSpec | None
    lmi: LmiSpec | None
    loci: tuple[LocusSpec, ...] = ()
    fixed_f: float | None = None

    def two_mass_of(self, v: VehicleParams, scales: dict[str, float] | None = None
                    ) -> TwoMassParams:
        """Two-mass parameters of a vehicle variant: Eqs. (21)-(24), the file's overrides,
        then a vertex's factors."""
        tm = replace(TwoMassParams.from_vehicle(v), **self.two_mass_overrides)
        return tm.scaled(**scales) if scales else tm


def _pair(t: Table, key: str) -> tuple[float, float]:
    lo, hi = t.numbers(key, length=2, positive=True)
    if not lo <= hi:
        raise t.error(key, [lo, hi], "[low, high] with low <= high is expected")
    return lo, hi


def _parse_requirements(t: Table) -> Requirements:
    rq = t.sub("requirements")  # defaults and bounds: hevopt.keyref.kinds.GAIN_TUNING
    mp = rq.number("max_overshoot")
    if mp >= 1.0:
        raise rq.error("max_overshoot", mp, "a fraction in (0, 1) is expected, e.g. 0.05 for 5 %")
    ts, zmin = rq.number("max_settling_time_s"), rq.number("min_damping")
    fn, fmax = rq.number("max_natural_hz"), rq.number("max_gain")
    rq.done()
    return Requirements(max_overshoot=mp, max_settling_time_s=ts, min_damping=zmin,
                        max_natural_hz=fn, max_gain=fmax)


def _parse_two_mass(t: Table, v: VehicleParams) -> tuple[TwoMassParams, str, dict[str, float]]:
    derived = TwoMassParams.from_vehicle(v)
    tm_t = t.table("two_mass", None)
    if tm_t is None:
        return derived, "derived from the vehicle (Eqs. 21-24)", {}
    over = {k: tm_t.number(k, positive=True) for k in _TWO_MASS_KEYS if tm_t.has(k)}
    tm_t.done()
    if not over:
        raise t.error("two_mass", {}, "give at least one of J_d, J_b, k_b, c_b")
    return (replace(derived, **over),
            "overridden in the problem file: " + ", ".join(sorted(over)), over)


def _parse_robust(t: Table, v: VehicleParams) -> RobustSpec | None:
    rb = t.table("robust", None)
    if rb is None:
        return None
    leaves = vehicle_leaves(v)
    include, points = rb.boolean("include_nominal"), rb.integer("check_points")
    ranges: dict[str, tuple[float, float]] = {}
    for key in [k for k in rb.data if k not in ("scale", "include_nominal", "check_points")]:
        if key not in leaves:
            raise rb.error(key, rb.data[key], "a vehicle parameter of gear_set, inertia or "
                           "compliance (e.g. mass_kg, k_Ds), or the tables/keys scale, "
                           "include_nominal, check_points")
        ranges[key] = _pair(rb, key)
    scales: dict[str, tuple[float, float]] = {}
    sc = rb.table("scale", None)
    if sc is not None:
        for key in list(sc.data):
            if key not in leaves and key not in _TWO_MASS_KEYS:
                raise sc.error(key, sc.data[key], "a vehicle parameter of gear_set, inertia or "
                               "compliance, or one of J_d, J_b, k_b, c_b (two-mass model)")
            if key in ranges:
                raise sc.error(key, sc.data[key], "a parameter given a range in [robust] "
                               "cannot be scaled as well")
            scales[key] = _pair(sc, key)
        sc.done()
    rb.done()
    n = len(ranges) + len(scales)
    if n == 0:
        raise t.error("robust", {}, "give at least one parameter range or scale")
    if n > 6:
        raise t.error("robust", sorted([*ranges, *scales]),
                      "at most 6 uncertain parameters (64 vertices)")
    return RobustSpec(ranges=ranges, scales=scales, include_nominal=include, check_points=points)


def _parse_region(t: Table) -> RegionSpec:
    kind = t.string("type", choices=_REGION_TYPES)
    if kind == "half-plane":
        h = t.number("max_real_part")
        if h >= 0:
            raise t.error("max_real_part", h, "a negative number (a stable half-plane)")
        r = RegionSpec("half-plane", max_real_part=h)
    elif kind == "sector":
        z = t.number("min_damping", positive=True)
        if z >= 1:
            raise t.error("min_damping", z, "a damping ratio in (0, 1)")
        r = RegionSpec("sector", min_damping=z)
    else:
        c = t.number("center")
        rad = t.number("radius", positive=True)
        if c + rad > 0:
            raise t.error("radius", rad, f"a disk in the left half-plane: radius <= {-c:g}")
        r = RegionSpec("disk", center=c, radius=rad)
    t.done()
    return r


def _parse_lmi(t: Table, method: str, req: Requirements) -> LmiSpec | None:
    lt = t.table("lmi", None)
    if method != "lmi":
        if lt is not None:
            raise t.error("lmi", lt.data, "only with method = \"lmi\"")
        return None
    if lt is None:
        lt = t.sub("lmi")
    model = lt.string("model")
    inputs = lt.string("inputs", "motors" if model == "chain" else "differential",
                       choices=("motors", "differential"))
    if model == "two-mass" and inputs != "differential":
        raise lt.error("inputs", inputs, "the two-mass model has one input, the torque at the "
                       "differential: \"differential\"")
    tighten, use_req = lt.number("tighten"), lt.boolean("requirement_regions")
    regions = tuple(_parse_region(rt) for rt in lt.tables("regions"))
    lt.done()
    if not use_req and not regions:
        raise lt.error("regions", [], "at least one region when requirement_regions = false")
    if req.max_gain is not None:
        raise t.error("requirements.max_gain", req.max_gain,
                      "max_gain bounds the scalar f of method \"root-locus\"; the LMI method "
                      "minimises a bound on the gain norm instead")
    if use_req and req.zeta_min >= 1.0:
        raise t.error("requirements.min_damping", req.min_damping,
                      "below 1 for an LMI sector region")
    return LmiSpec(model=model, inputs=inputs, tighten=tighten, requirement_regions=use_req,
                   regions=regions)


def _parse_loci(t: Table, v: VehicleParams, method: str, lmi: LmiSpec | None,
                tm: TwoMassParams) -> tuple[LocusSpec, ...]:
    from ..rootlocus import LOCUS_MODELS, locus_parameters

    out = []
    for lt in t.tables("locus"):
        model = lt.string("model", "two-mass", choices=LOCUS_MODELS)
        names = locus_parameters(v, model)
        par = lt.string("parameter")
        if par not in names:
            raise lt.error("parameter", par, "allowed: " + ", ".join(repr(n) for n in names))
        if method == "lmi":
            want = "two-mass" if lmi is not None and lmi.model == "two-mass" else "chain"
            if model != want:
                raise lt.error("model", model, f"the LMI gain was tuned on the {want} model: "
                               f"\"{want}\"")
            if par == "f":
                raise lt.error("parameter", par, "f is the scalar gain of method "
                               "\"root-locus\"; sweep a physical parameter")
        has_range, has_scale = lt.has("range"), lt.has("scale")
        if has_range == has_scale:
            raise lt.error("range", lt.data.get("range"), "exactly one of range = [low, high] "
                           "or scale = [low, high]")
        points, spacing = lt.integer("points"), lt.string("spacing")
        if has_range:
            lo, hi = lt.numbers("range", length=2)
            if par != "f" and (lo <= 0 or hi <= lo):
                raise lt.error("range", [lo, hi], "0 < low < high")
            if par == "f" and (lo < 0 or hi <= lo):
                raise lt.error("range", [lo, hi], "0 <= low < high")
        else:
            a, b = _pair(lt, "scale")
            if par == "f":
                raise lt.error("scale", [a, b], "range = [low, high] for f")
            nominal = (getattr(tm, par) if par in _TWO_MASS_KEYS
                       else vehicle_leaves(v)[par])
            lo, hi = a * nominal, b * nominal
            if hi <= lo:
                raise lt.error("scale", [a, b], "low < high")
        if spacing == "log" and lo <= 0:
            raise lt.error("spacing", spacing, "\"linear\" when the range starts at 0")
        vals = np.geomspace(lo, hi, points) if spacing == "log" else np.linspace(lo, hi, points)
        lt.done()
        out.append(LocusSpec(parameter=par, model=model, values=tuple(float(x) for x in vals),
                             spacing=spacing))
    return tuple(out)


def parse(t: Table, ctx: ProblemContext) -> TuningSpec:
    """Validate the gain-tuning tables (see the module docstring)."""
    method = t.string("method", "root-locus", choices=METHODS)
    objective = t.string("objective", "min-gain", choices=(*OBJECTIVES, "fixed"))
    gt = t.table("gain", None)
    fixed_f = None
    if objective == "fixed":
        if method != "root-locus":
            raise t.error("objective", objective, "\"fixed\" evaluates a given f: "
                          "method = \"root-locus\" is expected")
        if gt is None:
            raise t.missing("gain", "objective = \"fixed\" needs [gain] f = ...")
        fixed_f = gt.number("f", nonnegative=True)
        gt.done()
    elif gt is not None:
        raise t.error("gain", gt.data, "[gain] goes with objective = \"fixed\" only")
    if method == "lmi" and objective != "min-gain":
        raise t.error("objective", objective, "the LMI method minimises a bound on the gain "
                      "norm: \"min-gain\"")
    req = _parse_requirements(t)
    tm, source, over = _parse_two_mass(t, ctx.vehicle)
    dt = t.sub("discrete")
    Ts, delay = dt.number("sample_time_s"), dt.integer("delay_samples")
    dt.done()
    robust = _parse_robust(t, ctx.vehicle)
    lmi = _parse_lmi(t, method, req)
    chain = lmi is not None and lmi.model == "chain"
    if robust is not None and chain:
        bad = [k for k in robust.scales if k in _TWO_MASS_KEYS]
        if bad:
            raise t.error(f"robust.scale.{bad[0]}", robust.scales[bad[0]],
                          "two-mass parameters do not exist on the chain; scale the vehicle's "
                          "(k_Ds, k_Ti, mass_kg, ...)")
    if chain and over:
        raise t.error("two_mass", over, "the LMI on the chain uses the vehicle's own parameters; "
                      "drop [two_mass]")
    loci = _parse_loci(t, ctx.vehicle, method, lmi, tm)
    return TuningSpec(method=method, objective=objective, requirements=req, two_mass=tm,
                      two_mass_source=source, two_mass_overrides=over, sample_time_s=Ts,
                      delay_samples=delay, robust=robust, lmi=lmi, loci=loci, fixed_f=fixed_f)


# ---------------------------------------------------------------------------------------------
# solving

def _vertex_models(problem: Problem, spec: TuningSpec
                   ) -> list[tuple[str, VehicleParams, dict[str, float]]]:
    """``(label, vehicle, two-mass scales)`` of the design vertices, nominal first."""
    v = problem.vehicle
    out = [("nominal", v, {})]
    if spec.robust is not None:
        corners = [(c.label, v.with_changes(**c.vehicle_changes), c.two_mass_scales)
                   for c in spec.robust.corners(v)]
        out = out + corners if spec.robust.include_nominal else corners
    return out


def solve(problem: Problem, *, progress: bool = False) -> TuningResult:
    """Tune the gain; raises :class:`~hevopt.errors.NoSolutionError` when none exists."""
    spec: TuningSpec = problem.spec
    if spec.method == "lmi":
        return _solve_lmi(problem, spec)
    return _solve_root_locus(problem, spec)


def _solve_root_locus(problem: Problem, spec: TuningSpec) -> TuningResult:
    from ..evaluation import chain_check, evaluate_scalar, robust_grid
    from ..gainsdoc import scalar_gains
    from ..lmi import two_mass_relative
    from ..margins import scalar_loop
    from ..tuning import elastic_poly, feasible_interval, tune_gain

    t0 = time.perf_counter()
    req = spec.requirements
    regions = req.regions()
    verts = _vertex_models(problem, spec)
    tms = [(lb, spec.two_mass_of(v, sc)) for lb, v, sc in verts]
    if spec.fixed_f is None:
        tuning = tune_gain(tms, req, spec.objective)
        f = tuning.f
        tuned = tuning.to_dict()
        interval = tuning.interval.as_list()
        t_stats = {"tuning": tuning.stats, "nlp_iterations": tuning.nlp.iterations,
                   "nlp_status": tuning.nlp.status}
    else:
        f = spec.fixed_f
        try:
            interval = feasible_interval(tms, req).as_list()
        except NoSolutionError as exc:
            interval, why = None, str(exc)
        else:
            why = None
        tuned = {"f": f, "objective": "fixed", "feasible_interval": interval,
                 "infeasible_reason": why}
        t_stats = {}
    t1 = time.perf_counter()
    ev = evaluate_scalar(req, spec.two_mass, tms, f, spec.sample_time_s, spec.delay_samples)
    ep, K, poles, vertex_rows = ev["elastic"], ev["K"], ev["poles"], ev["vertices"]
    # the two-mass design on the full torsional chain, through the pure ring split
    chain = chain_check(problem.vehicle, f, poles, regions)
    gain = {**tuned, "K": K, "units": "N m s/rad",
            "fastest_settling_time_s": 4.0 / min(elastic_poly(t).wn for _, t in tms),
            "f_critical_damping": ep.f_of(2 * ep.wn)}
    requirements = {**req.to_dict(), "regions": [r.to_dict() for r in regions],
                    "table": ev["table"]}
    robust = robust_grid(spec.robust, problem.vehicle,
                         lambda v, sc: two_mass_relative(spec.two_mass_of(v, sc)),
                         np.array([[-f]]), True, ev["model"].C_rel, regions)
    loci, loci_plot = _loci(problem, spec, f=f, K=None)
    # root locus of f for Figs. 22-24
    f_hi = max(2.5 * (interval[1] if interval else f), 2.0 * f, 10.0)
    fs = np.concatenate([np.linspace(0, f_hi, 600), [ep.f_of(2 * ep.wn)]])
    fs.sort()
    locus = np.array([ep.poles(x) for x in fs])
    plot = {"bode": ev["bode"], "step": ev["step_plot"],
            "locus": {"f": fs, "poles": locus, "f_chosen": f,
                      "interval": interval, "poles_chosen": poles,
                      "vertex_poles": [np.array([[*p] for p in r["poles"]]) for r in vertex_rows]},
            "requirements": req, "loci": loci_plot,
            "pole_damping_min": ev["closed"]["pole_damping_min"]}
    stats = {**t_stats, "tuning_s": t1 - t0, "wall_time_s": time.perf_counter() - t0}
    met = ev["met"]
    gains = scalar_gains(problem, spec, tms, dict(gain=gain, closed=ev["closed"],
                                                  disc=ev["discrete"], met=met, regions=regions))
    margins, plot["loop"] = scalar_loop(spec.two_mass, f, spec.sample_time_s, spec.delay_samples)
    closed = {**ev["closed"], "margins": margins}
    return _result(problem, "root-locus", gain=gain, open_loop=ev["open_loop"],
                   closed_loop=closed, requirements=requirements, requirements_met=bool(met),
                   discrete=ev["discrete"], vertices=vertex_rows, robust=robust,
                   chain_check=chain, lmi=None, loci=loci, stats=stats, gains=gains, plot=plot)


def _result(problem: Problem, method: str, *, gains: Any, plot: dict[str, Any],
            **blocks: Any) -> TuningResult:
    """The typed result of the blocks the evaluation built (read through their JSON form, so
    each block is checked against its record's keys and types here)."""
    from ..results import to_jsonable

    disc, gain = blocks["discrete"], blocks["gain"]
    if not disc["stable"] and gain.get("objective") != "fixed":  # a fixed gain is evaluated
        raise NoSolutionError(
            f"the tuned gain makes the loop unstable once sampled at Ts = "
            f"{disc['sample_time_s']:g} s with {disc['delay_samples']} sample(s) delay (a "
            "closed-loop pole outside the unit circle): a shorter [discrete] sample_time_s "
            "is needed")
    data = to_jsonable({"problem": problem.record(), "status": "solved", "method": method,
                        **blocks})
    return replace(TuningResult.from_json(data), gains=gains, plot=plot, source=problem)


def _loci(problem: Problem, spec: TuningSpec, *, f: float, K: np.ndarray | None
          ) -> tuple[list[dict[str, Any]], list[Any]]:
    from ..rootlocus import parameter_locus

    out, plots = [], []
    for ls in spec.loci:
        inputs = spec.lmi.inputs if spec.lmi is not None and ls.model == "chain" else "differential"
        loc = parameter_locus(problem.vehicle, ls.parameter, ls.values, model=ls.model, f=f,
                              K=K, two_mass_of=spec.two_mass_of, chain_inputs=inputs)
        out.append(loc.to_dict())
        plots.append(loc)
    return out, plots


def _solve_lmi(problem: Problem, spec: TuningSpec) -> TuningResult:
    from ..analysis import peak_band
    from ..evaluation import evaluate_state_feedback, robust_grid
    from ..gainsdoc import gain_units, lmi_gains
    from ..lmi import chain_relative, regional_state_feedback, two_mass_relative
    from ..margins import state_feedback_loops

    t0 = time.perf_counter()
    lmi = spec.lmi
    if lmi is None:
        raise ValueError("method = \"lmi\" needs the [lmi] options (TuningSpec.lmi)")
    req = spec.requirements
    regions = (req.regions() if lmi.requirement_regions else ()) + lmi.regions
    verts = _vertex_models(problem, spec)

    def make_model(v: VehicleParams, scales: dict[str, float]) -> Any:
        if lmi.model == "chain":
            return chain_relative(v, inputs=lmi.inputs)
        return two_mass_relative(spec.two_mass_of(v, scales))

    models = [make_model(v, sc) for _, v, sc in verts]
    if verts[0][0] == "nominal" and lmi.model == "two-mass":
        models[0] = two_mass_relative(spec.two_mass)
    labels = [lb for lb, _, _ in verts]
    nominal_model = make_model(problem.vehicle, {}) if lmi.model == "chain" else \
        two_mass_relative(spec.two_mass)
    res = regional_state_feedback(models, regions, labels=labels, tighten=lmi.tighten,
                                  weights=nominal_model.weights)
    t1 = time.perf_counter()
    K = res.K
    rm = models[0]
    ev = evaluate_state_feedback(req, regions, models, labels, K, res.poles,
                                 peak_band(spec.two_mass), spec.sample_time_s,
                                 spec.delay_samples)
    vertex_rows, met = ev["vertices"], ev["met"]
    gain = {"f": None, "feasible_interval": None, "K": K, "K_units": gain_units(rm),
            "states": list(rm.states), "inputs": list(rm.inputs),
            "gain_bound": res.gain_bound, "gain_norm": res.gain_norm,
            "gain_norm_definition": "||K W||_2, W = diag(1/w_i for twists, 1 for rates): "
                                    "every entry in N m s/rad",
            "objective": "min-gain (bound on the gain norm)"}
    requirements = {**req.to_dict(), "regions": [r.to_dict() for r in regions],
                    "table": ev["table"]}
    if not lmi.requirement_regions:
        requirements["table"]["note"] = "requirement_regions = false: only [[lmi.regions]] apply"
    robust = robust_grid(spec.robust, problem.vehicle, make_model, K, False,
                         np.eye(rm.A.shape[0]), regions)
    loci, loci_plot = _loci(problem, spec, f=0.0, K=K)
    plot = {"bode": ev["bode"], "step": ev["step_plot"], "requirements": req, "regions": regions,
            "lmi_poles": [(lb, p) for lb, p in zip(labels, res.poles, strict=True)],
            "open_poles": ev["open_poles"], "loci": loci_plot, "model": rm.name}
    stats = {"lmi": res.stats, "tuning_s": t1 - t0, "wall_time_s": time.perf_counter() - t0}
    lmi_block = {**res.to_dict(), "model": rm.name, "inputs": lmi.inputs,
                 "tighten": lmi.tighten, "relative_states": list(rm.states),
                 "rigid_body_handling": (
                     "design on the twists and twist rates z = P x; the rigid motions (vehicle "
                     "rolling; on the chain also the engine/carrier turning against the ring "
                     "with both motors torque-controlled, and the crank angle) span ker P, "
                     "which the dynamics leave invariant, so they are neither fed back nor "
                     "moved")}
    core = dict(gain=gain, closed=ev["closed"], disc=ev["discrete"], met=met, regions=regions,
                lmi=res, model=rm, labels=labels)
    gains = lmi_gains(problem, spec, verts, core)
    # the loop broken at each motor input in turn, the others closed, on the nominal model
    margins, plot["loop"] = state_feedback_loops(rm.A, rm.B, K, spec.sample_time_s,
                                                 spec.delay_samples, rm.inputs)
    closed = {**ev["closed"], "margins": margins}
    return _result(problem, "lmi", gain=gain, open_loop=ev["open_loop"], closed_loop=closed,
                   requirements=requirements, requirements_met=bool(met),
                   discrete=ev["discrete"], vertices=vertex_rows, robust=robust,
                   chain_check=None, lmi=lmi_block, loci=loci, stats=stats, gains=gains,
                   plot=plot)


# ---------------------------------------------------------------------------------------------
# outputs

def write_outputs(result: TuningResult, out: Path, *, figures: bool = True) -> list[Path]:
    """``result.json``, ``gains.json`` (validated) and the figures."""
    from ..gains import write_gains
    from ..outputs import OutputSet

    with OutputSet(out) as s:  # one set (see hevopt.outputs)
        s.result(result)
        write_gains(s.path("gains.json"), result.gains)
        if figures:
            from ..plots import tuning as pt

            if result.method == "root-locus":
                s.figure("root_locus.png", pt.root_locus_figure(result))
            else:
                s.figure("lmi_poles.png", pt.lmi_poles_figure(result))
            s.figure("bode_closed.png", pt.bode_figure(result))
            s.figure("step.png", pt.step_figure(result))
            for loc in result.plot["loci"]:
                s.figure(f"locus_{loc.model}_{loc.parameter}.png", pt.locus_figure(loc))
    return s.written


def summary(result: TuningResult) -> str:
    """A few lines for the terminal."""
    cl, ol, g = result.closed_loop, result.open_loop, result.gain
    rq = result.requirements
    asked = (f"overshoot at most {100 * rq.max_overshoot:.3g} %, settling at most "
             f"{rq.max_settling_time_s:.3g} s")
    d = result.discrete
    sampled = "" if d.requirements_met or not result.requirements_met else (
        f", but NOT once sampled at Ts = {d.sample_time_s:g} s with {d.delay_samples} "
        "sample(s) delay (below)")
    lines = [f"{result.problem.name}: gain-tuning ({result.method}), {result.status}; the "
             f"closed-loop poles {'lie' if result.requirements_met else 'do NOT lie'} in the "
             f"requirements' regions ({asked}){sampled}"]
    if isinstance(g, FixedGainRecord):
        iv = g.feasible_interval
        where = (f"feasible f in [{iv[0]:.6g}, {iv[1]:.6g}]" if iv is not None
                 else f"no feasible f: {g.infeasible_reason}")
        lines.append(f"  f = {g.f:.6g} N m s/rad (fixed, evaluated); {where}")
    elif isinstance(g, TunedGainRecord):
        lo, hi = g.feasible_interval
        lines.append(f"  f = {g.f:.6g} N m s/rad ({g.objective}); feasible f in "
                     f"[{lo:.6g}, {hi:.6g}] ({g.binding.lower} .. {g.binding.upper})")
        lines.append(f"  optimisation vs exact: {g.agreement_rel:.2g} relative "
                     f"(IPOPT {g.nlp.solver_status}, {g.nlp.iterations} iterations)")
    else:
        lines.append(f"  state feedback K on [{', '.join(g.states)}] -> "
                     f"[{', '.join(g.inputs)}]; ||K W|| = {g.gain_norm:.6g} "
                     f"(bound {g.gain_bound:.6g}) N m s/rad over "
                     f"{len(result.vertices)} vertex/vertices")
    ps = ", ".join(f"{p[0]:.4g}{p[1]:+.4g}j" for p in cl.poles)
    ts = cl.settling_time_s
    zeta = (f"elastic-mode zeta {cl.elastic_zeta:.4g}" if cl.elastic_zeta is not None
            else f"least pole damping {cl.pole_damping_min:.4g}")
    lines.append(f"  closed-loop poles {ps}; {zeta}, settling {ts:.4g} s" if ts is not None
                 else f"  closed-loop poles {ps}; {zeta}")
    lines.append(_step_line(cl, rq.max_overshoot))
    where = f"{cl.peak_hz:.4g} Hz" if cl.peak_hz is not None else "none left"
    op = f"{ol.peak_hz:.4g} Hz" if ol.peak_hz is not None else "none"
    lines.append(f"  peak open {op} -> closed {where}; attenuation {cl.attenuation_db:.2f} dB")
    lines.append(_margins_line(cl.margins))
    dz = ", ".join(f"{p[0]:.5g}{p[1]:+.5g}j" for p in d.poles_z)
    lines.append(f"  at Ts = {d.sample_time_s:g} s with {d.delay_samples} sample(s) delay: "
                 f"z = {dz}; requirements {'still met' if d.requirements_met else 'NOT met'}")
    if result.robust is not None:
        lines.append(f"  robust: {len(result.vertices)} vertices; grid check "
                     f"({result.robust.grid_points} points) "
                     f"{'met' if result.robust.grid_requirements_met else 'NOT met'}")
    if result.chain_check is not None:
        cc = result.chain_check
        sm = cc.shuffle_mode
        lines.append(f"  on the torsional chain: the shuffle mode's damping {sm.min_damping:.3g}, "
                     f"settling {sm.settling_time_s:.3g} s: "
                     f"{'inside' if sm.requirements_met else 'OUTSIDE'} the regions")
        if cc.requirements_met:
            lines.append(f"  every chain mode inside the regions too (least damping "
                         f"{cc.min_damping:.3g})")
        else:
            lines.append(f"  other chain modes stay outside them: the least damped has damping "
                         f"{cc.min_damping:.3g} against the {rq.zeta_min:.3g} the regions ask "
                         f"(a mode the relative-speed feedback does not reach)")
    return "\n".join(lines)


def _step_line(cl: ClosedLoopRecord, bound: float) -> str:
    """The measured steps beside the overshoot bound: the requirements are on the poles, and a
    transfer with zeros (G_a) overshoots more than its poles' damping says."""
    body, diff = cl.step.body, cl.step.differential

    def pct(x: float) -> str:
        return f"{100 * x:.3g} %"

    rel = "<=" if body.overshoot <= bound else ">"
    settle = ("not settled in the simulated horizon" if body.settling_time_s is None
              else f"settling {body.settling_time_s:.3g} s")
    return (f"  measured steps: the body's speed overshoots {pct(body.overshoot)} "
            f"({rel} the {pct(bound)} bound), {settle}; the differential's (G_a, which has "
            f"zeros) {pct(diff.overshoot)}")


def _margins_line(m: LoopMarginsRecord | InputMarginsRecord) -> str:
    def fmt(v: float | None, spec: str, unit: str) -> str:
        return "none (no crossover)" if v is None else f"{v:{spec}} {unit}"

    where = "" if isinstance(m, LoopMarginsRecord) else \
        " (worst over the motor inputs, one loop at a time)"
    stable = "" if m.closed_loop_stable else "; the sampled loop is NOT stable"
    dm = None if m.delay_margin_s is None else 1e3 * m.delay_margin_s
    return (f"  loop margins{where}: gain {fmt(m.gain_margin_db, '.3g', 'dB')}, phase "
            f"{fmt(m.phase_margin_deg, '.3g', 'deg')}, delay {fmt(dm, '.3g', 'ms')}"
            f", sensitivity peak |S| {m.sensitivity_peak:.3g}{stable}")


def gains_for_gain(vehicle: VehicleParams, two_mass: TwoMassParams, f: float,
                   max_overshoot: float, max_settling_time_s: float, *,
                   sample_time_s: float = 1e-3, delay_samples: int = 1,
                   name: str = "interactive") -> Any:
    """The gains document for a given f on a given two-mass plant (objective ``fixed``).

    What the interactive tuning panel exports: the same evaluation and the same file as
    ``hevopt solve`` on a gain-tuning problem with ``objective = "fixed"``.
    """
    tm0 = TwoMassParams.from_vehicle(vehicle)
    over = {k: getattr(two_mass, k) for k in ("J_d", "J_b", "k_b", "c_b")
            if getattr(two_mass, k) != getattr(tm0, k)}
    spec = TuningSpec(method="root-locus", objective="fixed",
                      requirements=Requirements(max_overshoot, max_settling_time_s),
                      two_mass=two_mass, two_mass_source="set interactively",
                      two_mass_overrides=over, sample_time_s=sample_time_s,
                      delay_samples=delay_samples, robust=None, lmi=None, fixed_f=float(f))
    problem = Problem(name=name, kind="gain-tuning", file=Path(f"{name}.toml"),
                      vehicle=vehicle, spec=spec, description="exported from hevopt.widgets")
    return solve(problem).gains
