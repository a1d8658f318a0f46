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
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from ..config import Table
from ..errors import NoSolutionError
from ..gains import RegionSpec
from ..params import TwoMassParams, VehicleParams
from ..problem import Problem, ProblemContext
from ..tuning import OBJECTIVES, Requirements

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
_GROUPS = ("gear_set", "inertia", "compliance")
_REGION_TYPES = ("half-plane", "sector", "disk")


# ---------------------------------------------------------------------------------------------
# specification

@dataclass(frozen=True)
class VertexSpec:
    """One parameter vertex: vehicle changes (absolute, SI) and two-mass factors."""

    label: str
    vehicle_changes: dict[str, float]
    two_mass_scales: dict[str, float]


@dataclass(frozen=True)
class RobustSpec:
    """The parameter box of a robust design."""

    ranges: dict[str, tuple[float, float]]
    scales: dict[str, tuple[float, float]]
    include_nominal: bool
    check_points: int

    def _keys(self) -> tuple[list[tuple[str, str]], list[tuple[float, float]]]:
        keys = [("abs", k) for k in self.ranges] + [("scale", k) for k in self.scales]
        bounds = [self.ranges[k] if kind == "abs" else self.scales[k] for kind, k in keys]
        return keys, bounds

    def corners(self, vehicle: VehicleParams) -> list[VertexSpec]:
        """Every corner of the box (2^n vertices)."""
        keys, bounds = self._keys()
        return [self._vertex(vehicle, keys, c) for c in itertools.product(*bounds)]

    def grid(self, vehicle: VehicleParams) -> list[VertexSpec]:
        """A ``check_points^n`` grid over the box, for the post-design eigenvalue check."""
        keys, bounds = self._keys()
        axes = [np.linspace(lo, hi, self.check_points) for lo, hi in bounds]
        return [self._vertex(vehicle, keys, c) for c in itertools.product(*axes)]

    @staticmethod
    def _vertex(vehicle: VehicleParams, keys: list[tuple[str, str]], values: tuple[float, ...]
                ) -> VertexSpec:
        """Vehicle parameters become absolute changes (a factor times the nominal value); the
        two-mass ones stay factors, applied after Eqs. (21)-(24)."""
        leaves = _vehicle_leaves(vehicle)
        changes, scales, parts = {}, {}, []
        for (kind, k), x in zip(keys, values, strict=True):
            if kind == "abs":
                changes[k] = float(x)
                parts.append(f"{k}={x:g}")
            elif k in leaves:
                changes[k] = float(x) * leaves[k]
                parts.append(f"{k} x{x:g}")
            else:
                scales[k] = float(x)
                parts.append(f"{k} x{x:g}")
        return VertexSpec(label=", ".join(parts), vehicle_changes=changes, two_mass_scales=scales)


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


def _vehicle_leaves(v: VehicleParams) -> dict[str, float]:
    out = {}
    for g in _GROUPS:
        grp = getattr(v, g)
        for f in dataclasses.fields(grp):
            out[f.name] = float(getattr(grp, f.name))
    return out


def _pair(t: Table, key: str) -> tuple[float, float]:
    lo, hi = t.numbers(key, length=2, positive=True)
    if not lo <= hi:
        raise t.error(key, [lo, hi], "[low, high] with low <= high is expected")
    return lo, hi


def _parse_requirements(t: Table) -> Requirements:
    rq = t.table("requirements")
    assert rq is not None
    mp = rq.number("max_overshoot", positive=True)
    if mp >= 1.0:
        raise rq.error("max_overshoot", mp, "a fraction in (0, 1) is expected, e.g. 0.05 for 5 %")
    ts = rq.number("max_settling_time_s", positive=True)
    zmin = rq.number("min_damping", None, positive=True, hi=1.0)
    fn = rq.number("max_natural_hz", None, positive=True)
    fmax = rq.number("max_gain", None, positive=True)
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
    leaves = _vehicle_leaves(v)
    include = rb.boolean("include_nominal", True)
    points = rb.integer("check_points", 3, lo=2, hi=9)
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
        lt = Table({}, t.file, "lmi")
    model = lt.string("model", "two-mass", choices=("two-mass", "chain"))
    inputs = lt.string("inputs", "motors" if model == "chain" else "differential",
                       choices=("motors", "differential"))
    if model == "two-mass" and inputs != "differential":
        raise lt.error("inputs", inputs, "the two-mass model has one input, the torque at the "
                       "differential: \"differential\"")
    tighten = lt.number("tighten", 1e-3, positive=True, hi=0.1)
    use_req = lt.boolean("requirement_regions", True)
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
        points = lt.integer("points", 61, lo=3, hi=2000)
        spacing = lt.string("spacing", "linear", choices=("linear", "log"))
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
                       else _vehicle_leaves(v)[par])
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
    dt = t.table("discrete", None)
    Ts, delay = 1e-3, 1
    if dt is not None:
        Ts = dt.number("sample_time_s", 1e-3, positive=True, hi=1.0)
        delay = dt.integer("delay_samples", 1, lo=0, hi=10)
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
# result

