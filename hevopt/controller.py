"""The event controller: one sample of it as a CasADi function, and its parameters.

It samples the plant every ``control_period`` (1 kHz) and its command reaches the motors one
period later (zero-order hold, ``delay_periods = 1``), where a first-order lag (the plant's
``tau_mg1_s``, ``tau_mg2_s``) turns it into torque. In every strategy it holds the wheel torque
with the steady references of Eqs. (17)-(18): the rigid gear set's inverse dynamics
(:func:`hevopt.models.gearset.ripple_compensation`) for the planned carrier acceleration, no
ring acceleration (steady cruise), the controller's steady engine torque at the measured speed
(Eq. 16) and the road load reflected to the ring. The controller's gear-set model lumps the
engine's inertia with the carrier's (a rigid damper) and the reducer's with the ring's, so the
references include the inertial reaction of the planned speed ramp. A slow engine-speed loop
(a PI on the carrier speed, ``speed_loop_hz``) adds a carrier torque, split between the motors
as a pure carrier torque (no static torque on the ring, the split of the ripple compensation);
it keeps the engine on its profile when the plant differs from the model, and its integral
(the crank-angle error) makes the stop end at the planned rest angle. Then the
strategy adds the ripple compensation (Eqs. 19-20) and/or the transfer-path feedback
(Eqs. 31-36), or replaces the references by its feedforward table. The command is limited to
each motor's torque rate, torque and power envelope and speed limit at the measured speed, and
then to the battery's power limit.

Battery rule: ``|P_el,1 + P_el,2| <= P_bat`` with ``P_el = T w / efficiency`` motoring and ``T w
efficiency`` generating (as ``battery_peak_power_w`` in :mod:`hevopt.metrics`), for the command
at the measured speeds. Above it, both motors' commands are scaled by one factor ``P_bat /
|P_el|``, as a DC-link power limit derates every consumer alike: exact (``P_el`` is positively
homogeneous), the split between the motors kept (cranking and wheel torque cut in proportion),
and always feasible, which scaling only the compensation and feedback is not (the references
alone can exceed the limit). It may step faster than the rate limit (protective vs comfort).
"""

from __future__ import annotations

import math
from functools import lru_cache
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from .models.engine import ENGINE_PARAMS, engine_param_vector, engine_torque
from .models.gearset import (
    gearset_mass_matrix,
    ring_torque_split,
    ripple_compensation,
    ripple_split,
)
from .params import VehicleParams
from .plant import PLANT_OUTPUTS
from .strategies import Strategy

if TYPE_CHECKING:
    from .simulate import EventSpec

__all__ = [
    "CONTROLLER_LOG",
    "CTRL_PARAMS",
    "SCHEDULE",
    "controller_gearset",
    "controller_param_vector",
    "event_controller",
]


def controller_gearset(v: VehicleParams) -> tuple[float, float, float, float, float, float]:
    """The controller's rigid gear-set model ``(i01, i02, J_S1, J_S2, J_R, J_PC)`` (-, kg m^2):
    the reducer's inertia lumped with the ring's (reflected by ``(eta_Rd / eta)^2``), the
    engine's with the carrier's (a rigid damper)."""
    g, j = v.gear_set, v.inertia
    return (g.i01, g.i02, j.J_S1, j.J_S2, j.J_R + j.J_Rd * (g.eta_Rd / g.eta) ** 2,
            j.J_PC + j.J_e)


SCHEDULE = ("w_ref", "alpha_ref", "fired", "T_L", "T1_ff", "T2_ff")
"""Per-sample inputs of the controller: planned carrier speed (rad/s) and acceleration
(rad/s^2), commanded combustion (0..1), load torque on the ring (N m), feedforward table torques
(N m, used when ``use_ff`` is 1)."""

CTRL_PARAMS = (
    "i01", "i02", "J_S1", "J_S2", "J_R", "J_PC",  # the controller's rigid gear set (kg m^2)
    "eta",                                        # ring -> differential ratio
    *(f"eng_{n}" for n in ENGINE_PARAMS),         # the controller's engine model
    "crank_error_rad", "lead_s",                  # crank-angle measurement error, prediction (s)
    "use_ff", "comp_on", "f_gain",                # strategy: table on, compensation on, f
    "kp", "ki",                                   # speed loop (1/s, 1/s^2)
    "T1_max", "P1_max", "w1_max", "T2_max", "P2_max", "w2_max",  # envelopes (N m, W, rad/s)
    "dT1_max", "dT2_max",                         # torque change per period (N m)
    "Ts",                                         # sample time (s)
    "eff1", "eff2", "P_bat",                      # motor efficiencies (-), battery limit (W)
)
"""Order of the controller's parameter vector."""

