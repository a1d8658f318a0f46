"""Tables several kinds share: the top level, the event settings ([cruise], [controller],
[simulation], [start], [stop]), the strategies' tables, [robustness], the sensors, the vehicle
plant, [paper], [targets] and the torque OCP's tables.

The event settings' defaults are :class:`hevopt.simulate.EventSpec`'s, sourced in its docstring
and in ``problems/paper-start-stop.toml`` (the catalogue file they reproduce).
"""

from __future__ import annotations

from ._build import key, under
from .key import Key, Varies

KINDS_ALLOWED = ("analysis", "gain-tuning", "event", "compare", "torque-ocp", "study",
                 "observer-design")

TOP = [
    key("", "kind", "string", description="what the file solves", choices=KINDS_ALLOWED),
    key("", "name", "string", "", Varies("the file's name"), "names the output folder "
        "results/<name>/"),
    key("", "description", "string", "", "", "free text, kept in result.json"),
    key("", "vehicle", "path", description="the vehicle file, relative to this file"),
]

SETTINGS = [
    key("", "cruise", "table", "", None, "the electric-mode cruise the event happens in "
        "(each key optional)"),
    key("cruise", "speed_kmh", "number", "km/h", 30.0, "cruising speed (assumption: an urban "
        "electric-mode cruise; the paper gives none)", positive=True),
    key("cruise", "rolling_resistance", "number", "-", 0.010, "rolling-resistance coefficient "
        "(passenger-car tyre on asphalt, 0.008-0.012)", nonnegative=True),
    key("cruise", "drag_area_m2", "number", "m^2", 0.60, "C_d A (assumption: a compact sedan)",
        nonnegative=True),
    key("cruise", "air_density_kg_m3", "number", "kg/m^3", 1.2, "air density (ISO 2533 "
        "atmosphere near sea level, 20 C)", positive=True),
    key("", "controller", "table", "", None, "the discrete controller (each key optional)"),
    key("controller", "control_period_s", "number", "s", 1e-3, "sample time, zero-order hold "
        "(1 kHz)", lo=1e-5, hi=0.02),
    key("controller", "delay_periods", "integer", "", 1, "periods between a measurement and "
        "the command it produces (one period of computation delay)", lo=0, hi=1),
    key("controller", "speed_loop_hz", "number", "Hz", 0.5, "natural frequency of the "
        "engine-speed tracking loop, 0 switches it off (assumption)", nonnegative=True,
        hi=50.0),
    key("controller", "speed_loop_damping", "number", "-", 1.0, "its damping ratio "
        "(assumption: critically damped)", positive=True),
    key("controller", "lead_compensation", "boolean", "", False, "compensate the ripple at "
        "the crank angle the command acts at (false: the paper's scheme, at the measured "
        "angle)"),
    key("", "simulation", "table", "", None, "the simulation's step (optional)"),
    key("simulation", "substeps", "integer", "", 2, "RK4 steps per control period (a_x "
        "converges to 6e-7 m/s^2 at 2)", lo=1, hi=64),
]

_EVENT_TEXT = {"start": "engine start in electric mode: rest to idle, ignition, idle",
               "stop": "engine stop: fuel cut at idle, run-down to rest"}


def event_table(ev: str, *, required: bool = False) -> list[Key]:
    """The ``[start]`` or ``[stop]`` table (every key optional)."""
    start = ev == "start"
    out = [
        key("", ev, "table", "", Varies("required when the event is simulated",)
            if required else None, f"the {_EVENT_TEXT[ev]} (each key optional)"),
        key(ev, "ramp_time_s", "number", "s", 1.0 if start else 0.8,
            ("planned rest-to-idle ramp (a problem parameter; the paper gives none)" if start
             else "planned idle-to-rest run-down, quicker than the start (as the paper says)"),
            positive=True),
        key(ev, "profile", "string", "", "cubic", "ramp shape: linear, cubic (acceleration "
            "continuous) or quintic (jerk continuous)", choices=("linear", "cubic", "quintic")),
        key(ev, "pre_time_s", "number", "s", 0.1 if start else 0.5,
            ("steady cruise simulated before cranking" if start else "idle before the fuel "
             "cut, long enough for the start-up transient to settle"), nonnegative=True),
        key(ev, "duration_s", "number", "s", 1.5, "simulated time from the event's start",
            positive=True, extra="at least ramp_time_s; at most 200,000 control periods"),
    ]
    if start:
        out.append(key(ev, "fire_delay_s", "number", "s", 0.05, "ignition this long after "
                       "reaching idle (assumption: about one engine cycle)", nonnegative=True))
    out += [
        key(ev, "fire_ramp_s", "number", "s", 0.1 if start else 0.03,
            ("combustion builds up over this (assumption: about one engine cycle)" if start
             else "combustion dies over this after the fuel cut (assumption: one firing "
             "interval)"), positive=True),
        key(ev, "rest_crank_deg", "number", "deg", 90.0, "crank angle at rest from cylinder 1's "
            "firing TDC (the balanced rest position of an inline 4)", lo=-720.0, hi=720.0),
    ]
    return out