@dataclass(frozen=True)
class TuningResult:
    """Result of a gain-tuning problem; ``to_dict()`` is what ``result.json`` holds.

    ``gains`` is the :class:`hevopt.gains.Gains` written to ``gains.json``; ``plot`` holds the
    data of the figures.
    """

    problem: Problem
    status: str
    method: str
    gain: dict[str, Any]
    open_loop: dict[str, Any]
    closed_loop: dict[str, Any]
    requirements: dict[str, Any]
    requirements_met: bool
    discrete: dict[str, Any]
    vertices: list[dict[str, Any]]
    robust: dict[str, Any] | None
    chain_check: dict[str, Any] | None
    lmi: dict[str, Any] | None
    loci: list[dict[str, Any]]
    gains: Any
    plot: dict[str, Any]
    stats: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {"kind": "gain-tuning", "status": self.status, "method": self.method,
                "problem": self.problem.to_dict(), "gain": self.gain,
                "open_loop": self.open_loop, "closed_loop": self.closed_loop,
                "requirements": self.requirements, "requirements_met": self.requirements_met,
                "discrete": self.discrete, "vertices": self.vertices, "robust": self.robust,
                "chain_check": self.chain_check, "lmi": self.lmi, "loci": self.loci,
                "gains_file": "gains.json", "stats": self.stats}


# ---------------------------------------------------------------------------------------------
# solving

def _poles(p: Any) -> list[list[float]]:
    return [[float(complex(z).real), float(complex(z).imag)] for z in p]


_BOUNDARY_RTOL = 1e-9
"""A pole on a region's boundary (as min-gain puts it) counts as inside within 1e-9 |s|."""


def _pole_summary(poles: np.ndarray, regions: tuple[RegionSpec, ...]) -> dict[str, Any]:
    from ..tuning import pole_damping, regions_met

    sig = float(-np.max(poles.real))
    return {"poles": _poles(poles),
            "min_damping": float(min(pole_damping(complex(s)) for s in poles)),
            "settling_time_s": 4.0 / sig if sig > 0 else None,
            "max_natural_hz": float(np.max(np.abs(poles))) / (2 * math.pi),
            "requirements_met": bool(regions_met(poles, regions, rtol=_BOUNDARY_RTOL))}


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


def _requirement_table(req: Requirements, zeta: float, pole_zeta: float, sigma: float,
                       modulus: float, f: float | None) -> dict[str, Any]:
    from ..tuning import damping_to_overshoot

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


def _step_block(rm: Any, K: np.ndarray, on_T: bool) -> tuple[dict[str, Any], dict[str, Any]]:
    from ..tuning import model_step, step_metrics

    out, plot = {}, {}
    for name in ("differential", "body"):
        t, y, yf = model_step(*rm.step_system(K, name, on_T=on_T))
        sm = step_metrics(t, y, yf)
        out[name] = sm.to_dict()
        idx = np.unique(np.linspace(0, t.size - 1, 800).astype(int))
        plot[name] = {"t": t[idx], "y": y[idx], "y_final": yf}
    return out, plot


def _bode_block(rm: Any, K: np.ndarray, on_T: bool, band: tuple[float, float]
                ) -> tuple[dict[str, Any], dict[str, Any]]:
    from ..tuning import response_peak, speed_response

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


def _discrete_block(models: list[Any], labels: list[str], K: np.ndarray, C: np.ndarray,
                    on_T: bool, regions: tuple[RegionSpec, ...], Ts: float, delay: int
                    ) -> dict[str, Any]:
    from ..tuning import discrete_check

    checks = []
    for lb, rm in zip(labels, models, strict=True):
        B = rm.B_T if on_T else rm.B
        s_cont = np.linalg.eigvals(rm.A + B @ K @ C)
        d = discrete_check(rm.A, B, K, C, s_cont, regions, Ts, delay)
        checks.append(_jsonable({"vertex": lb, **d.to_dict(),
                                 "continuous_poles": _poles(s_cont)}))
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


