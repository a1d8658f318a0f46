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

from functools import lru_cache

import casadi as ca
import numpy as np

from .models.driveline import CHAIN_PARAMS, CHAIN_STATES, chain_model, chain_param_vector
from .models.engine import ENGINE_PARAMS, engine_param_vector, engine_torque
from .params import VehicleParams

__all__ = [
    "PLANT_EXOGENOUS",
    "PLANT_INPUTS",
    "PLANT_OUTPUTS",
    "PLANT_PARAMS",
    "PLANT_STATES",
    "event_plant",
    "event_plant_parts",
    "index",
    "plant_param_vector",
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
