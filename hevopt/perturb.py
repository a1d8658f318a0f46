"""Perturbations the robustness tables add for controllers on sensors: the plant's engine
against the controller's model, and the sensors' faults.

:class:`hevopt.simulate.PlantPerturbation` (``p`` below) holds them (``engine_changes``,
``resolver_offset_rad``, ``dropped_edge``, ``accel_bias_m_s2``); this module applies them and
parses their ``[robustness]`` keys::

    [robustness]
    engine_mismatch = [{ ivc_deg_abdc = 80.0 }, { friction_scale = 1.3 },
                       { compression_ratio = 12.0 }]   # the plant's engine (each a plant)
    resolver_offset_deg = [0.5]       # MG1's resolver angle off by this much (deg)
    dropped_edge = [20]               # a crank-wheel tooth position whose edge is lost
    accel_bias_m_s2 = [0.05]          # the accelerometer's bias (m/s^2)
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import replace
from typing import TYPE_CHECKING, Any

from .config import Table
from .sensors import SensorSet, with_perturbation

if TYPE_CHECKING:
    from .params import EngineParams

__all__ = ["ENGINE_CHANGES", "engine_variant", "fault_dict", "faulty_sensors",
           "parse_sensor_perturbations"]

ENGINE_CHANGES = {"ivc_deg_abdc": (20.0, 140.0), "compression_ratio": (4.0, 25.0),
                  "friction_scale": (0.2, 5.0)}
"""The engine changes a perturbation may make and their allowed ranges: intake valve closing
(deg after BDC), compression ratio (-), a factor on the breakaway, Coulomb and viscous
friction (-)."""


def engine_variant(e: EngineParams, changes: Mapping[str, float]) -> EngineParams:
    """The engine ``e`` with :data:`ENGINE_CHANGES` applied."""
    ch = dict(changes)
    unknown = set(ch) - set(ENGINE_CHANGES)
    if unknown:
        raise ValueError(f"unknown engine changes {sorted(unknown)}")
    scale = ch.pop("friction_scale", 1.0)
    return replace(e, **ch, friction_breakaway_nm=e.friction_breakaway_nm * scale,
                   friction_coulomb_nm=e.friction_coulomb_nm * scale,
                   friction_viscous_nms=e.friction_viscous_nms * scale)


def faulty_sensors(p: Any, s: SensorSet) -> SensorSet:
    """``s`` with the perturbation's sensor faults (ideal measurements have none)."""
    return with_perturbation(s, resolver_offset_rad=p.resolver_offset_rad,
                             dropped_edge=p.dropped_edge, accel_bias_m_s2=p.accel_bias_m_s2)


def fault_dict(p: Any) -> dict[str, Any]:
    """The perturbation's engine changes and sensor faults for the result file."""
    out: dict[str, Any] = {}
    if p.engine_changes:
        out["engine"] = dict(p.engine_changes)
    if p.resolver_offset_rad:
        out["resolver_offset_deg"] = math.degrees(p.resolver_offset_rad)
    if p.dropped_edge is not None:
        out["dropped_edge"] = p.dropped_edge
    if p.accel_bias_m_s2:
        out["accel_bias_m_s2"] = p.accel_bias_m_s2
    return out


def parse_sensor_perturbations(t: Table, make: Callable[..., Any]) -> list[Any]:
    """The ``[robustness]`` keys of this module (see its docstring), as plants built by
    ``make(label, **fields)`` (:class:`hevopt.simulate.PlantPerturbation`)."""
    out: list[Any] = []
    raw = t.raw("engine_mismatch", [])
    if not isinstance(raw, list) or not all(isinstance(x, dict) for x in raw):
        raise t.error("engine_mismatch", raw, "a list of tables such as "
                                              "[{ ivc_deg_abdc = 80.0 }] is expected")
    for i, item in enumerate(raw):
        sub = Table(item, t.file, f"{t.key('engine_mismatch')}[{i}]")
        changes = []
        for name, (lo, hi) in ENGINE_CHANGES.items():
            if sub.has(name):
                changes.append((name, sub.number(name, lo=lo, hi=hi)))
        sub.done()
        if not changes:
            raise t.error("engine_mismatch", raw, "each table changes one or more of "
                                                  + ", ".join(ENGINE_CHANGES))
        label = "engine:" + ",".join(f"{k}={v:g}" for k, v in changes)
        out.append(make(label, engine_changes=tuple(changes)))
    for d in t.numbers("resolver_offset_deg", ()):
        if abs(d) > 45.0:
            raise t.error("resolver_offset_deg", d, "offsets of at most 45 deg")
        out.append(make(f"resolver{d:+g}deg", resolver_offset_rad=math.radians(d)))
    for v in t.numbers("dropped_edge", ()):
        if v != int(v) or not 0 <= v < 58:
            raise t.error("dropped_edge", v, "a tooth position 0 .. 57 of the 60-2 wheel")
        out.append(make(f"edge{int(v)}lost", dropped_edge=int(v)))
    for b in t.numbers("accel_bias_m_s2", ()):
        if abs(b) > 5.0:
            raise t.error("accel_bias_m_s2", b, "a bias of at most 5 m/s^2")
        out.append(make(f"accel{b:+g}", accel_bias_m_s2=b))
    return out
