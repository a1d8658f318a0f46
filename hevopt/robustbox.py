"""The parameter box of a robust design: its corners (design vertices) and a check grid.

A box gives each uncertain parameter a ``[low, high]`` range: a vehicle parameter of the
gear_set, inertia or compliance groups (absolute, SI, or as factors on the nominal value), or a
factor on a two-mass parameter (J_d, J_b, k_b, c_b, applied after Eqs. (21)-(24)).
"""

from __future__ import annotations

import dataclasses
import itertools
from dataclasses import dataclass

import numpy as np

from .params import VehicleParams

__all__ = ["GROUPS", "RobustSpec", "VertexSpec", "vehicle_leaves"]

GROUPS = ("gear_set", "inertia", "compliance")
"""The vehicle's parameter groups a box may range over."""


def vehicle_leaves(v: VehicleParams) -> dict[str, float]:
    """Every scalar of the vehicle's gear_set, inertia and compliance groups, by name (SI)."""
    out = {}
    for g in GROUPS:
        grp = getattr(v, g)
        for f in dataclasses.fields(grp):
            out[f.name] = float(getattr(grp, f.name))
    return out


@dataclass(frozen=True)
class VertexSpec:
    """One parameter vertex: vehicle changes (absolute, SI) and two-mass factors."""

    label: str
    vehicle_changes: dict[str, float]
    two_mass_scales: dict[str, float]


@dataclass(frozen=True)
class RobustSpec:
    """The parameter box of a robust design."""

    ranges: dict[str, tuple[float, float]]
    scales: dict[str, tuple[float, float]]
    include_nominal: bool
    check_points: int

    def _keys(self) -> tuple[list[tuple[str, str]], list[tuple[float, float]]]:
        keys = [("abs", k) for k in self.ranges] + [("scale", k) for k in self.scales]
        bounds = [self.ranges[k] if kind == "abs" else self.scales[k] for kind, k in keys]
        return keys, bounds

    def corners(self, vehicle: VehicleParams) -> list[VertexSpec]:
        """Every corner of the box (2^n vertices)."""
        keys, bounds = self._keys()
        return [self._vertex(vehicle, keys, c) for c in itertools.product(*bounds)]

    def grid(self, vehicle: VehicleParams) -> list[VertexSpec]:
        """A ``check_points^n`` grid over the box, for the post-design eigenvalue check."""
        keys, bounds = self._keys()
        axes = [np.linspace(lo, hi, self.check_points) for lo, hi in bounds]
        return [self._vertex(vehicle, keys, c) for c in itertools.product(*axes)]

    @staticmethod
    def _vertex(vehicle: VehicleParams, keys: list[tuple[str, str]], values: tuple[float, ...]
                ) -> VertexSpec:
        """Vehicle parameters become absolute changes (a factor times the nominal value); the
        two-mass ones stay factors, applied after Eqs. (21)-(24)."""
        leaves = vehicle_leaves(vehicle)
        changes, scales, parts = {}, {}, []
        for (kind, k), x in zip(keys, values, strict=True):
            if kind == "abs":
                changes[k] = float(x)
                parts.append(f"{k}={x:g}")
            elif k in leaves:
                changes[k] = float(x) * leaves[k]
                parts.append(f"{k} x{x:g}")
            else:
                scales[k] = float(x)
                parts.append(f"{k} x{x:g}")
        return VertexSpec(label=", ".join(parts), vehicle_changes=changes, two_mass_scales=scales)
