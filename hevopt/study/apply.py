"""Dotted keys of a study's parameters, checked against the files and applied to a sample.

A key is a dotted path as the files spell it:

``vehicle.<table>.<key>``
    A number of the vehicle file: ``vehicle.inertia.mass_kg`` is ``mass_kg`` of its
    ``[inertia]`` table (on a vehicle with the vehicle plant's tables the body's mass follows,
    by the same amount, unless the study sets ``vehicle.body.mass_kg`` too);
    ``vehicle.compliance.k_Ds``, ``vehicle.engine.ivc_deg_abdc``.
``<table>.<key>`` (or ``<key>``)
    A value of the base problem file: ``cruise.speed_kmh`` is ``speed_kmh`` of its
    ``[cruise]`` table; ``start.ramp_time_s``, ``start.profile`` (a choice or grid of strings).
``plant.<name>``
    Event and compare bases: how the simulated plant differs from what the controller knows,
    as the base's ``[robustness]`` plants do, all at once in one plant: ``ripple_scale``
    (factor on the engine's torque ripple), ``crank_error_deg`` (error of the controller's
    crank-angle measurement), ``k_b_scale`` (factor on k_Ds and k_Ti together), ``mass_scale``.

Only keys the files have can be varied (a misspelt key is not silently added); the value a
sample gives is validated when the sample is solved, as the file would be (a negative
stiffness fails that sample, with the reason).
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from ..errors import ProblemError
from .spec import Parameter

__all__ = ["PLANT_DEFAULTS", "apply_sample", "check_key"]

PLANT_DEFAULTS: dict[str, float] = {"ripple_scale": 1.0, "crank_error_deg": 0.0,
                                    "k_b_scale": 1.0, "mass_scale": 1.0}
"""``plant.<name>`` keys and their values when a study does not vary them."""

_FIXED = frozenset({"kind", "vehicle", "name", "description"})
"""Top-level keys of a base problem that are not a sample's to change."""


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def _leaves(data: Mapping[str, Any], prefix: str = "") -> list[str]:
    """Dotted paths of the numbers and strings in ``data`` (tables descended)."""
    out = []
    for k, v in data.items():
        path = f"{prefix}.{k}" if prefix else k
        if isinstance(v, dict):
            out += _leaves(v, path)
        elif (_is_number(v) or isinstance(v, str)) and not (not prefix and k in _FIXED):
            out.append(path)
    return out


def _shown(keys: list[str], limit: int = 12) -> str:
    return ", ".join(keys[:limit]) + (", ..." if len(keys) > limit else "")


def _allowed(key: str, base: Mapping[str, Any], vehicle: Mapping[str, Any],
             base_kind: str) -> str:
    """What is allowed, starting with the keys closest to ``key`` (a misspelling)."""
    import difflib

    veh = [f"vehicle.{k}" for k in _leaves({t: v for t, v in vehicle.items()
                                            if isinstance(v, dict)})]
    own = _leaves(base)
    plant = [f"plant.{k}" for k in PLANT_DEFAULTS] if base_kind in ("event", "compare") else []
    every = veh + own + plant
    parent = key.rsplit(".", 1)[0] + "." if "." in key else ""
    near = difflib.get_close_matches(key, every, n=3, cutoff=0.6)
    near += [k for k in every if k.startswith(key + ".") and k not in near] or \
        [k for k in every if parent and k.startswith(parent) and k not in near]
    text = f"did you mean {', '.join(near[:12])}? " if near else ""
    text += (f"allowed: vehicle.<table>.<key> of the vehicle file ({_shown(veh)}); "
             f"<table>.<key> of the base problem ({_shown(own)})")
    if plant:
        text += "; " + ", ".join(plant)
    return text


def _target(data: Mapping[str, Any], parts: list[str]) -> Any:
    node: Any = data
    for p in parts:
        if not isinstance(node, dict) or p not in node:
            return None
        node = node[p]
    return node


