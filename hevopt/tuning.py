"""The relative-speed feedback gain f against s-plane regions (Sec. 4.3.3), and discrete time.

The closed loop of Eqs. (31)-(35) has the characteristic polynomial ``s (s^2 + a1(f) s + a0)``;
its quadratic factor is the elastic mode (the root ``s = 0`` is the vehicle's own rolling motion
and is left out). Both coefficients come from the CasADi model
(:func:`~hevopt.models.driveline.two_mass_char_poly`), and :func:`elastic_poly` checks the
structure that the exact analysis relies on: ``a1`` affine in f, ``a0`` independent of f
(``a1 = c_b (1/J_d + 1/J_b) + f/J_d``, ``a0 = k_b (1/J_d + 1/J_b)``).

Requirements map to regions for both elastic poles:

* overshoot ``Mp``: the sector ``zeta >= -ln Mp / sqrt(pi^2 + ln^2 Mp)``; for the quadratic
  ``a1 >= 2 zeta sqrt(a0)`` (real poles of an overdamped mode lie in every sector);
* settling time ``t_s`` (2 %): ``Re s <= -sigma``, ``sigma = 4 / t_s``, for *both* poles, i.e. the
  shifted polynomial ``p(s - sigma)`` is Hurwitz: ``a1 >= 2 sigma`` and
  ``sigma^2 - a1 sigma + a0 >= 0``. The second bounds f from above (the slow pole of an
  overdamped mode creeps back to s = 0); together they need ``sigma <= sqrt(a0)``, so the fastest
  settling time relative-speed feedback allows is ``4 / sqrt(a0)``, at critical damping;
* ``min_damping``: as the sector; ``max_natural_hz``: the disk ``|s| <= 2 pi max_natural_hz``
  (``a0 <= r^2`` and ``r^2 - a1 r + a0 >= 0``); ``max_gain``: ``f <= max_gain``; always f >= 0.

Two independent solutions are computed and must agree to 1e-6 relative:

* :func:`feasible_interval` and :func:`exact_optimum`: the exact one-dimensional analysis of the
  root locus (closed-form interval ends; for ``max-margin`` and ``min-peak`` a bracketing search
  on closed-form or exactly evaluated functions);
* :func:`nlp_optimum`: an optimisation over the symbolic CasADi model with IPOPT, the region
  conditions as smooth constraints, polished by a CasADi Newton rootfinder on the active
  region-boundary conditions.

A robust design passes several vertices (parameter sets); every condition must hold at each.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cache, lru_cache
from typing import Any

import casadi as ca
import numpy as np

from .analysis import golden_max as _golden_max
from .errors import NoSolutionError
from .gains import RegionSpec
from .models.driveline import two_mass_char_poly, two_mass_freq, two_mass_param_vector
from .params import TwoMassParams

__all__ = [
    "OBJECTIVES",
    "Bound",
    "DiscreteCheck",
    "ElasticPoly",
    "FeasibleInterval",
    "GainTuning",
    "NlpSolution",
    "Requirements",
    "StepMetrics",
    "damping_to_overshoot",
    "delayed_feedback_loop",
    "discrete_check",
    "elastic_poly",
    "exact_optimum",
    "expm",
    "feasible_interval",
    "margin",
    "nlp_optimum",
    "overshoot_to_damping",
    "peak_gain",
    "pole_damping",
    "region_violation",
    "regions_met",
    "step_metrics",
    "tune_gain",
    "frequency_response",
    "model_step",
    "response_peak",
    "speed_response",
    "zoh",
]

OBJECTIVES = ("min-gain", "max-margin", "min-peak")
TWO_PI = 2.0 * math.pi
AGREEMENT_RTOL = 1e-6
"""Relative agreement required between the optimisation and the exact analysis."""

Vertices = Sequence[tuple[str, TwoMassParams]]


# ---------------------------------------------------------------------------------------------
# requirements

def overshoot_to_damping(mp: float) -> float:
    """Damping ratio of a second-order pair with step overshoot ``mp`` (a fraction in (0, 1))."""
    lm = math.log(mp)
    return -lm / math.sqrt(math.pi**2 + lm**2)


def damping_to_overshoot(zeta: float) -> float:
    """Step overshoot of a second-order pair of damping ratio ``zeta`` (0 when ``zeta >= 1``)."""
    if zeta >= 1.0:
        return 0.0
    return math.exp(-math.pi * zeta / math.sqrt(1.0 - zeta * zeta))


@dataclass(frozen=True)
class Requirements:
    """Transient requirements on the elastic mode (Sec. 4.3.3).

    Attributes
    ----------
    max_overshoot
        Step overshoot as a fraction (0.05 = 5 %), mapped to a damping sector.
    max_settling_time_s
        2 % settling time (s), mapped to ``Re s <= -4 / t_s`` for every elastic pole.
    min_damping
        Optional lower bound on the damping ratio.
    max_natural_hz
        Optional bound on every elastic pole's natural frequency ``|s| / 2 pi`` (Hz): a disk.
    max_gain
        Optional upper bound on f (N m s/rad).
    """

    max_overshoot: float
    max_settling_time_s: float
    min_damping: float | None = None
    max_natural_hz: float | None = None
    max_gain: float | None = None

    @property
    def zeta_overshoot(self) -> float:
        return overshoot_to_damping(self.max_overshoot)

    @property
    def zeta_min(self) -> float:
        """The damping the sector demands: the larger of overshoot's and ``min_damping``."""
        return max(self.zeta_overshoot, self.min_damping or 0.0)

    @property
    def sigma_min(self) -> float:
        """Decay rate every elastic pole must reach (1/s): 4 / t_s."""
        return 4.0 / self.max_settling_time_s

    @property
    def radius_max(self) -> float | None:
        """Largest |s| (rad/s) or None."""
        return None if self.max_natural_hz is None else TWO_PI * self.max_natural_hz

    def regions(self) -> tuple[RegionSpec, ...]:
        """The s-plane regions (half-plane, sector, optional disk) for every elastic pole."""
        out = [RegionSpec("half-plane", max_real_part=-self.sigma_min),
               RegionSpec("sector", min_damping=self.zeta_min)]
        if self.radius_max is not None:
            out.append(RegionSpec("disk", center=0.0, radius=self.radius_max))
        return tuple(out)

    def tightened(self, t: float) -> Requirements:
        """Every requirement made stricter by a relative margin ``t >= 0`` (see :func:`margin`).

        The damping demand becomes ``zeta_min (1 + t)`` (it may exceed 1: then it is a bound on
        ``a1 / (2 sqrt(a0))``), the decay rate ``sigma (1 + t)``, the disk radius and the gain
        bound ``1 / (1 + t)`` of theirs.
        """
        if t < 0:
            raise ValueError("a tightening margin t >= 0 is expected")
        k = 1.0 + t
        return Requirements(
            max_overshoot=self.max_overshoot,
            max_settling_time_s=self.max_settling_time_s / k,
            min_damping=self.zeta_min * k,
            max_natural_hz=None if self.max_natural_hz is None else self.max_natural_hz / k,
            max_gain=None if self.max_gain is None else self.max_gain / k)

    def to_dict(self) -> dict[str, Any]:
        return {"max_overshoot": self.max_overshoot,
                "max_settling_time_s": self.max_settling_time_s,
                "min_damping": self.min_damping, "max_natural_hz": self.max_natural_hz,
                "max_gain": self.max_gain, "zeta_min": self.zeta_min,
                "sigma_min": self.sigma_min, "radius_max": self.radius_max}


