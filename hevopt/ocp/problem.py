"""The torque OCP as data: its states and their scales, weights, limits, transcription options.

What is solved (:class:`TorqueOCP`, with :class:`OCPWeights` and :class:`OCPLimits`) is kept
apart from how it is solved (:class:`Transcription`). :func:`global_params` turns an OCP on an
event setup into the NLP's global parameters (:data:`_PG`: SI units and the dimensionless
weights), so that a sweep over a limit or a weight re-solves without rebuilding.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from ..simulate import EventSetup

__all__ = ["CONSTRAINTS", "HESSIANS", "OCP_STATES", "SOLVERS", "TRANSCRIPTIONS", "OCPLimits",
           "OCPWeights", "TorqueOCP", "Transcription", "global_params", "with_limits"]

OCP_STATES = ("theta_e", "phi_Dp", "phi_Ds", "phi_Ti", "w_e", "w_mg1", "w_mg2", "w_w", "w_b",
              "T_mg1", "T_mg2", "u1_prev", "u2_prev", "T_c")
"""OCP state coordinates (rad, rad/s, N m, s)."""

_XSCALE = np.array([10.0, 0.1, 0.01, 1e-3, 100.0, 100.0, 100.0, 10.0, 10.0,
                    100.0, 100.0, 100.0, 100.0, 1.0])
"""Typical magnitudes of the OCP states (the NLP's variables are divided by them)."""
_USCALE = np.array([100.0, 100.0])

TRANSCRIPTIONS = ("multiple-shooting", "collocation")
SOLVERS = ("ipopt", "fatrop")
HESSIANS = ("exact", "gauss-newton")

# global NLP parameters
_PG = ("T_road", "fire_f0", "fire_f1", "fire_eT", "fire_t0", "fire_ramp", "P_bat", "band",
       "margin", "w_a", "w_j", "w_r", "w_e", "w_rip", "w_crk")
_PQ = ("a", "b", "c", "d")
"""Per-interval parameters: ``h = a + b T_c`` and start time ``t = c + d T_c``."""

CONSTRAINTS = ("rate_mg1", "rate_mg2", "power_mg1", "power_mg2", "battery", "wheel_torque")
"""Path constraints per interval, each scaled to [-1, 1]."""


@dataclass(frozen=True)
class OCPWeights:
    """Dimensionless weights of the objective's terms (see :mod:`hevopt.ocp`)."""

    accel: float = 1.0
    jerk: float = 1e-3
    torque_rate: float = 1e-3
    energy: float = 1e-4
    ripple_robust: float = 0.0
    """Weight ``sigma^2`` of the ripple-robustness term: the mean square body acceleration
    that an error ``sigma`` (relative) of the engine's ripple model would cause through the
    closed-loop ripple path (:func:`hevopt.ripplepath.ripple_path`); 0 leaves the term out."""
    crank_robust: float = 0.0
    """Weight ``sigma^2`` (rad^2) of the crank-angle robustness term: the mean square body
    acceleration that an error ``sigma`` of the measured crank angle would cause through the
    ripple compensation of ``ocp_feedback`` (a torque error ``sigma d(dT)/d theta``) and the
    closed-loop ripple path; 0 leaves the term out."""

    @property
    def robust(self) -> bool:
        """Whether a robustness term (and so the ripple path) is in the objective."""
        return self.ripple_robust > 0 or self.crank_robust > 0


@dataclass(frozen=True)
class OCPLimits:
    """Limits beyond the vehicle's motor and battery ratings.

    Attributes
    ----------
    wheel_torque_band_nm
        Half-width of the band the half-shaft torque (both shafts, N m) stays in around the
        road load the driver asks for.
    battery_power_w
        Battery power limit (W); ``None`` takes the vehicle's.
    limit_margin
        Fraction kept free below each motor's power envelope (the controller clips at the
        speed it measured one period earlier).
    post_speed_band
        Start: the engine stays in ``[idle, (1 + band) idle]`` after cranking.
    rest_speed_tol_rad_s
        Stop: the engine counts as at rest below this speed (rad/s) after ``T_c``.
    """

    wheel_torque_band_nm: float = 100.0
    battery_power_w: float | None = None
    limit_margin: float = 0.01
    post_speed_band: float = 0.2
    rest_speed_tol_rad_s: float = 0.1


@dataclass(frozen=True)
class TorqueOCP:
    """Optimal motor torques for one start or stop event.

    Attributes
    ----------
    event
        ``"start"`` or ``"stop"``.
    crank_time_s
        ``(lo, hi)``: time to reach idle (start) or rest (stop) from ``t = 0`` (s); given when
        ``lo == hi``, else free within the bounds.
    ignition
        Start only: ``"after-crank"`` fires ``fire_delay`` after ``T_c``; ``"scheduled"`` at the
        event spec's ``ramp_time + fire_delay`` (as the event simulator does), whatever ``T_c``.
    target_rest_crank_rad
        Stop only: crank angle at rest (rad from cylinder 1's firing TDC, modulo one firing
        interval), or ``None``.
    weights, limits
        Objective weights and extra limits.
    feedback_gain
        Transfer-path feedback ``f`` (N m s/rad) the plan will run with, for the closed-loop
        ripple path of the ripple-robustness term (``None``: the open-loop path).
    """

    event: str
    crank_time_s: tuple[float, float]
    ignition: str = "after-crank"
    target_rest_crank_rad: float | None = None
    weights: OCPWeights = field(default_factory=OCPWeights)
    limits: OCPLimits = field(default_factory=OCPLimits)
    feedback_gain: float | None = None

    @property
    def free_time(self) -> bool:
        return self.crank_time_s[1] > self.crank_time_s[0]

    def to_dict(self) -> dict[str, Any]:
        return {"event": self.event, "crank_time_s": list(self.crank_time_s),
                "free_time": self.free_time, "ignition": self.ignition,
                "target_rest_crank_deg": (None if self.target_rest_crank_rad is None
                                          else math.degrees(self.target_rest_crank_rad)),
                "weights": self.weights, "limits": self.limits,
                "feedback_gain": self.feedback_gain}


@dataclass(frozen=True)
class Transcription:
    """How the OCP becomes an NLP and which solver solves it.

    Attributes
    ----------
    method
        ``"multiple-shooting"`` (fixed-step RK4 over each interval) or ``"collocation"``
        (Legendre points, ``degree`` per interval).
    N
        Number of intervals over the whole horizon (``None``: one per controller period).
    rk4_steps
        RK4 steps per interval (multiple shooting).
    degree
        Collocation points per interval.
    solver
        ``"ipopt"`` or ``"fatrop"``.
    hessian
        ``"exact"`` (second derivatives of the Lagrangian) or ``"gauss-newton"`` (of the
        least-squares objective terms only; first derivatives stay exact).
    tol, max_iter
        Solver tolerance and iteration limit.
    jit
        Compile the stage functions to C with the system's C compiler (``gcc -O1``), cached
        on disk by the hash of the generated code, loaded only when the cache's manifest and
        permissions vouch for them (:func:`hevopt.jitcache.compile_functions`); without a
        compiler (or with ``HEVOPT_JIT=0``) CasADi's virtual machine evaluates them.
    """

    method: str = "multiple-shooting"
    N: int | None = None
    rk4_steps: int = 1
    degree: int = 3
    solver: str = "ipopt"
    hessian: str = "exact"
    tol: float = 1e-6
    max_iter: int = 300
    jit: bool = True


def global_params(ocp: TorqueOCP, setup: EventSetup, limits: OCPLimits | None = None,
                  weights: OCPWeights | None = None) -> np.ndarray:
    """The NLP's global parameters (:data:`_PG`) of ``ocp`` on ``setup``; ``limits`` and
    ``weights`` override the OCP's."""
    spec = setup.spec
    lim = limits or ocp.limits
    wt = weights or ocp.weights
    P_bat = lim.battery_power_w or setup.vehicle.battery.power_limit_w
    if ocp.event == "start":
        f0, f1 = 0.0, 1.0
        if ocp.ignition == "after-crank":
            eT, t0 = 1.0, spec.fire_delay_s
        else:
            eT, t0 = 0.0, spec.ramp_time_s + spec.fire_delay_s
    else:
        f0, f1, eT, t0 = 1.0, 0.0, 0.0, 0.0
    vals = dict(T_road=setup.T_road_nm, fire_f0=f0, fire_f1=f1, fire_eT=eT, fire_t0=t0,
                fire_ramp=spec.fire_ramp_s, P_bat=P_bat, band=lim.wheel_torque_band_nm,
                margin=lim.limit_margin, w_a=wt.accel, w_j=wt.jerk, w_r=wt.torque_rate,
                w_e=wt.energy, w_rip=wt.ripple_robust, w_crk=wt.crank_robust)
    return np.array([vals[k] for k in _PG], dtype=float)


def with_limits(ocp: TorqueOCP, **changes: Any) -> TorqueOCP:
    """A copy of ``ocp`` with some limits changed."""
    return replace(ocp, limits=replace(ocp.limits, **changes))