CONTROLLER_LOG = (
    "T1_ref", "T2_ref",      # references (steady, Eqs. 17-18, or the table) incl. speed loop
    "T1_comp", "T2_comp",    # ripple compensation, Eqs. 19-20
    "T1_fb", "T2_fb",        # transfer-path feedback, Eqs. 31-36
    "T1_cmd", "T2_cmd",      # limited command (applied one period later)
    "T1_limited", "T2_limited",  # 1 where the motor's limits changed the command
    "dT_model",              # the controller's engine ripple (N m)
    "T_steady_model",        # the controller's steady engine torque (N m)
    "battery_limited",       # 1 where the battery's limit scaled the command
)


@lru_cache(maxsize=8)
def event_controller(cylinders: int = 4, extra_inputs: bool = False) -> ca.Function:
    """One sample of the event controller.

    ``(y[18], u_prev[2], integ, sched[6], cp) -> (u_cmd[2], integ_next, log[13])`` with ``y``
    the plant's outputs (:data:`PLANT_OUTPUTS`; only measurable ones are used: crank angle and
    speed, carrier, differential and body speeds, motor speeds), ``u_prev`` the command in force,
    ``integ`` the speed loop's integral (rad), ``sched`` as :data:`SCHEDULE`, ``cp`` as
    :data:`CTRL_PARAMS`; ``log`` as :data:`CONTROLLER_LOG`.

    ``extra_inputs``: two more inputs for the observer-based strategies
    (:mod:`hevopt.observed`), ``dT_add`` (N m), a correction of the engine model's ripple
    added before the compensation (the learnt ripple), and ``T_add[2]`` (N m), motor torques
    added to the command before its limits (a state feedback on estimates).
    """
    y = ca.SX.sym("y", len(PLANT_OUTPUTS))
    dT_add = ca.SX.sym("dT_add")
    T_add = ca.SX.sym("T_add", 2)
    u_prev = ca.SX.sym("u_prev", 2)
    integ = ca.SX.sym("integ")
    s = ca.SX.sym("sched", len(SCHEDULE))
    cp = ca.SX.sym("cp", len(CTRL_PARAMS))
    C = {n: cp[i] for i, n in enumerate(CTRL_PARAMS)}
    Y = {n: y[i] for i, n in enumerate(PLANT_OUTPUTS)}
    S = {n: s[i] for i, n in enumerate(SCHEDULE)}
    ne = len(ENGINE_PARAMS)
    k0 = CTRL_PARAMS.index(f"eng_{ENGINE_PARAMS[0]}")
    pe = cp[k0:k0 + ne]
    w_e = Y["w_e"]
    theta_m = Y["theta_e"] + C["crank_error_rad"] + C["lead_s"] * w_e
    _, T_s, dT = engine_torque(cylinders)(theta_m, w_e, pe, S["fired"])[:3]
    if extra_inputs:
        dT = dT + dT_add
    err = S["w_ref"] - Y["w_pc"]
    integ_next = integ + C["Ts"] * err
    gs = [C[n] for n in ("i01", "i02", "J_S1", "J_S2", "J_R", "J_PC")]
    T1_ref, T2_ref, d1, d2 = ripple_compensation()(*gs, S["alpha_ref"], 0.0, T_s, dT, S["T_L"])
    # Speed loop: a carrier torque J_c (kp e + ki integral), with J_c the carrier's inertia with
    # the ring held, applied as a pure carrier torque (no static torque on the ring): the same
    # split as the ripple compensation's, which is a pure carrier torque of -dT_E.
    J_c = gearset_mass_matrix(*gs)[0, 0]
    T_c = J_c * (C["kp"] * err + C["ki"] * integ)
    k1, k2 = ripple_split()(gs[0], gs[1])
    sl1, sl2 = -k1 * T_c, -k2 * T_c
    base1 = (1 - C["use_ff"]) * T1_ref + C["use_ff"] * S["T1_ff"] + sl1
    base2 = (1 - C["use_ff"]) * T2_ref + C["use_ff"] * S["T2_ff"] + sl2
    comp1, comp2 = C["comp_on"] * d1, C["comp_on"] * d2
    # Transfer-path feedback (Eqs. 31-36): dT = f (w_d - w_b) at the differential is taken off
    # (Eq. 32), as the ring torque T_r = -dT / eta (Eq. 36), split as a pure ring torque.
    i01, i02 = C["i01"], C["i02"]
    T_r = -C["f_gain"] * (Y["w_d"] - Y["w_b"]) / C["eta"]
    s1, s2 = ring_torque_split()(i01, i02)
    fb1, fb2 = s1 * T_r, s2 * T_r
    raw = ca.vertcat(base1 + comp1 + fb1, base2 + comp2 + fb2)
    if extra_inputs:
        raw = raw + T_add
        fb1, fb2 = fb1 + T_add[0], fb2 + T_add[1]
    dmax = ca.vertcat(C["dT1_max"], C["dT2_max"])
    rl = u_prev + ca.fmin(ca.fmax(raw - u_prev, -dmax), dmax)
    w_m = ca.vertcat(Y["w_mg1"], Y["w_mg2"])
    T_max = ca.vertcat(C["T1_max"], C["T2_max"])
    P_max = ca.vertcat(C["P1_max"], C["P2_max"])
    w_max = ca.vertcat(C["w1_max"], C["w2_max"])
    aw = ca.fabs(w_m)
    avail = ca.if_else(aw > w_max, 0.0, ca.fmin(T_max, P_max / ca.fmax(aw, 1e-9)))
    u_env = ca.fmin(ca.fmax(rl, -avail), avail)
    limited = ca.fabs(u_env - raw) > 1e-9
    # battery: one factor on both commands (see the module's docstring)
    p1, p2 = u_env[0] * w_m[0], u_env[1] * w_m[1]
    p_el = (ca.if_else(p1 > 0, p1 / C["eff1"], p1 * C["eff1"])
            + ca.if_else(p2 > 0, p2 / C["eff2"], p2 * C["eff2"]))
    k_bat = ca.fmin(1.0, C["P_bat"] / ca.fmax(ca.fabs(p_el), 1e-9))
    u = k_bat * u_env
    log = ca.vertcat(base1, base2, comp1, comp2, fb1, fb2, u[0], u[1], limited[0], limited[1],
                     dT, T_s, k_bat < 1.0)
    if extra_inputs:
        return ca.Function("event_controller_x", [y, u_prev, integ, s, cp, dT_add, T_add],
                           [u, integ_next, log],
                           ["y", "u_prev", "integ", "sched", "cp", "dT_add", "T_add"],
                           ["u_cmd", "integ_next", "log"])
    return ca.Function("event_controller", [y, u_prev, integ, s, cp], [u, integ_next, log],
                       ["y", "u_prev", "integ", "sched", "cp"], ["u_cmd", "integ_next", "log"])