def _zeta_req(req: Requirements) -> float:
    return req.zeta_min


# ---------------------------------------------------------------------------------------------
# the elastic polynomial, from the CasADi model

@cache
def _elastic_function() -> ca.Function:
    p = ca.SX.sym("p", 4)
    f = ca.SX.sym("f")
    c = two_mass_char_poly()(p, f)
    a1, a0 = c[1], c[2]
    return ca.Function(
        "elastic_poly", [p, f],
        [c[0], a1, a0, c[3], ca.jacobian(a1, f), ca.jacobian(a0, f),
         ca.jacobian(ca.jacobian(a1, f), f)],
        ["p", "f"], ["lead", "a1", "a0", "const", "da1", "da0", "d2a1"])


@dataclass(frozen=True)
class ElasticPoly:
    """``s^2 + a1(f) s + a0`` with ``a1(f) = a1_0 + a1_slope f`` (from the CasADi model).

    Attributes
    ----------
    a1_0
        ``a1`` at f = 0 (1/s).
    a1_slope
        ``da1/df`` (1/(kg m^2)); 1/J_d for the two-mass model.
    a0
        ``a0`` (1/s^2), independent of f: the undamped mode squared.
    """

    a1_0: float
    a1_slope: float
    a0: float

    @property
    def wn(self) -> float:
        """Undamped natural frequency of the elastic mode (rad/s)."""
        return math.sqrt(self.a0)

    def a1(self, f: float) -> float:
        return self.a1_0 + self.a1_slope * f

    def f_of(self, a1: float) -> float:
        """The gain that gives ``a1``."""
        return (a1 - self.a1_0) / self.a1_slope

    def zeta(self, f: float) -> float:
        """Damping ratio of the mode, ``a1 / (2 sqrt(a0))`` (> 1 when overdamped)."""
        return self.a1(f) / (2.0 * self.wn)

    def poles(self, f: float) -> np.ndarray:
        """The two elastic poles (complex array; slow pole first when real)."""
        a1 = self.a1(f)
        disc = 0.25 * a1 * a1 - self.a0
        if disc < 0:
            im = math.sqrt(-disc)
            return np.array([complex(-a1 / 2, im), complex(-a1 / 2, -im)])
        q = -(0.5 * a1 + math.copysign(math.sqrt(disc), a1))  # the larger root in modulus
        other = self.a0 / q if q != 0 else 0.0
        return np.array([complex(other), complex(q)])

    def sigma_slow(self, f: float) -> float:
        """Decay rate of the slowest elastic pole (1/s)."""
        return float(-np.max(self.poles(f).real))

    def modulus_max(self, f: float) -> float:
        """Largest |s| of the elastic poles (rad/s)."""
        return float(np.max(np.abs(self.poles(f))))


def elastic_poly(tm: TwoMassParams) -> ElasticPoly:
    """The elastic factor of the closed-loop characteristic polynomial, from CasADi.

    Checks what the exact analysis relies on, numerically on the symbolic derivatives: the
    rigid-body coefficient vanishes, ``a1`` is affine in f and ``a0`` does not depend on f.

    Raises
    ------
    RuntimeError
        When the model no longer has that structure.
    """
    fn = _elastic_function()
    p = two_mass_param_vector(tm)
    out = [float(v) for v in fn(p, 0.0)]
    c0, a1_0, a0, c3, da1, da0, d2a1 = out
    probe = [float(v) for v in fn(p, 1e3 / max(da1, 1e-300))]
    scale = abs(a0)
    ok = (c0 == 1.0 and abs(c3) <= 1e-9 * scale * abs(a1_0 + 1.0)
          and abs(da0) <= 1e-9 * scale and abs(d2a1) <= 1e-12 * abs(da1)
          and abs(probe[2] - a0) <= 1e-9 * scale
          and abs(probe[1] - (a1_0 + da1 * 1e3 / da1)) <= 1e-9 * abs(probe[1]))
    if not ok or da1 <= 0 or a0 <= 0:
        raise RuntimeError("the two-mass characteristic polynomial is no longer "
                           "s (s^2 + a1(f) s + a0) with a1 affine in f and a0 constant")
    return ElasticPoly(a1_0=a1_0, a1_slope=da1, a0=a0)


# ---------------------------------------------------------------------------------------------
# pole regions and metrics

def pole_damping(s: complex) -> float:
    """Damping ratio ``-Re s / |s|`` of one pole (1 for s = 0 by convention)."""
    m = abs(s)
    return 1.0 if m == 0 else -s.real / m


