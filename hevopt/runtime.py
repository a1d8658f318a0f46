"""The discrete-time controller of a gains file, run sample by sample in Python.

This is the reference the generated C code (:mod:`hevopt.codegen`) is tested against, and what
an event simulation can run: each sample ``u[k] = C x[k] + D y[k]``, ``x[k+1] = A x[k] + B y[k]``,
then ``dT_motors = to_motors u``. Sums run in index order, as in the generated C.

:class:`GainController` runs a 1.0 file on the controller's inputs themselves;
:class:`EstimatedController` runs a 2.0 file on the sensors' measurements: the estimator first
(``x_hat = x_pred + M (y - C x_pred)``), the controller on ``to_controller x_hat``, then the
estimator's prediction with the known inputs (``x_pred = Phi x_hat + Gamma v``); with a ripple
estimator (``estimator.ripple``), its recursive least squares on the corrected estimate.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from .gains import Gains

__all__ = ["EstimatedController", "GainController"]


def _matvec(M: Sequence[Sequence[float]], v: Sequence[float]) -> list[float]:
    out = []
    for row in M:
        acc = 0.0
        for a, b in zip(row, v, strict=True):
            acc += a * b
        out.append(acc)
    return out


@dataclass
class GainController:
    """Runs ``gains.discrete.state_space`` and ``gains.actuation`` every sample.

    Parameters
    ----------
    gains
        A loaded gains file (:func:`hevopt.gains.load_gains`).
    """

    gains: Gains

    def __post_init__(self) -> None:
        self.reset()

    @property
    def sample_time_s(self) -> float:
        return self.gains.discrete.sample_time_s

    def reset(self) -> None:
        """Back to ``x0``."""
        self.x = [float(v) for v in self.gains.discrete.state_space.x0]

    def step(self, y: Sequence[float]) -> tuple[list[float], list[float]]:
        """One sample: measured ``y`` (controller inputs, SI) -> ``(u, dT_motors_nm)``."""
        ss = self.gains.discrete.state_space
        yv = [float(v) for v in y]
        u = [a + b for a, b in zip(_matvec(ss.C, self.x), _matvec(ss.D, yv), strict=True)] \
            if self.x else _matvec(ss.D, yv)
        if self.x:
            self.x = [a + b for a, b in zip(_matvec(ss.A, self.x), _matvec(ss.B, yv), strict=True)]
        motors = _matvec(self.gains.actuation.to_motors, u)
        return u, motors

    def ripple_compensation(self, dT_E_nm: float) -> list[float]:
        """Motor torques of Eqs. (19)-(20) for an engine ripple ``dT_E`` (N m)."""
        rc = self.gains.actuation.ripple_compensation
        return [rc.k1 * dT_E_nm, rc.k2 * dT_E_nm]

    def saturate(self, motor_nm: Sequence[float]) -> list[float]:
        """Clip total motor torque commands to the motors' peak torques."""
        lim = self.gains.actuation.motor_torque_limits_nm
        return [min(max(float(t), -m), m) for t, m in zip(motor_nm, lim, strict=True)]


