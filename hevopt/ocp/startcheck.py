"""The torque OCP's limits at the steady operating point it starts from, checked before any NLP.

The OCP's first node is fixed to the plant's steady state (``setup.x0``: the cruise before the
event, at ``t = -pre_time_s``) with the torque commands in force there; with one period of
delay (``delay_periods = 1``) the first interval's commands are fixed to them too. The path
constraints at that node are then numbers: when the steady point already breaks one (a 0.5 kW
battery against a cruise that draws 1.6 kW), no trajectory can start, and the solver would
only find out after hundreds of iterations and the NLP's build. :func:`check_start_limits`
evaluates the OCP's own path constraints there
(:func:`hevopt.ocp.constraints.path_constraints` with
:func:`hevopt.ocp.constraints.path_bounds`, the rows the fixed values determine), and the
motors' speed and torque limits, and raises :class:`~hevopt.errors.NoSolutionError` naming
each broken limit and its value, in milliseconds.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np

from ..errors import NoSolutionError
from ..numerics import cubic_ramp
from ..plant import PLANT_OUTPUTS
from .constraints import _plant_data, path_bounds, path_constraints
from .problem import _PG, CONSTRAINTS, global_params

if TYPE_CHECKING:
    from ..simulate import EventSetup
    from .problem import OCPLimits, TorqueOCP

__all__ = ["check_start_limits", "start_limit_violations"]

_RTOL = 1e-9
"""Relative slack of the check (a steady point exactly at a limit is not broken)."""


def _electrical(P: float, eff: float) -> float:
    """Battery-side power (W) of a motor's mechanical power ``P`` (W): exact, no smoothing."""
    return P / eff if P > 0 else P * eff


def start_limit_violations(ocp: TorqueOCP, setup: EventSetup, *,
                           limits: OCPLimits | None = None, plant: Any = None) -> list[str]:
    """The limits the steady point at the horizon's start breaks, each with its value and
    where it comes from (empty when none); ``plant``: the OCP's plant data if built."""
    pl = plant if plant is not None else _plant_data(setup)
    lim = limits or ocp.limits
    spec, v = setup.spec, setup.vehicle
    x0 = np.asarray(setup.x0, dtype=float)
    u_prev = x0[-2:]
    pg = global_params(ocp, setup, lim)
    u = ca.SX.sym("u", 2)
    pgs = ca.SX.sym("pg", pg.size)
    pgd = {n: pgs[i] for i, n in enumerate(_PG)}
    # the first node's time and combustion state, as the stage functions have them
    t, T_c = -spec.pre_time_s, ocp.crank_time_s[0]
    t_ev = pgd["fire_eT"] * T_c + pgd["fire_t0"]
    fired = pgd["fire_f0"] + (pgd["fire_f1"] - pgd["fire_f0"]) * cubic_ramp(
        (t - t_ev) / pgd["fire_ramp"])
    _, y = pl.f(x0[:11], u, ca.vertcat(fired, pgd["T_road"]))
    c = path_constraints(u, (u - u_prev) / spec.control_period_s, y, pgd, pl)
    cv, yv = (np.array(a, dtype=float).ravel()
              for a in ca.Function("start_point", [u, pgs], [c, y])(u_prev, pg))
    Y = {n: yv[i] for i, n in enumerate(PLANT_OUTPUTS)}
    P_bat = lim.battery_power_w or v.battery.power_limit_w
    lo, hi = path_bounds(pl, P_bat)
    # rows the fixed first node determines: all of them when its commands are fixed too
    fixed = spec.delay_periods == 1
    out: list[str] = []
    for i, name in enumerate(CONSTRAINTS):
        if not (fixed or not ca.depends_on(c[i], u)):
            continue
        if lo[i] - _RTOL * abs(lo[i]) <= cv[i] <= hi[i] + _RTOL * abs(hi[i]):
            continue
        if name.startswith("power_mg"):
            k = int(name[-1])
            P = u_prev[k - 1] * Y[f"w_mg{k}"]
            cap = pl.P_max[k - 1] * (1 - lim.limit_margin)
            out.append(f"the MG{k} power limit: MG{k} runs at {abs(P) / 1e3:.2f} kW, the limit "
                       f"is {cap / 1e3:.2f} kW (mg{k}.peak_power_w "
                       f"{pl.P_max[k - 1] / 1e3:g} kW less ocp.limits.limit_margin "
                       f"{lim.limit_margin:g})")
        elif name == "battery":
            el = (_electrical(Y["P_mg1"], pl.eff[0]) + _electrical(Y["P_mg2"], pl.eff[1]))
            src = ("ocp.limits.battery_power_w" if lim.battery_power_w
                   else "battery.power_limit_w of the vehicle")
            flow = (f"draw {el / 1e3:.2f} kW from" if el >= 0
                    else f"feed {-el / 1e3:.2f} kW into")
            out.append(f"the battery power limit: the motors {flow} the battery, the limit is "
                       f"{P_bat / 1e3:.2f} kW ({src})")
        elif name == "wheel_torque":
            out.append(f"the wheel-torque band: the half-shafts carry {Y['T_shaft']:.1f} N m "
                       f"against the road load's {setup.T_road_nm:.1f} N m, the band is "
                       f"+/-{lim.wheel_torque_band_nm:g} N m "
                       "(ocp.limits.wheel_torque_band_nm)")
        else:  # the torque rates: zero in a steady state with its own commands
            out.append(f"the {name} limit ({cv[i]:.3g} of it)")
    for k in (1, 2):
        w, w_max = abs(Y[f"w_mg{k}"]), pl.w_max[k - 1]
        if w > w_max * (1 + _RTOL):
            out.append(f"the MG{k} speed limit: MG{k} turns at {w * 30 / math.pi:.0f} rpm, the "
                       f"limit is {w_max * 30 / math.pi:.0f} rpm (mg{k}.max_speed_rpm)")
        T, T_max = abs(u_prev[k - 1]), pl.T_max[k - 1]
        if T > T_max * (1 + _RTOL):
            out.append(f"the MG{k} torque limit: MG{k} is commanded {T:.1f} N m, the limit is "
                       f"{T_max:g} N m (mg{k}.peak_torque_nm)")
    return out


def check_start_limits(ocp: TorqueOCP, setup: EventSetup, *, limits: OCPLimits | None = None,
                       plant: Any = None) -> None:
    """Raise :class:`NoSolutionError` when the steady point the OCP starts from already
    breaks a limit (:func:`start_limit_violations`)."""
    broken = start_limit_violations(ocp, setup, limits=limits, plant=plant)
    if broken:
        t = -setup.spec.pre_time_s or 0.0
        raise NoSolutionError(
            f"the steady cruise at t = {t:g} s already breaks " + "; ".join(broken)
            + f"; no {ocp.event} torque trajectory can begin there, so no NLP was built or "
            "solved")
