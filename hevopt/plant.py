"""The event plant: torsional chain + engine excitation + first-order motor torque lags.

One ``casadi.Function`` (built once, parameters symbolic) that the event simulation, the
torque OCP and the tests all use::

    event_plant()(x[11], u_cmd[2], w[2], p[38]) -> (xdot[11], y[18], energy)

* ``x`` -- :data:`PLANT_STATES`: the chain's nine states (crank angle, the three twists, the
  five shaft speeds; see :mod:`hevopt.models.driveline`) and the two motors' actual torques.
* ``u_cmd`` -- :data:`PLANT_INPUTS`: commanded torques of MG1 (on the small sun S1) and MG2
  (on the large sun S2), N m. Envelope limits are the controller's business (a saturated
  command is still a command); the plant only lags: ``dT/dt = (T_cmd - T) / tau``.
* ``w`` -- :data:`PLANT_EXOGENOUS`: ``fired`` in [0, 1] (0 motoring, 1 combustion) and the road
  load ``T_road`` on the body at the wheels (N m, resisting when positive).
* ``p`` -- :data:`PLANT_PARAMS`: the chain's parameters, the engine's, the two torque time
  constants (s) and ``ripple_scale``, a factor on the engine's ripple ``dT = T - T_steady``
  (1 nominal; the robustness study perturbs it). Build it with :func:`plant_param_vector`.
* ``y`` -- :data:`PLANT_OUTPUTS` (below), ``energy`` the chain's stored kinetic plus elastic
  energy (J).

The engine torque is ``T_steady(w_e) + ripple_scale dT(theta_e, w_e)`` from
:func:`hevopt.models.engine.engine_torque`, so the plant is smooth (C-infinity) in x and p.
:func:`event_plant_parts` gives the same plant split at the engine torque (the torque OCP takes
its derivatives through it by the chain rule, :mod:`hevopt.lifted`).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np

from .models.driveline import CHAIN_PARAMS, CHAIN_STATES, chain_model, chain_param_vector
from .models.engine import ENGINE_PARAMS, engine_param_vector, engine_torque
from .params import VehicleParams

__all__ = [
    "DRIVELINE",
    "PLANT_EXOGENOUS",
    "PLANT_INPUTS",
    "PLANT_OUTPUTS",
    "PLANT_PARAMS",
    "PLANT_STATES",
    "VEHICLE_EXTRA_OUTPUTS",
    "PlantConfig",
    "VehicleLinearModel",
    "VehicleModelPattern",
    "event_plant",
    "event_plant_parts",
    "index",
    "plant_param_vector",
    "vehicle_event_plant",
    "vehicle_event_plant_generic",
    "vehicle_initial_state",
]

PLANT_STATES = (*CHAIN_STATES, "T_mg1", "T_mg2")
"""Chain states (rad, rad/s) and the motors' actual torques (N m)."""

PLANT_INPUTS = ("T_MG1_cmd", "T_MG2_cmd")
"""Commanded motor torques (N m)."""

PLANT_EXOGENOUS = ("fired", "T_road")
"""Combustion on (0..1) and road load at the wheels (N m)."""

PLANT_PARAMS = (*CHAIN_PARAMS, *ENGINE_PARAMS, "tau_mg1_s", "tau_mg2_s", "ripple_scale")
"""Order of the plant's parameter vector."""

PLANT_OUTPUTS = (
    "a_x",           # body acceleration (m/s^2)
    "jerk",          # its time derivative along the trajectory (m/s^3), with w held
    "w_e",           # engine (crank) speed (rad/s)
    "w_mg1", "w_mg2",  # motor speeds (rad/s)
    "T_shaft",       # half-shaft torque, both shafts (N m)
    "w_d",           # differential speed, w_r / eta (rad/s)
    "w_b",           # body speed at the wheels, v / r_w (rad/s)
    "theta_e",       # crank angle (rad, unwrapped)
    "w_pc", "w_r",   # carrier and ring speeds (rad/s)
    "T_eng",         # engine torque on the crank (N m)
    "T_eng_steady",  # its steady term at this speed, Eq. (16) (N m)
    "dT_eng",        # its ripple as applied (ripple_scale x model ripple) (N m)
    "T_mg1", "T_mg2",  # actual motor torques (N m)
    "P_mg1", "P_mg2",  # motor shaft powers T w (W, positive when motoring)
)