GAIN_DEFAULT = ("f of the default gain-tuning problem on this vehicle (root locus, least f "
                "with 5 % overshoot and 0.25 s settling, 1 ms, one period delay)")


def feedback_gain(prefix: str, *, optional: bool = True) -> list[Key]:
    """A feedback gain f's table (``[strategy.compensation_feedback]`` and the like)."""
    one = Varies("exactly one of gain_f, gains, tuning")
    parent, _, leaf = prefix.rpartition(".")
    text = "where the feedback gain f comes from: gain_f, gains or tuning"
    return [
        key(parent, leaf, "table", "", Varies("the default gain") if optional else None,
            f"{text}; left out: {GAIN_DEFAULT}" if optional else text),
        key(prefix, "gain_f", "number", "N m s/rad", one, "the relative-speed feedback gain f "
            "at the differential (Eqs. 31-36)", nonnegative=True),
        key(prefix, "gains", "path", "", one, "a gains.json written by a gain-tuning solve "
            "(its f)"),
        key(prefix, "tuning", "path", "", one, "a gain-tuning problem file, solved first (its "
                                               "f)"),
    ]


def ocp_tables(prefix: str, *, strategy: bool = False) -> list[Key]:
    """An OCP table's keys (``[ocp]`` of a torque-OCP, ``[strategy.ocp]``, ...)."""
    w = "weights"
    keys = [
        key("", "crank_time_s", "number|numbers", "s", Varies("the event's ramp_time_s"),
            "rest to idle (start) or rest (stop): a number (given) or [low, high] for the OCP "
            "to choose", positive=True, extra="or [low, high]: each > 0, 2 numbers, "
            "low <= high"),
        key("", "ignition", "string", "", "scheduled" if strategy else "after-crank",
            "start: 'after-crank' fires fire_delay_s after reaching idle, 'scheduled' at "
            "ramp_time_s + fire_delay_s as the simulator fires", choices=("after-crank",
                                                                           "scheduled")),
        key("", "target_rest_crank_deg", "number", "deg", None, "stop only: the crank angle at "
            "rest (modulo one firing interval)", lo=-720.0, hi=720.0),
        key("", w, "table", "", None, "the objective's weights, dimensionless (each optional)"),
        key(w, "accel", "number", "-", 1.0, "body acceleration, the term that matters",
            nonnegative=True, extra="> 0"),
        key(w, "jerk", "number", "-", 1e-3, "small: smooths a_x without competing with it",
            nonnegative=True),
        key(w, "torque_rate", "number", "-", 1e-3, "small effort term on the command rates",
            nonnegative=True),
        key(w, "energy", "number", "-", 1e-4, "small energy term on the battery power",
            nonnegative=True),
        key(w, "ripple_robust", "number", "-", 0.0, "sigma^2: robustness to a relative "
            "ripple-model error sigma (0 leaves the term out)", nonnegative=True),
        key(w, "crank_robust", "number", "rad^2", 0.0, "sigma^2: robustness to a crank-angle "
            "error sigma (0 leaves the term out)", nonnegative=True),
        key("", "limits", "table", "", None, "limits beyond the motors' and battery's ratings "
            "(each optional)"),
        key("limits", "wheel_torque_band_nm", "number", "N m", 100.0, "half-shaft torque "
            "within this band of the road load", positive=True),
        key("limits", "battery_power_w", "number", "W", None, "battery power limit; not set: "
            "the vehicle's", positive=True),
        key("limits", "limit_margin", "number", "-", 0.01, "fraction kept free below each "
            "motor's power envelope", lo=0.0, hi=0.5),
        key("limits", "post_speed_band", "number", "-", 0.2, "start: the engine stays in "
            "[idle, (1 + band) idle] after cranking", positive=True, hi=1.0),
        key("limits", "rest_speed_tol_rad_s", "number", "rad/s", 0.1, "stop: the engine "
            "counts as at rest below this after T_c", positive=True),
        key("", "transcription", "table", "", None, "how the OCP becomes an NLP and which "
            "solver solves it (each optional)"),
        key("transcription", "method", "string", "", "multiple-shooting", "fixed-step RK4 per "
            "interval, or Legendre collocation", choices=("multiple-shooting", "collocation")),
        key("transcription", "N", "integer", "", None, "intervals over the horizon; not set: "
            "one per control period", lo=20, hi=20000),
        key("transcription", "rk4_steps", "integer", "", 1, "RK4 steps per interval (multiple "
            "shooting)", lo=1, hi=16),
        key("transcription", "degree", "integer", "", 3, "collocation points per interval",
            lo=1, hi=9),
        key("transcription", "solver", "string", "", "ipopt", "the NLP solver",
            choices=("ipopt", "fatrop")),
        key("transcription", "hessian", "string", "", "exact", "exact second derivatives or "
            "the Gauss-Newton approximation", choices=("exact", "gauss-newton")),
        key("transcription", "tol", "number", "-", 1e-6, "the solver's tolerance",
            positive=True, hi=0.01),
        key("transcription", "max_iter", "integer", "", 300, "the solver's iteration limit",
            lo=1, hi=100000),
        key("transcription", "jit", "boolean", "", True, "compile the stage functions once "
            "into ~/.cache/hevopt/jit (false: no C compiler needed)"),
    ]
    return under(prefix, keys)


