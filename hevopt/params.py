"""Physical parameters of the vehicle, as frozen dataclasses in SI units.

The vehicle file (``problems/reference-vehicle.toml``) is read by :func:`load_vehicle`;
every key is validated. Speeds given in rpm in the file carry ``_rpm`` in their key and are
stored in rad/s. Two-mass parameters are derived from the components (Eqs. 21-24 of the paper)
by :meth:`TwoMassParams.from_vehicle` unless a problem overrides them.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

from .config import Table, parse_with_suggestions, read_toml
from .vehicle_params import PLANT_TABLES, VehiclePlantParams, parse_plant

__all__ = [
    "BatteryParams",
    "ComplianceParams",
    "EngineParams",
    "GearSetParams",
    "InertiaParams",
    "MotorParams",
    "TwoMassParams",
    "VehicleParams",
    "RPM",
    "VEHICLE_TABLES",
    "load_vehicle",
    "parse_vehicle",
]

RPM = 2.0 * math.pi / 60.0
"""One revolution per minute in rad/s."""

VEHICLE_TABLES = ("gear_set", "inertia", "compliance", "engine", "mg1", "mg2", "battery",
                  *PLANT_TABLES)
"""The tables of a vehicle file (which has no top-level ``kind``); the plant's
(:data:`hevopt.vehicle_params.PLANT_TABLES`) are optional."""


@dataclass(frozen=True)
class GearSetParams:
    """Compound (Ravigneaux) planetary set and the reduction to the differential.

    Attributes
    ----------
    Z_R, Z_S1, Z_S2
        Tooth numbers of the ring, the small sun (MG1) and the large sun (MG2).
    counter_gear, final_drive
        Speed ratios ring -> counter shaft and reducer shaft -> differential.
    """

    Z_R: float
    Z_S1: float
    Z_S2: float
    counter_gear: float
    final_drive: float

    @property
    def i01(self) -> float:
        """w_S1 / w_R with the carrier held: +Z_R/Z_S1 (double-pinion path)."""
        return self.Z_R / self.Z_S1

    @property
    def i02(self) -> float:
        """w_S2 / w_R with the carrier held: -Z_R/Z_S2 (single-pinion path)."""
        return -self.Z_R / self.Z_S2

    @property
    def eta(self) -> float:
        """Speed ratio ring -> differential (counter gear x final drive)."""
        return self.counter_gear * self.final_drive

    @property
    def eta_Rd(self) -> float:
        """Speed ratio reducer shaft -> differential (final drive)."""
        return self.final_drive


@dataclass(frozen=True)
class InertiaParams:
    """Rotating inertias (kg m^2) and the vehicle's mass (kg) and wheel radius (m)."""

    J_S1: float
    J_S2: float
    J_R: float
    J_Rd: float
    J_PC: float
    J_e: float
    J_Ti: float
    mass_kg: float
    wheel_radius_m: float

    @property
    def J_Bd(self) -> float:
        """Vehicle mass reflected to the wheels, m r_w^2 (kg m^2)."""
        return self.mass_kg * self.wheel_radius_m**2


@dataclass(frozen=True)
class ComplianceParams:
    """Stiffness (N m/rad) and damping (N m s/rad), all at the differential except the damper."""

    k_Ti: float
    c_Ti: float
    k_Ds: float
    c_Ds: float
    k_Dp: float
    c_Dp: float