def region_violation(s: complex, region: RegionSpec) -> float:
    """How far a pole lies outside a region (rad/s; <= 0 inside)."""
    if region.type == "half-plane":
        return s.real - float(region.max_real_part)  # type: ignore[arg-type]
    if region.type == "sector":
        zeta = float(region.min_damping)  # type: ignore[arg-type]
        theta = math.acos(min(max(zeta, 0.0), 1.0))
        # distance-like: Re s sin(theta) + |Im s| cos(theta) <= 0 inside the sector
        return s.real * math.sin(theta) + abs(s.imag) * math.cos(theta)
    if region.type == "disk":
        return abs(s - float(region.center)) - float(region.radius)  # type: ignore[arg-type]
    raise ValueError(f"unknown region type {region.type!r}")


def regions_met(poles: Sequence[complex], regions: Sequence[RegionSpec], rtol: float = 0.0
                ) -> bool:
    """True when every pole lies in every region (with a relative slack ``rtol`` of |s|)."""
    return all(region_violation(complex(s), r) <= rtol * max(abs(s), 1.0)
               for s in poles for r in regions)


# ---------------------------------------------------------------------------------------------
# exact one-dimensional analysis

@dataclass(frozen=True)
class Bound:
    """One requirement's bound on f at one vertex."""

    requirement: str
    side: str
    f: float
    vertex: str


@dataclass(frozen=True)
class FeasibleInterval:
    """The gains f (N m s/rad) that meet every requirement at every vertex.

    ``lower`` and ``upper`` name the requirements (and vertices) that bind at the ends.
    """

    f_min: float
    f_max: float
    lower: Bound
    upper: Bound
    bounds: tuple[Bound, ...]

    def as_list(self) -> list[float]:
        return [self.f_min, self.f_max]


def _fmt_vertex(label: str) -> str:
    return "" if label in ("", "nominal") else f" at vertex '{label}'"


def _bounds(label: str, ep: ElasticPoly, req: Requirements) -> list[Bound]:
    """Closed-form bounds on f of each requirement for one vertex (raises if one is empty)."""
    out = [Bound("f >= 0 (passive feedback)", "lower", 0.0, label)]
    a0, wn = ep.a0, ep.wn
    zeta = _zeta_req(req)
    if zeta > 0:
        name = ("min_damping" if req.min_damping is not None
                and req.min_damping >= req.zeta_overshoot else "max_overshoot")
        out.append(Bound(name, "lower", ep.f_of(2.0 * zeta * wn), label))
    sigma = req.sigma_min
    if sigma > wn * (1 + 1e-15):
        f_crit = ep.f_of(2.0 * wn)
        raise NoSolutionError(
            f"requirement max_settling_time_s = {req.max_settling_time_s:.6g} s cannot be met"
            f"{_fmt_vertex(label)}: relative-speed feedback cannot move the slower elastic pole "
            f"left of -sqrt(a0) = {-wn:.6g} 1/s; the fastest settling time it allows is "
            f"4/sqrt(a0) = {4.0 / wn:.6g} s, at critical damping (f = {f_crit:.6g} N m s/rad)")
    out.append(Bound("max_settling_time_s", "lower", ep.f_of(2.0 * sigma), label))
    out.append(Bound("max_settling_time_s", "upper", ep.f_of(sigma + a0 / sigma), label))
    r = req.radius_max
    if r is not None:
        if a0 > r * r * (1 + 1e-15):
            raise NoSolutionError(
                f"requirement max_natural_hz = {req.max_natural_hz:.6g} Hz cannot be met"
                f"{_fmt_vertex(label)}: the elastic mode's natural frequency "
                f"sqrt(a0)/2pi = {wn / TWO_PI:.6g} Hz does not depend on f and an overdamped "
                f"mode only spreads its poles wider; the smallest reachable is "
                f"{wn / TWO_PI:.6g} Hz")
        out.append(Bound("max_natural_hz", "upper", ep.f_of(r + a0 / r), label))
    if req.max_gain is not None:
        out.append(Bound("max_gain", "upper", req.max_gain, label))
    return out


def _metric_at(req: Requirements, name: str, eps: Sequence[ElasticPoly], f: float) -> str:
    """The best value of requirement ``name`` reachable at gain f (worst vertex), in words."""
    if name == "max_overshoot":
        z = min(ep.zeta(f) for ep in eps)
        return f"overshoot {damping_to_overshoot(z):.4g} (zeta {z:.4g})"
    if name == "min_damping":
        return f"damping ratio {min(ep.zeta(f) for ep in eps):.4g}"
    if name == "max_settling_time_s":
        s = min(ep.sigma_slow(f) for ep in eps)
        return f"settling time {4.0 / s:.4g} s" if s > 0 else "no settling (unstable)"
    if name == "max_natural_hz":
        return f"natural frequency {max(ep.modulus_max(f) for ep in eps) / TWO_PI:.4g} Hz"
    if name == "max_gain":
        return f"gain {f:.6g} N m s/rad"
    return f"f = {f:.6g}"


def feasible_interval(vertices: Vertices, req: Requirements) -> FeasibleInterval:
    """Exact feasible interval of f from the closed-form region conditions.

    Raises
    ------
    NoSolutionError
        Naming the requirement that cannot be met and the best reachable value.
    """
    eps = [elastic_poly(tm) for _, tm in vertices]
    bounds: list[Bound] = []
    for (label, _), ep in zip(vertices, eps, strict=True):
        bounds.extend(_bounds(label, ep, req))
    lower = max((b for b in bounds if b.side == "lower"), key=lambda b: b.f)
    upper = min((b for b in bounds if b.side == "upper"), key=lambda b: b.f)
    if lower.f > upper.f:
        f_cap = max(upper.f, 0.0)
        best = _metric_at(req, lower.requirement, eps, f_cap)
        raise NoSolutionError(
            f"requirement {lower.requirement} cannot be met together with "
            f"{upper.requirement}: {lower.requirement} needs f >= {lower.f:.6g} N m s/rad"
            f"{_fmt_vertex(lower.vertex)} but {upper.requirement} allows f <= "
            f"{upper.f:.6g}{_fmt_vertex(upper.vertex)}; the best reachable within "
            f"{upper.requirement} is {best} at f = {f_cap:.6g} N m s/rad")
    return FeasibleInterval(f_min=lower.f, f_max=upper.f, lower=lower, upper=upper,
                            bounds=tuple(bounds))


