"""Small numerical building blocks shared by the simulator and the optimal control.

Each is written once here so that the event simulator and the torque OCP integrate and ramp
exactly alike (the same CasADi expression graphs, the same floating-point operations).

- :func:`cubic_ramp`, :func:`cubic_ramp_slope`: the smooth step ``3 s^2 - 2 s^3`` on [0, 1]
  (combustion building up or dying, the cubic speed profile);
- :func:`rk4`, :func:`rk4_step`: fixed-step classic Runge-Kutta, symbolic or numeric.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

__all__ = ["cubic_ramp", "cubic_ramp_slope", "rk4", "rk4_step"]


def _clip01(s: Any) -> Any:
    """``s`` clipped to [0, 1]: ``fmin(fmax(s, 0), 1)`` for CasADi, :func:`numpy.clip` else."""
    if type(s).__module__.startswith("casadi"):
        import casadi as ca

        return ca.fmin(ca.fmax(s, 0.0), 1.0)
    return np.clip(s, 0.0, 1.0)


def cubic_ramp(s: Any) -> Any:
    """The smooth step ``3 s^2 - 2 s^3`` of ``s`` clipped to [0, 1] (0 -> 0, 1 -> 1, zero
    slope at both ends); numpy arrays, floats or CasADi expressions."""
    s = _clip01(s)
    return 3 * s**2 - 2 * s**3


def cubic_ramp_slope(s: Any) -> Any:
    """``d/ds`` of :func:`cubic_ramp`: ``6 s - 6 s^2`` of ``s`` clipped to [0, 1]."""
    s = _clip01(s)
    return 6 * s - 6 * s**2


def rk4(rhs: Callable[[Any], Sequence[Any]], x: Any, h: Any, n: int,
        stage: Callable[..., None] | None = None) -> Any:
    """``n`` classic Runge-Kutta steps of ``xdot = rhs(x)[0]`` over ``n h``.

    Parameters
    ----------
    rhs
        ``x -> (xdot, *extra)``: the derivative first, then anything evaluated with it at the
        stage (outputs along the step, for quadratures and path constraints).
    x
        The initial state (CasADi expression or numpy array).
    h
        The step (s).
    n
        The number of steps.
    stage
        If given, called as ``stage(weight, *extra)`` at each of a step's four stages, with
        ``weight`` its quadrature weight ``w h / 6`` (``w`` = 1, 2, 2, 1): a stage's outputs
        integrated with RK4's own weights.

    Returns
    -------
    The state after ``n`` steps.
    """
    for _ in range(n):
        k1, *e1 = rhs(x)
        k2, *e2 = rhs(x + h / 2 * k1)
        k3, *e3 = rhs(x + h / 2 * k2)
        k4, *e4 = rhs(x + h * k3)
        if stage is not None:
            for w, extra in ((1, e1), (2, e2), (2, e3), (1, e4)):
                stage(w * h / 6, *extra)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def rk4_step(f: Any, x: Any, args: list[Any], h: Any, n: int) -> Any:
    """``n`` classic Runge-Kutta steps of ``xdot = f(x, *args)[0]`` over ``n h`` (``f`` a
    CasADi function, or any callable returning the derivative first)."""
    return rk4(lambda xk: (f(xk, *args)[0],), x, h, n)
