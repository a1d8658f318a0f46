"""Transient requirements and the s-plane regions they map to (Sec. 4.3.3).

Neutral ground for the design methods (:mod:`hevopt.tuning`, :mod:`hevopt.lmi`), the
closed-loop evaluation and the export format (:mod:`hevopt.gains` re-exports
:class:`RegionSpec`): the requirement values, the regions for the closed-loop poles
(Chilali-Gahinet half-plane, sector, disk) and the tests of poles against them. Standard library
only, so the export format can import it without numpy or CasADi.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

__all__ = [
    "TIGHTEN_SLACK",
    "RegionSpec",
    "Requirements",
    "damping_to_overshoot",
    "overshoot_to_damping",
    "pole_damping",
    "region_violation",
    "regions_met",
]

TWO_PI = 2.0 * math.pi
TIGHTEN_SLACK = 1e-9
"""Margin given up (relative) when requirements are tightened to a best margin, so that the
tightened problem keeps its solution under round-off."""


@dataclass(frozen=True)
class RegionSpec:
    """An s-plane region for the closed-loop poles (Chilali-Gahinet LMI regions).

    ``type`` is ``"half-plane"`` (``Re s <= max_real_part``), ``"sector"`` (damping ratio
    ``>= min_damping``) or ``"disk"`` (``|s - center| <= radius``); the other fields are ``None``.
    """

    type: str
    max_real_part: float | None = None
    min_damping: float | None = None
    center: float | None = None
    radius: float | None = None

    def to_dict(self) -> dict[str, Any]:
        return {k: v for k, v in dataclasses.asdict(self).items() if v is not None}


def overshoot_to_damping(mp: float) -> float:
    """Damping ratio of a second-order pair with step overshoot ``mp`` (a fraction in (0, 1))."""
    lm = math.log(mp)
    return -lm / math.sqrt(math.pi**2 + lm**2)


def damping_to_overshoot(zeta: float) -> float:
    """Step overshoot of a second-order pair of damping ratio ``zeta`` (0 when ``zeta >= 1``)."""
    if zeta >= 1.0:
        return 0.0
    return math.exp(-math.pi * zeta / math.sqrt(1.0 - zeta * zeta))


@dataclass(frozen=True)
class Requirements:
    """Transient requirements on the elastic mode (Sec. 4.3.3).

    Attributes
    ----------
    max_overshoot
        Step overshoot as a fraction (0.05 = 5 %), mapped to a damping sector.
    max_settling_time_s
        2 % settling time (s), mapped to ``Re s <= -4 / t_s`` for every elastic pole.
    min_damping
        Optional lower bound on the damping ratio.
    max_natural_hz
        Optional bound on every elastic pole's natural frequency ``|s| / 2 pi`` (Hz): a disk.
    max_gain
        Optional upper bound on f (N m s/rad).
    """

    max_overshoot: float
    max_settling_time_s: float
    min_damping: float | None = None
    max_natural_hz: float | None = None
    max_gain: float | None = None

    @property
    def zeta_overshoot(self) -> float:
        return overshoot_to_damping(self.max_overshoot)

    @property
    def zeta_min(self) -> float:
        """The damping the sector demands: the larger of overshoot's and ``min_damping``."""
        return max(self.zeta_overshoot, self.min_damping or 0.0)

    @property
    def sigma_min(self) -> float:
        """Decay rate every elastic pole must reach (1/s): 4 / t_s."""
        return 4.0 / self.max_settling_time_s

    @property
    def radius_max(self) -> float | None:
        """Largest |s| (rad/s) or None."""
        return None if self.max_natural_hz is None else TWO_PI * self.max_natural_hz

    def regions(self) -> tuple[RegionSpec, ...]:
        """The s-plane regions (half-plane, sector, optional disk) for every elastic pole."""
        out = [RegionSpec("half-plane", max_real_part=-self.sigma_min),
               RegionSpec("sector", min_damping=self.zeta_min)]
        if self.radius_max is not None:
            out.append(RegionSpec("disk", center=0.0, radius=self.radius_max))
        return tuple(out)

    def tightened(self, t: float) -> Requirements:
        """Every requirement made stricter by a relative margin ``t >= 0`` (see :func:`margin`).

        The damping demand becomes ``zeta_min (1 + t)`` (it may exceed 1: then it is a bound on
        ``a1 / (2 sqrt(a0))``), the decay rate ``sigma (1 + t)``, the disk radius and the gain
        bound ``1 / (1 + t)`` of theirs.
        """
        if t < 0:
            raise ValueError("a tightening margin t >= 0 is expected")
        k = 1.0 + t
        return Requirements(
            max_overshoot=self.max_overshoot,
            max_settling_time_s=self.max_settling_time_s / k,
            min_damping=self.zeta_min * k,
            max_natural_hz=None if self.max_natural_hz is None else self.max_natural_hz / k,
            max_gain=None if self.max_gain is None else self.max_gain / k)

    def to_dict(self) -> dict[str, Any]:
        return {"max_overshoot": self.max_overshoot,
                "max_settling_time_s": self.max_settling_time_s,
                "min_damping": self.min_damping, "max_natural_hz": self.max_natural_hz,
                "max_gain": self.max_gain, "zeta_min": self.zeta_min,
                "sigma_min": self.sigma_min, "radius_max": self.radius_max}


def pole_damping(s: complex) -> float:
    """Damping ratio ``-Re s / |s|`` of one pole (1 for s = 0 by convention)."""
    m = abs(s)
    return 1.0 if m == 0 else -s.real / m


def region_violation(s: complex, region: RegionSpec) -> float:
    """How far a pole lies outside a region (rad/s; <= 0 inside)."""
    if region.type == "half-plane":
        return s.real - float(region.max_real_part)  # type: ignore[arg-type]
    if region.type == "sector":
        zeta = float(region.min_damping)  # type: ignore[arg-type]
        theta = math.acos(min(max(zeta, 0.0), 1.0))
        # distance-like: Re s sin(theta) + |Im s| cos(theta) <= 0 inside the sector
        return s.real * math.sin(theta) + abs(s.imag) * math.cos(theta)
    if region.type == "disk":
        return abs(s - float(region.center)) - float(region.radius)  # type: ignore[arg-type]
    raise ValueError(f"unknown region type {region.type!r}")


def regions_met(poles: Sequence[complex], regions: Sequence[RegionSpec], rtol: float = 0.0
                ) -> bool:
    """True when every pole lies in every region (with a relative slack ``rtol`` of |s|)."""
    return all(region_violation(complex(s), r) <= rtol * max(abs(s), 1.0)
               for s in poles for r in regions)