def _robust_grid(problem: Problem, spec: TuningSpec, make_model: Any, K: np.ndarray,
                 on_T: bool, C: np.ndarray, regions: tuple[RegionSpec, ...]
                 ) -> dict[str, Any] | None:
    from ..tuning import region_violation

    if spec.robust is None:
        return None
    worst, worst_label, met = -math.inf, "", True
    pts = spec.robust.grid(problem.vehicle)
    for vs in pts:
        rm = make_model(problem.vehicle.with_changes(**vs.vehicle_changes), vs.two_mass_scales)
        B = rm.B_T if on_T else rm.B
        poles = np.linalg.eigvals(rm.A + B @ K @ C)
        viol = max(region_violation(complex(s), r) for s in poles for r in regions)
        if viol > worst:
            worst, worst_label = viol, vs.label
        met = met and viol <= 0
    return {"ranges": {k: list(v) for k, v in spec.robust.ranges.items()},
            "scales": {k: list(v) for k, v in spec.robust.scales.items()},
            "include_nominal": spec.robust.include_nominal,
            "grid_points": len(pts), "grid_requirements_met": bool(met),
            "grid_worst_violation": worst, "grid_worst_point": worst_label,
            "note": "the design holds at the vertices by construction; the parameters enter "
                    "the model non-affinely, so the box interior is checked on a grid"}


def solve(problem: Problem, *, progress: bool = False) -> TuningResult:
    """Tune the gain; raises :class:`~hevopt.errors.NoSolutionError` when none exists."""
    spec: TuningSpec = problem.spec
    if spec.method == "lmi":
        return _solve_lmi(problem, spec)
    return _solve_root_locus(problem, spec)