def check_key(param: Parameter, base: Mapping[str, Any], vehicle: Mapping[str, Any],
              base_kind: str, file: str | Path, where: str) -> None:
    """Reject a key the files do not have, or a distribution its value cannot take.

    Raises
    ------
    ProblemError
        Naming the study file, ``where`` (``parameter[i].key``), the key and what is allowed.
    """
    key = param.key
    parts = key.split(".")
    allowed = _allowed(key, base, vehicle, base_kind)
    if any(not p for p in parts):
        raise ProblemError(file, where, key, allowed)
    head = parts[0]
    if head == "plant":
        if base_kind not in ("event", "compare") or len(parts) != 2 \
                or parts[1] not in PLANT_DEFAULTS:
            raise ProblemError(file, where, key, allowed if base_kind in ("event", "compare")
                               else "plant.* keys need an event or compare base problem; "
                               + allowed)
        target: Any = PLANT_DEFAULTS[parts[1]]
    elif head == "sensors":
        raise ProblemError(file, where, key, "the vehicle has no sensor models to vary yet; "
                                             + allowed)
    elif head == "vehicle":
        target = _target(vehicle, parts[1:]) if len(parts) == 3 else None
        if not (_is_number(target) or isinstance(target, str)):
            raise ProblemError(file, where, key, allowed)
    else:
        target = _target(base, parts)
        if (len(parts) == 1 and head in _FIXED) or not (_is_number(target)
                                                        or isinstance(target, str)):
            raise ProblemError(file, where, key, allowed)
    dist = param.distribution
    if isinstance(target, str):
        if dist.sampled and dist.name != "choice" or not all(isinstance(v, str)
                                                             for v in dist.values):
            raise ProblemError(file, where, key, f"'{key}' is a string: a choice or grid of "
                                                 "strings is expected")
    elif not dist.sampled or dist.name == "choice":
        if not all(_is_number(v) for v in dist.values):
            raise ProblemError(file, where, key, f"'{key}' is a number: numeric values are "
                                                 "expected")
        if isinstance(target, int) and not all(isinstance(v, int) for v in dist.values):
            raise ProblemError(file, where, key, f"'{key}' is an integer: integer values are "
                                                 "expected")
    elif isinstance(target, int) and head != "plant":
        raise ProblemError(file, where, key, f"'{key}' is an integer: a choice or grid of "
                                             "integers is expected")


def _set(data: dict[str, Any], parts: list[str], value: Any) -> None:
    node = data
    for p in parts[:-1]:
        node = node[p]
    node[parts[-1]] = value


def apply_sample(base: Mapping[str, Any], vehicle: Mapping[str, Any],
                 values: Mapping[str, Any]) -> tuple[dict[str, Any], dict[str, Any], dict[str, float]]:
    """The base problem's and the vehicle's tables with a sample's values, and its plant.

    Returns
    -------
    base, vehicle
        Copies of the tables with the ``<table>.<key>`` and ``vehicle.*`` values set.
    plant
        ``plant.<name>`` values by name (:data:`PLANT_DEFAULTS` for the others).
    """
    b = copy.deepcopy(dict(base))
    v = copy.deepcopy(dict(vehicle))
    plant = dict(PLANT_DEFAULTS)
    for key, value in values.items():
        parts = key.split(".")
        if parts[0] == "plant":
            plant[parts[1]] = float(value)
        elif parts[0] == "vehicle":
            _set(v, parts[1:], value)
        else:
            _set(b, parts, value)
    body = v.get("body")
    if ("vehicle.inertia.mass_kg" in values and "vehicle.body.mass_kg" not in values
            and isinstance(body, dict) and _is_number(body.get("mass_kg"))):
        # the vehicle plant's body carries the added or removed mass (payload), as the
        # robustness study's mass_scale does; the powertrain and the wheels keep theirs
        body["mass_kg"] = float(vehicle["body"]["mass_kg"]) + (
            float(values["vehicle.inertia.mass_kg"]) - float(vehicle["inertia"]["mass_kg"]))
    return b, v, plant
