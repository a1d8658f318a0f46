"""Engine start and stop events on the torsional plant, under any :class:`Strategy`.

The events
----------
``start``
    The car cruises in electric mode at ``speed`` with the engine at rest at ``rest_crank``;
    from ``t = 0`` the motors crank the engine along a planned speed profile to idle in
    ``ramp_time``, the engine fires ``fire_delay`` after reaching idle (combustion builds up over
    ``fire_ramp``) and then idles.
``stop``
    The engine idles (fired) while the car cruises; at ``t = 0`` the fuel is cut (combustion dies
    over ``fire_ramp``) and the motors run the engine down to rest along a planned profile in
    ``ramp_time``, through the region near 400 rpm; the carrier is then held at rest.

Both start ``pre_time`` before ``t = 0`` (steady cruise or idle, so the idle vibration has
settled) and end ``duration`` after it. Metrics are taken over ``t >= 0``.

The controller
--------------
See :mod:`hevopt.controller` (what it does every sample, its limits and the battery rule).

Simulation
----------
One controller period is one CasADi function: measure, compute the command, integrate the plant
over the period with ``substeps`` classic Runge-Kutta (RK4) steps under the held command. It is
chained over the event with ``mapaccum``, so a whole event is one call into CasADi's virtual
machine (:func:`event_simulator`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from functools import lru_cache
from typing import Any

import casadi as ca
import numpy as np

from .controller import (
    CONTROLLER_LOG,
    CTRL_PARAMS,
    SCHEDULE,
    controller_gearset,
    controller_param_vector,
    event_controller,
)
from .errors import NoSolutionError
from .metrics import EventMetrics, event_goal, event_metrics
from .models.engine import ENGINE_PARAMS, engine_param_vector, engine_torque
from .models.gearset import gearset_inverse_dynamics
from .numerics import cubic_ramp, cubic_ramp_slope, rk4_step
from .params import VehicleParams
from .period import _period_function
from .plant import (
    DRIVELINE,
    PLANT_OUTPUTS,
    PLANT_PARAMS,
    PLANT_STATES,
    PlantConfig,
    VehicleLinearModel,
    plant_param_vector,
    vehicle_initial_state,
)
from .sensors import IDEAL, SensorSet
from .strategies import Strategy

__all__ = [
    "CONTROLLER_LOG",
    "CTRL_PARAMS",
    "EVENTS",
    "EVENT_DEFAULTS",
    "GRAVITY_M_S2",
    "LOG_NAMES",
    "NOMINAL",
    "PROFILES",
    "SCHEDULE",
    "EventRun",
    "EventSetup",
    "EventSpec",
    "PlantPerturbation",
    "controller_param_vector",
    "event_controller",
    "event_setup",
    "event_simulator",
    "initial_crank_angle",
    "initial_state",
    "log_names",
    "rk4_step",
    "road_load_nm",
    "run_event",
    "simulate_arrays",
    "speed_profile",
    "with_spec",
]

EVENTS = ("start", "stop")
PROFILES = ("linear", "cubic", "quintic")
GRAVITY_M_S2 = 9.80665
"""Standard gravity (m/s^2, CGPM 1901)."""

_BY_EVENT: float = float("nan")
"""Default of the :class:`EventSpec` fields that depend on the event (:data:`EVENT_DEFAULTS`);
recognised by identity, so a caller's own NaN is not taken for it."""

EVENT_DEFAULTS: dict[str, dict[str, float]] = {
    "start": {"ramp_time_s": 1.0, "pre_time_s": 0.1, "fire_delay_s": 0.05, "fire_ramp_s": 0.1},
    "stop": {"ramp_time_s": 0.8, "pre_time_s": 0.5, "fire_delay_s": 0.0, "fire_ramp_s": 0.03},
}
"""The event-dependent defaults of :class:`EventSpec` (s): ``problems/paper-start-stop.toml``'s
``[start]`` and ``[stop]``."""


