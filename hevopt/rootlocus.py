"""Root loci over any named parameter, not only the loop gain.

python-control's ``root_locus`` sweeps the loop gain of a fixed plant. Here any physical
parameter can be swept with the feedback held: a two-mass parameter (``J_d``, ``J_b``, ``k_b``,
``c_b``), a vehicle parameter (``k_Dp``, ``c_Dp``, ``k_Ds``, ``k_Ti``, ``mass_kg``, ``J_e`` ...,
which on the two-mass model act through Eqs. 21-24) or the gain ``f`` itself. Each point is the
eigenvalues of the closed relative (rigid-body-free) model of :mod:`hevopt.lmi`, so only
elastic poles appear; branches are tracked from point to point by nearest matching.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .lmi import RelativeModel, chain_relative, two_mass_relative
from .params import TwoMassParams, VehicleParams

__all__ = ["LOCUS_MODELS", "Locus", "locus_parameters", "parameter_locus", "parameter_units"]

LOCUS_MODELS = ("two-mass", "chain")

_TWO_MASS_UNITS = {"J_d": "kg m^2", "J_b": "kg m^2", "k_b": "N m/rad", "c_b": "N m s/rad"}
_VEHICLE_GROUPS = ("gear_set", "inertia", "compliance")


def locus_parameters(vehicle: VehicleParams, model: str) -> tuple[str, ...]:
    """The names a locus may sweep on ``model``: ``f``, vehicle parameters, and for the
    two-mass model its own four."""
    names = ["f"]
    if model == "two-mass":
        names += list(_TWO_MASS_UNITS)
    for g in _VEHICLE_GROUPS:
        names += [f.name for f in dataclasses.fields(getattr(vehicle, g))]
    return tuple(names)


def parameter_units(name: str) -> str:
    """SI units of a sweepable parameter."""
    if name in _TWO_MASS_UNITS:
        return _TWO_MASS_UNITS[name]
    if name == "f":
        return "N m s/rad"
    if name.startswith("J_"):
        return "kg m^2"
    if name.startswith("k_"):
        return "N m/rad"
    if name.startswith("c_"):
        return "N m s/rad"
    return {"mass_kg": "kg", "wheel_radius_m": "m"}.get(name, "1")


@dataclass(frozen=True)
class Locus:
    """Closed-loop elastic poles along a parameter sweep.

    Attributes
    ----------
    parameter, units
        The swept parameter and its SI units.
    model
        ``"two-mass"`` or ``"chain"``.
    values
        The parameter values.
    poles
        ``(len(values), n)`` complex array; column j follows one branch.
    feedback
        What was in the loop, in words.
    nominal
        The parameter's nominal value.
    """

    parameter: str
    units: str
    model: str
    values: np.ndarray
    poles: np.ndarray
    feedback: str
    nominal: float

    def to_dict(self) -> dict[str, Any]:
        return {"parameter": self.parameter, "units": self.units, "model": self.model,
                "values": self.values, "poles": self.poles, "feedback": self.feedback,
                "nominal": self.nominal}


def _track(rows: list[np.ndarray]) -> np.ndarray:
    """Order each row's poles to continue the previous row's branches (greedy nearest)."""
    out = [np.asarray(rows[0])[np.argsort(np.asarray(rows[0]).imag)]]
    for r in rows[1:]:
        prev = out[-1]
        left = list(np.asarray(r))
        cur = np.empty_like(prev)
        d = np.abs(prev[:, None] - np.array(left)[None, :])
        order = np.dstack(np.unravel_index(np.argsort(d, axis=None), d.shape))[0]
        used_p, used_c = set(), set()
        for i, j in order:
            if i in used_p or j in used_c:
                continue
            cur[i] = left[j]
            used_p.add(i)
            used_c.add(j)
        out.append(cur)
    return np.vstack(out)


def parameter_locus(vehicle: VehicleParams, parameter: str, values: Sequence[float], *,
                    model: str = "two-mass", f: float = 0.0, K: np.ndarray | None = None,
                    two_mass_of: Callable[[VehicleParams], TwoMassParams] | None = None,
                    chain_inputs: str = "differential") -> Locus:
    """Elastic closed-loop poles as ``parameter`` runs through ``values``.

    Parameters
    ----------
    vehicle
        The nominal vehicle.
    parameter
        See :func:`locus_parameters`.
    values
        Values of the parameter (SI units).
    model
        ``"two-mass"`` or ``"chain"`` (the torsional chain with the motors torque-controlled).
    f
        Relative-speed feedback gain (N m s/rad) in the loop (the swept value when
        ``parameter == "f"``); applied at the differential, through the pure ring split on the
        chain.
    K
        Instead of f, a state-feedback gain on the relative model's control inputs (as tuned by
        the LMI method); the model's inputs must match (``chain_inputs`` on the chain).
    two_mass_of
        How the two-mass parameters follow from a vehicle (default Eqs. 21-24), so problem-file
        overrides stay applied.
    chain_inputs
        ``"differential"`` or ``"motors"`` for the chain's control inputs.

    Raises
    ------
    KeyError
        For an unknown parameter name.
    """
    if model not in LOCUS_MODELS:
        raise ValueError(f"model must be one of {LOCUS_MODELS}, not {model!r}")
    if parameter not in locus_parameters(vehicle, model):
        raise KeyError(f"no parameter named {parameter!r} on the {model} model")
    if parameter == "f" and K is not None:
        raise ValueError("sweeping f needs the relative-speed feedback, not a state feedback K")
    derive = two_mass_of or TwoMassParams.from_vehicle
    vals = np.asarray(values, dtype=float)

    def rel_model(x: float) -> RelativeModel:
        if model == "two-mass":
            if parameter in _TWO_MASS_UNITS:
                return two_mass_relative(dataclasses.replace(derive(vehicle), **{parameter: x}))
            if parameter == "f":
                return two_mass_relative(derive(vehicle))
            return two_mass_relative(derive(vehicle.with_changes(**{parameter: x})))
        v = vehicle if parameter == "f" else vehicle.with_changes(**{parameter: x})
        return chain_relative(v, inputs=chain_inputs)

    rows = []
    fixed = rel_model(0.0) if parameter == "f" else None  # the plant does not move with f
    for x in vals:
        m = fixed or rel_model(float(x))
        if K is not None:
            A = m.closed_loop(K)
        else:
            A = m.closed_loop_f(float(x) if parameter == "f" else f)
        rows.append(np.linalg.eigvals(A))
    if parameter == "f":
        nominal = f
    elif parameter in _TWO_MASS_UNITS:
        nominal = float(getattr(derive(vehicle), parameter))
    else:
        nominal = float(next(getattr(getattr(vehicle, g), parameter) for g in _VEHICLE_GROUPS
                             if hasattr(getattr(vehicle, g), parameter)))
    where = "at the differential" if model == "two-mass" else "as a pure ring torque"
    fb = (f"state feedback u = K z on {', '.join(m.inputs)}" if K is not None else
          f"relative-speed feedback f {where}" + ("" if parameter == "f" else f" = {f:g} N m s/rad"))
    return Locus(parameter=parameter, units=parameter_units(parameter), model=model,
                 values=vals, poles=_track(rows), feedback=fb, nominal=nominal)
