"""The elastic factor ``s^2 + a1(f) s + a0`` of the two-mass closed loop, from the CasADi model.

The closed loop of Eqs. (31)-(35) has the characteristic polynomial ``s (s^2 + a1(f) s + a0)``;
:func:`elastic_poly` takes the quadratic factor from
:func:`~hevopt.models.driveline.two_mass_char_poly` and checks the structure the exact analysis
(:mod:`hevopt.tuning`) relies on.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np

from .models.driveline import two_mass_char_poly, two_mass_param_vector
from .params import TwoMassParams

__all__ = ["ElasticPoly", "elastic_poly"]


@lru_cache(maxsize=1)  # one symbolic function, built once
def _elastic_function() -> ca.Function:
    p = ca.SX.sym("p", 4)
    f = ca.SX.sym("f")
    c = two_mass_char_poly()(p, f)
    a1, a0 = c[1], c[2]
    return ca.Function(
        "elastic_poly", [p, f],
        [c[0], a1, a0, c[3], ca.jacobian(a1, f), ca.jacobian(a0, f),
         ca.jacobian(ca.jacobian(a1, f), f)],
        ["p", "f"], ["lead", "a1", "a0", "const", "da1", "da0", "d2a1"])


@dataclass(frozen=True)
class ElasticPoly:
    """``s^2 + a1(f) s + a0`` with ``a1(f) = a1_0 + a1_slope f`` (from the CasADi model).

    Attributes
    ----------
    a1_0
        ``a1`` at f = 0 (1/s).
    a1_slope
        ``da1/df`` (1/(kg m^2)); 1/J_d for the two-mass model.
    a0
        ``a0`` (1/s^2), independent of f: the undamped mode squared.
    """

    a1_0: float
    a1_slope: float
    a0: float

    @property
    def wn(self) -> float:
        """Undamped natural frequency of the elastic mode (rad/s)."""
        return math.sqrt(self.a0)

    def a1(self, f: float) -> float:
        return self.a1_0 + self.a1_slope * f

    def f_of(self, a1: float) -> float:
        """The gain that gives ``a1``."""
        return (a1 - self.a1_0) / self.a1_slope

    def zeta(self, f: float) -> float:
        """Damping ratio of the mode, ``a1 / (2 sqrt(a0))`` (> 1 when overdamped)."""
        return self.a1(f) / (2.0 * self.wn)

    def poles(self, f: float) -> np.ndarray:
        """The two elastic poles (complex array; slow pole first when real)."""
        a1 = self.a1(f)
        disc = 0.25 * a1 * a1 - self.a0
        if disc < 0:
            im = math.sqrt(-disc)
            return np.array([complex(-a1 / 2, im), complex(-a1 / 2, -im)])
        q = -(0.5 * a1 + math.copysign(math.sqrt(disc), a1))  # the larger root in modulus
        other = self.a0 / q if q != 0 else 0.0
        return np.array([complex(other), complex(q)])

    def sigma_slow(self, f: float) -> float:
        """Decay rate of the slowest elastic pole (1/s)."""
        return float(-np.max(self.poles(f).real))

    def modulus_max(self, f: float) -> float:
        """Largest |s| of the elastic poles (rad/s)."""
        return float(np.max(np.abs(self.poles(f))))


def elastic_poly(tm: TwoMassParams) -> ElasticPoly:
    """The elastic factor of the closed-loop characteristic polynomial, from CasADi.

    Checks what the exact analysis relies on, numerically on the symbolic derivatives: the
    rigid-body coefficient vanishes, ``a1`` is affine in f and ``a0`` does not depend on f.

    Raises
    ------
    RuntimeError
        When the model no longer has that structure.
    """
    fn = _elastic_function()
    p = two_mass_param_vector(tm)
    out = [float(v) for v in fn(p, 0.0)]
    c0, a1_0, a0, c3, da1, da0, d2a1 = out
    probe = [float(v) for v in fn(p, 1e3 / max(da1, 1e-300))]
    scale = abs(a0)
    ok = (c0 == 1.0 and abs(c3) <= 1e-9 * scale * abs(a1_0 + 1.0)
          and abs(da0) <= 1e-9 * scale and abs(d2a1) <= 1e-12 * abs(da1)
          and abs(probe[2] - a0) <= 1e-9 * scale
          and abs(probe[1] - (a1_0 + da1 * 1e3 / da1)) <= 1e-9 * abs(probe[1]))
    if not ok or da1 <= 0 or a0 <= 0:
        raise RuntimeError("the two-mass characteristic polynomial is no longer "
                           "s (s^2 + a1(f) s + a0) with a1 affine in f and a0 constant")
    return ElasticPoly(a1_0=a1_0, a1_slope=da1, a0=a0)

