"""The gains documents of gain-tuning results: :class:`hevopt.gains.Gains` built from a design.

:func:`scalar_gains` documents the relative-speed feedback f (method ``root-locus``),
:func:`lmi_gains` a state feedback K (method ``lmi``): the signals with units and signs, the
continuous law, the discrete controller with its delay line (:func:`hevopt.discrete.delay_line`),
the actuation split onto the motors, the model with its parameters' hash and what the design
achieved. The format itself is :mod:`hevopt.gains`.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING, Any

import numpy as np

from .gains import (
    SCHEMA_VERSION,
    Actuation,
    Controller,
    Discrete,
    Gains,
    Generator,
    ModelInfo,
    ProblemInfo,
    RequirementsInfo,
    RippleSplit,
    Signal,
    StateSpace,
    TransferFunction,
    Vertex,
    parameters_digest,
    utc_now,
    versions,
)
from .requirements import RegionSpec, Requirements

if TYPE_CHECKING:
    from .kinds.tuning import TuningSpec
    from .params import TwoMassParams, VehicleParams
    from .problem import Problem

__all__ = ["estimator_gains", "gain_units", "lmi_gains", "scalar_gains"]


def gain_units(rm: Any) -> list[list[str]]:
    """Units of each entry of a state-feedback gain on a relative model (outputs x states)."""
    return [[f"{iu}/({su})".replace("N m/(rad/s)", "N m s/rad").replace("N m/(rad)", "N m/rad")
             for su in rm.state_units] for iu in rm.input_units]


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


def _signal(name: str) -> Signal:
    units, definition, sign = _SIGNALS[name]
    return Signal(name=name, units=units, definition=definition, sign=sign)


def _discrete_controller(K: np.ndarray, Ts: float, delay: int) -> Discrete:
    """``u[k] = K y[k - delay]`` as a state-space difference equation (a delay line)."""
    from .discrete import delay_line

    p_out, p_in = K.shape
    A, B, C, D = delay_line(K, delay)

    def mat(M: np.ndarray) -> tuple[tuple[float, ...], ...]:
        return tuple(tuple(float(x) for x in row) for row in M)

    lag = f"y[k-{delay}]" if delay else "y[k]"
    tf = None
    if (p_in, p_out) == (1, 1):
        k = float(K[0, 0])  # float: a numpy scalar's repr is np.float64(...)
        tf = TransferFunction(num=tuple([0.0] * delay + [k]), den=(1.0,))
        eq = f"u[k] = {k!r} * {lag}"
    else:
        eq = (f"u[k] = gain @ {lag}"
              " (state space: u[k] = C x[k] + D y[k]; x[k+1] = A x[k] + B y[k])")
    return Discrete(
        sample_time_s=float(Ts), delay_samples=int(delay),
        method=(f"static gain sampled every {Ts:g} s; the output computed from the measurement "
                f"of sample k is applied at sample k+{delay} and held (zero-order hold)"),
        state_space=StateSpace(A=mat(A), B=mat(B), C=mat(C), D=mat(D),
                               x0=tuple([0.0] * A.shape[0])),
        transfer_function=tf, difference_equation=eq)


def _actuation(v: VehicleParams, location: str, n_out: int) -> Actuation:
    from .lmi import ripple_coefficients
    from .models.gearset import ring_torque_split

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
                vertices: list[tuple[str, dict[str, float]]]) -> ModelInfo:
    from .rootlocus import parameter_units

    units = {k: _TM_UNITS.get(k) or parameter_units(k) for k in params}
    return ModelInfo(name=name, vehicle=problem.vehicle.name,
                     vehicle_digest=problem.vehicle.digest(), parameters=params,
                     parameter_units=units, parameters_digest=parameters_digest(params),
                     vertices=tuple(Vertex(label=lb, parameters=p) for lb, p in vertices))


def _requirements_info(req: Requirements, regions: tuple[RegionSpec, ...]) -> RequirementsInfo:
    return RequirementsInfo(max_overshoot=req.max_overshoot,
                            max_settling_time_s=req.max_settling_time_s,
                            min_damping=req.min_damping, max_natural_hz=req.max_natural_hz,
                            max_gain=req.max_gain, regions=tuple(regions))


def _header(problem: Problem, spec: TuningSpec, extra: tuple[str, ...]) -> dict[str, Any]:
    from .version import __version__

    return dict(schema_version=SCHEMA_VERSION, format="hevopt-gains", created_utc=utc_now(),
                generator=Generator(name="hevopt", version=__version__,
                                    versions=versions(*extra)),
                problem=ProblemInfo(name=problem.name, file=problem.file.name,
                                    kind="gain-tuning", method=spec.method,
                                    objective=spec.objective))


def _jsonable(x: Any) -> Any:
    from .results import to_jsonable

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


def scalar_gains(problem: Problem, spec: TuningSpec, tms: list[tuple[str, TwoMassParams]],
                 core: dict[str, Any]) -> Gains:
    """The gains document of the relative-speed feedback f (method ``root-locus``).

    ``tms`` are the design vertices' two-mass parameters, nominal first; ``core`` holds the
    evaluated design (``gain``, ``closed``, ``disc``, ``met``, ``regions``).
    """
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
        "elastic_zeta": closed["elastic_zeta"], "feasible_interval": core["gain"]["feasible_interval"],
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


def lmi_gains(problem: Problem, spec: TuningSpec,
              verts: list[tuple[str, VehicleParams, dict[str, float]]],
              core: dict[str, Any]) -> Gains:
    """The gains document of a state feedback K (method ``lmi``).

    ``verts`` are the design vertices ``(label, vehicle, two-mass scales)``; ``core`` holds the
    evaluated design (as for :func:`scalar_gains`, plus ``lmi``, ``model``, ``labels``).
    """
    from .models.driveline import CHAIN_PARAMS, chain_param_vector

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
        gain_units=tuple(tuple(u) for u in gain_units(rm)), f=None)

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


_ESTIMATOR_SIGNALS = {
    "theta_e": ("rad", "crank angle", "positive in the engine's rotation"),
    "phi_Dp": _SIGNALS["phi_Dp"], "phi_Ds": _SIGNALS["phi_Ds"], "phi_Ti": _SIGNALS["phi_Ti"],
    "w_e": ("rad/s", "engine (crank) speed", "positive in the engine's rotation"),
    "w_pc": ("rad/s", "planet carrier speed", "positive in the engine's rotation"),
    "w_r": ("rad/s", "ring gear speed", "positive driving forward"),
    "w_w": ("rad/s", "wheel speed", "positive driving forward"),
    "w_b": ("rad/s", "body speed as a wheel speed (x / r_w)", "positive driving forward"),
    "T_mg1": ("N m", "MG1's actual torque (its command through the motor's lag)",
              "positive in MG1's positive rotation sense"),
    "T_mg2": ("N m", "MG2's actual torque (its command through the motor's lag)",
              "positive in MG2's positive rotation sense"),
    "d_eng": ("N m", "engine torque the controller's engine model misses (a random walk)",
              "positive when the engine gives more than the model"),
    "theta_pc": ("rad", "carrier angle from the two resolvers by the gear set's kinematics",
                 "positive in the engine's rotation"),
    "w_mg1": ("rad/s", "MG1 resolver's tracked speed", "positive in MG1's positive sense"),
    "w_mg2": ("rad/s", "MG2 resolver's tracked speed", "positive in MG2's positive sense"),
    "acc_lp": ("m/s^2", "the accelerometer's low-pass output", "positive accelerating forward"),
    "acc_bias": ("m/s^2", "the accelerometer's bias (a random walk)",
                 "positive reading more than the acceleration"),
    "a_x": ("m/s^2", "the body accelerometer's reading (low-passed)",
            "positive accelerating forward"),
    "T_MG1_cmd": ("N m", "MG1 torque command in force over the period (total, corrections "
                         "included)", "positive in MG1's positive rotation sense"),
    "T_MG2_cmd": ("N m", "MG2 torque command in force over the period (total, corrections "
                         "included)", "positive in MG2's positive rotation sense"),
    "T_eng_model": ("N m", "the controller's engine torque model over the period (steady "
                           "term and ripple at the measured crank angle)",
                    "positive driving the crank forward"),
    "T_road": ("N m", "road load at the wheels over the period", "positive resisting"),
}


def _est_signal(name: str, definition: str | None = None) -> Signal:
    units, text, sign = _ESTIMATOR_SIGNALS[name]
    return Signal(name=name, units=units, definition=definition or text, sign=sign)


def estimator_gains(controller: Gains, problem: Problem, est: Any, sensors: Any,
                    ripple: Any = None) -> Gains:
    """A 2.0 gains document: ``controller`` (a 1.0 document) running on the chain estimator
    ``est`` (:class:`hevopt.estimation.chain.ChainEstimator`) designed by ``problem`` (an
    observer-design problem) for ``sensors`` (:class:`hevopt.sensors.SensorSet`), with the
    ripple estimator ``ripple`` (:class:`hevopt.estimation.ripple.RippleEstimator`) or none.

    The estimator's measurements are its ``measurements``
    (:data:`~hevopt.estimation.chain.ESTIMATOR_MEASUREMENTS`: the wheel speed from the ABS
    sensor, the crank angle from the tooth wheel; the accelerometer after them when the
    sensors have one), its known inputs :data:`~hevopt.estimation.chain.ESTIMATOR_INPUTS`;
    ``to_controller`` gives each of the controller's inputs from the estimate
    (:func:`hevopt.gainsest.controller_input_row`).

    Raises
    ------
    ValueError
        When a controller input is not one the estimator gives.
    """
    from .estimation.chain import ESTIMATOR_INPUTS
    from .gains import ESTIMATOR_SCHEMA_VERSION, Estimator, EstimatorProblem, RippleLearning
    from .gainsest import controller_input_row

    def mat(m: Any) -> tuple[tuple[float, ...], ...]:
        return tuple(tuple(float(x) for x in row) for row in np.asarray(m, dtype=float))

    rows = []
    for s in controller.controller.inputs:
        row = controller_input_row(s.name, est.states, controller.actuation.eta)
        if row is None:
            raise ValueError(f"the chain estimator gives no controller input {s.name!r}")
        rows.append(row)
    rec = est.record()
    learning = None if ripple is None else RippleLearning(
        type="harmonic-rls",
        law=("while the crank is synchronised: c += g (d - phi(theta) . c) with the Kalman gain "
             "g of a random walk of the coefficients c = [c_0, a_h, b_h, ...], phi(theta) = [1, "
             "cos(h theta), sin(h theta), ...]; the learnt ripple is phi(theta) . c - c_0"),
        orders=tuple(float(h) for h in ripple.orders), angle_state="theta_e",
        observation_state="d_eng", coefficient_std_nm=float(ripple.coefficient_std_nm),
        observation_std_nm=float(ripple.observation_std_nm),
        initial_std_nm=float(ripple.initial_std_nm))
    block = Estimator(
        type="kalman-current-estimate",
        law=("every sample: x_hat = x_pred + M (y - C x_pred) on the measurements y; the "
             "controller's inputs = to_controller x_hat; x_pred = Phi x_hat + Gamma v with v "
             "the known inputs over the period that starts (stationary Kalman gain, dlqe)"),
        problem=EstimatorProblem(name=problem.name, file=problem.file.name, kind=problem.kind),
        sample_time_s=float(est.sample_time_s),
        states=tuple(_est_signal(k) for k in est.states),
        measurements=tuple(_est_signal(k, "crank angle from the 60-2 tooth wheel"
                                       if k == "theta_e" else
                                       "ABS wheel speed" if k == "w_w" else None)
                           for k in est.measurements),
        inputs=tuple(_est_signal(k) for k in ESTIMATOR_INPUTS),
        sensors=_jsonable(sensors.to_dict()),
        measurement_variances=tuple(rec.measurement_variances),
        process_std=tuple(rec.process_std),
        Phi=mat(est.Phi), Gamma=mat(est.Gamma), C=mat(est.C), M=mat(est.M),
        x0=tuple(0.0 for _ in est.states), to_controller=mat(rows),
        error_spectral_radius=float(rec.spectral_radius), ripple=learning)
    extra = [k for k in controller.generator.versions if k not in ("python", "hevopt")]
    generator = dataclasses.replace(controller.generator, versions=versions("control", *extra))
    return dataclasses.replace(controller, schema_version=ESTIMATOR_SCHEMA_VERSION,
                               created_utc=utc_now(), generator=generator, estimator=block)
