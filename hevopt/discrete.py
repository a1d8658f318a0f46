"""Discrete time: the plant sampled with a zero-order hold, the gain run with a delay.

The controller ``u[k] = K y[k - delay]`` runs every ``Ts`` seconds on the plant
``x' = A x + B u``, ``y = C x``, discretised exactly with a zero-order hold
(:func:`zoh`, scipy's ``cont2discrete``). :func:`delayed_feedback_loop` gives the closed-loop
matrix, :func:`discrete_check` its poles against the requirement regions, and
:func:`discrete_loop` the loop transfer ``L(z) = C(z) P(z)`` as a ``control.StateSpace`` for
frequency-domain checks (loop margins). scipy and python-control are imported inside the
functions.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .requirements import RegionSpec, pole_damping, regions_met

__all__ = [
    "DiscreteCheck",
    "delay_line",
    "delayed_feedback_loop",
    "discrete_check",
    "discrete_loop",
    "match_poles",
    "zoh",
]


def zoh(A: np.ndarray, B: np.ndarray, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretisation ``(Phi, Gamma)`` of ``x' = A x + B u`` at ``Ts`` (s)."""
    from scipy.signal import cont2discrete

    n, m = B.shape
    Phi, Gam, *_ = cont2discrete((A, B, np.zeros((1, n)), np.zeros((1, m))), Ts, method="zoh")
    return np.asarray(Phi), np.asarray(Gam)