STRATEGY_TEXT = ("each strategy's options, [strategy.<name>]; only the strategies that take "
                 "options have keys")


def strategy_tables(names: tuple[str, ...]) -> list[Key]:
    """``[strategy]`` and the tables of the strategies ``names`` that take options."""
    out = [key("", "strategy", "table", "", None, STRATEGY_TEXT)]
    for n in names:
        p = f"strategy.{n}"
        if n in ("uncontrolled", "compensation", "compensation_observer"):
            out.append(key("strategy", n, "table", "", None, f"'{n}' takes no options"))
        elif n in ("compensation_feedback", "feedback", "compensation_observer_feedback"):
            out += feedback_gain(p)
        elif n == "ocp":
            out.append(key("strategy", n, "table", "", None, "the OCP of strategy 'ocp' "
                           "(optional; as [ocp] of a torque-ocp problem)"))
            out += ocp_tables(p, strategy=True)
        elif n in ("ocp_feedback", "ocp_observer_feedback"):
            out += feedback_gain(p)
            out += ocp_tables(p, strategy=True)
        elif n == "lmi_feedback":
            out += [
                key("strategy", n, "table", "", Varies("required by 'lmi_feedback'"),
                    "the LMI state feedback's tables"),
                key(p, "lmi", "path", description="a gain-tuning problem with method = 'lmi' "
                    "on the chain, inputs the motors"),
                key(p, "learn_ripple", "boolean", "", False, "the compensation adds the "
                    "learnt ripple (off: on the reference vehicle it raised the perturbed "
                    "plants' peaks)"),
                key(p, "gain_f", "number", "N m s/rad", None, "optional transfer-path feedback "
                    "gain added on the estimated relative speed (or gains, tuning)",
                    nonnegative=True),
                key(p, "gains", "path", "", None, "as gain_f, from a gains.json"),
                key(p, "tuning", "path", "", None, "as gain_f, from a gain-tuning problem"),
            ]
    return out