@dataclass(frozen=True)
class EventSpec:
    """One start or stop event (SI units).

    Attributes
    ----------
    event
        ``"start"`` or ``"stop"``.
    speed_m_s
        Cruising speed in electric mode (m/s).
    ramp_time_s
        Duration of the planned engine-speed ramp, rest to idle or idle to rest (s).
    profile
        Shape of the ramp: ``"linear"``, ``"cubic"`` (3 s^2 - 2 s^3, acceleration continuous)
        or ``"quintic"`` (10 s^3 - 15 s^4 + 6 s^5, jerk continuous).
    pre_time_s, duration_s
        Simulated time before and after ``t = 0`` (s).
    fire_delay_s, fire_ramp_s
        Start: ignition this long after the ramp ends; combustion (``fired``) rises from 0 to 1
        (start) or falls from 1 to 0 from the fuel cut (stop) over ``fire_ramp_s``, cubically.
    rest_crank_rad
        Crank angle at rest, from cylinder 1's firing TDC (rad): where the engine rests before
        a start; where the run-down of a stop is planned to end (stop-position control: the
        crank angle at the fuel cut is chosen so that the planned profile ends there).
    rolling_resistance, drag_area_m2, air_density_kg_m3
        Road load at the cruising speed, ``m g c_r + rho C_d A v^2 / 2``, held constant.
    control_period_s
        Controller sample time (s).
    substeps
        RK4 steps per control period.
    delay_periods
        Periods between a measurement and the command it produces reaching the motors (0 or 1).
    speed_loop_hz, speed_loop_damping
        Natural frequency (Hz) and damping ratio of the engine-speed tracking loop, in the
        rigid model; 0 Hz switches it off.
    lead_compensation
        Evaluate the compensation's ripple at the crank angle the engine will have when the
        command acts (measured angle + speed x (delay + motor lag)) instead of at the measured
        angle. Off reproduces the paper's scheme (and is better on this plant: the damper
        delays the ripple on its way to the carrier).

    Defaults. Every field but ``event`` has one: the setting of ``problems/paper-start-stop.toml``
    (where each is sourced), so ``EventSpec("start")`` is that file's start. The catalogue
    files still set every value explicitly; these defaults serve Python callers.

    * cruise: ``speed_m_s`` 30 km/h (assumption: urban electric-mode cruise; the paper gives
      no speed), ``rolling_resistance`` 0.010 (passenger-car tyre on asphalt, 0.008-0.012),
      ``drag_area_m2`` 0.60 (C_d A of a compact sedan), ``air_density_kg_m3`` 1.2 (ISO 2533
      atmosphere near sea level, 20 C);
    * ``profile`` ``"cubic"`` (acceleration continuous), ``rest_crank_rad`` 90 deg (balanced
      rest position of an inline 4), ``duration_s`` 1.5 s (start: ramp, ignition, 0.4 s of
      idle);
    * by event (:data:`EVENT_DEFAULTS`), start / stop: ``ramp_time_s`` 1.0 / 0.8 s (problem
      parameters: the paper says the stop is quicker), ``pre_time_s`` 0.1 / 0.5 s (steady
      cruise; idle long enough for the start-up transient to settle), ``fire_delay_s`` 0.05 /
      0 s (ignition about one cycle after reaching idle; a stop has none), ``fire_ramp_s``
      0.1 / 0.03 s (combustion builds up over about one engine cycle at 1000 rpm; dies within
      one firing interval);
    * controller: ``control_period_s`` 1 ms (1 kHz, zero-order hold), ``substeps`` 2
      (``a_x`` converges to 6e-7 m/s^2), ``delay_periods`` 1 (one period of computation
      delay), ``speed_loop_hz`` 0.5 Hz and ``speed_loop_damping`` 1.0 (assumptions, see the
      file), ``lead_compensation`` off (the paper's scheme).
    """

    event: str
    speed_m_s: float = 30.0 * (1 / 3.6)  # as the files' speed_kmh is converted
    ramp_time_s: float = _BY_EVENT
    profile: str = "cubic"
    pre_time_s: float = _BY_EVENT
    duration_s: float = 1.5
    fire_delay_s: float = _BY_EVENT
    fire_ramp_s: float = _BY_EVENT
    rest_crank_rad: float = math.pi / 2
    rolling_resistance: float = 0.010
    drag_area_m2: float = 0.60
    air_density_kg_m3: float = 1.2
    control_period_s: float = 1e-3
    substeps: int = 2
    delay_periods: int = 1
    speed_loop_hz: float = 0.5
    speed_loop_damping: float = 1.0
    lead_compensation: bool = False

    def __post_init__(self) -> None:
        if self.event not in EVENTS:
            raise ValueError(f"event must be one of {EVENTS}")
        for name, value in EVENT_DEFAULTS[self.event].items():
            if getattr(self, name) is _BY_EVENT:  # identity: the sentinel, not any NaN
                object.__setattr__(self, name, value)
        if self.profile not in PROFILES:
            raise ValueError(f"profile must be one of {PROFILES}")
        if self.delay_periods not in (0, 1):
            raise ValueError("delay_periods must be 0 or 1")

    @property
    def samples(self) -> int:
        """Number of controller periods simulated."""
        return int(round((self.pre_time_s + self.duration_s) / self.control_period_s))