def _solve_root_locus(problem: Problem, spec: TuningSpec) -> TuningResult:
    from ..analysis import peak_band, resonance_peak
    from ..lmi import chain_relative, two_mass_relative
    from ..tuning import elastic_poly, feasible_interval, pole_damping, tune_gain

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
    tm = spec.two_mass
    rm = two_mass_relative(tm)
    K = rm.relative_speed_gain(f)  # 1 x 2 on B_T: T_fb = -f w_rel
    ep = elastic_poly(tm)
    poles = np.linalg.eigvals(rm.A + rm.B_T @ K)  # numpy, independent of the CasADi path
    summ = _pole_summary(poles, regions)
    vertex_rows, models = [], []
    for lb, tmv in tms:
        rmv = two_mass_relative(tmv)
        models.append(rmv)
        pv = np.linalg.eigvals(rmv.A + rmv.B_T @ K)
        row = {"label": lb, "two_mass": dataclasses.asdict(tmv), **_pole_summary(pv, regions),
               "zeta": elastic_poly(tmv).zeta(f)}
        vertex_rows.append(row)
    met = all(r["requirements_met"] for r in vertex_rows)
    band = peak_band(tm)
    pk_o = resonance_peak(tm, 0.0, band_hz=band)
    pk_c = resonance_peak(tm, f, band_hz=band)
    step, step_plot = _step_block(rm, K, on_T=True)
    _, bode = _bode_block(rm, K, True, band)
    disc = _discrete_block(models, [lb for lb, _ in tms], np.array([[-f]]), rm.C_rel, True,
                           regions, spec.sample_time_s, spec.delay_samples)
    # the two-mass design on the full torsional chain, through the pure ring split
    ch = chain_relative(problem.vehicle, inputs="differential")
    ch_poles = np.linalg.eigvals(ch.closed_loop_f(f))
    ch_open = np.linalg.eigvals(ch.A)
    shuffle = sorted(ch_poles, key=lambda s: min(abs(s - p) for p in poles))[:2]
    chain_check = {"open_loop_poles": _poles(ch_open), **_pole_summary(ch_poles, regions),
                   "shuffle_mode": _pole_summary(np.array(shuffle), regions),
                   "note": "the tuned f applied to the torsional chain (motors torque-"
                           "controlled, carrier free) as a pure ring torque; informative, the "
                           "design model is the two-mass model. shuffle_mode: the chain's pole "
                           "pair nearest the two-mass closed-loop poles; the chain's other "
                           "modes (damper, 28.7 Hz wheel mode) are barely moved by f"}
    closed = {"f": f, "poles": summ["poles"], "zeta": ep.zeta(f),
              "pole_damping_min": summ["min_damping"],
              "settling_time_s": summ["settling_time_s"],
              "natural_hz": ep.wn / (2 * math.pi), "max_pole_hz": summ["max_natural_hz"],
              "step_overshoot": step["differential"]["overshoot"],
              "step_settling_time_s": step["differential"]["settling_time_s"],
              "step": step,
              "peak_hz": pk_c.freq_hz, "peak_gain": pk_c.gain,
              "attenuation_db": 20 * math.log10(pk_o.gain / pk_c.gain)}
    open_loop = {"poles": _poles(ep.poles(0.0)), "zeta": ep.zeta(0.0),
                 "settling_time_s": 4.0 / ep.sigma_slow(0.0), "peak_hz": pk_o.freq_hz,
                 "peak_gain": pk_o.gain, "peak_band_hz": list(band),
                 "undamped_mode_hz": ep.wn / (2 * math.pi)}
    gain = {**tuned, "K": K, "units": "N m s/rad",
            "fastest_settling_time_s": 4.0 / min(elastic_poly(t).wn for _, t in tms),
            "f_critical_damping": ep.f_of(2 * ep.wn)}
    requirements = {**req.to_dict(), "regions": [r.to_dict() for r in regions],
                    "table": _requirement_table(req, min(r["zeta"] for r in vertex_rows),
                                                min(r["min_damping"] for r in vertex_rows),
                                                min(elastic_poly(t).sigma_slow(f) for _, t in tms),
                                                max(elastic_poly(t).modulus_max(f) for _, t in tms),
                                                f)}
    robust = _robust_grid(problem, spec,
                          lambda v, sc: two_mass_relative(spec.two_mass_of(v, sc)),
                          np.array([[-f]]), True, rm.C_rel, regions)
    loci, loci_plot = _loci(problem, spec, f=f, K=None)
    # root locus of f for Figs. 22-24
    f_hi = max(2.5 * (interval[1] if interval else f), 2.0 * f, 10.0)
    fs = np.concatenate([np.linspace(0, f_hi, 600), [ep.f_of(2 * ep.wn)]])
    fs.sort()
    locus = np.array([ep.poles(x) for x in fs])
    plot = {"bode": bode, "step": step_plot,
            "locus": {"f": fs, "poles": locus, "f_chosen": f,
                      "interval": interval, "poles_chosen": poles,
                      "vertex_poles": [np.array([[*p] for p in r["poles"]]) for r in vertex_rows]},
            "requirements": req, "loci": loci_plot, "pole_damping_min": summ["min_damping"]}
    stats = {**t_stats, "tuning_s": t1 - t0, "wall_time_s": time.perf_counter() - t0}
    result_core = dict(gain=gain, closed=closed, disc=disc, met=met, req=req, regions=regions)
    gains = _gains_scalar(problem, spec, tms, result_core, pole_damping)
    return TuningResult(problem=problem, status="solved", method="root-locus", gain=gain,
                        open_loop=open_loop, closed_loop=closed, requirements=requirements,
                        requirements_met=bool(met), discrete=disc, vertices=vertex_rows,
                        robust=robust, chain_check=chain_check, lmi=None, loci=loci,
                        gains=gains, plot=plot, stats=stats)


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
    from ..lmi import chain_relative, regional_state_feedback, two_mass_relative

    t0 = time.perf_counter()
    lmi = spec.lmi
    assert lmi is not None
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
    n = rm.A.shape[0]
    eye = np.eye(n)
    vertex_rows = []
    for lb, m, p in zip(labels, models, res.poles, strict=True):
        # re-verify here as well, on each vertex's own model (numpy eigenvalues)
        pv = np.linalg.eigvals(m.A + m.B @ K)
        assert np.allclose(np.sort_complex(pv), np.sort_complex(p))
        vertex_rows.append({"label": lb, **_pole_summary(pv, regions)})
    met = all(r["requirements_met"] for r in vertex_rows)
    summ = vertex_rows[0]
    band = peak_band(spec.two_mass)
    pk, bode = _bode_block(rm, K, False, band)
    step, step_plot = _step_block(rm, K, on_T=False)
    disc = _discrete_block(models, labels, K, eye, False, regions, spec.sample_time_s,
                           spec.delay_samples)
    open_poles = np.linalg.eigvals(rm.A)
    from ..tuning import pole_damping

    closed = {"poles": summ["poles"], "zeta": summ["min_damping"],
              "pole_damping_min": summ["min_damping"],
              "settling_time_s": summ["settling_time_s"], "max_pole_hz": summ["max_natural_hz"],
              "step_overshoot": step["differential"]["overshoot"],
              "step_settling_time_s": step["differential"]["settling_time_s"], "step": step,
              "peak_hz": pk["closed"][0], "peak_gain": pk["closed"][1],
              "attenuation_db": 20 * math.log10(pk["open"][1] / pk["closed"][1])}
    sig_o = float(-np.max(open_poles.real))
    open_loop = {"poles": _poles(open_poles),
                 "zeta": float(min(pole_damping(complex(s)) for s in open_poles)),
                 "settling_time_s": 4.0 / sig_o, "peak_hz": pk["open"][0],
                 "peak_gain": pk["open"][1], "peak_band_hz": list(band)}
    gain = {"f": None, "feasible_interval": None, "K": K, "K_units": _k_units(rm),
            "states": list(rm.states), "inputs": list(rm.inputs),
            "gain_bound": res.gain_bound, "gain_norm": res.gain_norm,
            "gain_norm_definition": "||K W||_2, W = diag(1/w_i for twists, 1 for rates): "
                                    "every entry in N m s/rad",
            "objective": "min-gain (bound on the gain norm)"}
    requirements = {**req.to_dict(), "regions": [r.to_dict() for r in regions],
                    "table": _requirement_table(
                        req, min(r["min_damping"] for r in vertex_rows),
                        min(r["min_damping"] for r in vertex_rows),
                        min(4.0 / r["settling_time_s"] for r in vertex_rows),
                        max(r["max_natural_hz"] for r in vertex_rows) * 2 * math.pi, None)}
    if not lmi.requirement_regions:
        requirements["table"]["note"] = "requirement_regions = false: only [[lmi.regions]] apply"
    robust = _robust_grid(problem, spec, make_model, K, False, eye, regions)
    loci, loci_plot = _loci(problem, spec, f=0.0, K=K)
    plot = {"bode": bode, "step": step_plot, "requirements": req, "regions": regions,
            "lmi_poles": [(lb, p) for lb, p in zip(labels, res.poles, strict=True)],
            "open_poles": open_poles, "loci": loci_plot, "model": rm.name}
    stats = {"lmi": res.stats, "tuning_s": t1 - t0, "wall_time_s": time.perf_counter() - t0}
    lmi_block = {**res.to_dict(), "model": rm.name, "inputs": lmi.inputs,
                 "tighten": lmi.tighten, "relative_states": list(rm.states),
                 "rigid_body_handling": (
                     "design on the twists and twist rates z = P x; the rigid motions (vehicle "
                     "rolling; on the chain also the engine/carrier turning against the ring "
                     "with both motors torque-controlled, and the crank angle) span ker P, "
                     "which the dynamics leave invariant, so they are neither fed back nor "
                     "moved")}
    core = dict(gain=gain, closed=closed, disc=disc, met=met, req=req, regions=regions,
                lmi=res, model=rm, labels=labels)
    gains = _gains_lmi(problem, spec, verts, core)
    return TuningResult(problem=problem, status="solved", method="lmi", gain=gain,
                        open_loop=open_loop, closed_loop=closed, requirements=requirements,
                        requirements_met=bool(met), discrete=disc, vertices=vertex_rows,
                        robust=robust, chain_check=None, lmi=lmi_block, loci=loci,
                        gains=gains, plot=plot, stats=stats)


