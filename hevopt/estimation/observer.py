"""What an observer-based strategy carries: the designed estimators and the gain on estimates.

An :class:`Observer` is numbers (a strategy receives numbers, never a problem to solve): the
chain's Kalman filter, optionally the ripple estimator whose learnt correction the ripple
compensation adds to the controller's engine model, and optionally a state-feedback gain on
the estimated states (``u = K x_hat`` added to the command, before its limits). The event
simulation runs it inside the controller (:mod:`hevopt.observed`); :meth:`param_vector` is
its parameter vector there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .chain import ChainEstimator
from .ripple import RippleEstimator

__all__ = ["Observer"]


@dataclass(frozen=True, eq=False)
class Observer:
    """The estimators and the gain of an observer-based strategy.

    Attributes
    ----------
    estimator
        The chain's Kalman filter (:func:`hevopt.estimation.chain.chain_estimator`).
    ripple
        The ripple estimator, or ``None``: the compensation uses the controller's engine model
        alone (at the estimated crank angle).
    state_gain
        ``K`` (2 x 12, motors x :data:`~hevopt.estimation.chain.ESTIMATOR_STATES`), or
        ``None`` (with an accelerometer the gain is zero on its two states).
    full_state
        Read the plant's exact states instead of the estimates (the reference an estimator is
        measured against; no car can).
    washout_hz
        The state gain's output passes a first-order washout ``s / (s + 2 pi f)`` (f in Hz):
        the LMI design is for deviations from an equilibrium, and the event's equilibrium
        twists move (the road load, the cranking torque through the damper), which a
        proportional gain would fight; below ``f`` the gain lets them be. 3 Hz: of 0.5, 2, 3
        and 5 Hz tried on the reference vehicle's start and stop, 0.5 Hz let the gain fight the
        cranking (the start failed its goal) and 3 Hz gave the lowest peaks (assumption).
    chain_numbers
        ``(J_e, k_Dp, k_Ds, k_Ti)`` of the controller's model (kg m^2, N m/rad): the twists
        the plan implies, which the state gain's deviations are taken from (the damper's
        under the controller's engine torque less the crank's planned inertial reaction, the
        half-shafts' and tyres' under the planned road load).
    """

    estimator: ChainEstimator
    ripple: RippleEstimator | None = None
    state_gain: np.ndarray | None = None
    full_state: bool = False
    washout_hz: float = 3.0
    chain_numbers: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)

    @property
    def orders(self) -> tuple[float, ...]:
        return () if self.ripple is None else self.ripple.orders

    def param_vector(self) -> np.ndarray:
        """``Phi, Gamma, C, M, K`` column by column (CasADi's order), then the ripple
        estimator's ``q, r`` (N m^2), the washout's factor a sample, :attr:`chain_numbers`."""
        e = self.estimator
        K = np.zeros((2, e.Phi.shape[0]))  # zero on the accelerometer's states, if any
        if self.state_gain is not None:
            K[:, :self.state_gain.shape[1]] = self.state_gain
        q = r = 0.0
        if self.ripple is not None:
            q, r = self.ripple.coefficient_std_nm**2, self.ripple.observation_std_nm**2
        parts = [np.asarray(m, dtype=float).reshape(-1, order="F")
                 for m in (e.Phi, e.Gamma, e.C, e.M, K)]
        a = 1.0 - math.exp(-2.0 * math.pi * self.washout_hz * self.estimator.sample_time_s)
        return np.concatenate([*parts, [q, r, a], self.chain_numbers])

    def to_dict(self) -> dict[str, Any]:
        return {"estimator": {"states": self.estimator.Phi.shape[0],
                              "spectral_radius": self.estimator.spectral_radius,
                              "sample_time_s": self.estimator.sample_time_s},
                "ripple_orders": list(self.orders), "full_state": self.full_state,
                "state_gain": None if self.state_gain is None else
                [[float(x) for x in row] for row in self.state_gain]}