_SCALE = "one more plant per factor"
ROBUSTNESS = [
    key("", "robustness", "table", "", None, "the same controllers on perturbed plants: each "
        "value is one more plant"),
    key("robustness", "ripple_scale", "numbers", "-", (), "engine ripple amplitude factors "
        "(the paper's +/- 20 %: [0.8, 1.2])", positive=True),
    key("robustness", "crank_error_deg", "numbers", "deg", (), "crank-angle measurement errors "
        "of the controller"),
    key("robustness", "k_b_scale", "numbers", "-", (), "half-shaft and tyre stiffness factors",
        positive=True),
    key("robustness", "mass_scale", "numbers", "-", (), "vehicle mass factors (on the vehicle "
        "plant the mass comes off the body)", positive=True),
    key("robustness", "damper_damping_scale", "numbers", "-", (), "factors on the torsional "
        "damper's c_Dp", positive=True),
    key("robustness", "mount_stiffness_scale", "numbers", "-", (), "mount stiffness factors "
        "(plant = 'vehicle')", positive=True),
    key("robustness", "mount_loss_scale", "numbers", "-", (), "mount loss-factor factors "
        "(plant = 'vehicle')", positive=True),
    key("robustness", "engine_mismatch", "tables", "", (), "the plant's engine against the "
        "controller's model: a list of tables, each a plant"),
    key("robustness.engine_mismatch[]", "ivc_deg_abdc", "number", "deg", None, "the plant's "
        "intake valve closing", lo=20.0, hi=140.0),
    key("robustness.engine_mismatch[]", "compression_ratio", "number", "-", None, "the "
        "plant's compression ratio", lo=4.0, hi=25.0),
    key("robustness.engine_mismatch[]", "friction_scale", "number", "-", None, "a factor on "
        "the breakaway, Coulomb and viscous friction", lo=0.2, hi=5.0),
    key("robustness", "resolver_offset_deg", "numbers", "deg", (), "MG1's resolver angle off "
        "by this much (sensors on)", extra="at most 45 deg each"),
    key("robustness", "dropped_edge", "numbers", "", (), "crank-wheel tooth positions whose "
        "edge is lost (sensors on)", extra="0 to 57"),
    key("robustness", "accel_bias_m_s2", "numbers", "m/s^2", (), "the accelerometer's bias "
        "(sensors on)", extra="at most 5 each"),
]

def _resolver(m: str) -> list[Key]:
    r = f"sensors.{m}_resolver"
    return [
        key("sensors", f"{m}_resolver", "table", "", None, f"{m.upper()}'s resolver with its "
            "resolver-to-digital converter"),
        key(r, "bits", "integer", "", 12, "resolution a revolution (12: the common RDC "
            "setting, e.g. AD2S1210)", lo=6, hi=24),
        key(r, "tracking_bandwidth_hz", "number", "Hz", 200.0, "the speed's tracking-loop "
            "bandwidth (assumption)", lo=1.0, hi=490.0),
        key(r, "noise_rad", "number", "rad", 2e-4, "angle noise rms (assumption, below one "
            "count)", nonnegative=True, hi=0.1),
        key(r, "offset_deg", "number", "deg", 0.0, "fixed angle offset", lo=-180.0, hi=180.0),
    ]


SENSORS = [
    key("", "sensors", "any", "", Varies("'ideal' (events); 'default' (observer-design)"),
        "'ideal': the plant's outputs exactly; 'default': production sensor models; or a "
        "[sensors] table", extra="'ideal', 'default' or a table"),
    key("sensors", "seed", "integer", "", 0, "seed of the sensors' noise", lo=0,
        hi=2**32 - 1),
    *_resolver("mg1"), *_resolver("mg2"),
    key("sensors", "crank_wheel", "table", "", None, "the crank's tooth wheel"),
    key("sensors.crank_wheel", "teeth", "integer", "", 60, "tooth pitch positions (60-2: the "
        "common pattern, Bosch Automotive Handbook)", lo=8, hi=720),
    key("sensors.crank_wheel", "missing", "integer", "", 2, "missing teeth (the gap for "
        "synchronisation)", lo=0, extra="at most teeth / 4"),
    key("sensors.crank_wheel", "timer_resolution_s", "number", "s", 1e-6, "edge time stamps' "
        "resolution (assumption: a 1 MHz capture timer)", positive=True, hi=1e-3),
    key("sensors", "wheel_speed", "table", "", None, "the ABS wheel-speed sensor"),
    key("sensors.wheel_speed", "teeth", "integer", "", 48, "teeth of the ABS wheel "
        "(production wheels carry 43 to 100)", lo=4, hi=400),
    key("sensors.wheel_speed", "timer_resolution_s", "number", "s", 1e-6, "edge time stamps' "
        "resolution (assumption)", positive=True, hi=1e-3),
    key("sensors", "accelerometer", "table", "", None, "a longitudinal accelerometer on the "
        "body (left out: none)"),
    key("sensors.accelerometer", "enabled", "boolean", "", True, "whether it is fitted (the "
        "default set has none)"),
    key("sensors.accelerometer", "noise_density", "number", "m/s^2/sqrt(Hz)", 1.5e-3, "white "
        "noise density (typical automotive MEMS: assumption)", nonnegative=True, hi=1.0),
    key("sensors.accelerometer", "bias_m_s2", "number", "m/s^2", 0.0, "bias (assumption)",
        lo=-5.0, hi=5.0),
    key("sensors.accelerometer", "bandwidth_hz", "number", "Hz", 50.0, "first-order low-pass "
        "bandwidth (assumption)", lo=1.0, hi=490.0),
]