def _k_units(rm: Any) -> list[list[str]]:
    return [[f"{iu}/({su})".replace("N m/(rad/s)", "N m s/rad").replace("N m/(rad)", "N m/rad")
             for su in rm.state_units] for iu in rm.input_units]


# ---------------------------------------------------------------------------------------------
# gains.json

_SIGNALS = {
    "w_rel": ("rad/s", "theta_d_dot - theta_b_dot: the differential's speed minus the body's "
                       "(wheels' rolling speed, theta_b = x / r_w), at the differential",
              "positive when the differential turns faster than the body (drive twist "
              "increasing)"),
    "phi_b": ("rad", "theta_d - theta_b: twist of the half-shafts and tyres in series, at the "
                     "differential", "positive in drive"),
    "phi_Dp": ("rad", "theta_e - theta_pc: torsional damper twist, engine side minus carrier",
               "positive when the engine leads the carrier"),
    "phi_Ds": ("rad", "theta_r / eta - theta_w: half-shaft twist, differential minus wheels",
               "positive in drive"),
    "phi_Ti": ("rad", "theta_w - theta_b: tyre twist, wheel minus body", "positive in drive"),
    "dphi_Dp": ("rad/s", "d/dt phi_Dp = w_e - w_pc", "positive when the engine turns faster"),
    "dphi_Ds": ("rad/s", "d/dt phi_Ds = w_r / eta - w_w", "positive when the differential "
                                                          "turns faster than the wheels"),
    "dphi_Ti": ("rad/s", "d/dt phi_Ti = w_w - w_b", "positive when the wheels turn faster "
                                                    "than the body"),
    "T_fb": ("N m", "torque added to the torque demand at the differential (T' = T + T_fb; "
                    "T_fb = -dT of Eqs. 31-32)", "positive drives the vehicle forward"),
    "T_MG1": ("N m", "torque correction added to MG1's reference, on the small sun S1",
              "positive in MG1's positive rotation sense (Eq. 14)"),
    "T_MG2": ("N m", "torque correction added to MG2's reference, on the large sun S2",
              "positive in MG2's positive rotation sense (Eq. 14)"),
}


