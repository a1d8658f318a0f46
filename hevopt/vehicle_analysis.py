"""The vehicle plant's modes, beside the paper's Table 3, and its identification.

What an analysis problem with ``plant = "vehicle"`` reports (:func:`vehicle_modes`):

* the natural frequencies of the vehicle plant (:mod:`hevopt.models.vehicle`) as the problem
  configures it (dynamic mount stiffness, the named DOFs held), ascending, each labelled with
  its dominant coordinate (largest kinetic energy share);
* the paper's 13-DOF configuration (driveline locked to the housing, the body's fore-aft
  motion held) mode by mode against Table 3, matched by the coordinate that names each mode;
* optionally the identification of the unknown numbers (:func:`hevopt.identify.identify_modes`):
  each parameter's prior, value, bounds and whether Table 3 determines it;
* the steady responses at the paper's 1000 and 1400 rpm (``steady_rpm``): the spectrum of the
  powertrain's vertical acceleration, its peaks beside Tables 4-5
  (:func:`hevopt.identify.steady_response`).

Frequencies in Hz, energy shares dimensionless (each mode's shares sum to 1).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .config import Table
from .errors import NoSolutionError
from .identify import (
    REFERENCE_PRIOR,
    TABLE3,
    FittedParameter,
    IdentificationResult,
    SteadyResponse,
    identify_modes,
    match_modes,
    steady_response,
)
from .models.vehicle import (
    PAPER_13DOF_FIXED,
    VEHICLE_DOFS,
    modal_analysis,
    vehicle_matrices,
    vehicle_param_vector,
)
from .params import VehicleParams
from .records import Record

__all__ = ["PLANTS", "PaperMode", "VehicleModesRecord", "VehiclePlantSpec", "parse_plant",
           "vehicle_modes"]

PLANTS = ("driveline", "vehicle")
"""The plants a problem can name: the torsional chain alone, or the vehicle plant (the chain in
the powertrain on its mounts, the body and the suspension)."""

RIGID_HZ = 1e-3
"""Modes below this (Hz) are rigid-body motions (the car rolling, the gear set turning freely
with torque-controlled motors) and are counted, not listed."""


@dataclass(frozen=True)
class VehiclePlantSpec:
    """The vehicle plant as a problem file configures it.

    Attributes
    ----------
    fixed
        Coordinates held (names of :data:`hevopt.models.vehicle.VEHICLE_DOFS`).
    identify
        Whether to run the identification against Table 3.
    prior
        ``"vehicle"``: the fit starts from the vehicle file's numbers; ``"reference"``: from the
        reference vehicle's sourced priors (:data:`hevopt.identify.REFERENCE_PRIOR`), which
        reproduces the identification behind the reference vehicle file.
    starts
        Number of starts of the fit (the prior, then fixed pseudo-random points).
    steady_rpm
        Engine speeds (rpm) of the steady responses compared with the paper's Tables 4-5
        (empty for none).
    """

    fixed: tuple[str, ...] = ()
    identify: bool = False
    prior: str = "vehicle"
    starts: int = 1
    steady_rpm: tuple[float, ...] = ()


@dataclass(frozen=True)
class PaperMode(Record):
    """One mode of the paper's Table 3 and the model's mode named by the same coordinate."""

    label: str
    dof: str
    paper_hz: float
    model_hz: float | None
    """``None`` when no single mode of the model is dominated by ``dof``."""
    error: float | None
    """``model_hz / paper_hz - 1``."""


@dataclass(frozen=True)
class VehicleModesRecord(Record):
    """The ``vehicle`` block of an analysis result (see the module docstring)."""

    dofs: tuple[str, ...]
    """Every coordinate of the vehicle plant: the names ``[vehicle_plant] fixed`` accepts."""
    fixed: tuple[str, ...]
    modes_hz: tuple[float, ...]
    """Elastic natural frequencies of the configured plant, ascending (Hz)."""
    mode_labels: tuple[str, ...]
    """Each mode's dominant coordinate."""
    mode_energy_share: tuple[tuple[float, ...], ...]
    """Per mode, the kinetic energy share of each free coordinate (``free_dofs`` order)."""
    free_dofs: tuple[str, ...]
    rigid_modes: int
    paper_hz: tuple[PaperMode, ...]
    """Table 3 beside the 13-DOF configuration of the model."""
    paper_max_abs_error: float | None
    """Largest ``|error|`` over the paper's modes the model names (None if none)."""
    identified: tuple[FittedParameter, ...] = ()
    """The identified parameters (when the problem asks for the identification)."""
    identification: IdentificationResult | None = None
    steady: tuple[SteadyResponse, ...] = ()
    """Steady responses at the problem's ``steady_rpm``, beside Tables 4-5 (with the vehicle
    file's numbers, or the identified ones when the problem identifies)."""