@dataclass(frozen=True)
class PlantPerturbation:
    """A plant that differs from the controller's nominal model.

    Attributes
    ----------
    label
        Name in result files, e.g. ``"k_b+20%"``.
    ripple_scale
        Factor on the engine's torque ripple.
    crank_error_rad
        Error of the controller's crank-angle measurement (rad, added to the true angle).
    k_b_scale
        Factor on the half-shaft and tyre stiffnesses ``k_Ds`` and ``k_Ti`` together, so the
        two-mass ``k_b`` of Eq. (23) scales by exactly this factor.
    mass_scale
        Factor on the vehicle's mass (and so on ``J_Bd = m r_w^2``).
    mount_stiffness_scale
        Vehicle plant: factor on the engine mounts' dynamic stiffness (their damping follows at
        the same loss factor), e.g. 1.2 for rubber stiffened by cold.
    mount_loss_scale
        Vehicle plant: factor on the mounts' loss factor (their damping alone).
    damper_damping_scale
        Factor on the torsional damper's damping ``c_Dp`` (the number the compensation's
        success hinges on, and the least certain of the chain's).
    engine_changes, resolver_offset_rad, dropped_edge, accel_bias_m_s2
        The plant's engine against the controller's model and the sensors' faults
        (:mod:`hevopt.perturb`).
    """

    label: str = "nominal"
    ripple_scale: float = 1.0
    crank_error_rad: float = 0.0
    k_b_scale: float = 1.0
    mass_scale: float = 1.0
    mount_stiffness_scale: float = 1.0
    mount_loss_scale: float = 1.0
    damper_damping_scale: float = 1.0
    engine_changes: tuple[tuple[str, float], ...] = ()
    resolver_offset_rad: float = 0.0
    dropped_edge: int | None = None
    accel_bias_m_s2: float = 0.0

    def sensors(self, s: SensorSet) -> SensorSet:
        """The sensors of this plant: ``s`` with this perturbation's faults."""
        from .perturb import faulty_sensors

        return faulty_sensors(self, s)

    def plant_vehicle(self, v: VehicleParams) -> VehicleParams:
        """The plant's vehicle: ``v`` with this perturbation's stiffness and mass (on a
        vehicle with the vehicle plant's tables, the added or removed mass is the body's:
        payload, ``(mass_scale - 1) mass_kg``) and its engine."""
        if self.engine_changes:
            from .perturb import engine_variant

            v = replace(v, engine=engine_variant(v.engine, dict(self.engine_changes)))
        if self.k_b_scale == 1.0 and self.mass_scale == 1.0 and self.damper_damping_scale == 1.0:
            return v
        out = v.with_changes(k_Ds=v.compliance.k_Ds * self.k_b_scale,
                             k_Ti=v.compliance.k_Ti * self.k_b_scale,
                             c_Dp=v.compliance.c_Dp * self.damper_damping_scale,
                             mass_kg=v.inertia.mass_kg * self.mass_scale)
        if v.plant is not None and self.mass_scale != 1.0:
            body = replace(v.plant.body, mass_kg=v.plant.body.mass_kg
                           + (self.mass_scale - 1.0) * v.inertia.mass_kg)
            if body.mass_kg <= 0:
                raise ValueError(f"mass_scale {self.mass_scale:g} leaves the body no mass")
            out = replace(out, plant=replace(v.plant, body=body))
        return out

    def to_dict(self) -> dict[str, Any]:
        out = {"label": self.label, "ripple_scale": self.ripple_scale,
               "crank_error_deg": math.degrees(self.crank_error_rad),
               "k_b_scale": self.k_b_scale, "mass_scale": self.mass_scale}
        if self.mount_stiffness_scale != 1.0 or self.mount_loss_scale != 1.0:
            out.update(mount_stiffness_scale=self.mount_stiffness_scale,
                       mount_loss_scale=self.mount_loss_scale)
        if self.damper_damping_scale != 1.0:
            out["damper_damping_scale"] = self.damper_damping_scale
        if self.engine_changes or self.resolver_offset_rad or self.dropped_edge is not None \
                or self.accel_bias_m_s2:
            from .perturb import fault_dict

            out.update(fault_dict(self))
        return out