def index(names: tuple[str, ...], name: str) -> int:
    """Position of ``name`` in one of the name tuples of this module."""
    return names.index(name)


def plant_param_vector(v: VehicleParams, *, ripple_scale: float = 1.0) -> np.ndarray:
    """The plant's parameter vector (:data:`PLANT_PARAMS`) for a vehicle.

    Parameters
    ----------
    v
        The vehicle.
    ripple_scale
        Factor on the engine's torque ripple (1 for the nominal plant).
    """
    return np.concatenate([
        chain_param_vector(v), engine_param_vector(v.engine),
        [v.mg1.torque_time_constant_s, v.mg2.torque_time_constant_s, float(ripple_scale)]])


@lru_cache(maxsize=8)
def event_plant(cylinders: int = 4) -> ca.Function:
    """The event plant ``(x, u_cmd, w, p) -> (xdot, y, energy)`` (see the module docstring).

    Parameters
    ----------
    cylinders
        Number of evenly fired cylinders of the engine (structural).
    """
    x, u, w, p = _plant_symbols()
    T_eng, dT = _engine_terms(cylinders)(x[0], x[4], w[0], p)
    xdot, y, energy = _plant_equations(x, u, w, p, T_eng, dT)
    return ca.Function("event_plant", [x, u, w, p], [xdot, y, energy],
                       ["x", "u_cmd", "w", "p"], ["xdot", "y", "energy"])


@lru_cache(maxsize=8)
def event_plant_parts(cylinders: int = 4) -> tuple[ca.Function, ca.Function]:
    """The event plant split at the engine torque, for derivatives through it.

    Returns
    -------
    engine : casadi.Function
        ``(theta_e, w_e, fired, p) -> (T_eng, dT)``: the engine's torque on the crank and its
        ripple as applied (``ripple_scale`` times the model's, N m), the plant's only
        dependence on the crank angle and its only nonlinear one on the crank speed.
    rest : casadi.Function
        ``(x, u_cmd, w, p, e[2]) -> (xdot, y, energy)``, :func:`event_plant` with
        ``e = (T_eng, dT)`` given; ``rest(x, u, w, p, engine(x[0], x[4], w[0], p))`` is
        ``event_plant()(x, u, w, p)``.
    """
    x, u, w, p = _plant_symbols()
    e = ca.SX.sym("e", 2)
    xdot, y, energy = _plant_equations(x, u, w, p, e[0], e[1])
    # the jerk is d a_x/dt along xdot with e held: exact only while a_x does not see e
    if ca.depends_on(y[0], e):
        raise RuntimeError("the body acceleration depends on the engine torque directly")
    rest = ca.Function("event_plant_rest", [x, u, w, p, e], [xdot, y, energy],
                       ["x", "u_cmd", "w", "p", "e"], ["xdot", "y", "energy"])
    return _engine_terms(cylinders), rest


def _plant_symbols() -> tuple[ca.SX, ca.SX, ca.SX, ca.SX]:
    return (ca.SX.sym("x", len(PLANT_STATES)), ca.SX.sym("u_cmd", len(PLANT_INPUTS)),
            ca.SX.sym("w", len(PLANT_EXOGENOUS)), ca.SX.sym("p", len(PLANT_PARAMS)))


