"""The discrete-time controller of a gains file, run sample by sample in Python.

This is the reference the generated C code (:mod:`hevopt.codegen`) is tested against, and what
an event simulation can run: each sample ``u[k] = C x[k] + D y[k]``, ``x[k+1] = A x[k] + B y[k]``,
then ``dT_motors = to_motors u``. Sums run in index order, as in the generated C.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from .gains import Gains

__all__ = ["GainController"]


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
