"""Step and frequency responses of the relative closed loops, and their metrics.

The step is sampled exactly (zero-order-hold discretisation, :func:`hevopt.discrete.zoh`, of a
step input, which a step is); frequency responses are python-control's evaluation of the state
space ``C (jw I - A)^-1 B + D``. python-control and scipy are imported inside the functions, off
the CLI's start-up path.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .analysis import golden_max as _golden_max
from .discrete import zoh

__all__ = [
    "StepMetrics",
    "frequency_response",
    "model_step",
    "response_peak",
    "speed_response",
    "step_metrics",
]

TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class StepMetrics:
    """Step-response metrics measured on a simulated response.

    The response goes from ``y0`` (its value just after the step, non-zero when the system has a
    direct feedthrough, as G_a has: 1/J_d) to ``y_final``. Overshoot is the largest excursion
    beyond ``y_final`` on the far side from ``y0``, and the 2 % band is 2 % of the swing
    ``|y_final - y0|``; for ``y0 = 0`` both are the usual definitions.
    """

    overshoot: float
    settling_time_s: float | None
    y0: float
    y_final: float
    peak: float
    """The extreme value past ``y_final`` (``y_final`` itself without overshoot)."""

    def to_dict(self) -> dict[str, Any]:
        return {"overshoot": self.overshoot, "settling_time_s": self.settling_time_s,
                "y0": self.y0, "y_final": self.y_final, "peak": self.peak}


def step_metrics(t: np.ndarray, y: np.ndarray, y_final: float, band: float = 0.02
                 ) -> StepMetrics:
    """Overshoot and settling time of a sampled step response (see :class:`StepMetrics`)."""
    y0 = float(y[0])
    swing = y_final - y0
    if swing == 0:
        return StepMetrics(0.0, 0.0, y0, y_final, y0)
    beyond = (y - y_final) / swing  # > 0 past the final value
    overshoot = max(0.0, float(np.max(beyond)))
    err = np.abs(y - y_final) / abs(swing)
    outside = np.nonzero(err > band)[0]
    if outside.size == 0:
        ts: float | None = 0.0
    elif outside[-1] == y.size - 1:
        ts = None
    else:
        i = int(outside[-1])
        e0, e1 = err[i], err[i + 1]
        ts = float(t[i] + (t[i + 1] - t[i]) * (e0 - band) / (e0 - e1))
    k = int(np.argmax(beyond))
    peak = float(y[k]) if beyond[k] > 0 else float(y_final)  # extreme value past y_final
    return StepMetrics(overshoot, ts, y0, y_final, peak)


def model_step(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, *,
               t_end: float | None = None, n: int = 4000
               ) -> tuple[np.ndarray, np.ndarray, float]:
    """Exactly sampled unit-step response of ``z' = A z + B T``, ``y = C z + D T``.

    Meant for the relative (rigid-body-free) closed loops, so ``A`` is invertible and the final
    value is ``D - C A^-1 B``. The default horizon is 12 time constants of the slowest pole.
    Returns ``(t, y, y_final)``.
    """
    lam = np.linalg.eigvals(A)
    sig = float(-np.max(lam.real))
    if t_end is None:
        t_end = min(12.0 / max(sig, 1e-3), 60.0)
    h = t_end / n
    Phi, Gam = zoh(A, B, h)
    z = np.zeros((A.shape[0], 1))
    ys = np.empty(n + 1)
    for k in range(n + 1):
        ys[k] = float((C @ z + D).item())
        z = Phi @ z + Gam
    y_final = float((D - C @ np.linalg.solve(A, B)).item())
    return np.linspace(0.0, t_end, n + 1), ys, y_final


def _frequency_evaluator(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray) -> Any:
    """``w -> G(jw)`` (SISO, w in rad/s) of the state space, built once for repeated calls."""
    import control

    sys_ = control.StateSpace(A, B, C, D)

    def g(w: np.ndarray) -> np.ndarray:
        w = np.atleast_1d(np.asarray(w, dtype=float))
        return np.asarray(sys_(1j * w), dtype=complex).reshape(w.shape)

    return g


def frequency_response(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray,
                       w: np.ndarray) -> np.ndarray:
    """``C (jw I - A)^-1 B + D`` (SISO) at angular frequencies ``w`` (rad/s), by python-control."""
    return _frequency_evaluator(A, B, C, D)(w)


def _speed(g: Any, freq_hz: np.ndarray) -> np.ndarray:
    w = TWO_PI * np.atleast_1d(np.asarray(freq_hz, dtype=float))
    return g(w) / (1j * w)


def speed_response(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray,
                   freq_hz: np.ndarray) -> np.ndarray:
    """``G(jw) = G_a(jw) / (jw)``: differential speed per torque from an acceleration output."""
    return _speed(_frequency_evaluator(A, B, C, D), freq_hz)


def response_peak(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray,
                  band_hz: tuple[float, float], tol_hz: float = 1e-4
                  ) -> tuple[float | None, float]:
    """Largest ``|G(jw)|`` of :func:`speed_response` in a band: ``(freq_hz or None, gain)``.

    ``freq_hz`` is None when the largest value sits at a band edge (no resonance peak left).
    """
    lo, hi = band_hz
    ga = _frequency_evaluator(A, B, C, D)
    grid = np.geomspace(lo, hi, 2001)
    g = np.abs(_speed(ga, grid))
    k = int(np.argmax(g))
    if k in (0, grid.size - 1):
        return None, float(g[k])

    def neg(x: float) -> float:
        return float(np.abs(_speed(ga, np.array([x])))[0])

    a, b = grid[k - 1], grid[k + 1]
    x, val = _golden_max(neg, a, b, iters=80, rtol=tol_hz / max(b, 1e-12) / 4)
    return float(x), max(val, float(g[k]))
