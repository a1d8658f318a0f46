"""Replaying a torque-OCP solution: the event controller's feedforward table and the
strategies ``ocp`` (the optimal torques alone) and ``ocp_feedback`` (with the controller's
loops acting on deviations from the plan).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..plant import PLANT_OUTPUTS
from ..strategies import FeedforwardTable, Strategy

if TYPE_CHECKING:
    from ..simulate import EventSetup
    from .solve import OCPSolution

__all__ = ["feedforward_table", "ocp_feedback_strategy", "ocp_strategy"]


def feedforward_table(sol: OCPSolution, setup: EventSetup, *, compensation: bool = False,
                      feedback_gain: float | None = None, speed_loop: bool = False
                      ) -> FeedforwardTable:
    """The solution's torque commands as the event controller's feedforward table.

    The controller computes a command at sample ``t_k`` and applies it ``delay_periods``
    later, so the table holds at ``t_k`` the command planned for the period that starts at
    ``t_(k+delay)``. When the controller also runs its ripple compensation (at the measured
    crank angle), the transfer-path feedback ``f (w_d - w_b)`` and/or its engine-speed loop,
    what they would add along the planned trajectory is computed with the controller itself
    (:func:`hevopt.simulate.event_controller`) and taken off the table: on the nominal plant
    the command is then exactly the optimal one, and the controller's loops act only on
    deviations from the plan (the ripple compensation follows the measured crank angle, so
    the ripple's share of the plan stays in phase with the engine when its timing drifts).
    """
    from ..simulate import CONTROLLER_LOG, controller_param_vector, event_controller

    spec, v = setup.spec, setup.vehicle
    d = spec.delay_periods
    ts = setup.t_s
    n = ts.size
    tn = sol.t_s[:-1]
    U = np.column_stack([sol.controls["T_MG1_cmd"], sol.controls["T_MG2_cmd"]])
    if tn.size == n and np.allclose(tn, ts, atol=1e-9):
        Us = U
        Y = np.vstack([sol.outputs[name] for name in PLANT_OUTPUTS])
    else:  # another grid: states linearly, commands held
        idx = np.clip(np.searchsorted(tn, ts + 1e-12, side="right") - 1, 0, tn.size - 1)
        Us = U[idx]
        Y = np.vstack([np.interp(ts, tn, sol.outputs[name]) for name in PLANT_OUTPUTS])
    target = np.vstack([Us[d:], np.repeat(Us[-1:], d, axis=0)])
    loops = np.zeros((n, 2))
    if compensation or feedback_gain or speed_loop:
        dummy = FeedforwardTable(t_s=np.array([0.0, 1.0]), T_mg1_nm=np.zeros(2),
                                 T_mg2_nm=np.zeros(2))
        template = Strategy("plan", compensation=compensation, feedback_gain=feedback_gain,
                            feedforward=dummy, speed_loop=speed_loop)
        cp = controller_param_vector(v, spec, template, 0.0)
        w_pc = Y[PLANT_OUTPUTS.index("w_pc")]
        err = setup.w_ref_rad_s - w_pc
        integ = np.concatenate([[0.0], np.cumsum(err)[:-1]]) * spec.control_period_s
        sched = np.vstack([setup.w_ref_rad_s, setup.alpha_ref_rad_s2, setup.fired,
                           np.full(n, setup.T_L_nm), np.zeros(n), np.zeros(n)])
        _, _, log = event_controller(v.engine.cylinders).map(n)(
            Y, Us.T, integ.reshape(1, -1), sched, cp)
        log = np.array(log)
        L = {name: log[i] for i, name in enumerate(CONTROLLER_LOG)}
        loops = np.column_stack([L["T1_ref"] + L["T1_comp"] + L["T1_fb"],
                                 L["T2_ref"] + L["T2_comp"] + L["T2_fb"]])
    table = target - loops
    parts = [p for p, on in (("ripple compensation", compensation),
                             (f"feedback f = {feedback_gain:g}" if feedback_gain else "", bool(
                                 feedback_gain)), ("speed loop", speed_loop)) if on]
    src = f"torque OCP ({sol.solver}, N = {sol.N}, {sol.transcription.method})"
    if parts:
        src += ", less the planned " + ", ".join(parts)
    return FeedforwardTable(t_s=ts.copy(), T_mg1_nm=table[:, 0], T_mg2_nm=table[:, 1],
                            source=src)


def ocp_strategy(sol: OCPSolution, setup: EventSetup) -> Strategy:
    """``ocp``: the optimal torques alone, as a time-indexed feedforward (open loop)."""
    return Strategy("ocp", feedforward=feedforward_table(sol, setup), speed_loop=False,
                    description=f"optimal torques (torque OCP, {sol.solver}) as feedforward "
                                "alone: no compensation, feedback or speed loop")


def ocp_feedback_strategy(sol: OCPSolution, setup: EventSetup, f: float) -> Strategy:
    """``ocp_feedback``: the optimal torques plus the controller's loops on deviations.

    The transfer-path feedback ``f``, the ripple compensation at the measured crank angle and
    the engine-speed loop run as in ``compensation_feedback``; what they would add along the
    plan is taken off the table (:func:`feedforward_table`).
    """
    table = feedforward_table(sol, setup, compensation=True, feedback_gain=f, speed_loop=True)
    return Strategy("ocp_feedback", compensation=True, feedback_gain=f, feedforward=table,
                    speed_loop=True,
                    description=f"optimal torques plus transfer-path feedback f = {f:g} N m "
                                "s/rad, ripple compensation at the measured crank angle and "
                                "the speed loop, all acting on deviations from the plan")