def _signal(name: str) -> Any:
    from ..gains import Signal

    units, definition, sign = _SIGNALS[name]
    return Signal(name=name, units=units, definition=definition, sign=sign)


def _discrete_controller(K: np.ndarray, Ts: float, delay: int) -> Any:
    """``u[k] = K y[k - delay]`` as a state-space difference equation (a delay line)."""
    from ..gains import Discrete, StateSpace, TransferFunction

    p_out, p_in = K.shape
    n = p_in * delay
    A = np.zeros((n, n))
    for j in range(1, delay):
        A[p_in * j:p_in * (j + 1), p_in * (j - 1):p_in * j] = np.eye(p_in)
    B = np.zeros((n, p_in))
    C = np.zeros((p_out, n))
    if delay == 0:
        D = K.copy()
    else:
        B[:p_in, :] = np.eye(p_in)
        C[:, p_in * (delay - 1):] = K
        D = np.zeros((p_out, p_in))

    def mat(M: np.ndarray) -> tuple[tuple[float, ...], ...]:
        return tuple(tuple(float(x) for x in row) for row in M)

    tf = None
    if (p_in, p_out) == (1, 1):
        tf = TransferFunction(num=tuple([0.0] * delay + [float(K[0, 0])]), den=(1.0,))
    lag = f"y[k-{delay}]" if delay else "y[k]"
    if (p_in, p_out) == (1, 1):
        eq = f"u[k] = {float(K[0, 0])!r} * {lag}"  # float: a numpy scalar's repr is np.float64(...)
    else:
        eq = (f"u[k] = gain @ {lag}"
              " (state space: u[k] = C x[k] + D y[k]; x[k+1] = A x[k] + B y[k])")
    return Discrete(
        sample_time_s=float(Ts), delay_samples=int(delay),
        method=(f"static gain sampled every {Ts:g} s; the output computed from the measurement "
                f"of sample k is applied at sample k+{delay} and held (zero-order hold)"),
        state_space=StateSpace(A=mat(A), B=mat(B), C=mat(C), D=mat(D),
                               x0=tuple([0.0] * n)),
        transfer_function=tf, difference_equation=eq)


def _actuation(v: VehicleParams, location: str, n_out: int) -> Any:
    from ..gains import Actuation, RippleSplit
    from ..lmi import ripple_coefficients
    from ..models.gearset import ring_torque_split

    g = v.gear_set
    s1, s2 = (float(x) for x in ring_torque_split()(g.i01, g.i02))
    k1, k2 = ripple_coefficients(g.i01, g.i02)
    if location == "differential":
        to_motors = ((s1 / g.eta,) * n_out, (s2 / g.eta,) * n_out)
    else:
        to_motors = tuple(tuple(1.0 if i == j else 0.0 for j in range(n_out)) for i in range(2))
    return Actuation(
        output_location=location, motors=("MG1", "MG2"), to_motors=to_motors,
        eta=float(g.eta), ring_factor=1.0 / float(g.eta),
        motor_split_per_ring_torque=(s1, s2), i01=float(g.i01), i02=float(g.i02),
        motor_torque_limits_nm=(float(v.mg1.peak_torque_nm), float(v.mg2.peak_torque_nm)),
        ripple_compensation=RippleSplit(
            k1=k1, k2=k2, law="dT_MG1 = k1 dT_E, dT_MG2 = k2 dT_E cancel an engine torque "
                             "ripple dT_E at the carrier (Eqs. 19-20, k1 = i02/(i01 - i02))"))


_TM_UNITS = {"J_d": "kg m^2", "J_b": "kg m^2", "k_b": "N m/rad", "c_b": "N m s/rad"}


def _model_info(problem: Problem, name: str, params: dict[str, float],
                vertices: list[tuple[str, dict[str, float]]]) -> Any:
    from ..gains import ModelInfo, Vertex, parameters_digest
    from ..rootlocus import parameter_units

    units = {k: _TM_UNITS.get(k) or parameter_units(k) for k in params}
    return ModelInfo(name=name, vehicle=problem.vehicle.name,
                     vehicle_digest=problem.vehicle.digest(), parameters=params,
                     parameter_units=units, parameters_digest=parameters_digest(params),
                     vertices=tuple(Vertex(label=lb, parameters=p) for lb, p in vertices))