NOMINAL = PlantPerturbation()


def speed_profile(s: np.ndarray, profile: str) -> tuple[np.ndarray, np.ndarray]:
    """Shape ``S(s)`` and its slope ``dS/ds`` for ``s`` in [0, 1] (clipped outside)."""
    s = np.clip(np.asarray(s, dtype=float), 0.0, 1.0)
    if profile == "linear":
        inside = (s > 0) & (s < 1)
        return s, inside.astype(float)
    if profile == "cubic":
        return cubic_ramp(s), cubic_ramp_slope(s)
    if profile == "quintic":
        return 10 * s**3 - 15 * s**4 + 6 * s**5, 30 * s**2 - 60 * s**3 + 30 * s**4
    raise ValueError(f"unknown profile {profile!r}")


# ---------------------------------------------------------------------------------------------
# integration (the controller: :mod:`hevopt.controller`; RK4: :mod:`hevopt.numerics`)

NZ = len(PLANT_STATES) + 3
"""Simulator state on the driveline plant: plant states, the command in force (2), the speed
loop's integral (on another plant: its states and the same three)."""


@lru_cache(maxsize=32)
def event_simulator(n: int, cylinders: int = 4, substeps: int = 2, delay: int = 1,
                    plant_config: PlantConfig = DRIVELINE,
                    model: VehicleLinearModel | None = None) -> ca.Function:
    """``n`` controller periods chained with ``mapaccum``.

    ``(z0[14], sched[6 x n], w[2 x n], p[38 x n], cp[nc x n]) -> (z[14 x n], log[nl x n])``
    on the driveline plant (on another: its states and parameters): ``z[:, k]`` is the state
    after period ``k``; ``log[:, k]`` holds the plant's outputs at the start of period ``k``,
    the torque command in force during it and the controller's log (:func:`log_names`). The
    vehicle plant needs its ``model`` (:meth:`hevopt.plant.PlantConfig.linear_model`).
    """
    return _period_function(cylinders, substeps, delay, plant_config, model).mapaccum(
        "event_sim", n)


LOG_NAMES = (*PLANT_OUTPUTS, "T1_applied", "T2_applied", *CONTROLLER_LOG)
"""Rows of the simulator's log on the driveline plant."""


def log_names(plant_config: PlantConfig = DRIVELINE) -> tuple[str, ...]:
    """Rows of the simulator's log on a plant (:data:`LOG_NAMES`, the vehicle plant's extra
    outputs after the driveline plant's)."""
    if not plant_config.is_vehicle:
        return LOG_NAMES
    extra = plant_config.outputs()[len(PLANT_OUTPUTS):]
    return (*PLANT_OUTPUTS, "T1_applied", "T2_applied", *CONTROLLER_LOG, *extra)


# ---------------------------------------------------------------------------------------------
# the event setup

