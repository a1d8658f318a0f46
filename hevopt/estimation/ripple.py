"""The engine's ripple the controller's model misses, learnt in crank angle while it cranks.

Model. The engine torque is the controller's model (steady term and ripple, Eq. 16, at the
measured crank angle) plus a correction that is periodic in crank angle with slowly varying
amplitude and phase per engine order::

    d(theta) = c_0 + sum_h [a_h cos(h theta) + b_h sin(h theta)],  h in orders

(``theta`` the crank angle, rad; ``h`` in engine orders, multiples of the firing order N/2;
``c_0`` the steady-torque error, e.g. of friction). The coefficients are the states of a
random walk (``coefficient_std_nm`` per sample); the observation is the chain estimator's
``d`` (:mod:`hevopt.estimation.chain`) with variance ``observation_std_nm^2``. Both make a
Kalman filter for a linear regression with a time-varying regressor ``phi(theta)``: recursive
least squares with a random-walk prior, exact for this model.

Verification. Over one firing period at constant speed, the mean of ``phi phi^T`` is
``diag(1, 1/2, ...)``; the averaged error dynamics of the coefficients contract by
``1 - k phi^T phi`` a sample; :func:`ripple_estimator` reports their stationary rate and the
time constant at idle (the slowest the coefficients learn at, once the gain has settled).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np

from ..records import Record

__all__ = ["RippleEstimator", "RippleEstimatorRecord", "regressor", "ripple_estimator",
           "ripple_step", "run_ripple_estimator"]


@dataclass(frozen=True)
class RippleEstimatorRecord(Record):
    """The ripple estimator's design, as ``result.json`` holds it.

    Attributes
    ----------
    orders
        Engine orders of the harmonics (per crank revolution).
    coefficients
        Names: ``c0`` then ``a_h``, ``b_h`` per order.
    coefficient_std_nm, observation_std_nm
        The random walk's and the observation's standard deviations (N m).
    stationary_gain
        The coefficients' stationary Kalman gain ``|k|`` at the averaged regressor (1/sample).
    time_constant_s
        The coefficients' learning time constant at that gain (s).
    sample_time_s
        ``Ts`` (s).
    """

    orders: tuple[float, ...]
    coefficients: tuple[str, ...]
    coefficient_std_nm: float
    observation_std_nm: float
    stationary_gain: float
    time_constant_s: float
    sample_time_s: float


@dataclass(frozen=True)
class RippleEstimator:
    """The harmonic ripple estimator (see the module docstring).

    Attributes
    ----------
    orders
        Engine orders (e.g. ``(2, 4, 6)`` for an inline four).
    coefficient_std_nm, observation_std_nm
        Tuning (N m).
    initial_std_nm
        Prior standard deviation of each coefficient (N m).
    sample_time_s
        ``Ts`` (s).
    """

    orders: tuple[float, ...]
    coefficient_std_nm: float = 0.3
    observation_std_nm: float = 20.0
    initial_std_nm: float = 30.0
    sample_time_s: float = 1e-3

    @property
    def size(self) -> int:
        return 1 + 2 * len(self.orders)

    def coefficient_names(self) -> tuple[str, ...]:
        out = ["c0"]
        for h in self.orders:
            out += [f"a_{h:g}", f"b_{h:g}"]
        return tuple(out)

    def stationary(self) -> tuple[float, float]:
        """``(gain, time constant s)`` of the averaged scalar recursion: per coefficient the
        random walk ``q`` against the observation ``r`` seen through ``E[phi_i^2]`` (1/2 for a
        harmonic): ``p = p + q``, ``k = p / (p + r / E)``; the stationary ``p`` solves
        ``p^2 - q p - q r / E = 0``."""
        q = self.coefficient_std_nm**2
        r = self.observation_std_nm**2 / 0.5
        p = 0.5 * (q + math.sqrt(q * q + 4 * q * r))
        k = p / (p + r)
        return k, -self.sample_time_s / math.log(1 - k)

    def record(self) -> RippleEstimatorRecord:
        k, tau = self.stationary()
        return RippleEstimatorRecord(
            orders=self.orders, coefficients=self.coefficient_names(),
            coefficient_std_nm=self.coefficient_std_nm,
            observation_std_nm=self.observation_std_nm, stationary_gain=k,
            time_constant_s=tau, sample_time_s=self.sample_time_s)

    def initial(self) -> tuple[np.ndarray, np.ndarray]:
        """Coefficients (zero: the controller's model) and their covariance."""
        n = self.size
        return np.zeros(n), np.eye(n) * self.initial_std_nm**2


def ripple_estimator(cylinders: int, sample_time_s: float, *, harmonics: int = 3,
                     coefficient_std_nm: float = 0.3, observation_std_nm: float = 20.0
                     ) -> RippleEstimator:
    """The estimator at the firing order and its first multiples (``harmonics`` of them):
    ``N/2, N, 3N/2`` engine orders for ``N`` cylinders."""
    if harmonics < 1:
        raise ValueError("at least one harmonic")
    fo = cylinders / 2
    return RippleEstimator(orders=tuple(fo * (h + 1) for h in range(harmonics)),
                           coefficient_std_nm=coefficient_std_nm,
                           observation_std_nm=observation_std_nm,
                           sample_time_s=sample_time_s)


def regressor(orders: tuple[float, ...], theta: Any, lib: Any = np) -> Any:
    """``phi(theta) = [1, cos(h theta), sin(h theta), ...]`` (numpy, or CasADi with
    ``lib=casadi``)."""
    parts = [theta * 0 + 1]
    for h in orders:
        parts += [lib.cos(h * theta), lib.sin(h * theta)]
    return lib.vertcat(*parts) if lib is not np else np.array(parts)


def run_ripple_estimator(est: RippleEstimator, theta: np.ndarray, d: np.ndarray
                         ) -> np.ndarray:
    """Run the estimator over crank angles ``theta`` and observations ``d`` ``(n,)``; returns
    the coefficients after each sample ``(size, n)``."""
    c, P = est.initial()
    q = est.coefficient_std_nm**2
    r = est.observation_std_nm**2
    out = np.empty((est.size, theta.size))
    for k in range(theta.size):
        phi = regressor(est.orders, float(theta[k]))
        P = P + q * np.eye(est.size)
        g = P @ phi / (phi @ P @ phi + r)
        c = c + g * (d[k] - phi @ c)
        P = P - np.outer(g, phi @ P)
        out[:, k] = c
    return out


@lru_cache(maxsize=8)
def ripple_step(orders: tuple[float, ...]) -> Any:
    """One sample as a CasADi function:
    ``(c[n], P[n*n], theta, d, gate, q, r) -> (c_next, P_next, d_hat)`` with ``d_hat`` the
    correction at ``theta`` after the update; ``gate`` 0 holds the coefficients (no update:
    before the crank is synchronised)."""
    import casadi as ca

    n = 1 + 2 * len(orders)
    c = ca.SX.sym("c", n)
    Pv = ca.SX.sym("P", n * n)
    theta, d, gate, q, r = (ca.SX.sym(k) for k in ("theta", "d", "gate", "q", "r"))
    P = ca.reshape(Pv, n, n) + q * ca.SX.eye(n)
    phi = regressor(orders, theta, ca)
    g = gate * ca.mtimes(P, phi) / (ca.mtimes([phi.T, P, phi]) + r)
    c_next = c + g * (d - ca.dot(phi, c))
    P_next = P - ca.mtimes(g, ca.mtimes(phi.T, P))
    P_next = 0.5 * (P_next + P_next.T)  # keep it symmetric against rounding
    return ca.Function("ripple_step", [c, Pv, theta, d, gate, q, r],
                       [c_next, ca.reshape(P_next, n * n, 1), ca.dot(phi, c_next)],
                       ["c", "P", "theta", "d", "gate", "q", "r"], ["c_next", "P_next", "d_hat"])