@dataclass(frozen=True)
class EngineParams:
    """Four-stroke engine for the cranking and stopping excitation.

    Attributes
    ----------
    cylinders
        Number of cylinders (evenly fired).
    bore_m, stroke_m, conrod_m
        Slider-crank geometry.
    compression_ratio
        Geometric compression ratio.
    ivc_deg_abdc
        Intake valve closing, crank degrees after bottom dead centre.
    intake_pressure_pa
        Manifold pressure while cranking (Pa, absolute): the throttle passes more air than the
        slowly turning engine draws, so the manifold sits near ambient.
    polytropic_exponent
        Exponent n of p V^n = const during compression and expansion.
    reciprocating_mass_kg
        Oscillating mass per cylinder (piston, pin, rings, small end).
    friction_breakaway_nm
        Static (breakaway) friction torque at rest (N m).
    friction_coulomb_nm
        Speed-independent running friction (N m).
    friction_viscous_nms
        Viscous friction coefficient (N m s/rad).
    friction_stribeck_rad_s
        Speed over which breakaway decays to running friction (rad/s).
    idle_speed_rad_s
        Idle speed at which the engine is fired (rad/s).
    combustion_mean_nm
        Mean indicated torque after ignition at idle, balancing friction (N m).
    firing_ripple_nm
        Amplitude of the firing-order torque ripple after ignition (N m), on top of the
        motored gas torque.
    firing_peak_deg_atdc
        Crank angle after each firing TDC at which the firing ripple peaks (deg).
    idle_manifold_pressure_pa
        Manifold pressure at idle speed with the throttle at its idle opening (Pa, absolute),
        or ``None`` for a manifold that stays at ``intake_pressure_pa`` at every speed. With a
        value, the manifold follows the quasi-steady balance of a choked throttle (constant
        air flow) and the engine's draw (proportional to pressure times speed):
        ``p = min(intake_pressure_pa, idle_manifold_pressure_pa * idle_speed / |omega|)``,
        smoothed (see :func:`hevopt.models.engine.manifold_pressure`).
    friction_smoothing_rad_s
        Speed scale of the smooth sign ``tanh(w / w_s)`` that regularises the friction torque
        at rest, so that the model is differentiable (rad/s; numerical, not physical).
    """

    cylinders: int
    bore_m: float
    stroke_m: float
    conrod_m: float
    compression_ratio: float
    ivc_deg_abdc: float
    intake_pressure_pa: float
    polytropic_exponent: float
    reciprocating_mass_kg: float
    friction_breakaway_nm: float
    friction_coulomb_nm: float
    friction_viscous_nms: float
    friction_stribeck_rad_s: float
    idle_speed_rad_s: float
    combustion_mean_nm: float
    firing_ripple_nm: float
    firing_peak_deg_atdc: float = 30.0
    friction_smoothing_rad_s: float = 0.5
    idle_manifold_pressure_pa: float | None = None


@dataclass(frozen=True)
class MotorParams:
    """One motor-generator: torque and power envelope, speed limit, torque response."""

    peak_torque_nm: float
    peak_power_w: float
    max_speed_rad_s: float
    efficiency: float
    torque_time_constant_s: float
    torque_rate_limit_nm_s: float


@dataclass(frozen=True)
class BatteryParams:
    """Traction battery: limit on the sum of both motors' electrical power (W)."""

    power_limit_w: float


@dataclass(frozen=True)
class VehicleParams:
    """The whole vehicle: gear set, inertias, compliances, engine, motors, battery, and
    optionally the plant's second transfer path (powertrain on mounts, body, suspension)."""

    name: str
    gear_set: GearSetParams
    inertia: InertiaParams
    compliance: ComplianceParams
    engine: EngineParams
    mg1: MotorParams
    mg2: MotorParams
    battery: BatteryParams
    source: str = field(default="", compare=False)
    plant: VehiclePlantParams | None = None

    def with_changes(self, **changes: float) -> VehicleParams:
        """A copy with named leaf parameters changed, e.g. ``k_Ds=9000, mass_kg=1700``."""
        groups = {"gear_set": self.gear_set, "inertia": self.inertia,
                  "compliance": self.compliance, "engine": self.engine}
        updated: dict[str, Any] = {}
        for key, value in changes.items():
            for gname, group in groups.items():
                if hasattr(group, key) and key in group.__dataclass_fields__:
                    groups[gname] = replace(groups[gname], **{key: value})
                    updated[key] = value
                    break
            else:
                raise KeyError(f"no vehicle parameter named {key!r}")
        return replace(self, **groups)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d.pop("source", None)
        if d.get("plant") is None:
            d.pop("plant", None)  # a vehicle without the plant keeps its digest
        return d

    def digest(self) -> str:
        """SHA-256 of the parameter values (stable across runs), for exported gains."""
        text = json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()


