"""The sensors a car has, and what the 1 kHz controller reads from them.

A :class:`SensorSet` is either ``"ideal"`` (the controller reads the plant's outputs exactly,
as every strategy did before sensors were modelled) or a set of models of production sensors:

* **MG1 and MG2 resolvers** (:class:`ResolverSpec`): the motor's mechanical angle plus white
  noise and a fixed offset, quantised to ``bits`` a revolution; the speed from a type-II
  tracking loop (an alpha-beta filter on the quantised angle, both poles at
  ``exp(-2 pi f_bw Ts)``) run at the controller's rate. The carrier angle follows from the two
  angles by the gear set's kinematics, ``theta_pc = (i02 theta_1 - i01 theta_2) / (i02 - i01)``.
* **Crank position from a 60-2 tooth wheel** (:class:`CrankWheelSpec`): an angle only at
  tooth edges (every 6 deg; no edges across the two missing teeth, which are the gap for
  synchronisation; optionally one edge that is never detected), each edge time-stamped with
  the timer's resolution. The controller's crank angle is the last edge's angle extrapolated
  with the speed of the last two edges, never past the next edge; the speed is bounded by one
  pitch over the time since the last edge (a stalled engine reads as slowing down). Before
  the first edges of a start the angle is the rest position (known from the last stop) and
  the speed zero.
* **Wheel speeds from the ABS sensors** (:class:`WheelSpeedSpec`): a pitch over the time
  between the last two edges of a ``teeth``-tooth wheel, updated only at edges (a few hundred
  a second at 30 km/h), time stamps quantised.
* **A longitudinal accelerometer** (:class:`AccelerometerSpec`, optional): the body's
  acceleration plus a bias and white noise of the stated density, through a first-order
  low-pass of the stated bandwidth.

What each sensor sees (:data:`SENSOR_INPUTS`, :mod:`hevopt.observed`): on the driveline plant
the chain's crank angle, motor speeds, wheel speed and body acceleration; on the vehicle plant
(``plant = "vehicle"``) the crank's angle and the motors' speeds relative to the housing (the
tooth wheel and the resolvers sit on it), the wheel's spin relative to the body (the ABS sensor
sits on the knuckle) and the body's fore-aft acceleration at its centre of gravity (the
accelerometer's tilt with the body's pitch left out).

Every sensor is sampled at the controller's sample instants; the controller's own delay
(``delay_periods``) is the simulation's, as before. The noise is drawn once per run from a
seeded generator (:func:`sensor_noise`), so a run is reproducible.

Sources of the defaults (each attribute's docstring repeats its own):
resolver 12 bits (the resolver-to-digital converters of traction drives resolve 10 to 16 bits
a revolution, 12 the common setting, e.g. Analog Devices AD2S1210 data sheet); tracking
bandwidth 200 Hz (assumption); angle noise 2e-4 rad rms (assumption, below one count); crank
wheel 60-2 (the common pattern of European and Japanese engines, Bosch Automotive Handbook);
timer resolution 1 us (assumption: a 1 MHz capture timer); ABS wheel 48 teeth (the brief's
value; production wheels carry 43 to 100 teeth, Bosch Automotive Handbook); accelerometer
noise density 1.5e-3 m/s^2/sqrt(Hz) (about 150 ug/sqrt(Hz), typical of automotive MEMS
accelerometers of ESC clusters: assumption), bandwidth 50 Hz (assumption), bias 0 (assumption).

The measurement model is one CasADi function (:func:`sensor_step`) with its own states, so the
event simulation carries it from period to period; :func:`measure` runs it over recorded
signals (tests, the estimator design's verification).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from functools import lru_cache
from typing import TYPE_CHECKING, Any

import numpy as np

from .config import Table

if TYPE_CHECKING:
    import casadi as ca

__all__ = [
    "IDEAL",
    "MEASUREMENTS",
    "SENSOR_INPUTS",
    "SENSOR_NOISES",
    "SENSOR_PARAMS",
    "SENSOR_STATES",
    "AccelerometerSpec",
    "CrankWheelSpec",
    "ResolverSpec",
    "SensorSet",
    "WheelSpeedSpec",
    "default_sensors",
    "measure",
    "parse_sensors",
    "sensor_initial_state",
    "sensor_noise",
    "sensor_param_vector",
    "sensor_step",
    "with_perturbation",
]

TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class ResolverSpec:
    """A motor's resolver with its resolver-to-digital converter.

    Attributes
    ----------
    bits
        Angle resolution, counts a mechanical revolution ``2^bits`` (12: the common setting of
        traction-drive resolver-to-digital converters, e.g. AD2S1210 data sheet).
    tracking_bandwidth_hz
        Bandwidth of the speed tracking loop (Hz): both poles of the alpha-beta loop at
        ``exp(-2 pi f Ts)`` (200 Hz: assumption).
    noise_rad
        White angle noise before quantisation, rms (rad; 2e-4: assumption, below one count).
    offset_rad
        Fixed error of the mechanical angle (rad; 0 nominal, a perturbation).
    """

    bits: int = 12
    tracking_bandwidth_hz: float = 200.0
    noise_rad: float = 2e-4
    offset_rad: float = 0.0

    @property
    def count_rad(self) -> float:
        """One count (rad)."""
        return TWO_PI / 2**self.bits


@dataclass(frozen=True)
class CrankWheelSpec:
    """The crank's tooth wheel.

    Attributes
    ----------
    teeth
        Tooth positions a revolution, missing ones included (60: Bosch Automotive Handbook).
    missing
        Missing teeth (the gap for synchronisation; 2).
    timer_resolution_s
        Resolution of the edge time stamps (s; 1e-6: assumption, a 1 MHz capture timer).
    dropped_edge
        One tooth position (0 .. teeth - missing - 1) whose edge is never detected (a
        perturbation: a damaged tooth or a lost capture); ``None`` nominal.
    """

    teeth: int = 60
    missing: int = 2
    timer_resolution_s: float = 1e-6
    dropped_edge: int | None = None

    @property
    def pitch_rad(self) -> float:
        return TWO_PI / self.teeth


@dataclass(frozen=True)
class WheelSpeedSpec:
    """The ABS wheel-speed sensors (one wheel of the driven axle is modelled).

    Attributes
    ----------
    teeth
        Teeth of the tone wheel (48: the brief's value; production wheels carry 43 to 100).
    timer_resolution_s
        Resolution of the edge time stamps (s; 1e-6: assumption).
    """

    teeth: int = 48
    timer_resolution_s: float = 1e-6

    @property
    def pitch_rad(self) -> float:
        return TWO_PI / self.teeth


@dataclass(frozen=True)
class AccelerometerSpec:
    """A longitudinal accelerometer on the body.

    Attributes
    ----------
    enabled
        Whether the car has one (default: no).
    noise_density
        White noise density ((m/s^2)/sqrt(Hz); 1.5e-3, about 150 ug/sqrt(Hz): assumption,
        typical of automotive MEMS accelerometers).
    bias_m_s2
        Constant bias (m/s^2; 0 nominal, a perturbation).
    bandwidth_hz
        First-order low-pass (Hz; 50: assumption).
    """

    enabled: bool = False
    noise_density: float = 1.5e-3
    bias_m_s2: float = 0.0
    bandwidth_hz: float = 50.0


@dataclass(frozen=True)
class SensorSet:
    """What the controller measures.

    Attributes
    ----------
    ideal
        ``True``: the plant's outputs, exactly (the other fields are then unused).
    mg1, mg2, crank, wheel, accelerometer
        The sensor models.
    seed
        Seed of the noise generator (:func:`sensor_noise`).
    """

    ideal: bool = False
    mg1: ResolverSpec = field(default_factory=ResolverSpec)
    mg2: ResolverSpec = field(default_factory=ResolverSpec)
    crank: CrankWheelSpec = field(default_factory=CrankWheelSpec)
    wheel: WheelSpeedSpec = field(default_factory=WheelSpeedSpec)
    accelerometer: AccelerometerSpec = field(default_factory=AccelerometerSpec)
    seed: int = 0

    @property
    def label(self) -> str:
        return "ideal" if self.ideal else "sensors"

    def to_dict(self) -> dict[str, Any]:
        if self.ideal:
            return {"kind": "ideal"}
        return {"kind": "sensors", "seed": self.seed,
                "mg1_resolver": vars(self.mg1).copy(), "mg2_resolver": vars(self.mg2).copy(),
                "crank_wheel": vars(self.crank).copy(), "wheel_speed": vars(self.wheel).copy(),
                "accelerometer": vars(self.accelerometer).copy()}


IDEAL = SensorSet(ideal=True)
"""The plant's outputs, exactly."""


def default_sensors() -> SensorSet:
    """The default sensor set (every default with its source: the module docstring)."""
    return SensorSet()


# ---------------------------------------------------------------------------------------------
# the [sensors] table

def _resolver(t: Table | None, d: ResolverSpec) -> ResolverSpec:
    if t is None:
        return d
    out = ResolverSpec(bits=t.integer("bits", d.bits, lo=6, hi=24),
                       tracking_bandwidth_hz=t.number("tracking_bandwidth_hz",
                                                      d.tracking_bandwidth_hz, lo=1.0, hi=490.0),
                       noise_rad=t.number("noise_rad", d.noise_rad, nonnegative=True, hi=0.1),
                       offset_rad=math.radians(t.number("offset_deg", 0.0, lo=-180.0,
                                                        hi=180.0)))
    t.done()
    return out


def parse_sensors(value: Any, file: str, key: str = "sensors") -> SensorSet:
    """``sensors = "ideal"``, ``sensors = "default"``, or a ``[sensors]`` table::

        [sensors]
        seed = 0
        mg1_resolver = { bits = 12, tracking_bandwidth_hz = 200.0, noise_rad = 2e-4,
                         offset_deg = 0.0 }
        mg2_resolver = { ... }
        crank_wheel = { teeth = 60, missing = 2, timer_resolution_s = 1e-6 }
        wheel_speed = { teeth = 48, timer_resolution_s = 1e-6 }
        accelerometer = { enabled = false, noise_density = 1.5e-3, bias_m_s2 = 0.0,
                          bandwidth_hz = 50.0 }

    Every key may be left out for its default (:class:`SensorSet`). ``value`` ``None``
    (absent) gives the default sensors.

    Raises
    ------
    ProblemError
        For a value out of range or an unknown key.
    """
    from .errors import ProblemError

    if value is None:
        return default_sensors()
    if isinstance(value, str):
        if value == "ideal":
            return IDEAL
        if value == "default":
            return default_sensors()
        raise ProblemError(file, key, value, "allowed: 'ideal', 'default' or a [sensors] table")
    if not isinstance(value, dict):
        raise ProblemError(file, key, value, "allowed: 'ideal', 'default' or a [sensors] table")
    t = Table(value, file, key)
    d = SensorSet()
    seed = t.integer("seed", 0, lo=0, hi=2**32 - 1)
    mg1 = _resolver(t.table("mg1_resolver", None), d.mg1)
    mg2 = _resolver(t.table("mg2_resolver", None), d.mg2)
    ct = t.table("crank_wheel", None)
    crank = d.crank
    if ct is not None:
        teeth = ct.integer("teeth", d.crank.teeth, lo=8, hi=720)
        missing = ct.integer("missing", d.crank.missing, lo=0, hi=max(0, teeth // 4))
        crank = CrankWheelSpec(teeth=teeth, missing=missing,
                               timer_resolution_s=ct.number("timer_resolution_s",
                                                            d.crank.timer_resolution_s,
                                                            positive=True, hi=1e-3))
        ct.done()
    wt = t.table("wheel_speed", None)
    wheel = d.wheel
    if wt is not None:
        wheel = WheelSpeedSpec(teeth=wt.integer("teeth", d.wheel.teeth, lo=4, hi=400),
                               timer_resolution_s=wt.number("timer_resolution_s",
                                                            d.wheel.timer_resolution_s,
                                                            positive=True, hi=1e-3))
        wt.done()
    at = t.table("accelerometer", None)
    acc = d.accelerometer
    if at is not None:
        acc = AccelerometerSpec(
            enabled=at.boolean("enabled", True),
            noise_density=at.number("noise_density", acc.noise_density, nonnegative=True,
                                    hi=1.0),
            bias_m_s2=at.number("bias_m_s2", acc.bias_m_s2, lo=-5.0, hi=5.0),
            bandwidth_hz=at.number("bandwidth_hz", acc.bandwidth_hz, lo=1.0, hi=490.0))
        at.done()
    t.done()
    return SensorSet(mg1=mg1, mg2=mg2, crank=crank, wheel=wheel, accelerometer=acc, seed=seed)


def with_perturbation(s: SensorSet, *, resolver_offset_rad: float = 0.0,
                      dropped_edge: int | None = None, accel_bias_m_s2: float = 0.0
                      ) -> SensorSet:
    """``s`` with a sensor fault: an offset on MG1's resolver, a crank edge never detected,
    a bias on the accelerometer (ideal sensors are returned unchanged)."""
    if s.ideal:
        return s
    out = s
    if resolver_offset_rad:
        out = replace(out, mg1=replace(out.mg1, offset_rad=out.mg1.offset_rad
                                       + resolver_offset_rad))
    if dropped_edge is not None:
        out = replace(out, crank=replace(out.crank, dropped_edge=dropped_edge))
    if accel_bias_m_s2:
        out = replace(out, accelerometer=replace(
            out.accelerometer, bias_m_s2=out.accelerometer.bias_m_s2 + accel_bias_m_s2))
    return out


# ---------------------------------------------------------------------------------------------
# the measurement model

SENSOR_INPUTS = ("theta_e", "w_mg1", "w_mg2", "w_w", "a_x")
"""What the sensors see of the plant at a sample: crank angle (rad, unwrapped), motor speeds
(rad/s), wheel speed (rad/s), body acceleration (m/s^2) (on the vehicle plant: relative to the
housing, the wheel's relative to the body; the module docstring)."""

SENSOR_NOISES = ("n_mg1", "n_mg2", "n_acc")
"""Per-sample noises: resolver angle noises (rad), accelerometer noise (m/s^2)."""

SENSOR_STATES = (
    "th1", "th2", "thw", "w1_prev", "w2_prev", "ww_prev", "the_prev",  # true angles, last speeds
    "r1_th", "r1_w", "r2_th", "r2_w",                     # resolver tracking loops
    "c_t_last", "c_a_last", "c_t_prev", "c_a_prev", "c_edges",  # crank: last two edges
    "w_t_last", "w_a_last", "w_t_prev", "w_a_prev",      # wheel: last two edges
    "acc",                                               # accelerometer low-pass
)
"""The measurement model's states (s, rad, rad/s, m/s^2)."""

MEASUREMENTS = ("theta_mg1", "theta_mg2", "w_mg1", "w_mg2", "theta_pc", "theta_e", "w_e",
                "crank_edge", "crank_synced", "w_w", "a_x")
"""What the controller reads: resolver angles (rad, quantised) and tracked speeds (rad/s), the
carrier angle from the resolvers (rad), crank angle (rad) and speed (rad/s) from the tooth
wheel, 1 at a sample with a new crank edge, 1 once two edges were seen, wheel speed (rad/s),
accelerometer (m/s^2; 0 without one)."""

SENSOR_PARAMS = ("Ts", "i01", "i02",
                 "q1", "g1_1", "g2_1", "off1", "q2", "g1_2", "g2_2", "off2",
                 "c_pitch", "c_teeth", "c_missing", "c_res", "c_drop",
                 "w_pitch", "w_res",
                 "acc_on", "acc_bias", "acc_alpha")
"""Order of the measurement model's parameter vector (:func:`sensor_param_vector`)."""


def _tracking_gains(f_hz: float, Ts: float) -> tuple[float, float]:
    """Alpha-beta gains with both poles at ``r = exp(-2 pi f Ts)``: the loop's characteristic
    polynomial ``z^2 - (2 - g1 - g2) z + (1 - g1)`` is ``(z - r)^2``."""
    r = math.exp(-TWO_PI * f_hz * Ts)
    return 1.0 - r * r, (1.0 - r) ** 2


def sensor_param_vector(s: SensorSet, Ts: float, i01: float, i02: float) -> np.ndarray:
    """The parameters of :func:`sensor_step` (:data:`SENSOR_PARAMS`) for a sensor set."""
    g11, g21 = _tracking_gains(s.mg1.tracking_bandwidth_hz, Ts)
    g12, g22 = _tracking_gains(s.mg2.tracking_bandwidth_hz, Ts)
    acc = s.accelerometer
    vals = dict(Ts=Ts, i01=i01, i02=i02,
                q1=s.mg1.count_rad, g1_1=g11, g2_1=g21, off1=s.mg1.offset_rad,
                q2=s.mg2.count_rad, g1_2=g12, g2_2=g22, off2=s.mg2.offset_rad,
                c_pitch=s.crank.pitch_rad, c_teeth=float(s.crank.teeth),
                c_missing=float(s.crank.missing), c_res=s.crank.timer_resolution_s,
                c_drop=-1.0 if s.crank.dropped_edge is None else float(s.crank.dropped_edge),
                w_pitch=s.wheel.pitch_rad, w_res=s.wheel.timer_resolution_s,
                acc_on=1.0 if acc.enabled else 0.0, acc_bias=acc.bias_m_s2,
                acc_alpha=1.0 - math.exp(-TWO_PI * acc.bandwidth_hz * Ts))
    return np.array([vals[k] for k in SENSOR_PARAMS], dtype=float)


def sensor_noise(s: SensorSet, n: int, Ts: float, stream: int = 0) -> np.ndarray:
    """The per-sample noises ``(3, n)`` (:data:`SENSOR_NOISES`), from ``numpy``'s PCG64 seeded
    with ``(s.seed, stream)``; the accelerometer's is white of density ``noise_density`` up to
    the Nyquist frequency, ``sigma = rho sqrt(1 / (2 Ts))``."""
    rng = np.random.default_rng([s.seed, stream])
    z = rng.standard_normal((3, n))
    sig = np.array([s.mg1.noise_rad, s.mg2.noise_rad,
                    s.accelerometer.noise_density * math.sqrt(0.5 / Ts)])
    return sig[:, None] * z


def sensor_initial_state(s: SensorSet, Ts: float, t0: float, y0: Mapping[str, float],
                         i01: float, i02: float, theta_pc0: float,
                         engine_running: bool) -> np.ndarray:
    """The model's state one sample before ``t0``, in a steady state at the speeds of ``y0``
    (:data:`SENSOR_INPUTS`): resolvers tracking, the wheel's edges at the cruising speed, the
    crank's at idle when ``engine_running`` (a stop), none yet at rest (a start)."""
    w1, w2, ww, we = (float(y0[k]) for k in ("w_mg1", "w_mg2", "w_w", "w_e"))
    th_e = float(y0["theta_e"])
    # motor angles consistent with the carrier angle (the ring's angle is arbitrary: 0)
    th1 = (1 - i01) * theta_pc0 - Ts * w1
    th2 = (1 - i02) * theta_pc0 - Ts * w2
    t_prev = t0 - Ts
    cp = s.crank.pitch_rad
    if engine_running and we > 0:
        a_last = math.floor((th_e - Ts * we) / cp) * cp
        c = [t_prev - (th_e - Ts * we - a_last) / we, a_last,
             t_prev - (th_e - Ts * we - a_last + cp) / we, a_last - cp, 2.0]
    else:
        c = [t_prev, th_e, t_prev, th_e, 0.0]
    # the wheel half a pitch past an edge one sample before t0
    wp = s.wheel.pitch_rad
    wt = t_prev - 0.5 * wp / ww if ww > 0 else t_prev
    wheel = [wt, 0.0, wt - wp / ww if ww > 0 else t_prev, -wp]
    return np.array([th1, th2, 0.5 * wp, w1, w2, ww, th_e - Ts * we,
                     th1, w1, th2, w2, *c, *wheel, float(y0["a_x"])], dtype=float)


@lru_cache(maxsize=1)
def sensor_step() -> ca.Function:
    """One sample of the sensors.

    ``(s[21], y[5], t, noise[3], sp[21]) -> (s_next[21], m[11])``: ``s`` as
    :data:`SENSOR_STATES`, ``y`` as :data:`SENSOR_INPUTS` (the plant at sample time ``t``,
    s), ``noise`` as :data:`SENSOR_NOISES`, ``sp`` as :data:`SENSOR_PARAMS`, ``m`` as
    :data:`MEASUREMENTS`. Angles are unwrapped (a resolver-to-digital converter's tracking
    loop unwraps its angle; the crank's count of edges does the same).
    """
    import casadi as ca

    s = ca.SX.sym("s", len(SENSOR_STATES))
    y = ca.SX.sym("y", len(SENSOR_INPUTS))
    t = ca.SX.sym("t")
    nz = ca.SX.sym("noise", len(SENSOR_NOISES))
    sp = ca.SX.sym("sp", len(SENSOR_PARAMS))
    S = {k: s[i] for i, k in enumerate(SENSOR_STATES)}
    Y = {k: y[i] for i, k in enumerate(SENSOR_INPUTS)}
    P = {k: sp[i] for i, k in enumerate(SENSOR_PARAMS)}
    Ts = P["Ts"]
    # true angles by the trapezoidal rule between samples (far below one count)
    th1 = S["th1"] + 0.5 * Ts * (Y["w_mg1"] + S["w1_prev"])
    th2 = S["th2"] + 0.5 * Ts * (Y["w_mg2"] + S["w2_prev"])
    thw = S["thw"] + 0.5 * Ts * (Y["w_w"] + S["ww_prev"])

    def resolver(th: Any, noise: Any, q: Any, g1: Any, g2: Any, off: Any, r_th: Any,
                 r_w: Any) -> tuple[Any, Any, Any]:
        meas = q * ca.floor((th + off + noise) / q + 0.5)
        pred = r_th + Ts * r_w
        e = meas - pred
        return meas, pred + g1 * e, r_w + g2 * e / Ts

    m1, r1_th, r1_w = resolver(th1, nz[0], P["q1"], P["g1_1"], P["g2_1"], P["off1"],
                               S["r1_th"], S["r1_w"])
    m2, r2_th, r2_w = resolver(th2, nz[1], P["q2"], P["g1_2"], P["g2_2"], P["off2"],
                               S["r2_th"], S["r2_w"])
    i01, i02 = P["i01"], P["i02"]
    theta_pc = (i02 * m1 - i01 * m2) / (i02 - i01)

    # crank: the last real edge at or before the angle
    p, teeth, missing = P["c_pitch"], P["c_teeth"], P["c_missing"]
    th_e, th_prev = Y["theta_e"], S["the_prev"]
    J = ca.floor(th_e / p)
    slot = J - teeth * ca.floor(J / teeth)
    last_real = teeth - missing - 1
    J = ca.if_else(slot > last_real, J - (slot - last_real), J)
    slot = ca.if_else(slot > last_real, last_real, slot)
    dropped = ca.logic_and(P["c_drop"] >= 0, slot == P["c_drop"])
    J = ca.if_else(dropped, J - ca.if_else(slot == 0, 1 + missing, 1), J)
    slot = ca.if_else(dropped, ca.if_else(slot == 0, last_real, slot - 1), slot)
    # an edge counts once, passing forward beyond the last one counted (a sensor without
    # direction sees an engine resting on an edge chatter; the count would not)
    new = ca.logic_and(ca.logic_and(J * p > th_prev, th_e > th_prev),
                       J * p > S["c_a_last"] + 0.5 * p)
    a_new = J * p
    t_new = t - Ts * (th_e - a_new) / ca.fmax(th_e - th_prev, 1e-12)
    t_new = P["c_res"] * ca.floor(t_new / P["c_res"] + 0.5)
    c_t_prev = ca.if_else(new, S["c_t_last"], S["c_t_prev"])
    c_a_prev = ca.if_else(new, S["c_a_last"], S["c_a_prev"])
    c_t_last = ca.if_else(new, t_new, S["c_t_last"])
    c_a_last = ca.if_else(new, a_new, S["c_a_last"])
    c_edges = ca.if_else(new, ca.fmin(S["c_edges"] + 1, 2), S["c_edges"])
    synced = c_edges >= 2
    # the next real edge (across the gap after the last tooth; a dropped edge is not known)
    to_next = p * ca.if_else(slot == last_real, 1 + missing, 1)
    age = t - c_t_last
    w_edges = (c_a_last - c_a_prev) / ca.fmax(c_t_last - c_t_prev, P["c_res"])
    w_e = ca.if_else(synced, ca.fmin(w_edges, to_next / ca.fmax(age, P["c_res"])), 0.0)
    theta_e = c_a_last + ca.if_else(synced, ca.fmin(w_e * age, to_next * (1 - 1e-9)), 0.0)
    theta_e = ca.if_else(c_edges >= 1, theta_e, S["c_a_last"])

    # wheel: pitch over the time between the last two edges
    wp = P["w_pitch"]
    Jw = ca.floor(thw / wp)
    thw_prev = S["thw"]
    new_w = ca.logic_and(Jw * wp > thw_prev, thw > thw_prev)
    tw_new = t - Ts * (thw - Jw * wp) / ca.fmax(thw - thw_prev, 1e-12)
    tw_new = P["w_res"] * ca.floor(tw_new / P["w_res"] + 0.5)
    w_t_prev = ca.if_else(new_w, S["w_t_last"], S["w_t_prev"])
    w_a_prev = ca.if_else(new_w, S["w_a_last"], S["w_a_prev"])
    w_t_last = ca.if_else(new_w, tw_new, S["w_t_last"])
    w_a_last = ca.if_else(new_w, Jw * wp, S["w_a_last"])
    w_w = (w_a_last - w_a_prev) / ca.fmax(w_t_last - w_t_prev, P["w_res"])

    acc = S["acc"] + P["acc_alpha"] * (Y["a_x"] + P["acc_bias"] + nz[2] - S["acc"])
    s_next = ca.vertcat(th1, th2, thw, Y["w_mg1"], Y["w_mg2"], Y["w_w"], th_e,
                        r1_th, r1_w, r2_th, r2_w,
                        c_t_last, c_a_last, c_t_prev, c_a_prev, c_edges,
                        w_t_last, w_a_last, w_t_prev, w_a_prev, acc)
    m = ca.vertcat(m1, m2, r1_w, r2_w, theta_pc, theta_e, w_e, new, synced, w_w,
                   P["acc_on"] * acc)
    return ca.Function("sensor_step", [s, y, t, nz, sp], [s_next, m],
                       ["s", "y", "t", "noise", "sp"], ["s_next", "m"])


def measure(s: SensorSet, t: np.ndarray, signals: Mapping[str, np.ndarray], *,
            i01: float, i02: float, theta_pc0: float, engine_running: bool,
            stream: int = 0) -> dict[str, np.ndarray]:
    """Run the sensors over recorded plant signals (:data:`SENSOR_INPUTS` at the times ``t``,
    s, evenly spaced); returns each of :data:`MEASUREMENTS` ``(n,)``. Ideal sensors return the
    signals themselves (the carrier angle ``theta_pc`` from ``signals`` when given)."""
    t = np.asarray(t, dtype=float)
    n = t.size
    if s.ideal:
        out = {k: np.asarray(signals[k], dtype=float) for k in SENSOR_INPUTS}
        out.update(w_e=np.asarray(signals.get("w_e", np.gradient(out["theta_e"], t))),
                   crank_edge=np.ones(n), crank_synced=np.ones(n))
        if "theta_pc" in signals:
            out["theta_pc"] = np.asarray(signals["theta_pc"], dtype=float)
        return out
    Ts = float(t[1] - t[0])
    y = np.vstack([np.asarray(signals[k], dtype=float) for k in SENSOR_INPUTS])
    y0 = {k: float(y[i, 0]) for i, k in enumerate(SENSOR_INPUTS)}
    y0["w_e"] = float(signals["w_e"][0]) if "w_e" in signals else 0.0
    s0 = sensor_initial_state(s, Ts, float(t[0]), y0, i01, i02, theta_pc0, engine_running)
    sp = sensor_param_vector(s, Ts, i01, i02)
    noise = sensor_noise(s, n, Ts, stream)
    sim = _sensor_run(n)
    _, m = sim(s0, y, t.reshape(1, -1), noise, np.tile(sp[:, None], (1, n)))
    m = np.array(m)
    return {k: m[i] for i, k in enumerate(MEASUREMENTS)}


@lru_cache(maxsize=8)
def _sensor_run(n: int) -> ca.Function:
    f = sensor_step()
    return f.mapaccum("sensor_run", n)