def margin(eps: Sequence[ElasticPoly], req: Requirements, f: float) -> float:
    """Smallest relative margin over the requirements and vertices at gain f.

    Each margin is achieved/required - 1 for a lower bound (decay rate ``sigma_slow / sigma``,
    damping ``zeta / zeta_min``) and required/achieved - 1 for an upper bound (largest |s|,
    gain). ``margin >= 0`` exactly on the feasible interval; ``max-margin`` maximises it.
    """
    zeta = _zeta_req(req)
    vals = []
    for ep in eps:
        if zeta > 0:
            vals.append(ep.zeta(f) / zeta - 1.0)
        vals.append(ep.sigma_slow(f) / req.sigma_min - 1.0)
        if req.radius_max is not None:
            vals.append(req.radius_max / ep.modulus_max(f) - 1.0)
    if req.max_gain is not None:
        vals.append(req.max_gain / f - 1.0 if f > 0 else math.inf)
    return min(vals)


def peak_gain(vertices: Vertices, f: float) -> float:
    """Worst-vertex closed-loop resonance peak max |G(jw)| ((rad/s)/(N m)) in each vertex's
    open-loop peak band (see :func:`hevopt.analysis.peak_band`)."""
    from .analysis import peak_band, resonance_peak

    return max(resonance_peak(tm, f, band_hz=peak_band(tm)).gain for _, tm in vertices)


_TIGHTEN_SLACK = 1e-9


def exact_optimum(vertices: Vertices, req: Requirements, objective: str,
                  interval: FeasibleInterval | None = None) -> tuple[float, float | None]:
    """The optimal f by the exact one-dimensional analysis; returns ``(f, margin or None)``.

    ``min-gain``: the interval's lower end. ``max-margin``: golden-section search of the
    quasi-concave closed-form :func:`margin`, then the smallest f reaching the best margin
    (a tie-break when the best margin is a plateau). ``min-peak``: golden-section search of the
    exactly evaluated resonance peak over the interval.
    """
    iv = interval if interval is not None else feasible_interval(vertices, req)
    if objective == "min-gain":
        return iv.f_min, None
    if objective == "max-margin":
        eps = [elastic_poly(tm) for _, tm in vertices]
        _, t_best = _golden_max(lambda f: margin(eps, req, f), iv.f_min, iv.f_max)
        t_use = t_best - _TIGHTEN_SLACK * max(1.0, abs(t_best))
        tight = feasible_interval(vertices, req.tightened(t_use))
        return tight.f_min, t_best
    if objective == "min-peak":
        f_best, _ = _golden_max(lambda f: -peak_gain(vertices, f), iv.f_min, iv.f_max,
                                iters=120, rtol=1e-12)
        return f_best, None
    raise ValueError(f"unknown objective {objective!r}")


# ---------------------------------------------------------------------------------------------
# optimisation over the CasADi model

@dataclass(frozen=True)
class NlpSolution:
    """IPOPT's solution, polished on the active region-boundary conditions.

    Attributes
    ----------
    f
        Optimal gain (N m s/rad) after polishing.
    f_ipopt
        IPOPT's own value before polishing.
    t
        Optimal margin (``max-margin``) or None.
    status
        IPOPT's return status.
    iterations
        IPOPT iterations (all stages).
    active
        Names of the conditions the rootfinder solved at the optimum.
    wall_time_s
        Time of the solves (s), excluding building the solvers.
    """

    f: float
    f_ipopt: float
    t: float | None
    status: str
    iterations: int
    active: tuple[str, ...]
    wall_time_s: float


def _conditions(p: ca.SX, f: ca.SX, t: ca.SX | float, req_p: ca.SX, has_disk: bool,
                label: str) -> list[tuple[str, ca.SX]]:
    """Normalised region conditions g >= 0 for one vertex (with a relative margin t)."""
    c = two_mass_char_poly()(p, f)
    a1, a0 = c[1], c[2]
    zeta, sigma, r = req_p[0], req_p[1], req_p[2]
    k = 1 + t
    wn = ca.sqrt(a0)
    sg = sigma * k
    out = [
        (f"max_overshoot{label}", a1 / wn - 2 * zeta * k),
        (f"max_settling_time_s (vertex){label}", (a1 - 2 * sg) / wn),
        (f"max_settling_time_s (slow pole){label}", (sg * sg - a1 * sg + a0) / a0),
    ]
    if has_disk:
        rr = r / k
        out.append((f"max_natural_hz{label}", (rr * rr - a1 * rr + a0) / a0))
        out.append((f"max_natural_hz (mode){label}", (rr * rr - a0) / a0))
    return out