def delay_line(K: np.ndarray, delay: int
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``u[k] = K y[k - delay]`` as ``x[k+1] = A x[k] + B y[k]``, ``u[k] = C x[k] + D y[k]``.

    The state holds the last ``delay`` measurements, newest first; ``delay = 0`` is the static
    gain (no state, ``D = K``). Returns ``(A, B, C, D)``.
    """
    p_out, p_in = K.shape
    n = p_in * delay
    A = np.zeros((n, n))
    for j in range(1, delay):
        A[p_in * j:p_in * (j + 1), p_in * (j - 1):p_in * j] = np.eye(p_in)
    B = np.zeros((n, p_in))
    C = np.zeros((p_out, n))
    if delay == 0:
        D = np.array(K, dtype=float, copy=True)
    else:
        B[:p_in, :] = np.eye(p_in)
        C[:, p_in * (delay - 1):] = K
        D = np.zeros((p_out, p_in))
    return A, B, C, D


def delayed_feedback_loop(A: np.ndarray, B: np.ndarray, K: np.ndarray, C: np.ndarray,
                          Ts: float, delay: int = 1) -> np.ndarray:
    """Closed loop of ``x' = A x + B u`` with ``u[k] = K y[k - delay]``, ``y = C x``, ZOH at Ts.

    The delay line holds the last ``delay`` measurements; the state is
    ``[x; y[k-1]; ...; y[k-delay]]``. Returns the discrete closed-loop matrix.
    """
    Phi, Gam = zoh(A, B, Ts)
    n, p = A.shape[0], C.shape[0]
    if delay == 0:
        return Phi + Gam @ K @ C
    N = n + p * delay
    M = np.zeros((N, N))
    M[:n, :n] = Phi
    M[:n, n + p * (delay - 1):] = Gam @ K  # u[k] = K y[k - delay]
    M[n:n + p, :n] = C
    for j in range(1, delay):
        M[n + p * j:n + p * (j + 1), n + p * (j - 1):n + p * j] = np.eye(p)
    return M


def discrete_loop(A: np.ndarray, B: np.ndarray, K: np.ndarray, C: np.ndarray, Ts: float,
                  delay: int = 1) -> Any:
    """The sampled loop ``L(z) = C(z) P(z)``, broken at the plant input, as ``control.StateSpace``.

    ``P(z)``: ``x' = A x + B u``, ``y = C x`` with a zero-order hold at ``Ts`` (s) (python-
    control's ``c2d``, method ``zoh``); ``C(z) = K z^-delay``, the gain with ``delay`` samples of
    computation delay (:func:`delay_line`). ``L`` maps the held input ``u`` (m inputs) back to
    the controller's output (m outputs), sample time ``Ts``.

    hevopt's loops add the feedback, ``u = K y`` (the relative-speed feedback has ``K = -f``),
    so the closed loop is ``control.feedback(P, C, sign=+1)``; its poles are the eigenvalues of
    :func:`delayed_feedback_loop`. For margin tools that assume negative feedback use ``-L``.
    """
    import control

    p, m = C.shape[0], B.shape[1]
    plant = control.c2d(control.ss(A, B, C, np.zeros((p, m))), Ts, method="zoh")
    ctl = control.ss(*delay_line(np.asarray(K, dtype=float), delay), Ts)
    return control.series(plant, ctl)


def match_poles(z: np.ndarray, s_cont: np.ndarray, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    """Split discrete poles into the images of continuous poles ``s_cont`` and the rest.

    The assignment of discrete poles (in the s-plane, ``log(z) / Ts``) to ``s_cont`` with the
    least total distance (``scipy.optimize.linear_sum_assignment``); returns
    ``(matched, extra)``, ``matched`` in the order of ``s_cont``, ``extra`` in the order of ``z``.
    """
    from scipy.optimize import linear_sum_assignment

    s_eq = np.log(z.astype(complex)) / Ts
    s_cont = np.asarray(s_cont, dtype=complex)
    cost = np.abs(s_eq[None, :] - s_cont[:, None])
    rows, cols = linear_sum_assignment(cost)
    matched = cols[np.argsort(rows)]
    free = np.setdiff1d(np.arange(z.size), matched)
    return z[matched], z[free]


@dataclass(frozen=True)
class DiscreteCheck:
    """Closed-loop poles with the gain run at ``Ts`` and ``delay`` samples of delay.

    Attributes
    ----------
    poles_z, poles_s
        The elastic poles in z and their equivalents ``ln(z)/Ts`` (1/s).
    extra_z
        Poles added by the delay line (and any other, unmatched), in z.
    stable
        All poles strictly inside the unit circle (the rigid-body z = 1 left out).
    requirements_met
        Stable, and every elastic equivalent pole inside every requirement region.
    """

    sample_time_s: float
    delay_samples: int
    poles_z: np.ndarray
    poles_s: np.ndarray
    extra_z: np.ndarray
    spectral_radius: float
    stable: bool
    requirements_met: bool
    min_damping: float
    settling_time_s: float | None

    def to_dict(self) -> dict[str, Any]:
        return {"sample_time_s": self.sample_time_s, "delay_samples": self.delay_samples,
                "poles_z": self.poles_z, "poles_s": self.poles_s, "extra_poles_z": self.extra_z,
                "spectral_radius": self.spectral_radius, "stable": self.stable,
                "requirements_met": self.requirements_met, "min_damping": self.min_damping,
                "settling_time_s": self.settling_time_s}


def discrete_check(A_r: np.ndarray, B_r: np.ndarray, K: np.ndarray, C_r: np.ndarray,
                   s_cont: np.ndarray, regions: Sequence[RegionSpec], Ts: float,
                   delay: int = 1) -> DiscreteCheck:
    """Run ``u = K y`` at Ts with a delay on the *relative* (rigid-body-free) model.

    ``A_r, B_r`` have no rigid-body mode, so every closed-loop pole is elastic or from the
    delay line; ``s_cont`` are the continuous closed-loop poles the elastic ones are matched to.
    """
    M = delayed_feedback_loop(A_r, B_r, K, C_r, Ts, delay)
    z = np.linalg.eigvals(M)
    zm, extra = match_poles(z.astype(complex), np.asarray(s_cont), Ts)
    s_eq = np.log(zm.astype(complex)) / Ts
    rho = float(np.max(np.abs(z)))
    stable = rho < 1.0
    met = stable and regions_met(s_eq, regions)
    sig = float(-np.max(s_eq.real))
    return DiscreteCheck(
        sample_time_s=Ts, delay_samples=delay, poles_z=zm, poles_s=s_eq, extra_z=extra,
        spectral_radius=rho, stable=stable, requirements_met=bool(met),
        min_damping=float(min(pole_damping(s) for s in s_eq)),
        settling_time_s=4.0 / sig if sig > 0 else None)