def controller_param_vector(v: VehicleParams, spec: EventSpec, strategy: Strategy,
                            crank_error_rad: float = 0.0) -> np.ndarray:
    """The controller's parameters (:data:`CTRL_PARAMS`): nominal model, strategy, limits."""
    g = v.gear_set
    i01, i02, J_S1, J_S2, J_R, J_PC = controller_gearset(v)
    wn = 2 * math.pi * spec.speed_loop_hz
    kp = 2 * spec.speed_loop_damping * wn if strategy.speed_loop else 0.0
    ki = wn**2 if strategy.speed_loop else 0.0
    lead = (spec.control_period_s * spec.delay_periods
            + 0.5 * (v.mg1.torque_time_constant_s + v.mg2.torque_time_constant_s)
            if spec.lead_compensation else 0.0)
    values: dict[str, float] = dict(
        i01=i01, i02=i02, J_S1=J_S1, J_S2=J_S2, J_R=J_R, J_PC=J_PC, eta=g.eta,
        crank_error_rad=crank_error_rad, lead_s=lead,
        use_ff=1.0 if strategy.feedforward is not None else 0.0,
        comp_on=1.0 if strategy.compensation else 0.0,
        f_gain=float(strategy.feedback_gain or 0.0), kp=kp, ki=ki,
        T1_max=v.mg1.peak_torque_nm, P1_max=v.mg1.peak_power_w, w1_max=v.mg1.max_speed_rad_s,
        T2_max=v.mg2.peak_torque_nm, P2_max=v.mg2.peak_power_w, w2_max=v.mg2.max_speed_rad_s,
        dT1_max=v.mg1.torque_rate_limit_nm_s * spec.control_period_s,
        dT2_max=v.mg2.torque_rate_limit_nm_s * spec.control_period_s,
        Ts=spec.control_period_s, eff1=v.mg1.efficiency, eff2=v.mg2.efficiency,
        P_bat=v.battery.power_limit_w)
    for name, val in zip(ENGINE_PARAMS, engine_param_vector(v.engine), strict=True):
        values[f"eng_{name}"] = float(val)
    return np.array([values[k] for k in CTRL_PARAMS], dtype=float)
