"""Each kind's keys, from the shared tables of :mod:`hevopt.keyref.events` and its own."""

from __future__ import annotations

from ._build import key
from .events import (
    PAPER,
    ROBUSTNESS,
    SENSORS,
    SETTINGS,
    TOP,
    event_table,
    feedback_gain,
    ocp_tables,
    plant,
    strategy_tables,
    targets,
)
from .key import Key, Varies

STRATEGIES = ("uncontrolled", "compensation", "compensation_feedback", "feedback", "ocp",
              "ocp_feedback", "ocp_observer_feedback", "compensation_observer",
              "compensation_observer_feedback", "lmi_feedback")
"""Every event strategy (:func:`hevopt.strategies.known_strategies`; a test checks)."""

DEFAULT_STRATEGIES = ("uncontrolled", "compensation", "compensation_feedback")
"""An event or compare problem's ``strategies`` when it names none: the paper's three."""

OCP_STRATEGIES = ("compensation_feedback", "ocp", "ocp_feedback")
"""A torque-OCP problem's ``strategies`` when it names none."""

DEFAULT_REQUIREMENTS = {"max_overshoot": 0.05, "max_settling_time_s": 0.25}
"""A gain-tuning problem's ``[requirements]`` when it sets none (and those of the default gain
tuning of a ``compensation_feedback`` without a gain): ``problems/paper-gain-tuning.toml``'s,
5 % overshoot (the classic second-order value, zeta >= 0.690) and 0.25 s 2 % settling (a fifth
of the open loop's 1.17 s)."""

DEFAULT_GAIN_TUNING = {"kind": "gain-tuning",
                       "description": "the default gain: every gain-tuning default"}
"""The gain-tuning problem whose gain f a ``compensation_feedback`` (or another strategy with a
feedback gain) takes when its ``[strategy.<name>]`` table is left out: every key at its default
(root locus, min gain, :data:`DEFAULT_REQUIREMENTS`, 1 ms sampling, one period delay), on the
problem's vehicle (:func:`hevopt.strategies.default_gain`)."""

_STRATEGY_LIST = ", ".join(STRATEGIES)

_TWO_MASS_TEXT = {"J_d": ("kg m^2", "drive-side inertia at the differential (Eq. 21)"),
                  "J_b": ("kg m^2", "body-side inertia at the differential (Eq. 22)"),
                  "k_b": ("N m/rad", "half-shaft + tyre stiffness (Eq. 23)"),
                  "c_b": ("N m s/rad", "half-shaft + tyre damping (Eq. 24)")}


def _two_mass(**bounds: float | bool) -> list[Key]:
    out = [key("", "two_mass", "table", "", None, "override two-mass parameters (left out: "
               "derived from the vehicle, Eqs. 21-24); at least one key")]
    out += [key("two_mass", k, "number", u, Varies("derived from the vehicle"), t, **bounds)
            for k, (u, t) in _TWO_MASS_TEXT.items()]
    return out


ANALYSIS = [
    *TOP,
    *_two_mass(positive=True, lo=1e-12),
    key("", "feedback", "table", "", None, "evaluate the closed loop with a feedback gain f"),
    key("feedback", "f", "number", "N m s/rad", description="the relative-speed feedback gain",
        nonnegative=True),
    key("feedback", "sweep", "numbers", "N m s/rad", (), "more gains f to sweep",
        extra=">= 0 each, at most 1000"),
    *plant(identify=True),
]