@dataclass(frozen=True)
class TwoMassParams:
    """Two-mass driveline of Fig. 19, reflected to the differential.

    Attributes
    ----------
    J_d
        Equivalent inertia of the gear set, reducer and differential (kg m^2), Eq. (21).
    J_b
        Wheels and body (kg m^2), Eq. (22).
    k_b
        Half-shafts and tyres in series (N m/rad), Eq. (23).
    c_b
        Their damping in series (N m s/rad), Eq. (24).
    """

    J_d: float
    J_b: float
    k_b: float
    c_b: float

    @classmethod
    def from_vehicle(cls, v: VehicleParams) -> TwoMassParams:
        g, j, c = v.gear_set, v.inertia, v.compliance
        J_d = ((g.i01 * g.eta) ** 2 * j.J_S1 + (g.i02 * g.eta) ** 2 * j.J_S2
               + g.eta**2 * j.J_R + g.eta_Rd**2 * j.J_Rd)
        J_b = j.J_Bd + j.J_Ti
        k_b = 1.0 / (1.0 / c.k_Ds + 1.0 / c.k_Ti)
        c_b = 1.0 / (1.0 / c.c_Ds + 1.0 / c.c_Ti)
        return cls(J_d=J_d, J_b=J_b, k_b=k_b, c_b=c_b)

    def scaled(self, **factors: float) -> TwoMassParams:
        """A copy with parameters multiplied by factors, e.g. ``scaled(k_b=1.2)``."""
        return replace(self, **{k: getattr(self, k) * f for k, f in factors.items()})


# ---------------------------------------------------------------------------------------------
# loading: each key's default and bounds are its declaration's (hevopt.keyref.vehicle)

def _gear_set(t: Table) -> GearSetParams:
    out = GearSetParams(
        Z_R=t.number("Z_R"), Z_S1=t.number("Z_S1"),
        Z_S2=t.number("Z_S2"), counter_gear=t.number("counter_gear"),
        final_drive=t.number("final_drive"))
    t.done()
    return out


def _inertia(t: Table) -> InertiaParams:
    names = ["J_S1", "J_S2", "J_R", "J_Rd", "J_PC", "J_e", "J_Ti", "mass_kg", "wheel_radius_m"]
    out = InertiaParams(**{n: t.number(n) for n in names})
    t.done()
    return out


def _compliance(t: Table) -> ComplianceParams:
    out = ComplianceParams(
        k_Ti=t.number("k_Ti"), c_Ti=t.number("c_Ti"),
        k_Ds=t.number("k_Ds"), c_Ds=t.number("c_Ds"),
        k_Dp=t.number("k_Dp"), c_Dp=t.number("c_Dp"))
    t.done()
    return out


def _engine(t: Table) -> EngineParams:
    out = EngineParams(
        cylinders=t.integer("cylinders"),
        bore_m=t.number("bore_m"),
        stroke_m=t.number("stroke_m"),
        conrod_m=t.number("conrod_m"),
        compression_ratio=t.number("compression_ratio"),
        ivc_deg_abdc=t.number("ivc_deg_abdc"),
        intake_pressure_pa=t.number("intake_pressure_pa"),
        polytropic_exponent=t.number("polytropic_exponent"),
        reciprocating_mass_kg=t.number("reciprocating_mass_kg"),
        friction_breakaway_nm=t.number("friction_breakaway_nm"),
        friction_coulomb_nm=t.number("friction_coulomb_nm"),
        friction_viscous_nms=t.number("friction_viscous_nms"),
        friction_stribeck_rad_s=t.number("friction_stribeck_rad_s"),
        idle_speed_rad_s=t.number("idle_speed_rpm") * RPM,
        combustion_mean_nm=t.number("combustion_mean_nm"),
        firing_ripple_nm=t.number("firing_ripple_nm"),
        firing_peak_deg_atdc=t.number("firing_peak_deg_atdc"),
        friction_smoothing_rad_s=t.number("friction_smoothing_rad_s"),
        idle_manifold_pressure_pa=t.number("idle_manifold_pressure_pa"),
    )
    if (out.idle_manifold_pressure_pa is not None
            and out.idle_manifold_pressure_pa > out.intake_pressure_pa):
        raise t.error("idle_manifold_pressure_pa", out.idle_manifold_pressure_pa,
                      f"at most intake_pressure_pa ({out.intake_pressure_pa:g} Pa): the throttle "
                      "at idle cannot raise the manifold above its cranking pressure")
    if out.conrod_m <= out.stroke_m / 2:
        raise t.error("conrod_m", out.conrod_m, "the con-rod must be longer than the crank radius")
    t.done()
    return out


