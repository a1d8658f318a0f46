"""A discrete Kalman filter of the torsional chain on the sensors a car has.

Model. The driveline plant's eleven states (:data:`hevopt.plant.PLANT_STATES`: crank angle,
the three twists, the five shaft speeds, the two motors' torques) and one more, ``d``, the
engine torque the controller's engine model misses (N m, a random walk). The chain is linear
(:func:`hevopt.analysis.chain_linearization`); the motors lag their commands by their time
constants; the engine torque is the controller's model (steady term plus ripple at the
measured crank angle, known to the controller) plus ``d``; the road load is the planned one.
Sampled with a zero-order hold at ``Ts`` (the inputs held over the period).

Measurements (:data:`ESTIMATOR_MEASUREMENTS`): the carrier angle from the two resolvers by the
gear set's kinematics, the two resolvers' tracked speeds, the crank angle from the tooth wheel
(so the damper's twist separates crank from carrier) and the ABS wheel speed. Their noise
variances follow from the sensor set: a resolver count and its noise; the tracking loop's
speed noise; one tooth pitch, uniformly, for the crank; the wheel's speed quantisation.

The accelerometer. When the sensor set has one (``accelerometer.enabled``), the filter takes
its reading as a sixth measurement (``a_x``, :data:`ACCEL_MEASUREMENT`) and has two more states
(:data:`ACCEL_STATES`, after ``d``): the sensor's low-pass output and its bias. The body's
acceleration is an output of the chain's states and inputs (``a_x = C_a x + D_a u``, the tyres'
force on the body less the road load); the sensor low-passes its samples as
:func:`hevopt.sensors.sensor_step` does, ``acc_k = acc_{k-1} + alpha (a_x(t_k) + b +
n_k - acc_{k-1})`` with ``alpha = 1 - exp(-2 pi f_bw Ts)``, so the sampled model has the exact
row ``acc_k = (1 - alpha) acc_{k-1} + alpha (C_a (Phi x_{k-1} + Gamma u_{k-1}) + D_a u_{k-1} +
b)``; the white noise ``n_k`` enters the low-pass, so it is process noise of ``acc`` (variance
``alpha^2 sigma^2``, plus the chain's own error of the body's acceleration,
:attr:`EstimatorNoise.accel_model_m_s2`), and the reading is ``acc`` itself (a small variance,
:data:`ACCEL_READ_VARIANCE`). The bias is a slow random walk. Without an accelerometer the
filter is the twelve-state one above, unchanged to the last bit.

Either plant. The model is the torsional chain on the vehicle plant too: the ECU's reduced
model, for which the engine mounts' path (the housing's motion, the body's heave and pitch) is
unmodelled and read as model error. It loses little there: on the reference vehicle's start
and stop under ``compensation_observer_feedback`` with the default sensors, the estimated
relative speed ``w_d - w_b`` is within 0.013 and 0.018 rad/s rms of the vehicle plant's
(0.012 and 0.020 on the driveline plant), the carrier speed within about 0.06 rad/s rms on
both (``tests/test_observer_vehicle.py`` checks the same on a shorter start); a model with
the mounts would add the powertrain's six coordinates and the body's, which no sensor of the
set observes apart from the accelerometer. The vehicle plant's states map to the chain's by
:func:`hevopt.observed.chain_state_map`.

Design. The stationary Kalman gain from python-control's ``dlqe`` (the discrete algebraic
Riccati equation), used in the *current estimate* form ``x_k = x_k^- + M (y_k - C x_k^-)``,
``M = P C^T (C P C^T + R)^-1`` with ``P`` the a-priori covariance. Verified by the eigenvalues
of the error dynamics ``(I - M C) Phi``, each strictly inside the unit circle (they equal
those of ``Phi - Phi M C``, dlqe's predictor, which the design also checks).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..params import VehicleParams
from ..plant import PLANT_STATES
from ..records import Pole, Record, poles_of
from ..sensors import SensorSet

__all__ = [
    "ACCEL_MEASUREMENT",
    "ACCEL_READ_VARIANCE",
    "ACCEL_STATES",
    "ESTIMATOR_INPUTS",
    "ESTIMATOR_MEASUREMENTS",
    "ESTIMATOR_STATES",
    "ChainEstimator",
    "ChainEstimatorRecord",
    "EstimatorNoise",
    "chain_estimator",
    "estimator_continuous_model",
    "run_chain_estimator",
]

ESTIMATOR_STATES = (*PLANT_STATES, "d_eng")
"""The plant's states and the engine torque the controller's model misses (N m)."""

ESTIMATOR_INPUTS = ("T_MG1_cmd", "T_MG2_cmd", "T_eng_model", "T_road")
"""Motor commands in force (N m), the controller's engine torque (N m), road load (N m)."""