_REQ = "requirements"
GAIN_TUNING = [
    *TOP,
    key("", "method", "string", "", "root-locus", "'root-locus': the scalar f on the two-mass "
        "model; 'lmi': a state feedback by LMIs", choices=("root-locus", "lmi")),
    key("", "objective", "string", "", "min-gain", "which feasible f: the least, the best "
        "margin, the least peak, or a given one ([gain] f)",
        choices=("min-gain", "max-margin", "min-peak", "fixed")),
    key("", "gain", "table", "", None, "objective = 'fixed': the gain evaluated"),
    key("gain", "f", "number", "N m s/rad", description="the gain f evaluated",
        nonnegative=True),
    key("", _REQ, "table", "", Varies("5 % overshoot, 0.25 s settling"), "what the closed "
        "loop must meet (left out: the defaults of its keys)"),
    key(_REQ, "max_overshoot", "number", "-", DEFAULT_REQUIREMENTS["max_overshoot"],
        "largest step overshoot, a fraction (default 5 %: the classic second-order value, "
        "zeta >= 0.690, as problems/paper-gain-tuning.toml)", positive=True,
        extra="below 1"),
    key(_REQ, "max_settling_time_s", "number", "s",
        DEFAULT_REQUIREMENTS["max_settling_time_s"], "2 % settling time (default: a fifth of "
        "the open loop's 1.17 s, as problems/paper-gain-tuning.toml)", positive=True),
    key(_REQ, "min_damping", "number", "-", None, "least damping ratio of the poles",
        positive=True, hi=1.0),
    key(_REQ, "max_natural_hz", "number", "Hz", None, "poles within |s| <= 2 pi max_natural_hz",
        positive=True),
    key(_REQ, "max_gain", "number", "N m s/rad", None, "the largest f the motors may spend "
        "(root locus)", positive=True),
    *_two_mass(positive=True),
    key("", "discrete", "table", "", None, "the discrete controller the gain is checked on"),
    key("discrete", "sample_time_s", "number", "s", 1e-3, "sample time (1 ms: a motor "
        "controller's outer-loop rate)", positive=True, hi=1.0),
    key("discrete", "delay_samples", "integer", "", 1, "periods of computation delay (the "
        "output of sample k applied at k + 1)", lo=0, hi=10),
    key("", "robust", "table", "", None, "tune for every vertex of a box of uncertain "
        "parameters (at most 6)"),
    key("robust", "include_nominal", "boolean", "", True, "the nominal plant among the "
        "vertices"),
    key("robust", "check_points", "integer", "", 3, "points per parameter of the check grid",
        lo=2, hi=9),
    key("robust", "<parameter>", "numbers", "", Varies("one per parameter given"),
        "[low, high] of a vehicle parameter of gear_set, inertia or compliance (its unit)",
        length=2, positive=True, extra="low <= high"),
    key("robust", "scale", "table", "", None, "[low, high] factors on parameters"),
    key("robust.scale", "<parameter>", "numbers", "-", Varies("one per parameter given"),
        "factors on a vehicle parameter or on J_d, J_b, k_b, c_b",
        length=2, positive=True, extra="low <= high"),
    key("", "lmi", "table", "", Varies("the defaults of its keys (method = 'lmi')"),
        "the LMI method's options (method = 'lmi' only)"),
    key("lmi", "model", "string", "", "two-mass", "the model the state feedback is tuned on",
        choices=("two-mass", "chain")),
    key("lmi", "inputs", "string", "", Varies("'motors' on the chain, else 'differential'",
                                              ("motors", "differential")),
        "the inputs: the two motors, or the torque at the differential",
        choices=("motors", "differential")),
    key("lmi", "tighten", "number", "-", 1e-3, "margin by which the LMIs are tightened",
        positive=True, hi=0.1),
    key("lmi", "requirement_regions", "boolean", "", True, "pole regions from [requirements]"),
    key("lmi", "regions", "tables", "", (), "more pole regions"),
    key("lmi.regions[]", "type", "string", "", description="the region",
        choices=("half-plane", "sector", "disk")),
    key("lmi.regions[]", "max_real_part", "number", "1/s", Varies("half-plane: required"),
        "half-plane Re(s) <= this", extra="< 0"),
    key("lmi.regions[]", "min_damping", "number", "-", Varies("sector: required"),
        "sector of this damping ratio", positive=True, extra="below 1"),
    key("lmi.regions[]", "center", "number", "1/s", Varies("disk: required"), "disk centre "
        "on the real axis"),
    key("lmi.regions[]", "radius", "number", "1/s", Varies("disk: required"), "disk radius",
        positive=True, extra="a disk in the left half-plane"),
    key("", "locus", "tables", "", (), "root loci over named parameters with the tuned gain "
        "in the loop"),
    key("locus[]", "model", "string", "", "two-mass", "the model swept",
        choices=("two-mass", "chain")),
    key("locus[]", "parameter", "string", description="f, J_d, J_b, k_b, c_b or a vehicle "
        "parameter of the model"),
    key("locus[]", "points", "integer", "", 61, "points of the sweep", lo=3, hi=2000),
    key("locus[]", "spacing", "string", "", "linear", "point spacing",
        choices=("linear", "log")),
    key("locus[]", "range", "numbers", "", Varies("exactly one of range, scale"), "[low, high] "
        "of the parameter (its unit)", length=2, extra="0 < low < high (0 <= low for f)"),
    key("locus[]", "scale", "numbers", "-", Varies("exactly one of range, scale"),
        "[low, high] factors on its nominal value", length=2, positive=True,
        extra="low < high"),
]


