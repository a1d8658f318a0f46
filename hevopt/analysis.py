"""Linear analysis: two-mass frequency response and resonance peak, poles, chain modes.

Numbers come from the CasADi models in :mod:`hevopt.models.driveline`, except the resonance
peak, which comes from the closed form of ``|G(jw)|^2`` (:class:`TwoMassRational`, checked
against the CasADi model in the tests); python-control is used only to cross-check and for Bode
data in figures, and is imported lazily.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .errors import NoSolutionError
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
    "TwoMassRational",
    "chain_modes",
    "gain_db",
    "peak_band",
    "resonance_peak",
    "two_mass_gain",
    "two_mass_matrices",
    "two_mass_poles",
    "two_mass_rational",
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
    rat = two_mass_rational(tm)
    mode = rat.w0 / TWO_PI
    return 1.5 * math.sqrt(rat.r) * mode, 10.0 * mode


@dataclass(frozen=True)
class TwoMassRational:
    """``|G(jw)|^2`` of the two-mass model with feedback ``f`` as a rational function.

    From Eqs. (30) and (34) (with ``B = [1/J_d, 0, 0]^T``), in ``y = 1 - (w/w0)^2``::

        |G(jw)|^2 = scale^2 P(y) / Q(y),
        P(y) = (y - rc)^2 + beta^2 (1 - y),
        Q(y) = (1 - y) (y^2 + alpha^2 (1 - y)),

    ``w0^2 = k_b (1/J_d + 1/J_b)`` the undamped mode, ``r = J_d / (J_d + J_b)`` the squared
    ratio of the anti-resonance ``sqrt(k_b/J_b)`` to ``w0`` and ``rc = 1 - r``, ``alpha = (c_b (1/J_d + 1/J_b)
    + f/J_d) / w0`` (twice the damping ratio of the elastic pair), ``beta = c_b / (J_b w0)``,
    ``scale = 1 / (J_d w0)``. The variable is centred on the mode so that a lightly damped
    peak (``y`` of order ``alpha^2``) keeps its relative precision.

    Attributes
    ----------
    w0
        Undamped mode (rad/s).
    r, rc, alpha, beta
        Dimensionless, as above (``rc = J_b / (J_d + J_b)`` computed as such).
    scale
        ``1 / (J_d w0)`` in (rad/s)/(N m).
    """

    w0: float
    r: float
    rc: float
    alpha: float
    beta: float
    scale: float

    def y_of_hz(self, freq_hz: np.ndarray) -> np.ndarray:
        return 1.0 - (TWO_PI * np.asarray(freq_hz, dtype=float) / self.w0) ** 2

    def hz_of_y(self, y: np.ndarray) -> np.ndarray:
        return self.w0 * np.sqrt(1.0 - np.asarray(y, dtype=float)) / TWO_PI

    def gain_y(self, y: np.ndarray) -> np.ndarray:
        """``|G|`` ((rad/s)/(N m)) at ``y`` (< 1), in the factored form."""
        y = np.asarray(y, dtype=float)
        u = 1.0 - y
        P = (y - self.rc) ** 2 + self.beta * self.beta * u
        Q = u * (y * y + self.alpha * self.alpha * u)
        return self.scale * np.sqrt(P / Q)

    def gain(self, freq_hz: np.ndarray) -> np.ndarray:
        """``|G(j 2 pi freq)|`` ((rad/s)/(N m))."""
        return self.gain_y(self.y_of_hz(freq_hz))

    def stationary_poly(self) -> np.ndarray:
        """Coefficients (highest power first) of ``P' Q - P Q'`` in ``y``: a quartic whose real
        roots below 1 are the stationary points of ``|G(jw)|`` in ``w > 0``."""
        a2, b2, rc = self.alpha * self.alpha, self.beta * self.beta, self.rc
        P = np.array([1.0, -2.0 * rc - b2, rc**2 + b2])
        Q = np.array([-1.0, 1.0 + a2, -2.0 * a2, a2])
        return np.polysub(np.polymul(np.polyder(P), Q), np.polymul(P, np.polyder(Q)))

    def stationary_y(self) -> np.ndarray:
        """The real roots of :meth:`stationary_poly` below 1, Newton-polished.

        The companion-matrix eigenvalues (``numpy.roots``) have an absolute error of order
        the unit round-off; two Newton steps on the Horner form bring a root near the mode
        (``y`` of order ``alpha^2``) to relative precision. Roots with a small imaginary part
        (a nearly double root: a peak about to vanish) are kept by their real part; evaluating
        the gain at an extra point never raises the maximum above the true one.
        """
        c = self.stationary_poly()
        dc = np.polyder(c)
        roots = np.roots(c)
        keep = np.abs(roots.imag) <= 1e-6 * np.maximum(1.0, np.abs(roots))
        out = []
        for y in roots.real[keep]:
            for _ in range(3):
                d = np.polyval(dc, y)
                if d == 0 or not math.isfinite(d):
                    break
                step = np.polyval(c, y) / d
                if not math.isfinite(step) or abs(step) > 0.5 * max(abs(y), 1e-300):
                    break  # not converging to a root at this scale: keep the unpolished one
                y -= step
            if y < 1.0:
                out.append(float(y))
        return np.array(sorted(out))


def two_mass_rational(tm: TwoMassParams, f: float = 0.0) -> TwoMassRational:
    """The closed form :class:`TwoMassRational` of ``|G(jw)|^2`` with feedback gain ``f``.

    Raises
    ------
    NoSolutionError
        When the parameters make the model degenerate in floating point (a mode or damping
        ratio that under- or overflows).
    """
    J_d, J_b, k_b, c_b = tm.J_d, tm.J_b, tm.k_b, tm.c_b
    with np.errstate(all="ignore"):
        inv = 1.0 / J_d + 1.0 / J_b
        w0 = math.sqrt(k_b) * math.sqrt(inv)
        r, rc = J_d / (J_d + J_b), J_b / (J_d + J_b)
        alpha = (c_b * inv + f / J_d) / w0 if w0 > 0 else math.inf
        beta = c_b / J_b / w0 if w0 > 0 else math.inf
        rat = TwoMassRational(w0=w0, r=r, rc=rc, alpha=alpha, beta=beta, scale=1.0 / (J_d * w0)
                              if w0 > 0 else math.inf)
        ok = (all(math.isfinite(v) and v > 0 for v in (w0, alpha, beta, rat.scale))
              and r > 0 and rc > 0 and bool(np.all(np.isfinite(rat.stationary_poly()))))
    if not ok:
        raise NoSolutionError(
            f"the two-mass model degenerates in floating point (J_d={J_d:g} kg m^2, "
            f"J_b={J_b:g} kg m^2, k_b={k_b:g} N m/rad, c_b={c_b:g} N m s/rad, "
            f"f={f:g} N m s/rad: undamped mode {w0:g} rad/s, 2 x damping ratio {alpha:g}); "
            "its frequency response cannot be evaluated")
    return rat


@dataclass(frozen=True)
class Peak:
    """Largest |G| in the band.

    Attributes
    ----------
    freq_hz
        Frequency of the largest interior local maximum, a root of ``d|G|^2/dw = 0`` (see
        :class:`TwoMassRational`); ``None`` when the largest gain sits at a band edge (no
        resonance peak left).
    gain
        The largest |G| in the band ((rad/s)/(N m)), interior or at an edge.
    band_hz
        The band searched.
    """

    freq_hz: float | None
    gain: float
    band_hz: tuple[float, float]


def resonance_peak(tm: TwoMassParams, f: float = 0.0, *,
                   band_hz: tuple[float, float] | None = None) -> Peak:
    """The resonance peak of |G(jw)| in :func:`peak_band` (G has a pole at s = 0, so the
    global maximum is meaningless).

    Closed form: ``|G(jw)|^2`` with or without the feedback ``f`` is a quadratic over a cubic
    in ``w^2`` (:class:`TwoMassRational`), so its stationary points are the real roots of a
    quartic; the largest of the gains at those inside the band and at the band's edges is the
    peak, to the precision of the arithmetic whatever the damping.

    Raises
    ------
    NoSolutionError
        When the model degenerates (see :func:`two_mass_rational`) or the band is empty.
    """
    rat = two_mass_rational(tm, f)
    lo, hi = band_hz if band_hz is not None else peak_band(tm)
    if not (0 < lo < hi and math.isfinite(hi)):
        raise NoSolutionError(f"the resonance peak's band {lo:g}-{hi:g} Hz is empty")
    y_hi, y_lo = (float(v) for v in rat.y_of_hz(np.array([lo, hi])))  # y falls with w
    ys = rat.stationary_y()
    cands = np.concatenate([[y_hi, y_lo], ys[(ys > y_lo) & (ys < y_hi)]])
    with np.errstate(all="ignore"):
        gains = rat.gain_y(cands)
    if not np.all(np.isfinite(gains)):
        raise NoSolutionError(f"the two-mass gain is not finite in the band {lo:g}-{hi:g} Hz "
                              f"(J_d={tm.J_d:g}, J_b={tm.J_b:g}, k_b={tm.k_b:g}, "
                              f"c_b={tm.c_b:g}, f={f:g})")
    k = int(np.argmax(gains))
    freq = None if k < 2 else float(rat.hz_of_y(cands[k]))
    return Peak(freq_hz=freq, gain=float(gains[k]), band_hz=(lo, hi))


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


@lru_cache(maxsize=1)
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
