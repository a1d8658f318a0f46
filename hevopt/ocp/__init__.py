"""Optimal MG1/MG2 torque trajectories for engine cranking and shutdown.

What is solved (the OCP as data, :class:`TorqueOCP`) is kept apart from how it is solved
(:class:`Transcription`: multiple shooting with a fixed-step RK4 integrator or direct
collocation, the number of intervals ``N`` and the NLP solver, all chosen at solve time).

The plant is :func:`hevopt.plant.event_plant` (torsional chain, crank-angle-resolved engine
torque, first-order motor torque lags) with the nominal vehicle's parameters; its states are
re-coordinated so that the motor speeds are states (their limits become simple bounds).

States (:data:`OCP_STATES`)
    ``theta_e`` crank angle (rad), the damper, half-shaft and tyre twists (rad), ``w_e``,
    ``w_mg1``, ``w_mg2``, ``w_w``, ``w_b`` (rad/s), the actual motor torques ``T_mg1``,
    ``T_mg2`` (N m), the commands in force ``u1_prev``, ``u2_prev`` (N m, for the torque rate
    limit) and the cranking (or run-down) time ``T_c`` (s, constant along the horizon).
Controls
    The MG1 and MG2 torque commands (N m), held over each interval (the controller's
    zero-order hold).

Horizon. The event's whole simulated window ``[-pre_time, duration]`` (see
:mod:`hevopt.simulate`), in three phases: before ``t = 0`` (steady cruise, or idle before a
stop), the crank (rest to idle) or run-down (idle to rest) over ``[0, T_c]``, and what follows
up to ``duration`` (ignition and idle, or rest). ``T_c`` is given or a decision variable within
bounds (the middle and last phases are then time-scaled); a free ``T_c`` is afterwards rounded
to the controller's grid and the OCP solved again there ("polish") so that the torques replay
exactly at the controller's samples; the polish starts from the free-time solution and its
multipliers moved to that grid (IPOPT's warm start), so it refines that optimum.

Constraints (at every interval's start; ``h`` the interval)
    * each motor's torque envelope: ``|u| <= T_max`` (bounds) and ``|u w| <= P_max (1 - margin)``;
    * speed limit ``|w_mg| <= w_max`` (bounds);
    * torque rate ``|u_k - u_(k-1)| <= R h``;
    * battery: ``|P_el,1 + P_el,2| <= P_bat`` with ``P_el = P / eta`` when motoring and
      ``P eta`` when generating, on the actual torques and speeds (a smooth, conservative
      approximation of the kink, see :func:`hevopt.ocp.constraints._electrical_upper`);
    * the driver's wheel torque held within a band: ``|T_shaft - T_road| <= band``;
    * start: ``w_e >= 0`` throughout and ``w_e >= idle`` (within ``post_speed_band`` above it)
      from the end of cranking on; stop: ``w_e >= 0`` throughout (no reverse rotation), ``w_e = 0``
      at ``T_c`` and at rest (``w_e <= rest_speed_tol``) after it; optionally the crank angle at
      rest ``theta_e(T_c) = target + k 4 pi / cylinders`` (``k`` the nearest from the warm start).

Objective ``J = int_(-pre)^(duration) [w_a (a_x/a_ref)^2 + w_j (j/j_ref)^2
+ w_r sum_i ((du_i/dt)/r_ref)^2 + w_e P_bat/P_ref] dt / t_ref`` with ``a_ref = 1 m/s^2``,
``j_ref = 10 m/s^3``, ``r_ref = 10^4 N m/s``, ``P_ref = 10 kW``, ``t_ref = 1 s``; the weights
are dimensionless (problem file). Body acceleration and jerk are integrated along the RK4
stages (or the collocation quadrature), the rate term is ``sum (du)^2 / h``. With
``weights.ripple_robust = sigma^2 > 0`` the integrand also holds ``sigma^2 (|G(j n w_e)|
dT / a_ref)^2``: the body acceleration that an error ``sigma`` of the ripple model would cause,
``G`` the closed-loop path from the engine's ripple to ``a_x`` (:func:`ripple_path`, with the
feedback ``f`` the plan runs with) at the firing frequency. A plan that cancels the model ripple
exactly is otherwise free to linger where the firing frequency is low and the path gain high.
With ``weights.crank_robust = sigma^2 > 0`` (rad^2) it also holds ``sigma^2 (|G(j n w_e)|
d(dT)/d theta / a_ref)^2``: ``ocp_feedback`` compensates the ripple at the *measured* crank
angle, so an angle error ``sigma`` becomes a torque error ``sigma d(dT)/d theta`` at the
ripple's source; a plan that passes the steep compression flanks where the path gain is high is
exposed to it.

The stage functions are evaluated for all intervals with ``map`` on ``$HEVOPT_THREADS`` threads
(default: the machine's cores, at most 4).

NLP. Built from SX stage functions with exact first and second derivatives, derived once per
stage and evaluated for all stages with ``map``; the Jacobian and the (block-diagonal) Hessian of
the Lagrangian are assembled from the stage blocks and handed to the solver through its function
cache, so neither IPOPT nor fatrop differentiates the whole NLP. The stage derivatives go
through the engine torque (the plant's only crank-angle dependence, called at every RK4 stage)
by the chain rule with its own derivatives, taken once per call (:mod:`hevopt.lifted`): half
the instructions of CasADi's Hessian straight through it. The stage Jacobian's function also
returns the stage constraints and the gradient's the stage cost, so IPOPT's calls for a
derivative with its function's value cost one stage evaluation, not two. The plant's parameters are
numeric constants in the stage functions (folded at build time); the cruise load, limits,
weights, ignition schedule and time grid are NLP parameters, so a sweep over the cranking time
or a limit re-solves without rebuilding. Built with ``parametric=True`` the vehicle's numbers
(the chain, the motor lags and limits, the ripple path) are NLP parameters too
(:mod:`~hevopt.ocp.plantparams`), and :class:`OCPResolver` (:mod:`~hevopt.ocp.warm`) re-solves
one such NLP for a study's many vehicles, each from the nominal solution and multipliers.

Modules
    :mod:`~hevopt.ocp.problem` (the OCP, its weights, limits and transcription options),
    :mod:`~hevopt.ocp.constraints` (the nominal plant's numbers, the path constraints),
    :mod:`~hevopt.ocp.objective`, :mod:`~hevopt.ocp.transcription` (:class:`EventNLP`),
    :mod:`~hevopt.ocp.startcheck` (the limits at the steady start, before any build),
    :mod:`~hevopt.ocp.solve` (warm start, polish, failure report, :class:`OCPSolution`),
    :mod:`~hevopt.ocp.phases` (the solver runs behind a result), :mod:`~hevopt.ocp.replay`
    (feedforward tables, the strategies' :class:`~hevopt.strategies.Strategy`),
    :mod:`~hevopt.ocp.lookup` (the lookup-table files), :mod:`~hevopt.ocp.verify` (the
    CVODES re-simulation), :mod:`~hevopt.ocp.plantparams` (the vehicle's numbers as NLP
    parameters) and :mod:`~hevopt.ocp.warm` (warm-started re-solves across vehicles).
    Solver-independent layers beside them: :mod:`hevopt.stagenlp`, :mod:`hevopt.lifted`,
    :mod:`hevopt.jitcache`; the ripple path is in
    :mod:`hevopt.ripplepath`. Problem-file parsing and the strategies ``ocp`` and
    ``ocp_feedback`` are in :mod:`hevopt.kinds.ocp_strategies`.
"""