def _requirements_info(req: Requirements, regions: tuple[RegionSpec, ...]) -> Any:
    from ..gains import RequirementsInfo

    return RequirementsInfo(max_overshoot=req.max_overshoot,
                            max_settling_time_s=req.max_settling_time_s,
                            min_damping=req.min_damping, max_natural_hz=req.max_natural_hz,
                            max_gain=req.max_gain, regions=tuple(regions))


def _header(problem: Problem, spec: TuningSpec, extra: tuple[str, ...]) -> dict[str, Any]:
    from .. import __version__
    from ..gains import SCHEMA_VERSION, Generator, ProblemInfo, utc_now, versions

    return dict(schema_version=SCHEMA_VERSION, format="hevopt-gains", created_utc=utc_now(),
                generator=Generator(name="hevopt", version=__version__,
                                    versions=versions(*extra)),
                problem=ProblemInfo(name=problem.name, file=problem.file.name,
                                    kind="gain-tuning", method=spec.method,
                                    objective=spec.objective))


def _jsonable(x: Any) -> Any:
    from ..results import to_jsonable

    return to_jsonable(x)


def _achieved_common(core: dict[str, Any]) -> dict[str, Any]:
    """The ``achieved`` entries every gains file has (see the schema)."""
    closed, disc = core["closed"], core["disc"]
    return {
        "requirements_met": bool(core["met"]),
        "poles": closed["poles"], "min_damping": closed["pole_damping_min"],
        "settling_time_s": closed["settling_time_s"],
        "discrete_requirements_met": bool(disc["requirements_met"]),
        "discrete_poles_z": _jsonable(disc["poles_z"]),
        "discrete_poles_s": _jsonable(disc["poles_s"]),
    }


def _gains_scalar(problem: Problem, spec: TuningSpec, tms: list[tuple[str, TwoMassParams]],
                  core: dict[str, Any], pole_damping: Any) -> Any:
    from ..gains import Controller, Gains

    f = float(core["gain"]["f"])
    closed = core["closed"]
    ctl = Controller(
        type="relative-speed-feedback",
        law="T_fb = -f (theta_d_dot - theta_b_dot): Eq. (31) dT = f (w_d - w_b) subtracted "
            "from the torque at the differential, Eq. (32) T' = T - dT",
        inputs=(_signal("w_rel"),), outputs=(_signal("T_fb"),),
        gain=((-f,),), gain_units=(("N m s/rad",),), f=f)
    nominal = {k: float(v) for k, v in dataclasses.asdict(spec.two_mass).items()}
    verts = ([(lb, {k: float(x) for k, x in dataclasses.asdict(t).items()}) for lb, t in tms[1:]]
             if spec.robust is not None else [])
    achieved = {
        **_achieved_common(core),
        "zeta": closed["zeta"], "feasible_interval": core["gain"]["feasible_interval"],
        "step_overshoot": closed["step_overshoot"],
        "step_settling_time_s": closed["step_settling_time_s"],
        "attenuation_db": closed["attenuation_db"], "peak_hz": closed["peak_hz"],
    }
    return Gains(**_header(problem, spec, ()),
                 model=_model_info(problem, "two-mass", nominal, verts), controller=ctl,
                 actuation=_actuation(problem.vehicle, "differential", 1),
                 discrete=_discrete_controller(np.array([[-f]]), spec.sample_time_s,
                                               spec.delay_samples),
                 requirements=_requirements_info(spec.requirements, core["regions"]),
                 achieved=_jsonable(achieved))