@dataclass(frozen=True)
class EventSetup:
    """An event planned on the nominal vehicle: what every strategy (and an OCP) starts from.

    Attributes
    ----------
    spec, vehicle
        The event and the nominal vehicle (the controller's model).
    t_s
        Controller sample times (s from the event's start; negative before it).
    w_ref_rad_s, alpha_ref_rad_s2
        Planned carrier (= engine) speed and acceleration at the samples.
    fired
        Commanded combustion (0..1) at the samples.
    T_road_nm
        Road load at the wheels (N m), from the nominal vehicle.
    T_L_nm
        The same reflected to the ring, the load torque of the gear-set model (N m).
    T_ref_nm
        Steady references (Eqs. 17-18) along the plan, at the planned speed, ``(n, 2)`` (N m).
    x0
        Initial state of the nominal driveline plant (:data:`hevopt.plant.PLANT_STATES`).
    p
        Nominal driveline plant parameters (:data:`hevopt.plant.PLANT_PARAMS`).
    plant_config
        The plant the runs simulate (:class:`hevopt.plant.PlantConfig`): the driveline plant,
        or the vehicle plant (whose states and parameters each run derives from ``x0``'s
        steady torques and the run's vehicle). The controller and the torque OCP are designed
        on the driveline plant either way.
    sensors
        What the controller measures (:mod:`hevopt.sensors`); ideal: the plant's outputs.
    """

    spec: EventSpec
    vehicle: VehicleParams
    t_s: np.ndarray
    w_ref_rad_s: np.ndarray
    alpha_ref_rad_s2: np.ndarray
    fired: np.ndarray
    T_road_nm: float
    T_L_nm: float
    T_ref_nm: np.ndarray
    x0: np.ndarray
    p: np.ndarray
    plant_config: PlantConfig = DRIVELINE
    sensors: SensorSet = IDEAL

    def to_dict(self) -> dict[str, Any]:
        out = {"spec": self.spec, "T_road_nm": self.T_road_nm, "T_L_nm": self.T_L_nm,
               "samples": int(self.t_s.size)}
        if self.plant_config.is_vehicle:
            out["plant"] = {"kind": "vehicle", "fixed": list(self.plant_config.fixed)}
        if not self.sensors.ideal:
            out["sensors"] = self.sensors.to_dict()
        return out


def road_load_nm(spec: EventSpec, v: VehicleParams) -> float:
    """Road load at the wheels at the cruising speed (N m)."""
    force = (v.inertia.mass_kg * GRAVITY_M_S2 * spec.rolling_resistance
             + 0.5 * spec.air_density_kg_m3 * spec.drag_area_m2 * spec.speed_m_s**2)
    return force * v.inertia.wheel_radius_m


def _schedule(spec: EventSpec, v: VehicleParams) -> tuple[np.ndarray, ...]:
    n = spec.samples
    t = -spec.pre_time_s + spec.control_period_s * np.arange(n)
    idle = v.engine.idle_speed_rad_s
    S, dS = speed_profile(t / spec.ramp_time_s, spec.profile)
    if spec.event == "start":
        w_ref = idle * S
        alpha = idle * dS / spec.ramp_time_s
        t_fire = spec.ramp_time_s + spec.fire_delay_s
        fired = cubic_ramp((t - t_fire) / spec.fire_ramp_s)
    else:
        w_ref = idle * (1 - S)
        alpha = -idle * dS / spec.ramp_time_s
        fired = 1 - cubic_ramp(t / spec.fire_ramp_s)
    return t, w_ref, alpha, fired


def initial_crank_angle(spec: EventSpec, v: VehicleParams) -> float:
    """Crank angle at ``t = -pre_time`` (rad).

    Start: the rest angle. Stop: the angle that puts the engine at ``rest_crank_rad`` (modulo
    one firing interval) at the end of the planned run-down, at idle speed until the fuel cut.
    Every profile of :data:`PROFILES` covers ``idle x ramp_time / 2`` of crank angle.
    """
    if spec.event == "start":
        return spec.rest_crank_rad
    idle = v.engine.idle_speed_rad_s
    interval = 4 * math.pi / v.engine.cylinders
    travel = idle * (spec.pre_time_s + spec.ramp_time_s / 2)
    return float(np.mod(spec.rest_crank_rad - travel, interval))