@lru_cache(maxsize=64)
def _nlp(objective: str, n_vertices: int, has_disk: bool, has_fmax: bool, n_grid: int
         ) -> tuple[ca.Function, ca.Function, tuple[str, ...], int]:
    """Build (and cache) the IPOPT solver and the condition function of one problem shape.

    Decision variables: ``fh = f / fscale`` and, for ``max-margin`` the margin ``t``, for
    ``min-peak`` the epigraph level ``tau`` of ``|G(jw_k)|^2 / |G_open,peak|^2`` on a grid.
    Parameters: the vertices' two-mass vectors, the requirements ``(zeta, sigma, r, f_max)``,
    ``fscale``, and for ``min-peak`` each vertex's frequency grid and open-loop peak.
    """
    P = ca.SX.sym("p", 4 * n_vertices)
    R = ca.SX.sym("req", 4)
    fscale = ca.SX.sym("fscale")
    W = ca.SX.sym("w", n_vertices * n_grid)
    G0 = ca.SX.sym("g0", n_vertices)
    fh = ca.SX.sym("fh")
    f = fh * fscale
    extra = ca.SX.sym("e")
    t = extra if objective == "max-margin" else 0.0
    conds: list[tuple[str, ca.SX]] = []
    for i in range(n_vertices):
        conds += _conditions(P[4 * i:4 * i + 4], f, t, R, has_disk, f" #{i}")
    if has_fmax:
        conds.append(("max_gain", (R[3] - f * (1 + t)) / fscale))
    names = tuple(n for n, _ in conds)
    g = [e for _, e in conds]
    params = [P, R, fscale]
    if objective == "min-gain":
        x, obj = fh, fh
    elif objective == "max-margin":
        x, obj = ca.vertcat(fh, extra), -extra
    elif objective == "min-peak":
        x, obj = ca.vertcat(fh, extra), extra
        freq = two_mass_freq()
        for i in range(n_vertices):
            for k in range(n_grid):
                re, im = freq(P[4 * i:4 * i + 4], f, W[i * n_grid + k])
                g.append(extra - (re * re + im * im) / (G0[i] * G0[i]))
        params += [W, G0]
    else:
        raise ValueError(f"unknown objective {objective!r}")
    pvec = ca.vertcat(*params)
    nlp = {"x": x, "f": obj, "g": ca.vertcat(*g), "p": pvec}
    opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
            "ipopt.tol": 1e-12, "ipopt.acceptable_tol": 1e-10, "ipopt.max_iter": 500,
            "ipopt.bound_relax_factor": 0.0, "error_on_fail": False}
    solver = ca.nlpsol("gain_" + objective.replace("-", "_"), "ipopt", nlp, opts)
    xs = ca.SX.sym("xs", x.shape[0])
    gfun = ca.Function("conds", [xs, pvec], [ca.substitute(ca.vertcat(*g[:len(names)]), x, xs)])
    return solver, gfun, names, x.shape[0]


def _polish(gfun: ca.Function, x0: np.ndarray, pv: np.ndarray, idx: Sequence[int]
            ) -> np.ndarray | None:
    """Newton on the chosen conditions ``g_idx(x) = 0`` (as many as variables)."""
    xs = ca.SX.sym("x", x0.size)
    g = gfun(xs, pv)
    eqs = ca.vertcat(*[g[i] for i in idx])
    rf = ca.rootfinder("polish", "newton", ca.Function("eqs", [xs], [eqs]),
                       {"abstol": 1e-14, "max_iter": 50, "error_on_fail": False})
    try:
        sol = np.array(rf(x0), dtype=float).ravel()
    except RuntimeError:
        return None
    if not np.all(np.isfinite(sol)):
        return None
    res = np.array(ca.Function("r", [xs], [eqs])(sol), dtype=float).ravel()
    return sol if np.max(np.abs(res)) <= 1e-10 else None


def _param_vector(vertices: Vertices, req: Requirements, fscale: float) -> np.ndarray:
    zeta = _zeta_req(req)
    r = req.radius_max if req.radius_max is not None else 0.0
    fmax = req.max_gain if req.max_gain is not None else 0.0
    P = np.concatenate([two_mass_param_vector(tm) for _, tm in vertices])
    return np.concatenate([P, [zeta, req.sigma_min, r, fmax, fscale]])


def _solve_stage(objective: str, vertices: Vertices, req: Requirements, fscale: float,
                 x0: Sequence[float], grid: tuple[np.ndarray, np.ndarray] | None = None
                 ) -> tuple[np.ndarray, np.ndarray, str, int, ca.Function, tuple[str, ...]]:
    n_grid = 0 if grid is None else grid[0].size // len(vertices)
    solver, gfun, names, nx = _nlp(objective, len(vertices), req.radius_max is not None,
                                   req.max_gain is not None, n_grid)
    pv = _param_vector(vertices, req, fscale)
    if grid is not None:
        pv = np.concatenate([pv, grid[0], grid[1]])
    lbx = [0.0] + ([-0.99] if objective == "max-margin" else
                   [-np.inf] if objective == "min-peak" else [])
    sol = solver(x0=np.array(x0[:nx]), p=pv, lbx=lbx, ubx=[np.inf] * nx, lbg=0.0, ubg=np.inf)
    st = solver.stats()
    x = np.array(sol["x"], dtype=float).ravel()
    return x, pv, st["return_status"], int(st.get("iter_count", 0)), gfun, names


_OK_STATUS = ("Solve_Succeeded", "Solved_To_Acceptable_Level")