@lru_cache(maxsize=8)
def _engine_terms(cylinders: int) -> ca.Function:
    theta, omega, fired = ca.SX.sym("theta"), ca.SX.sym("omega"), ca.SX.sym("fired")
    p = ca.SX.sym("p", len(PLANT_PARAMS))
    nc = len(CHAIN_PARAMS)
    pe = p[nc:nc + len(ENGINE_PARAMS)]
    scale = p[nc + len(ENGINE_PARAMS) + 2]
    _, T_steady, dT = engine_torque(cylinders)(theta, omega, pe, fired)[:3]
    return ca.Function("engine_terms", [theta, omega, fired, p],
                       [T_steady + scale * dT, scale * dT],
                       ["theta_e", "w_e", "fired", "p"], ["T_eng", "dT"])


def _plant_equations(x: ca.SX, u: ca.SX, w: ca.SX, p: ca.SX, T_eng: ca.SX, dT: ca.SX
                     ) -> tuple[ca.SX, ca.SX, ca.SX]:
    """The plant given the engine torque ``T_eng`` and its applied ripple ``dT`` (N m)."""
    nc = len(CHAIN_PARAMS)
    ne = len(ENGINE_PARAMS)
    pc = p[:nc]
    tau1, tau2 = p[nc + ne], p[nc + ne + 1]
    xc = x[:len(CHAIN_STATES)]
    T1, T2 = x[len(CHAIN_STATES)], x[len(CHAIN_STATES) + 1]
    T_road = w[1]
    theta_e = xc[0]
    xdot_c, yc, energy = chain_model()(xc, ca.vertcat(T1, T2, T_eng, T_road), pc)
    xdot = ca.vertcat(xdot_c, (u[0] - T1) / tau1, (u[1] - T2) / tau2)
    a_x = yc[0]
    jerk = ca.jtimes(a_x, x, xdot)
    w_mg1, w_mg2 = yc[2], yc[3]
    y = ca.vertcat(a_x, jerk, yc[1], w_mg1, w_mg2, yc[4], yc[5], xc[8], theta_e, xc[5], xc[6],
                   T_eng, T_eng - dT, dT, T1, T2, T1 * w_mg1, T2 * w_mg2)
    assert y.shape[0] == len(PLANT_OUTPUTS)
    return xdot, y, energy


# ---------------------------------------------------------------------------------------------
# the vehicle plant (the chain in the powertrain on its mounts, the body, the suspension)

VEHICLE_EXTRA_OUTPUTS = (
    "a_z", "a_pitch", "a_roll",          # body at its CG (m/s^2, rad/s^2)
    "seat_ax", "seat_ay", "seat_az",     # body at the seat point (m/s^2)
    "pt_az",                             # powertrain CG, vertical (m/s^2)
    "a_x_driveline", "a_x_mounts",       # a_x by transfer path (m/s^2)
)
"""Outputs the vehicle plant has beyond :data:`PLANT_OUTPUTS` (appended after them)."""