def initial_state(spec: EventSpec, v_ctrl: VehicleParams, v_plant: VehicleParams,
                  p_plant: np.ndarray, T_road: float, fired0: float, w0: float
                  ) -> np.ndarray:
    """Steady initial state: cruise at ``spec.speed_m_s``, engine at ``w0`` (rest or idle).

    The twists carry the static torques of the plant: half-shafts and tyres the road load,
    the damper the engine's torque (its gas torque at the rest angle, or its steady torque at
    idle). The motor torques are the controller's first steady references, so the command
    and the plant agree at ``t = -pre_time``.
    """
    g = v_plant.gear_set
    w_b = spec.speed_m_s / v_plant.inertia.wheel_radius_m
    w_r = g.eta * w_b
    theta0 = initial_crank_angle(spec, v_ctrl)
    nc = PLANT_PARAMS.index("tau_mg1_s") - len(ENGINE_PARAMS)
    pe = p_plant[nc:nc + len(ENGINE_PARAMS)]
    scale = p_plant[PLANT_PARAMS.index("ripple_scale")]
    _, Ts, dT = engine_torque(v_plant.engine.cylinders)(theta0, w0, pe, fired0)[:3]
    T_eng0 = float(Ts) + scale * float(dT)
    c = v_plant.compliance
    T_L = T_road / v_ctrl.gear_set.eta
    ctrl_eng = engine_param_vector(v_ctrl.engine)
    T_s_model = float(engine_torque(v_ctrl.engine.cylinders)(theta0, w0, ctrl_eng, fired0)[1])
    T1, T2 = (float(t) for t in gearset_inverse_dynamics()(*controller_gearset(v_ctrl), 0.0,
                                                            0.0, T_s_model, T_L))
    x0 = dict(theta_e=theta0, phi_Dp=T_eng0 / c.k_Dp, phi_Ds=T_road / c.k_Ds,
              phi_Ti=T_road / c.k_Ti, w_e=w0, w_pc=w0, w_r=w_r, w_w=w_b, w_b=w_b,
              T_mg1=T1, T_mg2=T2)
    return np.array([x0[k] for k in PLANT_STATES], dtype=float)


def event_setup(spec: EventSpec, vehicle: VehicleParams,
                plant_config: PlantConfig = DRIVELINE, sensors: SensorSet = IDEAL
                ) -> EventSetup:
    """Plan an event on the nominal vehicle (see :class:`EventSetup`), to be simulated on the
    plant ``plant_config`` names with the controller on ``sensors``."""
    t, w_ref, alpha, fired = _schedule(spec, vehicle)
    T_road = road_load_nm(spec, vehicle)
    T_L = T_road / vehicle.gear_set.eta
    p = plant_param_vector(vehicle)
    gs = controller_gearset(vehicle)
    n = t.size
    eng = engine_torque(vehicle.engine.cylinders)
    pe = engine_param_vector(vehicle.engine)
    T_s = np.array(eng.map(n)(np.zeros((1, n)), w_ref.reshape(1, -1), pe,
                              fired.reshape(1, -1))[1]).ravel()
    inv = gearset_inverse_dynamics().map(n)
    T1, T2 = inv(*gs, alpha.reshape(1, -1), np.zeros((1, n)), T_s.reshape(1, -1), T_L)
    T_ref = np.column_stack([np.array(T1).ravel(), np.array(T2).ravel()])
    w0 = 0.0 if spec.event == "start" else vehicle.engine.idle_speed_rad_s
    x0 = initial_state(spec, vehicle, vehicle, p, T_road, float(fired[0]), w0)
    return EventSetup(spec=spec, vehicle=vehicle, t_s=t, w_ref_rad_s=w_ref,
                      alpha_ref_rad_s2=alpha, fired=fired, T_road_nm=T_road, T_L_nm=T_L,
                      T_ref_nm=T_ref, x0=x0, p=p, plant_config=plant_config, sensors=sensors)


# ---------------------------------------------------------------------------------------------
# running an event