def _motor(t: Table) -> MotorParams:
    out = MotorParams(
        peak_torque_nm=t.number("peak_torque_nm"),
        peak_power_w=t.number("peak_power_w"),
        max_speed_rad_s=t.number("max_speed_rpm") * RPM,
        efficiency=t.number("efficiency"),
        torque_time_constant_s=t.number("torque_time_constant_s"),
        torque_rate_limit_nm_s=t.number("torque_rate_limit_nm_s"),
    )
    t.done()
    return out


def parse_vehicle(data: dict[str, Any], file: str | Path) -> VehicleParams:
    """Validate a parsed vehicle table into :class:`VehicleParams` (a misspelt key is reported
    as unknown, with a suggestion: :func:`hevopt.config.parse_with_suggestions`)."""
    return parse_with_suggestions(data, lambda d: _parse_vehicle(d, file))


def _parse_vehicle(data: dict[str, Any], file: str | Path) -> VehicleParams:
    t = Table(data, file, kind="vehicle")
    name = t.string("name", Path(file).stem)
    gs = t.table("gear_set")
    assert gs is not None
    out = VehicleParams(
        name=name,
        gear_set=_gear_set(gs),
        inertia=_inertia(t.table("inertia")),  # type: ignore[arg-type]
        compliance=_compliance(t.table("compliance")),  # type: ignore[arg-type]
        engine=_engine(t.table("engine")),  # type: ignore[arg-type]
        mg1=_motor(t.table("mg1")),  # type: ignore[arg-type]
        mg2=_motor(t.table("mg2")),  # type: ignore[arg-type]
        battery=_battery(t.table("battery")),  # type: ignore[arg-type]
        source=str(file),
        plant=parse_plant(t),
    )
    t.done()
    if out.plant is not None:
        _check_masses(t, out)
    return out


def _check_masses(t: Table, v: VehicleParams) -> None:
    """The vehicle plant's masses add up to the chain's: body + powertrain + unsprung is
    ``[inertia] mass_kg`` (the chain's body inertia m r_w^2; a car made heavier in one place
    only would be two cars)."""
    p = v.plant
    assert p is not None
    m, total = v.inertia.mass_kg, p.total_mass_kg
    if abs(total - m) > 1e-3 * m:
        body = t.table("body")
        assert body is not None
        want = m - p.powertrain.mass_kg - sum(p.suspension.unsprung_mass_kg)
        raise body.error("mass_kg", p.body.mass_kg,
                         f"body + powertrain + unsprung ({total:.1f} kg) must equal [inertia] "
                         f"mass_kg ({m:g} kg): a body mass_kg of {want:.1f} is expected")


def _battery(t: Table) -> BatteryParams:
    out = BatteryParams(power_limit_w=t.number("power_limit_w"))
    t.done()
    return out


def load_vehicle(path: str | Path) -> VehicleParams:
    """Read and validate a vehicle file.

    Raises
    ------
    ProblemError
        For an unreadable file, malformed TOML, or any missing, unknown or invalid key.
    """
    return parse_vehicle(read_toml(path), path)