@dataclass(frozen=True)
class PlantConfig:
    """Which plant an event runs on.

    Attributes
    ----------
    kind
        ``"driveline"``: the torsional chain (:func:`event_plant`); ``"vehicle"``: the chain in
        the powertrain on its mounts, the body and the suspension
        (:mod:`hevopt.models.vehicle`).
    fixed
        Vehicle coordinates held (:data:`hevopt.models.vehicle.VEHICLE_DOFS`).
    n_mounts
        Number of engine mounts (structural).
    """

    kind: str = "driveline"
    fixed: tuple[str, ...] = ()
    n_mounts: int = 4

    @property
    def is_vehicle(self) -> bool:
        return self.kind == "vehicle"

    def states(self) -> tuple[str, ...]:
        """State names: the chain's (:data:`PLANT_STATES`), or ``q_<dof>``, ``v_<dof>`` of the
        free vehicle coordinates followed by the motors' torques."""
        if not self.is_vehicle:
            return PLANT_STATES
        from .models.vehicle import free_dofs

        dofs = free_dofs(self.fixed)
        return (*(f"q_{d}" for d in dofs), *(f"v_{d}" for d in dofs), "T_mg1", "T_mg2")

    def outputs(self) -> tuple[str, ...]:
        return PLANT_OUTPUTS if not self.is_vehicle else (*PLANT_OUTPUTS, *VEHICLE_EXTRA_OUTPUTS)

    def params(self) -> tuple[str, ...]:
        """Parameter names: :data:`PLANT_PARAMS`; on the vehicle plant the wheel radius and the
        final drive ratio, the engine's parameters, the motors' time constants and the ripple
        scale (its linear model is a :class:`VehicleLinearModel`, part of the function)."""
        if not self.is_vehicle:
            return PLANT_PARAMS
        return ("r_w", "eta", *ENGINE_PARAMS, "tau_mg1_s", "tau_mg2_s", "ripple_scale")

    def _dofs(self) -> tuple[str, ...]:
        from .models.vehicle import free_dofs

        return free_dofs(self.fixed)

    def function(self, cylinders: int = 4, model: VehicleLinearModel | None = None
                 ) -> ca.Function:
        """The plant ``(x, u_cmd, w, p) -> (xdot, y, energy)`` with this config's names (the
        vehicle plant needs its ``model``, :meth:`linear_model`)."""
        if not self.is_vehicle:
            return event_plant(cylinders)
        if model is None:
            raise ValueError("the vehicle plant needs its linear model (PlantConfig.linear_model)")
        return vehicle_event_plant(cylinders, self.fixed, model)

    def param_vector(self, v: VehicleParams, *, ripple_scale: float = 1.0) -> np.ndarray:
        """The parameter vector of :meth:`params` for a vehicle."""
        if not self.is_vehicle:
            return plant_param_vector(v, ripple_scale=ripple_scale)
        return np.concatenate([
            [v.inertia.wheel_radius_m, v.gear_set.eta], engine_param_vector(v.engine),
            [v.mg1.torque_time_constant_s, v.mg2.torque_time_constant_s, float(ripple_scale)]])

    def linear_model(self, v: VehicleParams, *, mount_scale: float = 1.0,
                     mount_loss_scale: float = 1.0) -> VehicleLinearModel:
        """The vehicle plant's linear model for a vehicle: ``mount_scale`` a factor on the
        mounts' stiffness and damping (the loss factor kept), ``mount_loss_scale`` a factor on
        their damping alone (the loss factor)."""
        pv = self.physical_vector(v, mount_scale=mount_scale, mount_loss_scale=mount_loss_scale)
        n2 = 2 * len(self._dofs())
        A, B, C, D = (np.array(m) for m in _vehicle_linearisation(self.fixed, self.n_mounts)(
            np.zeros(n2), np.zeros(4), pv))
        return VehicleLinearModel.of(A, B, C, D)

    def physical_vector(self, v: VehicleParams, *, mount_scale: float = 1.0,
                        mount_loss_scale: float = 1.0) -> np.ndarray:
        """The vehicle model's physical parameters
        (:func:`hevopt.models.vehicle.vehicle_param_vector`) with the mounts scaled."""
        from .models.vehicle import vehicle_param_names, vehicle_param_vector

        pv = vehicle_param_vector(v, mount_scale=mount_scale)
        if mount_loss_scale != 1.0:
            names = vehicle_param_names(self.n_mounts)
            damping = [i for i, n in enumerate(names)
                       if n[:1] == "m" and n[1:].split("_")[0].isdigit()
                       and n.split("_")[1] in ("cu", "cv", "cw")]
            pv[damping] *= mount_loss_scale
        return pv


DRIVELINE = PlantConfig()
"""The torsional chain (the default plant)."""


