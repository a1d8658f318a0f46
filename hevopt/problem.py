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
import os
import stat
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, Any

from .config import (
    MissingKeyError,
    Table,
    _check_nesting,
    check_path,
    parse_with_suggestions,
    read_toml,
    recording_reads,
)
from .errors import ProblemError
from .params import VEHICLE_TABLES, VehicleParams, load_vehicle, parse_vehicle

if TYPE_CHECKING:
    from .records import ProblemRecord

__all__ = ["KIND_STRATEGIES", "KINDS", "Problem", "ProblemContext", "is_problem_file",
           "kind_module", "load_problem", "problem_from_dict", "validate_input"]

KINDS: dict[str, str] = {
    "analysis": "hevopt.kinds.analysis",
    "gain-tuning": "hevopt.kinds.tuning",
    "event": "hevopt.kinds.event",
    "compare": "hevopt.kinds.event",
    "torque-ocp": "hevopt.kinds.ocp",
    "study": "hevopt.kinds.study",
    "observer-design": "hevopt.kinds.observer",
}
"""kind -> module implementing ``parse``, ``solve``, ``write_outputs``, ``summary``."""

KIND_STRATEGIES: dict[str, str] = {
    "ocp": "torque-ocp",
    "ocp_feedback": "torque-ocp",
    "ocp_observer_feedback": "torque-ocp",
    "compensation_observer": "observer-design",
    "compensation_observer_feedback": "observer-design",
    "lmi_feedback": "observer-design",
}
"""Event strategies a kind provides: strategy name -> the kind (:data:`KINDS`) whose module has
them in ``EVENT_STRATEGIES`` (:func:`hevopt.strategies.strategy_kind` imports it when a
problem first names the strategy)."""


@dataclass(frozen=True)
class ProblemContext:
    """What a kind's parser may need besides its tables.

    ``file`` names the problem in messages; included files are looked for in ``include_dir``
    (a problem from a dict: :func:`problem_from_dict`'s ``base_dir``, ``None`` when none was
    given), else beside ``file``.
    """

    file: Path
    kind: str
    vehicle: VehicleParams
    include_dir: Path | None = None
    from_dict: bool = False

    @property
    def base_dir(self) -> Path:
        return self.include_dir if self.include_dir is not None else self.file.parent

    def resolve(self, t: Table, key: str, value: str) -> Path:
        """A path given in the file, relative to the file; it must be a regular file."""
        _check_relative(t, key, value, self.from_dict and self.include_dir is None)
        p = _include(t, key, value, self.base_dir,
                     "no such file (looked for it in base_dir)" if self.from_dict
                     else "no such file (looked for it beside the problem file)")
        return p.resolve()


def _check_relative(t: Table, key: str, value: str, no_base: bool) -> None:
    """A relative include of a problem from a dict needs a ``base_dir`` to be relative to."""
    if no_base and isinstance(value, str) and value and "\0" not in value \
            and not Path(value).is_absolute():
        raise t.error(key, value, "an absolute path is expected, or pass base_dir= to "
                                  "problem_from_dict for paths relative to it")


def _include(t: Table, key: str, value: str, base: Path, absent: str) -> Path:
    """``base / value`` for the included file named at ``key``, which must exist and be a
    regular file; ``absent`` says what is allowed when it does not exist. (The reader checks
    the type again on the open file: this check gives the message the including key.)"""
    check_path(t.file, t.key(key), value)
    p = base / value
    try:
        info = p.stat()
    except OSError:
        raise t.error(key, value, absent) from None
    if not stat.S_ISREG(info.st_mode):
        raise t.error(key, value, "a regular file is expected (not a folder, device, FIFO or "
                                  "socket)")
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

    def record(self) -> ProblemRecord:
        """The problem as a result states it (:class:`hevopt.records.ProblemRecord`)."""
        from .records import ProblemRecord

        return ProblemRecord(**self.to_dict())


def kind_module(kind: str) -> ModuleType:
    return importlib.import_module(KINDS[kind])


def is_problem_file(path: str | Path) -> bool:
    """True when a TOML file has a top-level ``kind`` (vehicle files have none)."""
    try:
        return "kind" in read_toml(path)
    except ProblemError:
        return False


def load_problem(path: str | Path) -> Problem:
    """Read and validate a problem file and the files it includes (the vehicle; the tuning
    problems and gains files its kind names, each validated in full).

    Raises
    ------
    ProblemError
        With the file, the key, the value and what is allowed.
    """
    file = Path(path)
    return parse_with_suggestions(read_toml(file), lambda data: _parse_problem(data, file))