def nlp_optimum(vertices: Vertices, req: Requirements, objective: str = "min-gain",
                *, f_guess: float | None = None) -> NlpSolution:
    """The optimal gain by IPOPT over the CasADi model, polished by a Newton rootfinder.

    ``min-gain`` minimises f under the region conditions; ``max-margin`` maximises a common
    relative margin t (requirements scaled by 1 + t) and then minimises f at that margin;
    ``min-peak`` minimises the worst grid value of ``|G(jw)|^2`` (epigraph form). The active
    conditions at IPOPT's solution are then solved exactly with ``casadi.rootfinder``.

    Raises
    ------
    NoSolutionError
        When IPOPT does not converge.
    """
    t0 = time.perf_counter()
    ep = elastic_poly(vertices[0][1])
    fscale = vertices[0][1].J_d * ep.wn
    g0 = 0.0 if f_guess is None else f_guess / fscale
    iters = 0
    t_opt: float | None = None
    grid = None
    if objective == "min-peak":
        from .analysis import peak_band, resonance_peak

        ws, gs = [], []
        for _, tm in vertices:
            lo, hi = peak_band(tm)
            ws.append(TWO_PI * np.geomspace(lo, hi, 160))
            gs.append(resonance_peak(tm, 0.0, band_hz=(lo, hi)).gain)
        grid = (np.concatenate(ws), np.array(gs))
    stage_req = req
    if objective == "max-margin":
        x, pv, status, it, gfun, names = _solve_stage("max-margin", vertices, req, fscale,
                                                      [g0, 0.0])
        iters += it
        if status not in _OK_STATUS:
            raise NoSolutionError("the max-margin optimisation did not converge", status)
        g = np.array(gfun(x, pv), dtype=float).ravel()
        act = list(np.argsort(np.abs(g))[:2])
        pol = _polish(gfun, x, pv, act) if np.all(np.abs(g[act]) < 1e-6) else None
        t_opt = float(pol[1]) if pol is not None else float(x[1])
        stage_req = req.tightened(t_opt - _TIGHTEN_SLACK * max(1.0, abs(t_opt)))
        g0 = float(x[0])
    stage_obj = "min-peak" if objective == "min-peak" else "min-gain"
    x, pv, status, it, gfun, names = _solve_stage(stage_obj, vertices, stage_req, fscale,
                                                  [g0, 1.0], grid)
    iters += it
    if status not in _OK_STATUS:
        raise NoSolutionError(f"the {objective} optimisation did not converge", status)
    f_ipopt = float(x[0]) * fscale
    g = np.array(gfun(x, pv), dtype=float).ravel()
    active: tuple[str, ...] = ()
    f_final = f_ipopt
    k = int(np.argmin(np.abs(g)))
    if abs(x[0]) < 1e-9 and (g.size == 0 or abs(g[k]) > 1e-6):
        f_final, active = 0.0, ("f >= 0",)
    elif g.size and abs(g[k]) < 1e-6:
        # one active condition in f; extra variables (tau) stay where IPOPT put them
        xs = ca.SX.sym("fh")
        full = ca.vertcat(xs, *[float(v) for v in x[1:]])
        gi = gfun(full, pv)[k]
        pol = _polish(ca.Function("gk", [xs, ca.SX.sym("dummy", 0)], [gi]),
                      np.array([x[0]]), np.zeros(0), [0])
        if pol is not None:
            f_final, active = float(pol[0]) * fscale, (names[k],)
    elif objective == "min-peak" and len(vertices) == 1:
        pol = _stationary_peak(vertices[0][1], f_ipopt)
        if pol is not None:
            f_final, active = pol, ("d|G|^2/dw = 0", "d|G|^2/df = 0")
    return NlpSolution(f=f_final, f_ipopt=f_ipopt, t=t_opt, status=status, iterations=iters,
                       active=active, wall_time_s=time.perf_counter() - t0)


def _stationary_peak(tm: TwoMassParams, f0: float) -> float | None:
    """An interior min over f of max over w of |G|^2: both partial derivatives vanish."""
    from .analysis import resonance_peak

    pk = resonance_peak(tm, f0)
    if pk.freq_hz is None:
        return None
    fw = ca.SX.sym("fw", 2)
    re, im = two_mass_freq()(two_mass_param_vector(tm), fw[0], fw[1])
    g2 = re * re + im * im
    eqs = ca.gradient(g2, fw) / (g2 + 1e-300)
    rf = ca.rootfinder("peak", "newton", ca.Function("e", [fw], [eqs]),
                       {"abstol": 1e-12, "max_iter": 50, "error_on_fail": False})
    try:
        sol = np.array(rf([f0, TWO_PI * pk.freq_hz]), dtype=float).ravel()
    except RuntimeError:
        return None
    return float(sol[0]) if np.all(np.isfinite(sol)) and sol[0] >= 0 else None


# ---------------------------------------------------------------------------------------------
# the tuning, both ways

@dataclass(frozen=True)
class GainTuning:
    """The tuned relative-speed feedback gain and how it was found.

    Attributes
    ----------
    f
        The gain (N m s/rad): the exact analysis' value, confirmed by the optimisation.
    objective
        ``min-gain``, ``max-margin`` or ``min-peak``.
    interval
        The feasible interval of f.
    f_exact, f_nlp
        The two independent solutions.
    agreement
        ``|f_nlp - f_exact| / max(|f_exact|, fscale)``, must be <= :data:`AGREEMENT_RTOL`.
    margin
        Best relative margin (``max-margin``) else the margin at f.
    nlp
        The optimisation's details.
    stats
        Wall times (s) of the exact analysis and the optimisation.
    """

    f: float
    objective: str
    interval: FeasibleInterval
    f_exact: float
    f_nlp: float
    agreement: float
    margin: float
    nlp: NlpSolution
    stats: dict[str, float] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {"f": self.f, "objective": self.objective,
                "feasible_interval": self.interval.as_list(),
                "binding": {"lower": self.interval.lower.requirement
                            + _fmt_vertex(self.interval.lower.vertex),
                            "upper": self.interval.upper.requirement
                            + _fmt_vertex(self.interval.upper.vertex)},
                "f_exact": self.f_exact, "f_nlp": self.f_nlp, "f_ipopt": self.nlp.f_ipopt,
                "agreement_rel": self.agreement, "agreement_required": AGREEMENT_RTOL,
                "margin": self.margin,
                "nlp": {"status": self.nlp.status, "iterations": self.nlp.iterations,
                        "active_conditions": list(self.nlp.active)},
                "stats": self.stats}