ESTIMATOR_MEASUREMENTS = ("theta_pc", "w_mg1", "w_mg2", "theta_e", "w_w")
"""Carrier angle (rad), motor speeds (rad/s), crank angle (rad), wheel speed (rad/s)."""

ACCEL_STATES = ("acc_lp", "acc_bias")
"""With an accelerometer: its low-pass output and its bias (m/s^2), after ``d_eng``."""

ACCEL_MEASUREMENT = "a_x"
"""With an accelerometer: its reading (m/s^2), after :data:`ESTIMATOR_MEASUREMENTS`."""

ACCEL_READ_VARIANCE = 1e-8
"""Variance of the accelerometer's reading given its low-pass state ((m/s^2)^2): the reading
is the state (its noise is the state's process noise); a small positive number keeps the
filter's innovation covariance regular."""


@dataclass(frozen=True)
class EstimatorNoise:
    """The Kalman filter's tuning (its process noises; the measurement noises come from the
    sensor set).

    Attributes
    ----------
    engine_torque_nm
        Standard deviation of the random walk of ``d`` per sample (N m): large enough to
        follow the engine's torque error, small enough not to chase the crank angle's
        quantisation (assumption: 2 N m a sample; 1 to 3 gave the smallest relative-speed
        error beside a simulated start, ``problems/observer-design.toml``).
    motor_torque_nm
        Of the motors' torque states per sample (N m; assumption: 0.5).
    shaft_speed_rad_s
        Of each shaft speed per sample (rad/s), for model error (assumption: 2e-3).
    accel_model_m_s2
        With an accelerometer: the chain model's error of the body's acceleration, per sample
        (m/s^2), before the sensor's low-pass (assumption: 0.02, a fifth of the 0.1 m/s^2 the
        observer strategies aim at; on the vehicle plant the engine mounts' path, which the
        chain does not model, is part of it).
    accel_bias_m_s2
        With an accelerometer: of the random walk of its bias per sample (m/s^2; assumption:
        1e-4, a bias that drifts over seconds, not within an event's shake).
    """

    engine_torque_nm: float = 2.0
    motor_torque_nm: float = 0.5
    shaft_speed_rad_s: float = 2e-3
    accel_model_m_s2: float = 0.02
    accel_bias_m_s2: float = 1e-4