def problem_from_dict(data: dict[str, Any], *, vehicle: VehicleParams | dict[str, Any] | str | Path
                      | None = None, base_dir: str | Path | None = None,
                      name: str | None = None) -> Problem:
    """A problem from a dict laid out as a problem file, validated as :func:`load_problem` does.

    Parameters
    ----------
    data
        The problem file's tables (``kind`` and the kind's keys), as ``tomllib`` would give them.
    vehicle
        The vehicle, when ``data`` has no ``vehicle`` key: :class:`VehicleParams`, a dict laid
        out as a vehicle file (validated by :func:`hevopt.params.parse_vehicle`) or the path
        of a vehicle file (as :func:`hevopt.load_vehicle` opens it). Not both.
    base_dir
        The folder the dict's relative includes (``vehicle``, ``tuning``, ``gains``) are
        relative to; without it, a relative include is an error.
    name
        Names the dict in error messages (default ``"<dict>"``) and is the problem's ``name``
        when ``data`` has none (default: the kind).

    Raises
    ------
    ProblemError
        One line, as for a file, naming ``name`` (or ``"<dict>"``) as the file.
    """
    label = Path(name if name is not None else "<dict>")
    inc = Path(base_dir) if base_dir is not None else None
    if isinstance(data, dict):
        _check_nesting(data, label)
    return parse_with_suggestions(data, lambda d: _parse_problem(
        d, label, vehicle=vehicle, include_dir=inc, from_dict=True, default_name=name))


def _dict_vehicle(t: Table, given: VehicleParams | dict[str, Any] | str | Path,
                  label: Path) -> VehicleParams:
    if t.has("vehicle"):
        raise t.error("vehicle", t.raw("vehicle"), "give the vehicle in the dict or as "
                                                   "vehicle=, not both")
    if isinstance(given, VehicleParams):
        return given
    if isinstance(given, dict):
        return parse_vehicle(given, f"{label}:vehicle")
    if isinstance(given, str | Path):
        return load_vehicle(given)
    raise ProblemError(label, "vehicle", given, "VehicleParams, a dict laid out as a vehicle "
                                                "file or a vehicle file's path is expected")


def validate_input(path: str | Path) -> str:
    """Validate a problem file with all it includes, or a vehicle file: ``hevopt validate``.

    Returns
    -------
    str
        The line to print: what the file is and the files checked with it.

    Raises
    ------
    ProblemError
        As :func:`load_problem`, or for a TOML file that is neither a problem nor a vehicle.
    """
    file = Path(path)
    with recording_reads() as files:
        data = read_toml(file)
        if "kind" not in data and any(k in data for k in VEHICLE_TABLES):
            vehicle = parse_vehicle(data, file)
            line = f"{file}: valid vehicle file '{vehicle.name}'"
        else:
            try:
                problem = parse_with_suggestions(data, lambda d: _parse_problem(d, file))
            except MissingKeyError as exc:
                if exc.name != "kind" or exc.table.prefix:
                    raise
                raise ProblemError(file, "kind", "<missing>",
                                   "a problem file has a top-level kind (" + ", ".join(KINDS)
                                   + "); a vehicle file has tables " + ", ".join(
                                       f"[{k}]" for k in VEHICLE_TABLES)) from None
            line = f"{file}: valid {problem.kind} problem '{problem.name}'"
    included = [_shown(f, file.parent) for f in files if f != file]
    return line + (f" (checked with {', '.join(dict.fromkeys(included))})" if included else "")


def _shown(p: Path, base: Path) -> str:
    try:
        return os.path.relpath(p, base)
    except ValueError:  # another drive
        return str(p)


def _parse_problem(data: dict[str, Any], file: Path, *,
                   vehicle: VehicleParams | dict[str, Any] | str | Path | None = None,
                   include_dir: Path | None = None, from_dict: bool = False,
                   default_name: str | None = None) -> Problem:
    t = Table(data, file)
    kind = t.string("kind", choices=KINDS)
    t.kind = kind  # from here on, a getter without a default takes the declared one
    name = t.string("name", (default_name or kind) if from_dict else file.stem)
    from .outputs import output_slug

    output_slug(name, file)  # it names results/<slug>/: a name that cannot is bad input
    description = t.string("description", "")
    if vehicle is not None:
        params = _dict_vehicle(t, vehicle, file)
    else:
        vref = t.path("vehicle")
        _check_relative(t, "vehicle", vref, from_dict and include_dir is None)
        vpath = _include(t, "vehicle", vref, file.parent if include_dir is None else include_dir,
                         "a vehicle file relative to base_dir is expected; none is there"
                         if from_dict else "a vehicle file relative to the problem file is "
                         "expected; none is there")
        params = load_vehicle(vpath)
    ctx = ProblemContext(file=file, kind=kind, vehicle=params, include_dir=include_dir,
                         from_dict=from_dict)
    spec = kind_module(kind).parse(t, ctx)
    t.done()
    return Problem(name=name, kind=kind, file=file, vehicle=params, spec=spec,
                   description=description)