@dataclass
class EstimatedController:
    """Runs a 2.0 file's ``estimator`` and then its controller every sample, on measurements.

    Parameters
    ----------
    gains
        A loaded gains file with an estimator (schema 2.0).

    Attributes
    ----------
    x_pred
        The estimator's prediction for the next sample (``estimator.x0`` after :meth:`reset`).
    x_hat
        The last sample's corrected estimate (``estimator.states``).
    ripple_c, ripple_P
        The ripple estimator's coefficients and their covariance (row by row, flat); empty
        without one.
    """

    gains: Gains

    def __post_init__(self) -> None:
        if self.gains.estimator is None:
            raise ValueError("a gains file with an estimator (schema 2.0) is expected")
        self.controller = GainController(self.gains)
        self.reset()

    @property
    def sample_time_s(self) -> float:
        return self.gains.discrete.sample_time_s

    def reset(self) -> None:
        """The estimator back to its prior ``x0``, the controller to its ``x0``."""
        est = self.gains.estimator
        assert est is not None
        self.x_pred = [float(v) for v in est.x0]
        self.x_hat = list(self.x_pred)
        self.controller.reset()
        n = 0 if est.ripple is None else 1 + 2 * len(est.ripple.orders)
        p0 = 0.0 if est.ripple is None else est.ripple.initial_std_nm * est.ripple.initial_std_nm
        self.ripple_c = [0.0] * n
        self.ripple_P = [p0 if i == j else 0.0 for i in range(n) for j in range(n)]

    def step(self, y: Sequence[float], v: Sequence[float], crank_synced: bool = True
             ) -> tuple[list[float], list[float], float]:
        """One sample: measurements ``y`` (``estimator.measurements``, SI), the known inputs
        ``v`` in force over the period that starts (``estimator.inputs``) and whether the
        crank angle is synchronised (the ripple estimator learns only then) ->
        ``(u, dT_motors_nm, learnt_ripple_nm)`` (the last 0.0 without a ripple estimator)."""
        est = self.gains.estimator
        assert est is not None
        yv = [float(x) for x in y]
        vv = [float(x) for x in v]
        innov = [a - b for a, b in zip(yv, _matvec(est.C, self.x_pred), strict=True)]
        self.x_hat = [a + b for a, b in zip(self.x_pred, _matvec(est.M, innov), strict=True)]
        u, motors = self.controller.step(_matvec(est.to_controller, self.x_hat))
        ripple = self._learn(crank_synced) if est.ripple is not None else 0.0
        self.x_pred = [a + b for a, b in zip(_matvec(est.Phi, self.x_hat),
                                             _matvec(est.Gamma, vv), strict=True)]
        return u, motors, ripple

    def _learn(self, crank_synced: bool) -> float:
        """The ripple estimator's sample (as :func:`hevopt.estimation.ripple.ripple_step`,
        in the generated C's order of operations); returns the learnt ripple (N m)."""
        est = self.gains.estimator
        assert est is not None and est.ripple is not None
        rip = est.ripple
        names = [s.name for s in est.states]
        th = self.x_hat[names.index(rip.angle_state)]
        d = self.x_hat[names.index(rip.observation_state)]
        phi = [1.0]
        for h in rip.orders:
            phi += [math.cos(h * th), math.sin(h * th)]
        n = len(phi)
        P, c = self.ripple_P, self.ripple_c
        q = rip.coefficient_std_nm * rip.coefficient_std_nm
        r = rip.observation_std_nm * rip.observation_std_nm
        gate = 1.0 if crank_synced else 0.0
        for i in range(n):
            P[i * n + i] = P[i * n + i] + q
        Pphi = _matvec([P[i * n:(i + 1) * n] for i in range(n)], phi)
        den = _matvec([phi], Pphi)[0] + r
        innov = d - _matvec([phi], c)[0]
        g = [gate * Pphi[i] / den for i in range(n)]
        c[:] = [c[i] + g[i] * innov for i in range(n)]
        phiP = _matvec([P[j::n] for j in range(n)], phi)  # (phi^T P)[j], summed over i in order
        Pn = [P[i * n + j] - g[i] * phiP[j] for i in range(n) for j in range(n)]
        P[:] = [0.5 * (Pn[i * n + j] + Pn[j * n + i]) for i in range(n) for j in range(n)]
        return _matvec([phi], c)[0] - c[0]

    def ripple_compensation(self, dT_E_nm: float) -> list[float]:
        """As :meth:`GainController.ripple_compensation`."""
        return self.controller.ripple_compensation(dT_E_nm)

    def saturate(self, motor_nm: Sequence[float]) -> list[float]:
        """As :meth:`GainController.saturate`."""
        return self.controller.saturate(motor_nm)
