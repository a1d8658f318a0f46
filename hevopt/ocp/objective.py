"""The torque OCP's objective: its integrand, least-squares residuals and robustness terms.

``J = int_(-pre)^(duration) [w_a (a_x/a_ref)^2 + w_j (j/j_ref)^2 + w_r sum_i ((du_i/dt)/r_ref)^2
+ w_e P_bat/P_ref] dt / t_ref`` (see :mod:`hevopt.ocp`), with the reference scales
:data:`A_REF`, :data:`J_REF`, :data:`R_REF`, :data:`P_REF` and, with ``weights.ripple_robust``
or ``weights.crank_robust``, the body acceleration an error of the ripple model or of the
measured crank angle would cause through the closed-loop ripple path
(:func:`hevopt.ripplepath.ripple_path`). The torque-rate term is added per interval by the
transcription.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import casadi as ca

from ..ripplepath import RipplePath
from .constraints import _Y, _electrical_upper, _Plant

__all__ = ["A_REF", "J_REF", "P_REF", "R_REF", "SymbolicPath", "pole_terms"]

A_REF, J_REF, R_REF, P_REF = 1.0, 10.0, 1.0e4, 1.0e4
"""Reference scales of the objective's terms (m/s^2, m/s^3, N m/s, W)."""


@dataclass(frozen=True)
class SymbolicPath:
    """A ripple path whose poles and residues are the NLP's parameters: ``terms`` holds
    ``(Re p, Im p, Re r, Im r)`` per pole slot (a slot with a zero residue adds nothing)."""

    orders: float
    terms: tuple[tuple[ca.SX, ca.SX, ca.SX, ca.SX], ...]


def pole_terms(path: RipplePath | SymbolicPath) -> list[tuple[Any, Any, Any, Any]]:
    """``(Re p, Im p, Re r, Im r)`` of each pole of ``path`` (numbers or symbols)."""
    if isinstance(path, SymbolicPath):
        return list(path.terms)
    return [(lam.real, lam.imag, r.real, r.imag)
            for lam, r in zip(path.poles, path.residues, strict=True)]


def _path_gain(y: ca.SX, path: RipplePath | SymbolicPath) -> ca.SX:
    """``|G(j n w_e)|`` ((m/s^2)/(N m)): the ripple path's gain at the firing frequency (``n``
    firings per crank revolution, the ripple's fundamental)."""
    w = path.orders * y[_Y["w_e"]]
    re = im = 0
    for a, b, c, d in pole_terms(path):
        den = a * a + (w - b) ** 2
        re = re + (-a * c + d * (w - b)) / den
        im = im + (-a * d - c * (w - b)) / den
    return ca.sqrt(re * re + im * im)


def _robust_accels(y: ca.SX, e: ca.SX, pgd: Mapping[str, ca.SX], pl: _Plant
                   ) -> list[tuple[ca.SX, ca.SX]]:
    """``(weight, a)`` of the robustness terms: the body acceleration (m/s^2) that a unit
    error would cause through the ripple path, ``|G| dT`` for the ripple model's scale and
    ``|G| d(dT)/d theta`` for the measured crank angle (rad) of the compensation."""
    if pl.ripple_path is None:
        return []
    gain = _path_gain(y, pl.ripple_path)
    out = [(pgd["w_rip"], gain * e[1])]
    if e.numel() > 2:
        out.append((pgd["w_crk"], gain * e[2]))
    return out


def _integrand(y: ca.SX, e: ca.SX, pgd: Mapping[str, ca.SX], pl: _Plant) -> ca.SX:
    """The objective's integrand (dimensionless per second); ``e`` the engine's torque terms
    (:attr:`_Plant.engine`)."""
    p_bat = (_electrical_upper(y[_Y["P_mg1"]], pl.eff[0])
             + _electrical_upper(y[_Y["P_mg2"]], pl.eff[1]))
    out = (pgd["w_a"] * (y[_Y["a_x"]] / A_REF) ** 2 + pgd["w_j"] * (y[_Y["jerk"]] / J_REF) ** 2
           + pgd["w_e"] * p_bat / P_REF)
    for wt, a in _robust_accels(y, e, pgd, pl):
        out = out + wt * (a / A_REF) ** 2
    return out


def _residuals(y: ca.SX, e: ca.SX, pgd: Mapping[str, ca.SX], weight: ca.SX, pl: _Plant
               ) -> list[ca.SX]:
    """Least-squares residuals ``r`` of the quadratic terms: ``r^T r / 2`` is their share of
    the quadrature with ``weight`` (for the Gauss-Newton Hessian)."""
    res = [ca.sqrt(2 * weight * pgd["w_a"]) * y[_Y["a_x"]] / A_REF,
           ca.sqrt(2 * weight * pgd["w_j"]) * y[_Y["jerk"]] / J_REF]
    res += [ca.sqrt(2 * weight * wt) * a / A_REF for wt, a in _robust_accels(y, e, pgd, pl)]
    return res
