"""Linear analysis: two-mass frequency response and resonance peak, poles, chain modes.

Numbers come from the CasADi models in :mod:`hevopt.models.driveline`; python-control is used
only to cross-check and for Bode data in figures, and is imported lazily.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import cache

import numpy as np

from .models.driveline import (
    CHAIN_PARAMS,
    chain_matrices,
    chain_model,
    two_mass_char_poly,
    two_mass_freq,
    two_mass_model,
    two_mass_param_vector,
)
from .params import TwoMassParams

__all__ = [
    "ChainModes",
    "golden_max",
    "chain_linearization",
    "Peak",
    "chain_modes",
    "gain_db",
    "peak_band",
    "resonance_peak",
    "two_mass_gain",
    "two_mass_matrices",
    "two_mass_poles",
]

TWO_PI = 2.0 * math.pi


def golden_max(fun: Callable[[float], float], a: float, b: float, iters: int = 200, rtol: float = 1e-14
                ) -> tuple[float, float]:
    """Maximise a unimodal (quasi-concave) function on [a, b] by golden-section search.

    Stops when the bracket is within ``rtol`` relative; the ends are candidates too.
    Returns ``(x, fun(x))``.
    """
    invphi = (math.sqrt(5.0) - 1.0) / 2.0
    lo, hi = a, b
    c, d = hi - invphi * (hi - lo), lo + invphi * (hi - lo)
    fc, fd = fun(c), fun(d)
    for _ in range(iters):
        if hi - lo <= rtol * max(abs(lo), abs(hi), 1.0):
            break
        if fc >= fd:
            hi, d, fd = d, c, fc
            c = hi - invphi * (hi - lo)
            fc = fun(c)
        else:
            lo, c, fc = c, d, fd
            d = lo + invphi * (hi - lo)
            fd = fun(d)
    cands = [(fun(a), a), (fun(b), b), (fun(0.5 * (lo + hi)), 0.5 * (lo + hi))]
    best = max(cands, key=lambda t: t[0])
    return best[1], best[0]



def two_mass_matrices(tm: TwoMassParams, f: float = 0.0) -> tuple[np.ndarray, ...]:
    """Numeric ``(A, B, C, C_a, D_a)`` of the two-mass model with feedback gain ``f``."""
    return tuple(np.array(m, dtype=float) for m in two_mass_model()(two_mass_param_vector(tm), f))


def two_mass_gain(tm: TwoMassParams, f: float, freq_hz: np.ndarray) -> np.ndarray:
    """|G(j 2 pi freq)| in (rad/s)/(N m) with feedback gain ``f`` (N m s/rad)."""
    w = TWO_PI * np.atleast_1d(np.asarray(freq_hz, dtype=float))
    fn = two_mass_freq().map(w.size)
    re, im = fn(two_mass_param_vector(tm), f, w.reshape(1, -1))
    return np.hypot(np.array(re).ravel(), np.array(im).ravel())


def gain_db(gain: np.ndarray) -> np.ndarray:
    return 20.0 * np.log10(gain)


def two_mass_poles(tm: TwoMassParams, f: float = 0.0) -> np.ndarray:
    """Roots of the closed-loop characteristic polynomial (includes the rigid-body s = 0)."""
    c = np.array(two_mass_char_poly()(two_mass_param_vector(tm), f), dtype=float).ravel()
    c[-1] = 0.0  # identically zero (rigid-body pole); drop round-off
    roots = np.roots(c)
    return roots[np.argsort(-roots.real)]


def peak_band(tm: TwoMassParams) -> tuple[float, float]:
    """Search band (Hz): 1.5 x anti-resonance sqrt(k_b/J_b) to 10 x the undamped mode."""
    anti = math.sqrt(tm.k_b / tm.J_b) / TWO_PI
    mode = math.sqrt(tm.k_b * (1 / tm.J_d + 1 / tm.J_b)) / TWO_PI
    return 1.5 * anti, 10.0 * mode


@dataclass(frozen=True)
class Peak:
    """Largest |G| in the band.

    Attributes
    ----------
    freq_hz
        Frequency of an interior local maximum, refined to 1e-4 Hz; ``None`` when the largest
        gain sits at a band edge (no resonance peak left).
    gain
        The largest |G| in the band ((rad/s)/(N m)), interior or at an edge.
    band_hz
        The band searched.
    """

    freq_hz: float | None
    gain: float
    band_hz: tuple[float, float]


def resonance_peak(tm: TwoMassParams, f: float = 0.0, *, tol_hz: float = 1e-4,
                   band_hz: tuple[float, float] | None = None) -> Peak:
    """The resonance peak of |G(jw)| in :func:`peak_band` (G has a pole at s = 0, so the
    global maximum is meaningless).

    A log-spaced grid locates the maximum; golden-section search refines it to ``tol_hz``.
    """
    lo, hi = band_hz if band_hz is not None else peak_band(tm)
    grid = np.geomspace(lo, hi, 2001)
    g = two_mass_gain(tm, f, grid)
    k = int(np.argmax(g))
    if k == 0 or k == grid.size - 1:
        return Peak(freq_hz=None, gain=float(g[k]), band_hz=(lo, hi))
    a, b = grid[k - 1], grid[k + 1]

    def gain_at(x: float) -> float:
        return float(two_mass_gain(tm, f, np.array([x]))[0])

    fpk, gpk = golden_max(gain_at, a, b, rtol=tol_hz / (4 * b))
    return Peak(freq_hz=float(fpk), gain=max(gpk, float(g[k])), band_hz=(lo, hi))


@dataclass(frozen=True)
class ChainModes:
    """Elastic modes of the torsional chain, ascending.

    Attributes
    ----------
    freq_hz
        Undamped natural frequencies (Hz) from ``K phi = w^2 M phi``.
    damped_freq_hz, damping_ratios
        From the eigenvalues of the damped first-order model.
    shapes
        Mode shapes (columns), in the chain's coordinates, scaled to unit largest entry.
    coordinates
        Names of the coordinates (rows of ``shapes``).
    rigid_modes
        Number of zero-frequency (rigid-body) modes left out.
    """

    freq_hz: tuple[float, ...]
    damped_freq_hz: tuple[float, ...]
    damping_ratios: tuple[float, ...]
    shapes: np.ndarray
    coordinates: tuple[str, ...]
    rigid_modes: int


_CHAIN_COORDS = ("theta_e", "theta_pc", "theta_r", "theta_w", "theta_b")


def chain_modes(p: np.ndarray, *, carrier_held: bool = False) -> ChainModes:
    """Modal analysis of the torsional chain for a parameter vector (see ``CHAIN_PARAMS``).

    Parameters
    ----------
    p
        Chain parameters, e.g. ``chain_param_vector(vehicle)``.
    carrier_held
        Hold the engine and carrier at rest (the assumption behind the two-mass model's
        Eq. (21) ratios), leaving ring, wheels and body.
    """
    assert p.size == len(CHAIN_PARAMS)
    m = chain_matrices(p)
    keep = np.arange(5) if not carrier_held else np.array([2, 3, 4])
    M = m.M[np.ix_(keep, keep)]
    K = m.K[np.ix_(keep, keep)]
    C = m.C[np.ix_(keep, keep)]
    # Undamped modes: symmetric-definite generalised eigenproblem via Cholesky of M.
    L = np.linalg.cholesky(M)
    Li = np.linalg.inv(L)
    w2, V = np.linalg.eigh(Li @ K @ Li.T)
    shapes = Li.T @ V
    scale = float(np.max(np.abs(K))) / float(np.max(np.abs(M)))
    elastic = w2 > 1e-9 * scale
    n_rigid = int(np.sum(~elastic))
    freq = np.sqrt(w2[elastic]) / TWO_PI
    shapes = shapes[:, elastic]
    shapes = shapes / np.max(np.abs(shapes), axis=0) * np.sign(
        shapes[np.argmax(np.abs(shapes), axis=0), np.arange(shapes.shape[1])])
    # Damped modes from the first-order form. Each eigenvalue is assigned to the undamped mode
    # its eigenvector projects on most (M-orthogonal projection of the displacement part); the
    # two eigenvalues of a mode, a conjugate pair or two real ones when it is overdamped, give
    # w_n = sqrt(l1 l2) and zeta = -(l1 + l2) / (2 w_n).
    n = keep.size
    A = np.block([[np.zeros((n, n)), np.eye(n)],
                  [-np.linalg.solve(M, K), -np.linalg.solve(M, C)]])
    lam, X = np.linalg.eig(A)
    modal = shapes.T @ M @ X[:n, :]  # participation of each undamped mode in each eigenvector
    modal = np.abs(modal) / np.linalg.norm(shapes.T @ M, axis=1, keepdims=True)
    owner = np.argmax(modal, axis=0)
    rigid = np.abs(lam) <= 1e-6 * math.sqrt(scale)
    wn_d, zeta = [], []
    for i in range(freq.size):
        li = lam[(owner == i) & ~rigid]
        if li.size != 2:  # strongly coupled modes: fall back to the two nearest in |lambda|
            cand = lam[~rigid]
            li = cand[np.argsort(np.abs(np.abs(cand) - TWO_PI * freq[i]))[:2]]
        l1, l2 = li[0], li[1]
        wn = math.sqrt(abs((l1 * l2).real))
        wn_d.append(float(np.max(np.abs(li.imag))) / TWO_PI)
        zeta.append(float(-(l1 + l2).real / (2 * wn)))
    coords = tuple(_CHAIN_COORDS[i] for i in keep)
    return ChainModes(freq_hz=tuple(float(x) for x in freq),
                      damped_freq_hz=tuple(wn_d), damping_ratios=tuple(zeta),
                      shapes=shapes, coordinates=coords, rigid_modes=n_rigid)


@cache
def _chain_jacobians():  # noqa: ANN202 - casadi.Function
    import casadi as ca

    f = chain_model()
    x = ca.SX.sym("x", f.size1_in(0))
    u = ca.SX.sym("u", f.size1_in(1))
    p = ca.SX.sym("p", f.size1_in(2))
    xdot, y, _ = f(x, u, p)
    return ca.Function("chain_lin", [x, u, p],
                       [ca.jacobian(xdot, x), ca.jacobian(xdot, u), ca.jacobian(y, x),
                        ca.jacobian(y, u)], ["x", "u", "p"], ["A", "B", "C", "D"])


def chain_linearization(p: np.ndarray, x0: np.ndarray | None = None,
                        u0: np.ndarray | None = None) -> tuple[np.ndarray, ...]:
    """``(A, B, C, D)`` of the chain at an operating point, by CasADi's exact Jacobians.

    States, inputs and outputs are ``CHAIN_STATES``, ``CHAIN_INPUTS``, ``CHAIN_OUTPUTS`` of
    :mod:`hevopt.models.driveline`. The chain is linear, so the point only matters for models
    built on it with nonlinear terms; it defaults to rest.
    """
    f = _chain_jacobians()
    x0 = np.zeros(f.size1_in(0)) if x0 is None else x0
    u0 = np.zeros(f.size1_in(1)) if u0 is None else u0
    return tuple(np.array(m, dtype=float) for m in f(x0, u0, p))