def tune_gain(vertices: Vertices | TwoMassParams, req: Requirements,
              objective: str = "min-gain") -> GainTuning:
    """Tune f: exact analysis and CasADi optimisation, checked against each other.

    Parameters
    ----------
    vertices
        One :class:`TwoMassParams` or ``(label, params)`` pairs for a robust gain.
    req
        The requirements.
    objective
        One of :data:`OBJECTIVES`.

    Raises
    ------
    NoSolutionError
        When no gain meets the requirements (naming the requirement and the best reachable),
        when IPOPT fails, or when the two solutions disagree by more than 1e-6 relative.
    """
    if isinstance(vertices, TwoMassParams):
        vertices = [("nominal", vertices)]
    if objective not in OBJECTIVES:
        raise ValueError(f"objective must be one of {OBJECTIVES}, not {objective!r}")
    t0 = time.perf_counter()
    iv = feasible_interval(vertices, req)
    f_exact, t_exact = exact_optimum(vertices, req, objective, iv)
    t1 = time.perf_counter()
    nlp = nlp_optimum(vertices, req, objective, f_guess=0.5 * (iv.f_min + iv.f_max))
    t2 = time.perf_counter()
    ep = elastic_poly(vertices[0][1])
    fscale = vertices[0][1].J_d * ep.wn
    agree = abs(nlp.f - f_exact) / max(abs(f_exact), fscale)
    if not agree <= AGREEMENT_RTOL:
        raise NoSolutionError(
            f"the optimisation (f = {nlp.f:.9g}) and the exact analysis (f = {f_exact:.9g}) "
            f"disagree by {agree:.2g} relative (required <= {AGREEMENT_RTOL:g})", nlp.status)
    eps = [elastic_poly(tm) for _, tm in vertices]
    m = t_exact if t_exact is not None else margin(eps, req, f_exact)
    return GainTuning(f=f_exact, objective=objective, interval=iv, f_exact=f_exact,
                      f_nlp=nlp.f, agreement=agree, margin=m, nlp=nlp,
                      stats={"exact_s": t1 - t0, "nlp_s": t2 - t1, "total_s": t2 - t0})


# ---------------------------------------------------------------------------------------------
# step responses

def expm(M: np.ndarray) -> np.ndarray:
    """Matrix exponential by scaling and squaring of a Taylor series (numpy only).

    Accurate to round-off for the small, well-scaled matrices used here (tested against
    ``scipy.linalg.expm``).
    """
    M = np.asarray(M, dtype=float)
    norm = float(np.max(np.sum(np.abs(M), axis=1))) if M.size else 0.0
    s = max(0, int(math.ceil(math.log2(norm / 0.25))) if norm > 0.25 else 0)
    A = M / (2.0**s)
    E = np.eye(M.shape[0])
    term = np.eye(M.shape[0])
    for k in range(1, 20):
        term = term @ A / k
        E = E + term
    for _ in range(s):
        E = E @ E
    return E