@dataclass(frozen=True)
class EventRun:
    """One simulated event under one strategy on one plant.

    Attributes
    ----------
    event, strategy, perturbation
        What was simulated.
    status
        ``"simulated"`` when the event reached its goal (:func:`hevopt.metrics.event_goal`:
        start, idle reached and held; stop, the engine at rest), ``"failed"`` when not.
    t_s
        Sample times (s from the event's start).
    signals
        Time series at the samples, by name (:data:`LOG_NAMES` plus ``w_ref``, ``fired``):
        SI units (rad/s, N m, W, m/s^2, m/s^3).
    metrics
        :class:`hevopt.metrics.EventMetrics` over ``t >= 0``.
    stats
        Wall time (s), periods, substeps, real-time factor.
    failure
        Why the event missed its goal, with the share of time the motor and battery limits
        bound; ``None`` when it reached it.
    """

    event: str
    strategy: Strategy
    perturbation: PlantPerturbation
    status: str
    t_s: np.ndarray
    signals: Mapping[str, np.ndarray]
    metrics: EventMetrics
    stats: Mapping[str, Any] = field(default_factory=dict)
    failure: str | None = None

    @property
    def failed(self) -> bool:
        return self.status == "failed"

    def to_dict(self) -> dict[str, Any]:
        return {"event": self.event, "strategy": self.strategy.to_dict(),
                "perturbation": self.perturbation.to_dict(), "status": self.status,
                "failure": self.failure, "metrics": self.metrics.to_dict(),
                "stats": dict(self.stats)}


def _sim_inputs(setup: EventSetup, strategy: Strategy, perturbation: PlantPerturbation
                ) -> tuple[tuple[np.ndarray, ...], VehicleLinearModel | None]:
    """The simulator's inputs ``(z0, sched, w, p, cp)`` for one run, and the vehicle plant's
    linear model (``None`` on the driveline plant)."""
    spec, v = setup.spec, setup.vehicle
    v_plant = perturbation.plant_vehicle(v)
    p = plant_param_vector(v_plant, ripple_scale=perturbation.ripple_scale)
    cp = controller_param_vector(v, spec, strategy, perturbation.crank_error_rad)
    n = setup.t_s.size
    w0 = 0.0 if spec.event == "start" else v.engine.idle_speed_rad_s
    x0 = initial_state(spec, v, v_plant, p, setup.T_road_nm, float(setup.fired[0]), w0)
    cfg = setup.plant_config
    model = None
    if cfg.is_vehicle:
        S = dict(zip(PLANT_STATES, x0, strict=True))
        mounts = dict(mount_scale=perturbation.mount_stiffness_scale,
                      mount_loss_scale=perturbation.mount_loss_scale)
        p = cfg.param_vector(v_plant, ripple_scale=perturbation.ripple_scale)
        model = cfg.linear_model(v_plant, **mounts)
        x0 = vehicle_initial_state(cfg, cfg.physical_vector(v_plant, **mounts),
                                   theta0=S["theta_e"], w_e0=S["w_e"], w_b0=S["w_b"],
                                   T_eng0=S["phi_Dp"] * v_plant.compliance.k_Dp,
                                   T_road=setup.T_road_nm, T1=S["T_mg1"], T2=S["T_mg2"])
    z0 = np.concatenate([x0, x0[-2:], [0.0]])
    T_ff = np.zeros((n, 2))
    if strategy.feedforward is not None:
        T_ff = np.column_stack(strategy.feedforward.at(setup.t_s))
    sched = np.vstack([setup.w_ref_rad_s, setup.alpha_ref_rad_s2, setup.fired,
                       np.full(n, setup.T_L_nm), T_ff[:, 0], T_ff[:, 1]])
    w = np.vstack([setup.fired, np.full(n, setup.T_road_nm)])
    return (z0, sched, w, np.tile(p[:, None], (1, n)), np.tile(cp[:, None], (1, n))), model