def _events(kind: str) -> list[Key]:
    if kind == "event":
        head = [key("", "event", "string", description="the event simulated",
                    choices=("start", "stop"))]
    else:
        head = [key("", "events", "strings", description="the events simulated, each once",
                    choices=("start", "stop"))]
    return [
        *TOP, *head,
        key("", "strategies", "strings", "", DEFAULT_STRATEGIES, "the strategies compared, "
            "each once (default: the paper's three)", extra=_STRATEGY_LIST),
        *strategy_tables(STRATEGIES),
        *SETTINGS,
        *event_table("start"), *event_table("stop"),
        *(ROBUSTNESS if kind == "compare" else [
            key("", "robustness", "table", "", None, "perturbed plants: kind 'compare' only",
                extra="not in an event problem")]),
        *plant(), *PAPER, *SENSORS,
        *targets(("ocp_feedback", "observer", "lmi_feedback")),
    ]


TORQUE_OCP = [
    *TOP,
    key("", "event", "string", description="the event whose motor torques are optimised",
        choices=("start", "stop")),
    key("", "strategies", "strings", "", OCP_STRATEGIES, "the strategies simulated with the "
        "plan", extra=_STRATEGY_LIST),
    *strategy_tables(STRATEGIES),
    *SETTINGS,
    *event_table("start"), *event_table("stop"),
    key("", "ocp", "table", "", None, "the optimal control problem (each key optional)"),
    *ocp_tables("ocp"),
    *ROBUSTNESS,
    key("", "pareto", "table", "", None, "a sweep over given cranking times, one OCP each"),
    key("pareto", "crank_time_s", "numbers", "s", description="the cranking times",
        positive=True, min_length=1),
    *targets(("ocp_feedback", "observer", "lmi_feedback")),
]

_DIST = ("normal", "truncnormal", "uniform", "lognormal", "choice", "grid")
_P = "parameter[]"
STUDY = [
    *TOP,
    key("", "base", "path", description="the problem each sample solves (event, compare, "
        "analysis, gain-tuning or torque-ocp), relative to this file"),
    key("", "events", "strings", "", Varies("the base's"), "replaces a compare base's events",
        choices=("start", "stop")),
    key("", "strategies", "strings", "", Varies("the base's"), "replaces an event or compare "
        "base's strategies"),
    key("", "retune", "boolean", "", False, "false: the nominal car's controller on every "
        "sample (what would be shipped); true: designed again per sample"),
    key("", "parameter", "tables", "", (), "one table per varied parameter (at least one)"),
    key(_P, "key", "string", description="a dotted key as the vehicle file spells it "
        "(vehicle.<table>.<key>), a base key, or plant.<perturbation>", max_length=200),
    key(_P, "distribution", "string", description="how it is sampled", choices=_DIST),
    key(_P, "source", "string", "", "", "where the distribution comes from"),
    key(_P, "values", "numbers|strings", "", Varies("choice, grid: required"), "the values "
        "of a choice or grid, each once"),
    key(_P, "low", "number", "", Varies("uniform, truncnormal: required"), "lower bound (the "
        "key's unit)"),
    key(_P, "high", "number", "", Varies("uniform, truncnormal: required"), "upper bound",
        extra="above low"),
    key(_P, "mean", "number", "", Varies("normal, truncnormal, lognormal: required"),
        "mean (the key's unit)", extra="> 0 for lognormal"),
    key(_P, "std", "number", "", Varies("normal, truncnormal, lognormal: required"),
        "standard deviation", positive=True),
    key("", "sensitivity", "string", "", "rank", "Spearman rank correlations of any design, or "
        "Sobol' indices from SALib's design", choices=("rank", "sobol")),
    key("", "samples", "integer", "", Varies("1 when every parameter is a grid"), "points of "
        "the design", lo=1, hi=1_000_000, extra="a power of two for sobol"),
    key("", "sampler", "string", "", "sobol", "scrambled Sobol' points, Latin hypercube or "
        "plain random", choices=("sobol", "lhs", "random")),
    key("", "seed", "integer", "", 0, "the sampler's seed", lo=0, hi=2**32 - 1),
    key("", "metrics", "strings", "", Varies("by base kind", (
        ("peak_abs_accel", "vdv", "peak_jerk", "peak_shaft_torque"),
        ("two_mass.peak_hz", "closed_loop.attenuation_db"),
        ("gain.f", "closed_loop.settling_time_s", "closed_loop.pole_damping_min"),
        ("ocp.objective", "ocp.iterations"))),
        "event metrics, or dotted result paths, each once"),
    key("", "requirements", "table", "", None, "bounds on the metrics, checked on every "
        "sample"),
    key("requirements", "<metric...>", "table", "", Varies("one per metric given"),
        "bounds on one of the study's metrics (max and/or min); a dotted result path in "
        "quotes"),
    key("requirements.<metric...>", "max", "number", "", None,
        "upper bound (the metric's unit)"),
    key("requirements.<metric...>", "min", "number", "", None, "lower bound"),
]