@dataclass(frozen=True, eq=False)
class VehicleLinearModel:
    """The vehicle model of one vehicle as numbers: ``x' = A x + B u``, ``y = C x + D u``
    (``x = [q; q']`` on the free coordinates, ``u`` the four torques, ``y``
    :data:`hevopt.models.vehicle.VEHICLE_OUTPUTS`).

    Equal and hashed by the SHA-256 of its matrices, so that compiled functions built on it
    are cached by content (:func:`vehicle_event_plant`).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    key: str

    @classmethod
    def of(cls, A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray
           ) -> VehicleLinearModel:
        import hashlib

        h = hashlib.sha256()
        for m in (A, B, C, D):
            m = np.ascontiguousarray(m, dtype=float)
            h.update(str(m.shape).encode())
            h.update(m.tobytes())
        return cls(A=A, B=B, C=C, D=D, key=h.hexdigest())

    def __eq__(self, other: object) -> bool:
        return isinstance(other, VehicleLinearModel) and other.key == self.key

    def __hash__(self) -> int:
        return hash(self.key)

    @property
    def pattern(self) -> VehicleModelPattern:
        """Where the matrices have nonzeros (:class:`VehicleModelPattern`)."""
        return VehicleModelPattern.of(tuple(m != 0.0 for m in (self.A, self.B, self.C, self.D)))

    def nonzeros(self, pattern: VehicleModelPattern) -> np.ndarray:
        """The matrices' entries at ``pattern``'s places, column by column, matrix by matrix
        (the ``m`` of :func:`vehicle_event_plant_generic`).

        Raises
        ------
        ValueError
            When the model has a nonzero outside ``pattern``.
        """
        parts = []
        for m, mask in zip((self.A, self.B, self.C, self.D), pattern.masks, strict=True):
            if m.shape != mask.shape or np.any(m[~mask] != 0.0):
                raise ValueError("the vehicle model has nonzeros outside the pattern")
            parts.append(m.T[mask.T])
        return np.concatenate(parts)


@dataclass(frozen=True, eq=False)
class VehicleModelPattern:
    """The sparsity of a :class:`VehicleLinearModel`'s four matrices (boolean masks), equal
    and hashed by their content."""

    masks: tuple[np.ndarray, ...]
    key: str

    @classmethod
    def of(cls, masks: tuple[np.ndarray, ...]) -> VehicleModelPattern:
        import hashlib

        h = hashlib.sha256()
        for m in masks:
            h.update(str(m.shape).encode())
            h.update(np.packbits(np.ascontiguousarray(m)).tobytes())
        return cls(masks=tuple(np.array(m, dtype=bool) for m in masks), key=h.hexdigest())

    @property
    def count(self) -> int:
        return int(sum(int(m.sum()) for m in self.masks))

    def __eq__(self, other: object) -> bool:
        return isinstance(other, VehicleModelPattern) and other.key == self.key

    def __hash__(self) -> int:
        return hash(self.key)


@lru_cache(maxsize=16)
def _vehicle_linearisation(fixed: tuple[str, ...], n_mounts: int) -> ca.Function:
    """``(x, u, p) -> (A, B, C, D)`` of the vehicle model (linear: exact at any point)."""
    from .models.vehicle import vehicle_model

    f = vehicle_model(fixed, True, True, n_mounts)
    x = ca.MX.sym("x", f.size1_in(0))
    u = ca.MX.sym("u", f.size1_in(1))
    p = ca.MX.sym("p", f.size1_in(2))
    xdot, y, _ = f(x, u, p, ca.DM.zeros(6))
    return ca.Function("vehicle_linearisation", [x, u, p],
                       [ca.jacobian(xdot, x), ca.jacobian(xdot, u), ca.jacobian(y, x),
                        ca.jacobian(y, u)])


@lru_cache(maxsize=32)
def vehicle_event_plant(cylinders: int, fixed: tuple[str, ...], model: VehicleLinearModel
                        ) -> ca.Function:
    """The event plant on the vehicle: :func:`event_plant`'s signature and outputs (the engine
    speed and angle, the motor and carrier speeds relative to the housing, as the sensors on it
    see them; ``w_d`` the ring's speed relative to the housing over ``eta``, as the resolvers
    give it; ``w_b`` the body's speed over the wheel radius), then
    :data:`VEHICLE_EXTRA_OUTPUTS`.

    The vehicle model is linear in its states and its four torques: the plant holds it as the
    numbers of ``model`` (:meth:`PlantConfig.linear_model`), so a step costs matrix products
    with constants instead of the symbolic solve with the mass matrix (and the function is
    cached by the model's content). The engine's torque (nonlinear in the crank angle and
    speed) and the motors' lags are added here. ``x``: ``PlantConfig("vehicle",
    fixed).states()``; ``p``: its ``params()``.
    """
    x, u, w, p = _vehicle_symbols(fixed)
    A, B, C, D = (ca.sparsify(ca.DM(ca.Sparsity.dense(*m.shape), m.ravel(order="F").tolist()))
                  for m in (model.A, model.B, model.C, model.D))  # structural zeros cost nothing
    return _vehicle_plant_function(cylinders, fixed, x, u, w, p, A, B, C, D, ())


@lru_cache(maxsize=16)
def vehicle_event_plant_generic(cylinders: int, fixed: tuple[str, ...],
                                pattern: VehicleModelPattern) -> ca.Function:
    """:func:`vehicle_event_plant` for every model of one sparsity ``pattern``: the model's
    numbers are a fifth input ``m`` (:meth:`VehicleLinearModel.nonzeros`), so one compiled
    function serves every variant of a vehicle (masses, mount rates, loss factors)."""
    x, u, w, p = _vehicle_symbols(fixed)
    m = ca.SX.sym("m", pattern.count)
    mats = []
    offset = 0
    for mask in pattern.masks:
        rows, cols = np.nonzero(mask.T)  # column-major, as CasADi stores them
        sp = ca.Sparsity.triplet(mask.shape[0], mask.shape[1], cols.tolist(), rows.tolist())
        mats.append(ca.SX(sp, m[offset:offset + rows.size]))
        offset += rows.size
    return _vehicle_plant_function(cylinders, fixed, x, u, w, p, *mats, (m,))


def _vehicle_symbols(fixed: tuple[str, ...]) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX]:
    from .models.vehicle import free_dofs

    n = len(free_dofs(fixed))
    return (ca.SX.sym("x", 2 * n + 2), ca.SX.sym("u_cmd", len(PLANT_INPUTS)),
            ca.SX.sym("w", len(PLANT_EXOGENOUS)), ca.SX.sym("p", 2 + len(ENGINE_PARAMS) + 3))


def _vehicle_plant_function(cylinders: int, fixed: tuple[str, ...], x: ca.SX, u: ca.SX,
                            w: ca.SX, p: ca.SX, A: ca.SX | ca.DM, B: ca.SX | ca.DM,
                            C: ca.SX | ca.DM, D: ca.SX | ca.DM, extra: tuple[ca.SX, ...]
                            ) -> ca.Function:
    from .models.vehicle import VEHICLE_OUTPUTS, free_dofs

    dofs = free_dofs(fixed)
    if "crank" not in dofs:
        raise ValueError("the crank cannot be held in an event")
    n = len(dofs)
    n2 = 2 * n
    ne = len(ENGINE_PARAMS)
    r_w, eta = p[0], p[1]
    pe = p[2:2 + ne]
    tau1, tau2, scale = p[2 + ne], p[3 + ne], p[4 + ne]
    xv = x[:n2]
    T1, T2 = x[n2], x[n2 + 1]
    iq = {d: i for i, d in enumerate(dofs)}

    def speed(d: str) -> ca.SX:
        return xv[n + iq[d]] if d in iq else ca.SX(0)

    theta, w_e = xv[iq["crank"]], xv[n + iq["crank"]]
    _, T_steady, dT = engine_torque(cylinders)(theta, w_e, pe, w[0])[:3]
    T_eng = T_steady + scale * dT
    uv = ca.vertcat(T1, T2, T_eng, w[1])
    xdot_v = ca.mtimes(A, xv) + ca.mtimes(B, uv)
    yv = ca.mtimes(C, xv) + ca.mtimes(D, uv)
    Y = {name: yv[i] for i, name in enumerate(VEHICLE_OUTPUTS)}
    xdot = ca.vertcat(xdot_v, (u[0] - T1) / tau1, (u[1] - T2) / tau2)
    a_x = Y["a_x"]
    jerk = ca.jtimes(a_x, x, xdot)
    w_r = speed("ring")
    y = ca.vertcat(a_x, jerk, Y["w_e"], Y["w_mg1"], Y["w_mg2"], Y["T_shaft"], w_r / eta,
                   speed("body_x") / r_w, theta, speed("carrier"), w_r,
                   T_eng, T_eng - scale * dT, scale * dT, T1, T2, T1 * Y["w_mg1"],
                   T2 * Y["w_mg2"],
                   *[Y[k_] for k_ in ("a_z", "a_pitch", "a_roll", "seat_ax", "seat_ay", "seat_az",
                                      "pt_az", "a_x_driveline", "a_x_mounts")])
    if y.shape[0] != len(PLANT_OUTPUTS) + len(VEHICLE_EXTRA_OUTPUTS):
        raise RuntimeError("the vehicle event plant's outputs do not match their names")
    energy = ca.SX(0)  # the vehicle's stored energy: hevopt.models.vehicle.vehicle_model
    names = ["x", "u_cmd", "w", "p", *(f"m{i}" if i else "m" for i in range(len(extra)))]
    return ca.Function("vehicle_event_plant", [x, u, w, p, *extra], [xdot, y, energy],
                       names, ["xdot", "y", "energy"])


def vehicle_initial_state(cfg: PlantConfig, pv: np.ndarray, *, theta0: float, w_e0: float,
                          w_b0: float, T_eng0: float, T_road: float, T1: float, T2: float
                          ) -> np.ndarray:
    """Steady state of the vehicle plant (``pv``: its physical parameters,
    :meth:`PlantConfig.physical_vector`): cruising at ``w_b0`` (wheel speed, rad/s), the crank
    at ``theta0`` turning at ``w_e0`` relative to the housing, every element deflected by the
    steady torques (the motors' ``T1, T2``, the engine's ``T_eng0``, the road's ``T_road``).

    The deflections are the least-squares solution of ``K q = F u`` (``K`` is singular: the
    car rolls and the gear set turns freely), moved along ``K``'s null space so that the crank
    sits at ``theta0`` and the car at the origin.
    """
    from .models.vehicle import free_dofs, vehicle_matrices, vehicle_param_names

    m = vehicle_matrices(pv, fixed=cfg.fixed, n_mounts=cfg.n_mounts)
    dofs = free_dofs(cfg.fixed)
    u0 = np.array([T1, T2, T_eng0, T_road])
    q0 = np.linalg.lstsq(m.K, m.F @ u0, rcond=None)[0]
    _, sv, vt = np.linalg.svd(m.K)
    null = vt[sv < 1e-9 * sv[0]].T  # rigid motions of the configured plant
    pin = [dofs.index(d) for d in ("crank", "body_x") if d in dofs]
    if null.size:
        target = np.zeros(len(pin))
        target[0] = theta0 - q0[pin[0]]
        if len(pin) > 1:
            target[1] = -q0[pin[1]]
        q0 = q0 + null @ np.linalg.lstsq(null[pin], target, rcond=None)[0]
    else:
        q0[pin[0]] = theta0
    P = dict(zip(vehicle_param_names(cfg.n_mounts), pv, strict=True))
    speeds = {"body_x": w_b0 * P["r_w"], "powertrain_x": w_b0 * P["r_w"], "wheel_spin": w_b0,
              "ring": P["eta"] * w_b0,
              "carrier": w_e0, "crank": w_e0}
    qd0 = np.array([speeds.get(d, 0.0) for d in dofs])
    return np.concatenate([q0, qd0, [T1, T2]])
