"""One call from Python for what ``hevopt solve`` does from the shell."""

from __future__ import annotations

from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, TypeAlias

from .params import VehicleParams, load_vehicle
from .problem import Problem, kind_module, load_problem

if TYPE_CHECKING:  # the kinds import numpy and CasADi: not at start-up
    from .kinds.analysis import AnalysisResult
    from .kinds.event import EventResult
    from .kinds.ocp import OCPResult
    from .kinds.tuning import TuningResult

    Result: TypeAlias = AnalysisResult | TuningResult | EventResult | OCPResult
    """What :func:`solve` returns: the result of the problem's kind (``compare`` gives an
    :class:`EventResult`)."""

__all__ = ["RESULT_TYPES", "read_result", "reference_vehicle", "solve"]

RESULT_TYPES: dict[str, tuple[str, str]] = {
    "analysis": ("hevopt.kinds.analysis", "AnalysisResult"),
    "gain-tuning": ("hevopt.kinds.tuning", "TuningResult"),
    "event": ("hevopt.kinds.event", "EventResult"),
    "compare": ("hevopt.kinds.event", "EventResult"),
    "torque-ocp": ("hevopt.kinds.ocp", "OCPResult"),
    "study": ("hevopt.kinds.study", "StudyResult"),
    "observer-design": ("hevopt.kinds.observer", "ObserverDesignResult"),
}
"""The result class of each kind: ``kind -> (module, class name)``."""

ENVELOPE = ("outputs",)
"""Keys ``result.json`` has beside the result itself: the output set's manifest (each other
file's SHA-256, :class:`hevopt.outputs.OutputSet`)."""

REFERENCE_VEHICLE = "reference-vehicle.toml"
"""The reference vehicle shipped as package data (``hevopt/data/``): a copy of the catalogue's
``problems/reference-vehicle.toml``, which an installed package does not have."""


def solve(problem: str | Path | Problem, *, progress: bool = False) -> Result:
    """Solve a problem file (or a loaded :class:`Problem`) and return its result.

    The result's type is the kind's (:class:`~hevopt.kinds.analysis.AnalysisResult`,
    :class:`~hevopt.kinds.tuning.TuningResult`, :class:`~hevopt.kinds.event.EventResult`,
    :class:`~hevopt.kinds.ocp.OCPResult`); the kind is known only once the problem is read,
    so a type checker sees their union: narrow it with ``isinstance`` (all four are exported
    from :mod:`hevopt`).

    Raises
    ------
    ProblemError
        For invalid input.
    NoSolutionError
        When the problem has no solution.
    """
    p = problem if isinstance(problem, Problem) else load_problem(problem)
    result: Result = kind_module(p.kind).solve(p, progress=progress)
    return result


def read_result(path: str | Path) -> Result:
    """Read a ``result.json`` back into its kind's typed result (:mod:`hevopt.records`).

    The attachments (time series, figure data, the live problem) are not in the file and read
    back as ``None``; the output set's manifest (``outputs``) is dropped.

    Raises
    ------
    ProblemError
        When the file is not a result of a known kind, or its content does not have the
        kind's shape (the message names the first key that differs).
    """
    import importlib

    from .errors import ProblemError
    from .strictjson import read_json

    data = read_json(path)
    kind = data.get("kind") if isinstance(data, dict) else None
    if kind not in RESULT_TYPES:
        raise ProblemError(path, "kind", kind, "a result.json of one of: "
                           + ", ".join(sorted(RESULT_TYPES)))
    module, name = RESULT_TYPES[kind]
    cls = getattr(importlib.import_module(module), name)
    try:
        result: Result = cls.from_json({k: v for k, v in data.items() if k not in ENVELOPE})
    except ValueError as exc:
        raise ProblemError(path, None, "<result>", str(exc)) from None
    return result


def reference_vehicle() -> VehicleParams:
    """The catalogue's reference vehicle (``problems/reference-vehicle.toml``, each number with
    its source), read from the copy shipped in the package."""
    with resources.as_file(resources.files("hevopt.data") / REFERENCE_VEHICLE) as path:
        return load_vehicle(path)
