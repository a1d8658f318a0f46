"""The nominal plant's numbers for the torque OCP and its path constraints.

:func:`_plant_data` folds the nominal vehicle's parameters into the event plant's functions and
gathers the limits (motor torque, power, speed and rate, efficiencies, idle speed);
:func:`path_constraints` are the constraints at each interval's start (:data:`CONSTRAINTS`,
each scaled to ``[-1, 1]``), :func:`path_bounds` their bounds. The battery power is a smooth,
conservative approximation of the motoring/generating kink (:func:`_electrical_upper`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from ..plant import PLANT_OUTPUTS, PLANT_STATES, event_plant_parts
from ..ripplepath import RipplePath, ripple_path

if TYPE_CHECKING:
    from ..simulate import EventSetup
    from .problem import TorqueOCP

__all__ = ["path_bounds", "path_constraints"]

_EL_SMOOTH_W = 100.0
"""Width (W) of the smooth |P| in the electrical power: an error of at most 0.11 x 100 W."""


def _electrical_upper(P: ca.SX, eff: float) -> ca.SX:
    """A smooth upper bound of the electrical power ``P/eff (P > 0), P eff (P < 0)``.

    ``a P + b sqrt(P^2 + w^2)`` with ``a = (1/eff + eff)/2``, ``b = (1/eff - eff)/2`` is the
    exact value plus at most ``b w`` (``w`` = :data:`_EL_SMOOTH_W`); subtracting ``b w`` gives
    a lower bound. The battery constraint uses the upper one for the discharge limit and the
    lower one for the charge limit, so the smooth constraint is conservative.
    """
    a, b = (1 / eff + eff) / 2, (1 / eff - eff) / 2
    return a * P + b * ca.sqrt(P * P + _EL_SMOOTH_W**2)


@dataclass(frozen=True)
class _Plant:
    """Numeric plant data for the OCP: coordinates and limits of the nominal vehicle."""

    f: ca.Function        # (xp, u, w) -> (xdot, y) with the parameters folded in
    engine: ca.Function   # [theta_e, w_e, fired] -> [T_eng, dT(, d dT/d theta)]
    rest: ca.Function     # (xp, u, w, [T_eng, dT]) -> (xdot, y): f = rest(.., engine(..))
    to_plant: np.ndarray  # 11 x 11: plant state from the first 11 OCP states
    to_ocp: np.ndarray    # inverse
    T_max: np.ndarray
    P_max: np.ndarray
    w_max: np.ndarray
    rate: np.ndarray
    eff: tuple[float, float]
    idle: float
    interval: float       # firing interval (rad)
    ripple_path: RipplePath | None = None


def _plant_data(setup: EventSetup, ocp: TorqueOCP | None = None) -> _Plant:
    v = setup.vehicle
    g = v.gear_set
    xs = ca.SX.sym("x", len(PLANT_STATES))
    us = ca.SX.sym("u", 2)
    ws = ca.SX.sym("w", 2)
    eng_f, rest_f = event_plant_parts(v.engine.cylinders)
    a = ca.SX.sym("a", 3)
    e = ca.vertcat(*eng_f(a[0], a[1], a[2], setup.p))
    if ocp is not None and ocp.weights.crank_robust > 0:
        # the ripple's slope: a crank-angle error sigma shifts the compensation by sigma dT_theta
        e = ca.vertcat(e, ca.jacobian(e[1], a[0]))
    engine = ca.Function("engine_num", [a], [e])
    es = ca.SX.sym("e", 2)
    rest = ca.Function("plant_rest_num", [xs, us, ws, es], rest_f(xs, us, ws, setup.p, es)[:2])
    f = ca.Function("plant_num", [xs, us, ws],
                    rest(xs, us, ws, engine(ca.vertcat(xs[0], xs[4], ws[0]))[:2]))
    # OCP coordinates: motor speeds instead of carrier and ring speeds (Eq. 14)
    G = np.array([[1 - g.i01, g.i01], [1 - g.i02, g.i02]])
    to_plant = np.eye(11)
    to_plant[5:7, 5:7] = np.linalg.inv(G)
    to_ocp = np.eye(11)
    to_ocp[5:7, 5:7] = G
    path = None
    if ocp is not None and ocp.weights.robust:
        path = ripple_path(setup, ocp.feedback_gain)
    return _Plant(
        ripple_path=path, f=f, engine=engine, rest=rest, to_plant=to_plant, to_ocp=to_ocp,
        T_max=np.array([v.mg1.peak_torque_nm, v.mg2.peak_torque_nm]),
        P_max=np.array([v.mg1.peak_power_w, v.mg2.peak_power_w]),
        w_max=np.array([v.mg1.max_speed_rad_s, v.mg2.max_speed_rad_s]),
        rate=np.array([v.mg1.torque_rate_limit_nm_s, v.mg2.torque_rate_limit_nm_s]),
        eff=(v.mg1.efficiency, v.mg2.efficiency), idle=v.engine.idle_speed_rad_s,
        interval=4 * math.pi / v.engine.cylinders)


_Y = {n: i for i, n in enumerate(PLANT_OUTPUTS)}


def path_constraints(u: ca.SX, rate: ca.SX, y: ca.SX, pgd: Mapping[str, ca.SX], pl: _Plant
                     ) -> ca.SX:
    """The path constraints (:data:`CONSTRAINTS`, each scaled; bounds :func:`path_bounds`) at
    an interval's start: commands ``u`` (N m) changing at ``rate`` (N m/s, ``(u - u_prev) /
    h``), the plant's outputs ``y`` there, the global parameters ``pgd``.

    The battery row is the mid point of the conservative upper and lower bounds of the
    electrical power (:func:`_electrical_upper`); its bounds are tightened by the half-width.
    """
    w_mg = ca.vertcat(y[_Y["w_mg1"]], y[_Y["w_mg2"]])
    p_bat = (_electrical_upper(y[_Y["P_mg1"]], pl.eff[0])
             + _electrical_upper(y[_Y["P_mg2"]], pl.eff[1]))
    b1 = (1 / pl.eff[0] - pl.eff[0]) / 2 * _EL_SMOOTH_W
    b2 = (1 / pl.eff[1] - pl.eff[1]) / 2 * _EL_SMOOTH_W
    return ca.vertcat(
        rate / _column(pl.rate),
        u * w_mg / (_column(pl.P_max) * (1 - pgd["margin"])),
        (p_bat - 0.5 * (b1 + b2)) / pgd["P_bat"],
        (y[_Y["T_shaft"]] - pgd["T_road"]) / pgd["band"],
    )


def _column(a: np.ndarray | ca.SX) -> ca.DM | ca.SX:
    """A limit as a CasADi column: numbers folded, or the NLP's parameters."""
    return a if isinstance(a, ca.SX) else ca.DM(a)


def path_bounds(pl: _Plant, P_bat: float) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper bounds of :func:`path_constraints` for a battery limit ``P_bat`` (W)."""
    bat = 1.0 - 0.5 * sum((1 / e - e) / 2 * _EL_SMOOTH_W for e in pl.eff) / P_bat
    hi = np.array([1.0, 1.0, 1.0, 1.0, bat, 1.0])
    return -hi, hi