from __future__ import annotations

from ..ripplepath import RipplePath, ripple_path
from ..stagenlp import CASADI_OPENBLAS
from .constraints import path_bounds, path_constraints
from .lookup import LOOKUP_COLUMNS, read_lookup_table, write_lookup_table
from .phases import OCPSolveError
from .problem import (
    CONSTRAINTS,
    HESSIANS,
    OCP_STATES,
    SOLVERS,
    TRANSCRIPTIONS,
    OCPLimits,
    OCPWeights,
    TorqueOCP,
    Transcription,
    global_params,
    with_limits,
)
from .replay import feedforward_table, ocp_feedback_strategy, ocp_strategy
from .solve import OCPSolution, WarmStart, solve_event_ocp
from .startcheck import check_start_limits
from .transcription import EventNLP, NLPBounds, PhaseGrid, build_event_nlp
from .verify import Resimulation, resimulate
from .warm import OCPResolver

__all__ = [
    "CASADI_OPENBLAS",
    "CONSTRAINTS",
    "HESSIANS",
    "LOOKUP_COLUMNS",
    "OCP_STATES",
    "SOLVERS",
    "TRANSCRIPTIONS",
    "EventNLP",
    "NLPBounds",
    "OCPLimits",
    "OCPResolver",
    "OCPSolution",
    "OCPSolveError",
    "OCPWeights",
    "PhaseGrid",
    "Resimulation",
    "RipplePath",
    "TorqueOCP",
    "Transcription",
    "WarmStart",
    "build_event_nlp",
    "check_start_limits",
    "feedforward_table",
    "global_params",
    "ocp_feedback_strategy",
    "ocp_strategy",
    "path_bounds",
    "path_constraints",
    "read_lookup_table",
    "resimulate",
    "ripple_path",
    "solve_event_ocp",
    "with_limits",
    "write_lookup_table",
]
