"""The vehicle's numbers as NLP parameters: one built torque OCP for every car of a study.

An :class:`~hevopt.ocp.transcription.EventNLP` built with ``parametric=True`` takes the
plant's numbers from its parameter vector instead of folding them into the stage functions,
so a study's worker builds (and compiles) it once and re-solves it for each sampled vehicle
(:mod:`hevopt.ocp.warm`). Parameters, after the global ones (:data:`hevopt.ocp.problem._PG`):

* the plant without its engine, ``(x, u, w, e) -> (xdot, y)``: linear in the states, commands,
  road load and engine torque except the motors' shaft powers ``T w`` (bilinear), so it is
  exactly ``c + J s + (H s) s / 2`` in ``s = (x, u, w, e)``, and its coefficients ``c``,
  ``J``, ``H`` (on their structural non-zeros, the same for every vehicle) are parameters.
  This covers every number of the chain and the motor lags: inertias and mass, stiffnesses and
  damping, gear ratios and efficiency of the gear set, wheel radius, torque time constants;
* the motors' torque-rate and power limits and efficiencies (path constraints, energy term);
* the ripple path's poles and residues (robustness terms), in a fixed number of slots.

What stays structural (the same for every vehicle an NLP serves, :func:`structure`): the
engine (cylinders and its geometry and combustion numbers, the crank-angle-resolved torque
whose derivatives are lifted), the gear set's ratios (the OCP's speed coordinates) and the
number of ripple-path poles (at most the slots). Torque, speed and idle limits, the battery
limit, the road load and the initial state are bounds and global parameters already.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from functools import lru_cache
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from ..models.driveline import CHAIN_PARAMS
from ..models.engine import ENGINE_PARAMS
from ..plant import PLANT_OUTPUTS, PLANT_PARAMS, PLANT_STATES, event_plant_parts
from .objective import SymbolicPath, pole_terms

if TYPE_CHECKING:
    from .constraints import _Plant

__all__ = ["PlantLayout", "check_parameters", "plant_layout", "plant_parameters", "structure",
           "symbolic_plant"]

_NS = len(PLANT_STATES) + 2 + 2 + 2
"""Arguments of the engine-less plant: states, commands, exogenous inputs, engine torques."""
_NF = len(PLANT_STATES) + len(PLANT_OUTPUTS)
"""Its outputs: state derivatives and plant outputs."""
_ENGINE = slice(len(CHAIN_PARAMS), len(CHAIN_PARAMS) + len(ENGINE_PARAMS))
EXTRA_POLE_SLOTS = 2
"""Pole slots beyond the nominal ripple path's: one more conjugate pair for a sample whose
path needs it."""


@lru_cache(maxsize=4)
def _rest_structure(cylinders: int) -> tuple[ca.Sparsity, ca.Sparsity, ca.Function]:
    """The engine-less plant's ``J`` and ``H`` sparsities (structural, from symbolic
    parameters) and ``p -> (c, J.nz, H.nz)``."""
    _, rest = event_plant_parts(cylinders)
    x, u, w, e = (ca.SX.sym(n, k) for n, k in (("x", len(PLANT_STATES)), ("u", 2), ("w", 2),
                                                ("e", 2)))
    p = ca.SX.sym("p", len(PLANT_PARAMS))
    s = ca.vertcat(x, u, w, e)
    xdot, y, _ = rest(x, u, w, p, e)
    F = ca.vertcat(xdot, y)
    J = ca.jacobian(F, s)
    H = ca.jacobian(ca.vec(J), s)
    if ca.depends_on(H, s):
        # the form below is exact only for a plant of degree two in its arguments
        raise RuntimeError("the plant is not quadratic in its states and inputs")
    zero = ca.DM.zeros(_NS)
    subs = ca.Function("rest_coeffs_sym", [s, p], [F, J.nz[:], H.nz[:]])
    c, jv, hv = subs(zero, p)
    coeffs = ca.Function("rest_coeffs", [p], [c, jv, hv])
    return J.sparsity(), H.sparsity(), coeffs


@dataclass(frozen=True)
class PlantLayout:
    """Where the plant's numbers sit in the parameters after the global ones.

    Attributes
    ----------
    cylinders
        The engine's (structural).
    n_rest
        Coefficients of the engine-less plant (``c``, ``J``'s and ``H``'s non-zeros).
    pole_slots
        Ripple-path poles (0 without a robustness term).
    """

    cylinders: int
    n_rest: int
    pole_slots: int

    @property
    def size(self) -> int:
        return self.n_rest + 6 + 4 * self.pole_slots


def plant_layout(pl: _Plant, cylinders: int) -> PlantLayout:
    """The layout for a plant like ``pl`` (its ripple path's poles and some spare slots)."""
    J_sp, H_sp, _ = _rest_structure(cylinders)
    slots = 0 if pl.ripple_path is None else len(pl.ripple_path.poles) + EXTRA_POLE_SLOTS
    return PlantLayout(cylinders=cylinders, n_rest=_NF + J_sp.nnz() + H_sp.nnz(),
                       pole_slots=slots)


def structure(setup: object, pl: _Plant) -> tuple[object, ...]:
    """What a parametric NLP folds in: two setups with equal structures share one NLP."""
    v = setup.vehicle  # type: ignore[attr-defined]
    p = np.asarray(setup.p)  # type: ignore[attr-defined]
    return (v.engine.cylinders, tuple(np.round(p[_ENGINE], 12)), float(p[-1]),
            tuple(np.round(pl.to_plant.ravel(), 12)), setup.spec)  # type: ignore[attr-defined]


def plant_parameters(pl: _Plant, p: np.ndarray, layout: PlantLayout) -> np.ndarray:
    """The parameter values of a plant ``pl`` (with plant parameter vector ``p``).

    Raises
    ------
    ValueError
        When its ripple path has more poles than ``layout`` has slots.
    """
    *_, coeffs = _rest_structure(layout.cylinders)
    c, jv, hv = (np.array(a, dtype=float).ravel() for a in coeffs(p))
    lims = np.concatenate([pl.rate, pl.P_max, pl.eff])
    terms = np.zeros((layout.pole_slots, 4))
    terms[:, 0] = -1.0  # an empty slot: a stable pole with a zero residue
    if layout.pole_slots:
        path = pl.ripple_path
        assert path is not None
        got = pole_terms(path)
        if len(got) > layout.pole_slots:
            raise ValueError(f"the ripple path has {len(got)} poles, the NLP "
                             f"{layout.pole_slots} slots")
        terms[:len(got)] = np.array(got, dtype=float)
    out = np.concatenate([c, jv, hv, lims, terms.ravel()])
    assert out.size == layout.size
    return out


def symbolic_plant(pl: _Plant, th: ca.SX, layout: PlantLayout
                   ) -> tuple[_Plant, Callable[..., tuple[ca.SX, ca.SX]]]:
    """``pl`` with its numbers taken from the parameters ``th`` and the plant's ``rest``
    ``(x, u, w, e) -> (xdot, y)`` built from them (see the module)."""
    J_sp, H_sp, _ = _rest_structure(layout.cylinders)
    nJ, nH = J_sp.nnz(), H_sp.nnz()
    c = th[:_NF]
    Jm = ca.SX(J_sp, th[_NF:_NF + nJ])
    Hm = ca.SX(H_sp, th[_NF + nJ:_NF + nJ + nH])
    k = layout.n_rest
    nx = len(PLANT_STATES)

    def rest(x: ca.SX, u: ca.SX, w: ca.SX, e: ca.SX) -> tuple[ca.SX, ca.SX]:
        s = ca.vertcat(x, u, w, e)
        F = c + ca.mtimes(Jm, s) + 0.5 * ca.mtimes(ca.reshape(ca.mtimes(Hm, s), _NF, _NS), s)
        return F[:nx], F[nx:]

    path = None
    if layout.pole_slots:
        assert pl.ripple_path is not None
        t0 = k + 6
        path = SymbolicPath(orders=pl.ripple_path.orders, terms=tuple(
            tuple(th[t0 + 4 * i + j] for j in range(4))  # type: ignore[misc]
            for i in range(layout.pole_slots)))
    sym = replace(pl, rate=th[k:k + 2], P_max=th[k + 2:k + 4], eff=(th[k + 4], th[k + 5]),
                  ripple_path=path)
    return sym, rest


def check_parameters(pl: _Plant, th: np.ndarray, layout: PlantLayout, seed: int = 0) -> float:
    """Largest relative difference between the plant ``pl``'s own ``rest`` and the one built
    from its parameter values ``th``, at a few random points (a guard: about 1e-15)."""
    ts = ca.SX.sym("th", layout.size)
    a = [ca.SX.sym(n, k) for n, k in (("x", len(PLANT_STATES)), ("u", 2), ("w", 2), ("e", 2))]
    _, sym_rest = symbolic_plant(pl, ts, layout)
    fun = ca.Function("rest_param", [*a, ts], list(sym_rest(*a)))

    def rest(x: np.ndarray, u: np.ndarray, w: np.ndarray, e: np.ndarray) -> list[ca.DM]:
        return fun(x, u, w, e, th)

    rng = np.random.default_rng(seed)
    scale = np.concatenate([[1.0, 0.1, 0.01, 1e-3], np.full(5, 100.0), [100.0, 100.0],
                            [100.0, 100.0], [1.0, 500.0], [100.0, 30.0]])
    worst = 0.0
    for _ in range(3):
        s = rng.standard_normal(_NS) * scale
        x, u, w, e = s[:11], s[11:13], s[13:15], s[15:17]
        got = np.concatenate([np.array(a, dtype=float).ravel() for a in rest(x, u, w, e)])
        ref = np.concatenate([np.array(a, dtype=float).ravel() for a in pl.rest(x, u, w, e)])
        worst = max(worst, float(np.max(np.abs(got - ref) / (np.abs(ref) + 1e-6))))
    return worst
