"""The records of ``kind = "observer-design"`` (:mod:`hevopt.kinds.observer`)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from ..estimation.chain import ChainEstimatorRecord
from ..estimation.ripple import RippleEstimatorRecord
from ..margins import InputLoopMargins, LoopMargins
from ..records import ProblemRecord, Record, Status, attachment

__all__ = ["EstimateErrors", "InputMargins", "ObserverDesignResult", "ObserverLoop",
           "Verification"]


@dataclass(frozen=True)
class InputMargins(Record):
    """Loop-at-a-time margins of a two-input loop, the worst over the inputs at the top (as
    :class:`hevopt.margins.InputLoopMargins`)."""

    gain_margin_db: float | None
    phase_margin_deg: float | None
    delay_margin_s: float | None
    sensitivity_peak: float
    closed_loop_stable: bool
    delay_samples: int
    inputs: Mapping[str, LoopMargins]

    @classmethod
    def of(cls, m: InputLoopMargins) -> InputMargins:
        return cls(gain_margin_db=m.gain_margin_db, phase_margin_deg=m.phase_margin_deg,
                   delay_margin_s=m.delay_margin_s, sensitivity_peak=m.sensitivity_peak,
                   closed_loop_stable=m.closed_loop_stable, delay_samples=m.delay_samples,
                   inputs=dict(zip(m.inputs, m.loops, strict=True)))


@dataclass(frozen=True)
class ObserverLoop(Record):
    """One gain closed through the estimator, beside the same gain on exact states.

    Attributes
    ----------
    description
        The gain and where it comes from.
    through_estimator
        Margins with the estimator in the loop (:mod:`hevopt.estimation.loops`).
    full_state
        Margins of the same gain on the exact relative states.
    """

    description: str
    through_estimator: InputMargins
    full_state: InputMargins


@dataclass(frozen=True)
class EstimateErrors(Record):
    """RMS errors over an event's samples with ``t >= 0`` (SI units).

    Attributes
    ----------
    measured
        The sensors' errors against the plant: ``theta_e``, ``w_e``, ``theta_pc``, ``w_mg1``,
        ``w_mg2``, ``w_w``.
    estimated
        The chain estimator's: the same and ``phi_Dp``, ``w_rel`` (``w_d - w_b``), ``d_eng``
        (the engine torque the controller's model misses, N m).
    signal_rms
        RMS of each true signal over the same samples (for scale).
    ripple_error_rms_nm
        RMS error of the model's ripple alone and of the model plus the learnt correction
        against the plant's engine torque, after ``learn_time_s``: ``{"model": ..,
        "learnt": ..}`` (N m).
    """

    measured: Mapping[str, float]
    estimated: Mapping[str, float]
    signal_rms: Mapping[str, float]
    ripple_error_rms_nm: Mapping[str, float]


@dataclass(frozen=True)
class Verification(Record):
    """The estimators run on a simulated event of a perturbed plant (the controller's model
    nominal).

    Attributes
    ----------
    event, strategy, perturbation
        What was simulated (the strategy runs on ideal measurements; the estimators only
        watch).
    learn_time_s
        From when the learnt ripple is scored (s from the event's start).
    errors
        :class:`EstimateErrors`.
    """

    event: str
    strategy: str
    perturbation: Mapping[str, Any]
    learn_time_s: float
    errors: EstimateErrors


@dataclass(frozen=True)
class ObserverDesignResult(Record):
    """Result of an observer-design problem; ``to_json()`` is what ``result.json`` holds.

    Attributes
    ----------
    sensors
        The sensor set (:meth:`hevopt.sensors.SensorSet.to_dict`).
    estimator
        The chain's Kalman filter: matrices' summary, eigenvalues, gain.
    ripple
        The ripple estimator's design.
    loops
        Observer-based loops by name (``feedback``: the paper's transfer-path feedback on the
        estimated relative speed; ``lmi``: the LMI gain on the estimated twists).
    verification
        The estimators on a simulated event, or ``None`` when not asked for.
    """

    kind: str
    status: Status
    problem: ProblemRecord
    sensors: Mapping[str, Any]
    estimator: ChainEstimatorRecord
    ripple: RippleEstimatorRecord
    loops: Mapping[str, ObserverLoop]
    verification: Verification | None
    stats: Mapping[str, Any]
    plot: Any = attachment()