def _gains_lmi(problem: Problem, spec: TuningSpec,
               verts: list[tuple[str, VehicleParams, dict[str, float]]],
               core: dict[str, Any]) -> Any:
    from ..gains import Controller, Gains
    from ..models.driveline import CHAIN_PARAMS, chain_param_vector

    rm, res = core["model"], core["lmi"]
    K = res.K
    closed = core["closed"]
    chain = rm.name == "torsional-chain"
    ctl = Controller(
        type="state-feedback",
        law=("u = K z on the relative states z = [" + ", ".join(rm.states) + "] (regional "
             "pole placement by LMIs; rigid-body motions are not fed back)"),
        inputs=tuple(_signal(s) for s in rm.states),
        outputs=tuple(_signal(s) for s in rm.inputs),
        gain=tuple(tuple(float(x) for x in row) for row in K),
        gain_units=tuple(tuple(u) for u in _k_units(rm)), f=None)

    def params_of(v: VehicleParams, sc: dict[str, float]) -> dict[str, float]:
        if chain:
            return {k: float(x) for k, x in zip(CHAIN_PARAMS, chain_param_vector(v),
                                                strict=True)}
        return {k: float(x) for k, x in dataclasses.asdict(spec.two_mass_of(v, sc)).items()}

    nominal = (params_of(problem.vehicle, {}) if chain else
               {k: float(x) for k, x in dataclasses.asdict(spec.two_mass).items()})
    vlist = ([(lb, params_of(v, sc)) for lb, v, sc in verts if lb != "nominal"]
             if spec.robust is not None else [])
    achieved = {
        **_achieved_common(core),
        "gain_bound": res.gain_bound, "gain_norm": res.gain_norm,
        "vertices": len(core["labels"]),
        "step_overshoot": closed["step_overshoot"],
        "step_settling_time_s": closed["step_settling_time_s"],
        "attenuation_db": closed["attenuation_db"],
    }
    location = "motors" if rm.inputs == ("T_MG1", "T_MG2") else "differential"
    return Gains(**_header(problem, spec, ("cvxpy", "clarabel")),
                 model=_model_info(problem, rm.name, nominal, vlist), controller=ctl,
                 actuation=_actuation(problem.vehicle, location, K.shape[0]),
                 discrete=_discrete_controller(K, spec.sample_time_s, spec.delay_samples),
                 requirements=_requirements_info(spec.requirements, core["regions"]),
                 achieved=_jsonable(achieved))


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
    lines = [f"{result.problem.name}: gain-tuning ({result.method}), {result.status}; "
             f"requirements {'met' if result.requirements_met else 'NOT met'}"]
    if result.method == "root-locus" and g["objective"] == "fixed":
        iv = g["feasible_interval"]
        where = (f"feasible f in [{iv[0]:.6g}, {iv[1]:.6g}]" if iv is not None
                 else f"no feasible f: {g['infeasible_reason']}")
        lines.append(f"  f = {g['f']:.6g} N m s/rad (fixed, evaluated); {where}")
    elif result.method == "root-locus":
        lo, hi = g["feasible_interval"]
        lines.append(f"  f = {g['f']:.6g} N m s/rad ({g['objective']}); feasible f in "
                     f"[{lo:.6g}, {hi:.6g}] ({g['binding']['lower']} .. {g['binding']['upper']})")
        lines.append(f"  optimisation vs exact: {g['agreement_rel']:.2g} relative "
                     f"(IPOPT {g['nlp']['status']}, {g['nlp']['iterations']} iterations)")
    else:
        lines.append(f"  state feedback K on [{', '.join(g['states'])}] -> "
                     f"[{', '.join(g['inputs'])}]; ||K W|| = {g['gain_norm']:.6g} "
                     f"(bound {g['gain_bound']:.6g}) N m s/rad over "
                     f"{len(result.vertices)} vertex/vertices")
    ps = ", ".join(f"{p[0]:.4g}{p[1]:+.4g}j" for p in cl["poles"])
    ts = cl["settling_time_s"]
    lines.append(f"  closed-loop poles {ps}; zeta {cl['zeta']:.4g}, settling "
                 f"{ts:.4g} s" if ts is not None else f"  closed-loop poles {ps}")
    sts = cl["step_settling_time_s"]
    lines.append(f"  step of G_a: overshoot {cl['step_overshoot']:.4g} (past the final value, "
                 f"of the swing), settling {sts:.4g} s" if sts is not None else
                 "  step of G_a: not settled in the simulated horizon")
    where = f"{cl['peak_hz']:.4g} Hz" if cl["peak_hz"] is not None else "none left"
    op = f"{ol['peak_hz']:.4g} Hz" if ol["peak_hz"] is not None else "none"
    lines.append(f"  peak open {op} -> closed {where}; attenuation "
                 f"{cl['attenuation_db']:.2f} dB")
    d = result.discrete
    dz = ", ".join(f"{p[0]:.5g}{p[1]:+.5g}j" for p in d["poles_z"])
    lines.append(f"  at Ts = {d['sample_time_s']:g} s with {d['delay_samples']} sample(s) delay: "
                 f"z = {dz}; requirements {'still met' if d['requirements_met'] else 'NOT met'}")
    if result.robust is not None:
        lines.append(f"  robust: {len(result.vertices)} vertices; grid check "
                     f"({result.robust['grid_points']} points) "
                     f"{'met' if result.robust['grid_requirements_met'] else 'NOT met'}")
    if result.chain_check is not None:
        cc = result.chain_check
        sm = cc["shuffle_mode"]
        lines.append(f"  on the torsional chain: shuffle-mode damping {sm['min_damping']:.3g}, "
                     f"settling {sm['settling_time_s']:.3g} s (regions "
                     f"{'met' if sm['requirements_met'] else 'not met'}); all chain modes "
                     f"{'met' if cc['requirements_met'] else 'not met'} (min damping "
                     f"{cc['min_damping']:.3g})")
    return "\n".join(lines)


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