def zoh(A: np.ndarray, B: np.ndarray, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretisation ``(Phi, Gamma)`` of ``x' = A x + B u`` at ``Ts`` (s)."""
    n, m = B.shape
    big = np.zeros((n + m, n + m))
    big[:n, :n] = A
    big[:n, n:] = B
    E = expm(big * Ts)
    return E[:n, :n], E[:n, n:]


@dataclass(frozen=True)
class StepMetrics:
    """Step-response metrics measured on a simulated response.

    The response goes from ``y0`` (its value just after the step, non-zero when the system has a
    direct feedthrough, as G_a has: 1/J_d) to ``y_final``. Overshoot is the largest excursion
    beyond ``y_final`` on the far side from ``y0``, and the 2 % band is 2 % of the swing
    ``|y_final - y0|``; for ``y0 = 0`` both are the usual definitions.
    """

    overshoot: float
    settling_time_s: float | None
    y0: float
    y_final: float
    peak: float
    """The extreme value past ``y_final`` (``y_final`` itself without overshoot)."""

    def to_dict(self) -> dict[str, Any]:
        return {"overshoot": self.overshoot, "settling_time_s": self.settling_time_s,
                "y0": self.y0, "y_final": self.y_final, "peak": self.peak}


def step_metrics(t: np.ndarray, y: np.ndarray, y_final: float, band: float = 0.02
                 ) -> StepMetrics:
    """Overshoot and settling time of a sampled step response (see :class:`StepMetrics`)."""
    y0 = float(y[0])
    swing = y_final - y0
    if swing == 0:
        return StepMetrics(0.0, 0.0, y0, y_final, y0)
    beyond = (y - y_final) / swing  # > 0 past the final value
    overshoot = max(0.0, float(np.max(beyond)))
    err = np.abs(y - y_final) / abs(swing)
    outside = np.nonzero(err > band)[0]
    if outside.size == 0:
        ts: float | None = 0.0
    elif outside[-1] == y.size - 1:
        ts = None
    else:
        i = int(outside[-1])
        e0, e1 = err[i], err[i + 1]
        ts = float(t[i] + (t[i + 1] - t[i]) * (e0 - band) / (e0 - e1))
    k = int(np.argmax(beyond))
    peak = float(y[k]) if beyond[k] > 0 else float(y_final)  # extreme value past y_final
    return StepMetrics(overshoot, ts, y0, y_final, peak)


def model_step(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, *,
               t_end: float | None = None, n: int = 4000
               ) -> tuple[np.ndarray, np.ndarray, float]:
    """Exactly sampled unit-step response of ``z' = A z + B T``, ``y = C z + D T``.

    Meant for the relative (rigid-body-free) closed loops, so ``A`` is invertible and the final
    value is ``D - C A^-1 B``. The default horizon is 12 time constants of the slowest pole.
    Returns ``(t, y, y_final)``.
    """
    lam = np.linalg.eigvals(A)
    sig = float(-np.max(lam.real))
    if t_end is None:
        t_end = min(12.0 / max(sig, 1e-3), 60.0)
    h = t_end / n
    Phi, Gam = zoh(A, B, h)
    z = np.zeros((A.shape[0], 1))
    ys = np.empty(n + 1)
    for k in range(n + 1):
        ys[k] = float((C @ z + D).item())
        z = Phi @ z + Gam
    y_final = float((D - C @ np.linalg.solve(A, B)).item())
    return np.linspace(0.0, t_end, n + 1), ys, y_final


def frequency_response(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray,
                       w: np.ndarray) -> np.ndarray:
    """``C (jw I - A)^-1 B + D`` (SISO) at angular frequencies ``w`` (rad/s)."""
    n = A.shape[0]
    lam, V = np.linalg.eig(A)
    Vi_B = np.linalg.solve(V, B).ravel()
    CV = (C @ V).ravel()
    w = np.atleast_1d(np.asarray(w, dtype=float))
    # diagonal form; fall back to direct solves when V is ill-conditioned (near a double pole)
    if np.linalg.cond(V) < 1e8:
        g = (CV[None, :] * Vi_B[None, :] / (1j * w[:, None] - lam[None, :])).sum(axis=1)
    else:
        g = np.array([(C @ np.linalg.solve(1j * wk * np.eye(n) - A, B)).item() for wk in w])
    return g + float(D.item())


def speed_response(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray,
                   freq_hz: np.ndarray) -> np.ndarray:
    """``G(jw) = G_a(jw) / (jw)``: differential speed per torque from an acceleration output."""
    w = TWO_PI * np.atleast_1d(np.asarray(freq_hz, dtype=float))
    return frequency_response(A, B, C, D, w) / (1j * w)


def response_peak(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray,
                  band_hz: tuple[float, float], tol_hz: float = 1e-4
                  ) -> tuple[float | None, float]:
    """Largest ``|G(jw)|`` of :func:`speed_response` in a band: ``(freq_hz or None, gain)``.

    ``freq_hz`` is None when the largest value sits at a band edge (no resonance peak left).
    """
    lo, hi = band_hz
    grid = np.geomspace(lo, hi, 2001)
    g = np.abs(speed_response(A, B, C, D, grid))
    k = int(np.argmax(g))
    if k in (0, grid.size - 1):
        return None, float(g[k])

    def neg(x: float) -> float:
        return float(np.abs(speed_response(A, B, C, D, np.array([x])))[0])

    a, b = grid[k - 1], grid[k + 1]
    x, val = _golden_max(neg, a, b, iters=80, rtol=tol_hz / max(b, 1e-12) / 4)
    return float(x), max(val, float(g[k]))


# ---------------------------------------------------------------------------------------------
# discrete time with a computation delay

def delayed_feedback_loop(A: np.ndarray, B: np.ndarray, K: np.ndarray, C: np.ndarray,
                          Ts: float, delay: int = 1) -> np.ndarray:
    """Closed loop of ``x' = A x + B u`` with ``u[k] = K y[k - delay]``, ``y = C x``, ZOH at Ts.

    The delay line holds the last ``delay`` measurements; the state is
    ``[x; y[k-1]; ...; y[k-delay]]``. Returns the discrete closed-loop matrix.
    """
    Phi, Gam = zoh(A, B, Ts)
    n, p = A.shape[0], C.shape[0]
    if delay == 0:
        return Phi + Gam @ K @ C
    N = n + p * delay
    M = np.zeros((N, N))
    M[:n, :n] = Phi
    M[:n, n + p * (delay - 1):] = Gam @ K  # u[k] = K y[k - delay]
    M[n:n + p, :n] = C
    for j in range(1, delay):
        M[n + p * j:n + p * (j + 1), n + p * (j - 1):n + p * j] = np.eye(p)
    return M


def match_poles(z: np.ndarray, s_cont: np.ndarray, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    """Split discrete poles into the images of continuous poles ``s_cont`` and the rest.

    Greedy nearest matching in the s-plane of ``log(z) / Ts``; returns ``(matched, extra)``.
    """
    s_eq = np.log(z.astype(complex)) / Ts
    free = list(range(z.size))
    matched = []
    for sc in s_cont:
        j = min(free, key=lambda i: abs(s_eq[i] - sc))
        matched.append(j)
        free.remove(j)
    return z[matched], z[free]


@dataclass(frozen=True)
class DiscreteCheck:
    """Closed-loop poles with the gain run at ``Ts`` and ``delay`` samples of delay.

    Attributes
    ----------
    poles_z, poles_s
        The elastic poles in z and their equivalents ``ln(z)/Ts`` (1/s).
    extra_z
        Poles added by the delay line (and any other, unmatched), in z.
    stable
        All poles strictly inside the unit circle (the rigid-body z = 1 left out).
    requirements_met
        Stable, and every elastic equivalent pole inside every requirement region.
    """

    sample_time_s: float
    delay_samples: int
    poles_z: np.ndarray
    poles_s: np.ndarray
    extra_z: np.ndarray
    spectral_radius: float
    stable: bool
    requirements_met: bool
    min_damping: float
    settling_time_s: float | None

    def to_dict(self) -> dict[str, Any]:
        return {"sample_time_s": self.sample_time_s, "delay_samples": self.delay_samples,
                "poles_z": self.poles_z, "poles_s": self.poles_s, "extra_poles_z": self.extra_z,
                "spectral_radius": self.spectral_radius, "stable": self.stable,
                "requirements_met": self.requirements_met, "min_damping": self.min_damping,
                "settling_time_s": self.settling_time_s}


def discrete_check(A_r: np.ndarray, B_r: np.ndarray, K: np.ndarray, C_r: np.ndarray,
                   s_cont: np.ndarray, regions: Sequence[RegionSpec], Ts: float,
                   delay: int = 1) -> DiscreteCheck:
    """Run ``u = K y`` at Ts with a delay on the *relative* (rigid-body-free) model.

    ``A_r, B_r`` have no rigid-body mode, so every closed-loop pole is elastic or from the
    delay line; ``s_cont`` are the continuous closed-loop poles the elastic ones are matched to.
    """
    M = delayed_feedback_loop(A_r, B_r, K, C_r, Ts, delay)
    z = np.linalg.eigvals(M)
    zm, extra = match_poles(z.astype(complex), np.asarray(s_cont), Ts)
    s_eq = np.log(zm.astype(complex)) / Ts
    rho = float(np.max(np.abs(z)))
    stable = rho < 1.0
    met = stable and regions_met(s_eq, regions)
    sig = float(-np.max(s_eq.real))
    return DiscreteCheck(
        sample_time_s=Ts, delay_samples=delay, poles_z=zm, poles_s=s_eq, extra_z=extra,
        spectral_radius=rho, stable=stable, requirements_met=bool(met),
        min_damping=float(min(pole_damping(s) for s in s_eq)),
        settling_time_s=4.0 / sig if sig > 0 else None)