OBSERVER_DESIGN = [
    *TOP,
    *SENSORS,
    key("", "controller", "table", "", None, "the controller the estimators run in"),
    key("controller", "control_period_s", "number", "s", 1e-3, "sample time (1 kHz)",
        lo=1e-5, hi=0.02),
    key("controller", "delay_periods", "integer", "", 1, "one period of computation delay "
        "(in the loops' margins)", lo=1, hi=1),
    key("", "estimator", "table", "", None, "the chain's Kalman filter: process noise per "
        "sample"),
    key("estimator", "engine_torque_nm", "number", "N m", 2.0, "random walk of the "
        "engine-torque error (assumption)", positive=True, hi=1e4),
    key("estimator", "motor_torque_nm", "number", "N m", 0.5, "motor torque model error "
        "(assumption)", positive=True, hi=1e3),
    key("estimator", "shaft_speed_rad_s", "number", "rad/s", 0.002, "shaft speed model error "
        "(assumption)", positive=True, hi=10.0),
    key("", "ripple", "table", "", None, "the ripple estimator"),
    key("ripple", "harmonics", "integer", "", 3, "engine orders 2, 4, 6 of an inline four, "
        "plus the steady term", lo=1, hi=8),
    key("ripple", "coefficient_std_nm", "number", "N m", 0.3, "random walk of each "
        "coefficient per sample (assumption)", positive=True, hi=1e3),
    key("ripple", "observation_std_nm", "number", "N m", 20.0, "the chain estimator's torque "
        "as an observation of the ripple (assumption)", positive=True, hi=1e4),
    key("", "loops", "table", "", None, "gains closed through the estimator"),
    *feedback_gain("loops.feedback", optional=False),
    key("loops", "lmi", "path", "", None, "a gain-tuning problem with method = 'lmi' on the "
        "chain"),
    key("", "verification", "table", "", None, "the estimators beside a simulated event"),
    key("verification", "event", "string", "", "start", "the event (its defaults)",
        choices=("start", "stop")),
    key("verification", "ripple_scale", "number", "-", 1.0, "the plant's ripple against the "
        "controller's model", positive=True, hi=10.0),
    key("verification", "learn_time_s", "number", "s", 0.3, "score the learnt ripple after "
        "this much cranking", nonnegative=True, hi=10.0),
]

KIND_KEYS: dict[str, tuple[Key, ...]] = {
    "analysis": tuple(ANALYSIS),
    "gain-tuning": tuple(GAIN_TUNING),
    "event": tuple(_events("event")),
    "compare": tuple(_events("compare")),
    "torque-ocp": tuple(TORQUE_OCP),
    "study": tuple(STUDY),
    "observer-design": tuple(OBSERVER_DESIGN),
}
"""Every kind's keys, in the order the reference prints them."""
