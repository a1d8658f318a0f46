"""Problem files: TOML with a top-level ``kind`` and a ``vehicle`` include.

A problem file names its kind and the vehicle it is posed on::

    kind = "analysis"
    vehicle = "reference-vehicle.toml"   # relative to the problem file

Each kind lives in a module of :mod:`hevopt.kinds` that parses its own tables into a frozen
spec, solves it into a result, writes its outputs and prints a summary. The registry below maps
kinds to modules by name, so the CLI imports only the module it needs.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

from .config import Table, read_toml
from .errors import ProblemError
from .params import VehicleParams, load_vehicle

__all__ = ["KINDS", "Problem", "ProblemContext", "is_problem_file", "kind_module", "load_problem"]

KINDS: dict[str, str] = {
    "analysis": "hevopt.kinds.analysis",
    "gain-tuning": "hevopt.kinds.tuning",
    "event": "hevopt.kinds.event",
    "compare": "hevopt.kinds.event",
    "torque-ocp": "hevopt.kinds.ocp",
}
"""kind -> module implementing ``parse``, ``solve``, ``write_outputs``, ``summary``."""


@dataclass(frozen=True)
class ProblemContext:
    """What a kind's parser may need besides its tables."""

    file: Path
    kind: str
    vehicle: VehicleParams

    @property
    def base_dir(self) -> Path:
        return self.file.parent

    def resolve(self, t: Table, key: str, value: str) -> Path:
        """A path given in the file, relative to the file; it must exist."""
        p = (self.base_dir / value).resolve()
        if not p.is_file():
            raise t.error(key, value, f"no such file (looked for {p.name} beside the problem file)")
        return p


@dataclass(frozen=True)
class Problem:
    """A validated design problem.

    Attributes
    ----------
    name
        From the file's ``name`` key, else the file's stem.
    kind
        One of :data:`KINDS`.
    file
        The problem file.
    vehicle
        The included vehicle's parameters.
    spec
        The kind's own frozen specification.
    description
        Free text from the file.
    """

    name: str
    kind: str
    file: Path
    vehicle: VehicleParams
    spec: Any
    description: str = ""

    def to_dict(self) -> dict[str, Any]:
        from .results import to_jsonable

        return {"name": self.name, "kind": self.kind, "file": self.file.name,
                "description": self.description, "vehicle": self.vehicle.name,
                "vehicle_digest": self.vehicle.digest(), "spec": to_jsonable(self.spec)}


def kind_module(kind: str) -> ModuleType:
    return importlib.import_module(KINDS[kind])


def is_problem_file(path: str | Path) -> bool:
    """True when a TOML file has a top-level ``kind`` (vehicle files have none)."""
    try:
        return "kind" in read_toml(path)
    except ProblemError:
        return False


def load_problem(path: str | Path) -> Problem:
    """Read and validate a problem file and the vehicle it includes.

    Raises
    ------
    ProblemError
        With the file, the key, the value and what is allowed.
    """
    file = Path(path)
    t = Table(read_toml(file), file)
    kind = t.string("kind", choices=KINDS)
    name = t.string("name", file.stem)
    description = t.string("description", "")
    vref = t.string("vehicle")
    vpath = (file.parent / vref)
    if not vpath.is_file():
        raise t.error("vehicle", vref, "a vehicle file relative to the problem file is expected; "
                      "none is there")
    vehicle = load_vehicle(vpath)
    ctx = ProblemContext(file=file, kind=kind, vehicle=vehicle)
    spec = kind_module(kind).parse(t, ctx)
    t.done()
    return Problem(name=name, kind=kind, file=file, vehicle=vehicle, spec=spec,
                   description=description)