def estimator_continuous_model(v: VehicleParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(A, B, C)`` of the estimator's model, continuous: ``x' = A x + B u``, ``y = C x``
    with ``x`` :data:`ESTIMATOR_STATES`, ``u`` :data:`ESTIMATOR_INPUTS`, ``y``
    :data:`ESTIMATOR_MEASUREMENTS`."""
    from ..analysis import chain_linearization
    from ..models.driveline import CHAIN_OUTPUTS, CHAIN_STATES, chain_param_vector

    Ac, Bc, Cc, _ = chain_linearization(chain_param_vector(v))
    nc = len(CHAIN_STATES)
    n = nc + 3
    A = np.zeros((n, n))
    B = np.zeros((n, len(ESTIMATOR_INPUTS)))
    A[:nc, :nc] = Ac
    A[:nc, nc:nc + 2] = Bc[:, :2]      # the motors' actual torques
    A[:nc, nc + 2] = Bc[:, 2]          # d acts where the engine torque does
    tau = (v.mg1.torque_time_constant_s, v.mg2.torque_time_constant_s)
    for i in range(2):
        A[nc + i, nc + i] = -1.0 / tau[i]
        B[nc + i, i] = 1.0 / tau[i]
    B[:nc, 2] = Bc[:, 2]
    B[:nc, 3] = Bc[:, 3]
    C = np.zeros((len(ESTIMATOR_MEASUREMENTS), n))
    C[0, CHAIN_STATES.index("theta_e")] = 1.0
    C[0, CHAIN_STATES.index("phi_Dp")] = -1.0
    C[1, :nc] = Cc[CHAIN_OUTPUTS.index("w_mg1")]
    C[2, :nc] = Cc[CHAIN_OUTPUTS.index("w_mg2")]
    C[3, CHAIN_STATES.index("theta_e")] = 1.0
    C[4, CHAIN_STATES.index("w_w")] = 1.0
    return A, B, C


def measurement_noise(s: SensorSet, Ts: float, i01: float, i02: float,
                      wheel_speed_rad_s: float = 28.0) -> np.ndarray:
    """The measurement noise variances of :data:`ESTIMATOR_MEASUREMENTS` for a sensor set:
    quantisation as uniform (``q^2 / 12``) plus the white noise; the tracked speed's noise as
    the angle noise through the tracking loop's derivative at its bandwidth; one crank pitch;
    the wheel speed's time-stamp resolution over one pitch interval at ``wheel_speed_rad_s``
    (28 rad/s: 30 km/h on 0.30 m wheels)."""
    if s.ideal:
        return np.array([1e-8, 1e-4, 1e-4, 1e-8, 1e-6])
    a1 = s.mg1.count_rad**2 / 12 + s.mg1.noise_rad**2
    a2 = s.mg2.count_rad**2 / 12 + s.mg2.noise_rad**2
    k1 = (i02 / (i02 - i01)) ** 2
    k2 = (i01 / (i02 - i01)) ** 2
    theta_pc = k1 * a1 + k2 * a2
    w1 = a1 * (2 * math.pi * s.mg1.tracking_bandwidth_hz) ** 2 * 2
    w2 = a2 * (2 * math.pi * s.mg2.tracking_bandwidth_hz) ** 2 * 2
    crank = s.crank.pitch_rad**2 / 12
    # pitch / dt with both stamps uniform within the resolution, at the cruise's wheel speed;
    # plus the speed's change over one interval between updates (1e-2 rad/s: assumption)
    w = wheel_speed_rad_s
    wheel = (w * w * s.wheel.timer_resolution_s / s.wheel.pitch_rad) ** 2 / 6 + 1e-4
    return np.array([theta_pc, w1, w2, crank, wheel])


@dataclass(frozen=True)
class ChainEstimatorRecord(Record):
    """The chain estimator's design, as ``result.json`` holds it.

    Attributes
    ----------
    states, inputs, measurements
        Names (:data:`ESTIMATOR_STATES`, ...).
    sample_time_s
        ``Ts`` (s).
    measurement_variances
        ``R``'s diagonal (SI units squared).
    process_std
        ``Q``'s square-rooted diagonal (per sample, SI units).
    eigenvalues
        Of the error dynamics ``(I - M C) Phi`` (z plane), as ``(re, im)``.
    spectral_radius
        Their largest modulus (< 1: verified).
    slowest_time_constant_s
        ``-Ts / ln(spectral_radius)`` (s).
    gain
        ``M`` (states x measurements), row by row.
    """

    states: tuple[str, ...]
    inputs: tuple[str, ...]
    measurements: tuple[str, ...]
    sample_time_s: float
    measurement_variances: tuple[float, ...]
    process_std: tuple[float, ...]
    eigenvalues: tuple[Pole, ...]
    spectral_radius: float
    slowest_time_constant_s: float
    gain: tuple[tuple[float, ...], ...]


@dataclass(frozen=True, eq=False)
class ChainEstimator:
    """A designed chain estimator (numbers; :meth:`record` for ``result.json``).

    Attributes
    ----------
    Phi, Gamma, C
        The sampled model ``x+ = Phi x + Gamma u``, ``y = C x``.
    M
        Current-estimate gain (states x measurements).
    Q, R
        Process and measurement noise covariances (per sample).
    P
        A-priori stationary error covariance.
    eigenvalues
        Of ``(I - M C) Phi``.
    sample_time_s
        ``Ts`` (s).
    states, measurements
        Names: :data:`ESTIMATOR_STATES` and :data:`ESTIMATOR_MEASUREMENTS`, with an
        accelerometer :data:`ACCEL_STATES` and :data:`ACCEL_MEASUREMENT` after them.
    """

    Phi: np.ndarray
    Gamma: np.ndarray
    C: np.ndarray
    M: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    P: np.ndarray
    eigenvalues: np.ndarray
    sample_time_s: float
    states: tuple[str, ...] = ESTIMATOR_STATES
    measurements: tuple[str, ...] = ESTIMATOR_MEASUREMENTS

    @property
    def has_accelerometer(self) -> bool:
        """Whether the filter reads the accelerometer."""
        return ACCEL_MEASUREMENT in self.measurements

    @property
    def spectral_radius(self) -> float:
        return float(np.max(np.abs(self.eigenvalues)))

    def record(self) -> ChainEstimatorRecord:
        rho = self.spectral_radius
        return ChainEstimatorRecord(
            states=self.states, inputs=ESTIMATOR_INPUTS,
            measurements=self.measurements, sample_time_s=self.sample_time_s,
            measurement_variances=tuple(float(x) for x in np.diag(self.R)),
            process_std=tuple(float(math.sqrt(x)) for x in np.diag(self.Q)),
            eigenvalues=poles_of(self.eigenvalues), spectral_radius=rho,
            slowest_time_constant_s=-self.sample_time_s / math.log(rho),
            gain=tuple(tuple(float(x) for x in row) for row in self.M))

    def step(self, x: np.ndarray, u_prev: np.ndarray, y: np.ndarray) -> np.ndarray:
        """One sample: predict with the inputs of the last period, correct with ``y``."""
        xp = self.Phi @ x + self.Gamma @ u_prev
        return xp + self.M @ (y - self.C @ xp)


def chain_estimator(v: VehicleParams, sensors: SensorSet, sample_time_s: float,
                    noise: EstimatorNoise | None = None) -> ChainEstimator:
    """Design the stationary Kalman filter (see the module docstring).

    Raises
    ------
    ValueError
        When the error dynamics are not stable (an eigenvalue on or outside the unit circle).
    """
    import control

    from ..discrete import zoh

    noise = noise or EstimatorNoise()
    A, B, C = estimator_continuous_model(v)
    Phi, Gamma = zoh(A, B, sample_time_s)
    n = A.shape[0]
    q = np.full(n, 1e-12)
    speeds = [PLANT_STATES.index(k) for k in ("w_e", "w_pc", "w_r", "w_w", "w_b")]
    q[speeds] = noise.shaft_speed_rad_s**2
    q[[PLANT_STATES.index("T_mg1"), PLANT_STATES.index("T_mg2")]] = noise.motor_torque_nm**2
    q[-1] = noise.engine_torque_nm**2
    Q = np.diag(q)
    R = np.diag(measurement_noise(sensors, sample_time_s, v.gear_set.i01, v.gear_set.i02))
    states, meas = ESTIMATOR_STATES, ESTIMATOR_MEASUREMENTS
    if not sensors.ideal and sensors.accelerometer.enabled:
        Phi, Gamma, C, Q, R = _with_accelerometer(v, sensors, sample_time_s, noise,
                                                  Phi, Gamma, C, Q, R)
        n = Phi.shape[0]
        states, meas = (*ESTIMATOR_STATES, *ACCEL_STATES), (*ESTIMATOR_MEASUREMENTS,
                                                            ACCEL_MEASUREMENT)
    L, P, E = control.dlqe(Phi, np.eye(n), C, Q, R)
    P = np.asarray(P)
    M = P @ C.T @ np.linalg.inv(C @ P @ C.T + R)
    eig = np.linalg.eigvals((np.eye(n) - M @ C) @ Phi)
    if not np.all(np.abs(eig) < 1.0) or not np.all(np.abs(np.asarray(E)) < 1.0):
        raise ValueError("the chain estimator's error dynamics are not stable (spectral "
                         f"radius {np.max(np.abs(eig)):.6f})")
    return ChainEstimator(Phi=Phi, Gamma=Gamma, C=C, M=M, Q=Q, R=R, P=P, eigenvalues=eig,
                          sample_time_s=sample_time_s, states=states, measurements=meas)


def accel_output(v: VehicleParams) -> tuple[np.ndarray, np.ndarray]:
    """``(C_a, D_a)``: the body's acceleration ``a_x = C_a x + D_a u`` on the estimator's
    twelve states and :data:`ESTIMATOR_INPUTS` (the chain's output, the motors' torques its
    states, the engine's the model's plus ``d``)."""
    from ..analysis import chain_linearization
    from ..models.driveline import CHAIN_OUTPUTS, CHAIN_STATES, chain_param_vector

    _, _, Cc, Dc = chain_linearization(chain_param_vector(v))
    i = CHAIN_OUTPUTS.index("a_x")
    nc = len(CHAIN_STATES)
    Ca = np.zeros(len(ESTIMATOR_STATES))
    Da = np.zeros(len(ESTIMATOR_INPUTS))
    Ca[:nc] = Cc[i]
    Ca[nc:nc + 2] = Dc[i, :2]
    Ca[nc + 2] = Dc[i, 2]
    Da[2:4] = Dc[i, 2:4]
    return Ca, Da


def _with_accelerometer(v: VehicleParams, sensors: SensorSet, Ts: float, noise: EstimatorNoise,
                        Phi: np.ndarray, Gamma: np.ndarray, C: np.ndarray, Q: np.ndarray,
                        R: np.ndarray) -> tuple[np.ndarray, ...]:
    """The sampled model with the accelerometer's low-pass and bias (the module docstring)."""
    acc = sensors.accelerometer
    alpha = 1.0 - math.exp(-2.0 * math.pi * acc.bandwidth_hz * Ts)
    sigma = acc.noise_density * math.sqrt(0.5 / Ts)  # as hevopt.sensors.sensor_noise draws it
    Ca, Da = accel_output(v)
    n, m = Phi.shape[0], Gamma.shape[1]
    Phi2 = np.zeros((n + 2, n + 2))
    Gam2 = np.zeros((n + 2, m))
    Phi2[:n, :n] = Phi
    Gam2[:n] = Gamma
    Phi2[n, :n] = alpha * Ca @ Phi
    Phi2[n, n] = 1.0 - alpha
    Phi2[n, n + 1] = alpha
    Phi2[n + 1, n + 1] = 1.0
    Gam2[n] = alpha * (Ca @ Gamma + Da)
    C2 = np.zeros((C.shape[0] + 1, n + 2))
    C2[:-1, :n] = C
    C2[-1, n] = 1.0
    q = np.concatenate([np.diag(Q), [alpha**2 * (sigma**2 + noise.accel_model_m_s2**2),
                                     noise.accel_bias_m_s2**2]])
    r = np.concatenate([np.diag(R), [ACCEL_READ_VARIANCE]])
    return Phi2, Gam2, C2, np.diag(q), np.diag(r)


def run_chain_estimator(est: ChainEstimator, x0: np.ndarray, u: np.ndarray, y: np.ndarray
                        ) -> np.ndarray:
    """Run the estimator over recorded inputs ``u`` ``(4, n)`` (those in force during each
    period) and measurements ``y`` ``(5, n)`` (``(6, n)`` with an accelerometer, as
    :attr:`ChainEstimator.measurements`); ``x0`` is the prior estimate at the first sample
    (corrected by its measurement, not predicted; padded with zeros to the estimator's states).
    Returns the estimates ``(12, n)`` (``(14, n)`` with an accelerometer) after each sample's
    correction."""
    n = y.shape[1]
    ne = est.Phi.shape[0]
    out = np.empty((ne, n))
    x = np.zeros(ne)
    x0 = np.asarray(x0, dtype=float)
    x[:x0.size] = x0
    x = x + est.M @ (y[:, 0] - est.C @ x)
    out[:, 0] = x
    for k in range(1, n):
        x = est.step(x, u[:, k - 1], y[:, k])
        out[:, k] = x
    return out