VEHICLE_DOFS = ("powertrain_x", "powertrain_y", "powertrain_z", "powertrain_rx",
                "powertrain_ry", "powertrain_rz", "body_x", "body_z", "body_pitch", "body_roll",
                "wheel_z_fl", "wheel_z_fr", "wheel_z_rl", "wheel_z_rr", "crank", "carrier",
                "ring", "wheel_spin")


def plant(*, identify: bool = False) -> list[Key]:
    """The ``plant`` key and ``[vehicle_plant]`` (``identify``: an analysis's extra keys)."""
    out = [
        key("", "plant", "string", "", "driveline", "'driveline': the torsional chain alone; "
            "'vehicle': with the powertrain on its mounts, the body and the suspension",
            choices=("driveline", "vehicle")),
        key("", "vehicle_plant", "table", "", None, "the vehicle plant's options (plant = "
            "'vehicle')"),
        key("vehicle_plant", "fixed", "strings", "", (), "coordinates held fixed",
            choices=VEHICLE_DOFS),
    ]
    if identify:
        out += [
            key("vehicle_plant", "identify", "boolean", "", False, "fit the mounts, body and "
                "suspension to the paper's natural frequencies (Table 3)"),
            key("vehicle_plant", "prior", "string", "", "vehicle", "the fit's starting point",
                choices=("vehicle", "reference")),
            key("vehicle_plant", "starts", "integer", "", 1, "starts of the fit", lo=1, hi=8),
            key("vehicle_plant", "steady_rpm", "numbers", "rpm", (1000.0, 1400.0), "engine "
                "speeds of the steady responses (the paper's idle and charging, Sec. 3.2)",
                max_length=8, extra="300 to 6000 each"),
        ]
    return out


PAPER = [
    key("", "paper", "table", "", None, "someone's peak |a_x| to print beside these results"),
    key("paper", "source", "string", "", "", "where the numbers come from"),
    key("paper", "<event>", "table", "", None, "start or stop: a peak per strategy"),
    key("paper.<event>", "<strategy>", "number", "m/s^2", Varies("one per strategy given"),
        "the peak |a_x| of that strategy", positive=True),
]

_LIMITS = ("nominal_max_m_s2", "nominal_ratio_max", "perturbed_max_m_s2", "perturbed_ratio_max")
_LIMIT_TEXT = {"nominal_max_m_s2": "peak |a_x| on the nominal plant at most this",
               "nominal_ratio_max": "that peak over compensation_feedback's at most this",
               "perturbed_max_m_s2": "worst peak over the perturbed plants at most this",
               "perturbed_ratio_max": "worst perturbed peak over compensation_feedback's at "
                                      "most this"}


def targets(subtables: tuple[str, ...]) -> list[Key]:
    """``[targets]`` with the sub-tables ``subtables`` (the kind's strategies' own)."""
    out = [key("", "targets", "table", "", None, "targets the run is checked against (none "
               "set: none reported)")]
    for s in subtables:
        if s == "lmi_feedback":
            out += [key("targets", s, "table", "", None, "target of 'lmi_feedback'"),
                    key("targets.lmi_feedback", "estimator_ratio_max", "number", "-",
                        description="its peak over the same gain on the true states at most "
                        "this", positive=True)]
            continue
        who = "'ocp_feedback'" if s == "ocp_feedback" else "the observer-based strategies"
        out.append(key("targets", s, "table", "", None, f"targets of {who} (at least one "
                       "key)"))
        out += [key(f"targets.{s}", k, "number", "m/s^2" if k.endswith("m_s2") else "-", None,
                    _LIMIT_TEXT[k], nonnegative=True) for k in _LIMITS]
    return out