def _stats(setup: EventSetup, wall: float) -> dict[str, Any]:
    n = setup.t_s.size
    sim_time = n * setup.spec.control_period_s
    return {"wall_time_s": wall, "periods": n, "substeps": setup.spec.substeps,
            "simulated_time_s": sim_time,
            "real_time_factor": sim_time / wall if wall > 0 else None}


def simulate_arrays(setup: EventSetup, strategy: Strategy,
                    perturbation: PlantPerturbation = NOMINAL
                    ) -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
    """Run the compiled simulator; returns the log ``(n_log, n)``, final states, statistics."""
    log, z, stats, _ = _simulate(setup, strategy, perturbation)
    return log, z, stats


def _simulate(setup: EventSetup, strategy: Strategy, perturbation: PlantPerturbation
              ) -> tuple[np.ndarray, np.ndarray, dict[str, Any], dict[str, np.ndarray]]:
    """:func:`simulate_arrays` and the signals an observed run adds
    (:data:`hevopt.observed.OBSERVED_SIGNALS`; none on ideal measurements without an
    observer, which run as before)."""
    spec, v = setup.spec, setup.vehicle
    n = setup.t_s.size
    args, model = _sim_inputs(setup, strategy, perturbation)
    if not setup.sensors.ideal or strategy.observer is not None:
        from .observed import observed_arrays

        log, z, extra, wall = observed_arrays(setup, strategy, perturbation,
                                              perturbation.sensors(setup.sensors), args, model)
        return log, z, _stats(setup, wall), extra
    sim = event_simulator(n, v.engine.cylinders, spec.substeps, spec.delay_periods,
                          setup.plant_config, model)
    t0 = time.perf_counter()
    z, log = sim(*args)
    wall = time.perf_counter() - t0
    log = np.array(log)
    z = np.array(z)
    if not np.all(np.isfinite(log)):
        raise NoSolutionError(f"the {spec.event} simulation under '{strategy.name}' "
                              f"({perturbation.label}) diverged")
    return log, z, _stats(setup, wall), {}


def _event_run(setup: EventSetup, strategy: Strategy, perturbation: PlantPerturbation,
               log: np.ndarray, stats: dict[str, Any]) -> EventRun:
    signals = {name: log[i] for i, name in enumerate(log_names(setup.plant_config))}
    signals["w_ref"] = setup.w_ref_rad_s
    signals["fired"] = setup.fired
    v = setup.vehicle
    m = event_metrics(setup.t_s, signals, event=setup.spec.event,
                      idle_speed_rad_s=v.engine.idle_speed_rad_s,
                      efficiency=(v.mg1.efficiency, v.mg2.efficiency))
    goal = event_goal(setup.t_s, signals["w_e"], event=setup.spec.event,
                      idle_speed_rad_s=v.engine.idle_speed_rad_s,
                      ramp_time_s=setup.spec.ramp_time_s)
    failure = None
    if not goal.reached:
        failure = (f"{goal.reason} (motor limits bound {m.limited_fraction:.0%} of the time, "
                   f"the battery's {m.battery_limited_fraction:.0%})")
    return EventRun(event=setup.spec.event, strategy=strategy, perturbation=perturbation,
                    status="simulated" if goal.reached else "failed", t_s=setup.t_s,
                    signals=signals, metrics=m, stats=stats, failure=failure)


def run_event(setup: EventSetup, strategy: Strategy,
              perturbation: PlantPerturbation = NOMINAL) -> EventRun:
    """Simulate ``setup`` under ``strategy`` on the (possibly perturbed) plant.

    An event that misses its goal is returned with ``status = "failed"`` and the reason.

    Raises
    ------
    NoSolutionError
        When the simulation diverges (non-finite values).
    """
    log, _, stats, extra = _simulate(setup, strategy, perturbation)
    run = _event_run(setup, strategy, perturbation, log, stats)
    run.signals.update(extra)  # type: ignore[attr-defined]  # the dict _event_run built
    return run


def with_spec(setup: EventSetup, **changes: Any) -> EventSetup:
    """Re-plan an event with some of its spec changed (e.g. ``ramp_time_s=0.5``)."""
    return event_setup(replace(setup.spec, **changes), setup.vehicle, setup.plant_config,
                       setup.sensors)