def vehicle_modes(v: VehicleParams, spec: VehiclePlantSpec) -> VehicleModesRecord:
    """The vehicle plant's modes for an analysis result (see the module docstring).

    Raises
    ------
    NoSolutionError
        When the configured plant's mass matrix is singular or the fit fails.
    """
    if v.plant is None:
        raise NoSolutionError(f"vehicle '{v.name}' has no vehicle-plant tables ([powertrain], "
                              "[[mounts]], [mount_damping], [body], [suspension])")
    n_mounts = len(v.plant.mounts)
    p = vehicle_param_vector(v)
    try:
        m = vehicle_matrices(p, fixed=spec.fixed, n_mounts=n_mounts)
        modes = modal_analysis(m)
        paper = match_modes(vehicle_matrices(p, fixed=PAPER_13DOF_FIXED, driveline=False,
                                             n_mounts=n_mounts))
    except np.linalg.LinAlgError as exc:
        raise NoSolutionError(f"the vehicle plant's modal analysis failed: {exc}") from None
    elastic = np.flatnonzero(modes.frequencies_hz >= RIGID_HZ)
    rows = []
    for label, dof, hz in TABLE3:
        hit = paper.get(dof)
        model = None if hit is None else float(hit[1])
        rows.append(PaperMode(label=label, dof=dof, paper_hz=float(hz), model_hz=model,
                              error=None if model is None else model / hz - 1.0))
    errors = [abs(r.error) for r in rows if r.error is not None]
    identified: tuple[FittedParameter, ...] = ()
    ident = None
    if spec.identify:
        prior = REFERENCE_PRIOR if spec.prior == "reference" else None
        ident = identify_modes(v, prior=prior, starts=spec.starts)
        if ident.status.value != "solved":
            raise NoSolutionError(f"the identification against Table 3 did not converge "
                                  f"({ident.solver_status})", solver_status=ident.solver_status)
        identified = ident.parameters
    steady = tuple(steady_response(v, rpm) for rpm in spec.steady_rpm)
    return VehicleModesRecord(
        dofs=tuple(VEHICLE_DOFS), fixed=tuple(spec.fixed),
        modes_hz=tuple(float(modes.frequencies_hz[i]) for i in elastic),
        mode_labels=tuple(modes.dominant[i] for i in elastic),
        mode_energy_share=tuple(tuple(float(x) for x in modes.energy_share[i]) for i in elastic),
        free_dofs=tuple(m.dofs), rigid_modes=int(len(modes.frequencies_hz) - elastic.size),
        paper_hz=tuple(rows), paper_max_abs_error=max(errors) if errors else None,
        identified=identified, identification=ident, steady=steady)


STEADY_RPM = (1000.0, 1400.0)
"""The paper's steady speeds (Sec. 3.2: idle, where the engine is fired, and charging)."""


def _steady_rpm(vt: Table) -> tuple[float, ...]:
    rpm = tuple(vt.numbers("steady_rpm", STEADY_RPM, max_length=8))
    for r in rpm:
        if not 300.0 <= r <= 6000.0:
            raise vt.error("steady_rpm", list(rpm), "engine speeds of 300-6000 rpm")
    return rpm


def parse_plant(t: Table, vehicle: VehicleParams, *, identify: bool = False
                ) -> tuple[str, VehiclePlantSpec | None]:
    """The top-level ``plant`` key and the ``[vehicle_plant]`` table of a problem file.

    ``[vehicle_plant]`` holds ``fixed`` (coordinates held) and, where ``identify`` allows it
    (an analysis), ``identify`` (bool), ``prior`` (``"vehicle"`` or ``"reference"``), ``starts``
    (1-8) and ``steady_rpm`` (engine speeds of the steady responses, 300-6000 rpm; default the
    paper's 1000 and 1400).
    """
    plant = t.string("plant", "driveline", choices=PLANTS)
    vt = t.table("vehicle_plant", None)
    if plant == "driveline":
        if vt is not None:
            raise t.error("vehicle_plant", t.raw("vehicle_plant"),
                          '[vehicle_plant] needs plant = "vehicle"')
        return plant, None
    if vehicle.plant is None:
        raise t.error("plant", plant, f"the vehicle '{vehicle.name}' has no vehicle-plant tables "
                                      "([powertrain], [[mounts]], [mount_damping], [body], "
                                      '[suspension]); use plant = "driveline" or add them')
    if vt is None:
        return plant, VehiclePlantSpec(steady_rpm=STEADY_RPM if identify else ())
    fixed = vt.strings("fixed", (), choices=VEHICLE_DOFS)
    if len(set(fixed)) != len(fixed):
        raise vt.error("fixed", list(fixed), "each coordinate at most once")
    spec = VehiclePlantSpec(fixed=tuple(fixed))
    if identify:
        spec = VehiclePlantSpec(fixed=spec.fixed, identify=vt.boolean("identify", False),
                                prior=vt.string("prior", "vehicle", choices=("vehicle", "reference")),
                                starts=vt.integer("starts", 1, lo=1, hi=8),
                                steady_rpm=_steady_rpm(vt))
    vt.done()
    return plant, spec
