"""The feedback gain f of a strategy that names a gain-tuning problem (``tuning = "..."``).

The strategies (:mod:`hevopt.strategies`) take f as a number; loading and solving the problem
that gives it is the kinds' business, done here: :func:`load_tunings` when a kind parses (the
tuning problem validated in full, so its errors show before a long run) and
:func:`resolve_tunings` when it solves (each :class:`~hevopt.strategies.FeedbackOptions` that
names a tuning replaced by one holding f).

The solved f is memoised for the process, bounded and keyed on the content that feeds it: the
SHA-256 of the tuning file's bytes and of the vehicle it includes (its parsed parameters), so
an edited file is solved again whatever its modification time says.
"""

from __future__ import annotations

import dataclasses
import hashlib
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

from ..config import read_input_bytes
from ..errors import NoSolutionError
from ..strategies import FeedbackOptions

__all__ = ["TunedGainSource", "load_tunings", "resolve_tunings", "tuned_gain"]

TUNED_CACHE_SIZE = 16
"""Gain-tuning solutions kept per process (a comparison names one or two)."""


@dataclass(frozen=True)
class TunedGainSource:
    """A loaded gain-tuning problem, compared and hashed by its content only.

    Attributes
    ----------
    key
        SHA-256 (hex) of the tuning file's bytes and of its vehicle's parameters.
    problem
        The validated :class:`hevopt.problem.Problem`.
    """

    key: str
    problem: Any = field(compare=False, hash=False, repr=False)


def load_tuning(path: Path) -> TunedGainSource:
    """Load and validate the gain-tuning problem at ``path`` (with its vehicle).

    Raises
    ------
    ProblemError
        As :func:`hevopt.problem.load_problem`.
    """
    from ..problem import load_problem

    data = read_input_bytes(path)
    problem = load_problem(path)
    h = hashlib.sha256()
    h.update(hashlib.sha256(data).digest())
    h.update(problem.vehicle.digest().encode())
    return TunedGainSource(key=h.hexdigest(), problem=problem)


@lru_cache(maxsize=TUNED_CACHE_SIZE)
def _solved_gain(source: TunedGainSource) -> float:
    from ..problem import kind_module

    problem = source.problem
    result = kind_module(problem.kind).solve(problem)
    f = result.gains.controller.f if result.gains is not None else None
    if f is None:
        raise NoSolutionError(f"the gain-tuning problem {problem.file.name} gave no gain f")
    return float(f)


def tuned_gain(path: Path) -> float:
    """f (N m s/rad) of the gain-tuning problem at ``path``, solved once per content.

    Raises
    ------
    ProblemError
        When the problem or its vehicle is invalid.
    NoSolutionError
        When the gain-tuning problem has no solution or gives no f.
    """
    return _solved_gain(load_tuning(path))


def _problem_source(problem: Any) -> TunedGainSource:
    """A gain-tuning problem built in memory (the default gain's), keyed on its spec and its
    vehicle."""
    import json

    from ..results import to_jsonable

    h = hashlib.sha256()
    h.update(json.dumps(to_jsonable(problem.spec), sort_keys=True, default=str).encode())
    h.update(problem.vehicle.digest().encode())
    return TunedGainSource(key=h.hexdigest(), problem=problem)


def _each_feedback(options: Any) -> list[FeedbackOptions]:
    """The :class:`FeedbackOptions` in a strategy's options: itself, or a dataclass field."""
    if isinstance(options, FeedbackOptions):
        return [options]
    if dataclasses.is_dataclass(options) and not isinstance(options, type):
        return [v for f in dataclasses.fields(options)
                if isinstance(v := getattr(options, f.name), FeedbackOptions)]
    return []


def load_tunings(options: Mapping[str, Any]) -> None:
    """Validate in full every gain-tuning problem the strategies' options name.

    Raises
    ------
    ProblemError
        As :func:`hevopt.problem.load_problem`, for the first invalid one.
    """
    for opts in options.values():
        for fb in _each_feedback(opts):
            if fb.gain_f is None and fb.tuning is not None:
                load_tuning(fb.tuning)


def _resolved(options: Any) -> Any:
    if isinstance(options, FeedbackOptions):
        if options.gain_f is None and options.tuning is not None:
            return dataclasses.replace(options, gain_f=tuned_gain(options.tuning))
        if options.gain_f is None and options.problem is not None:  # the default gain
            return dataclasses.replace(options,
                                       gain_f=_solved_gain(_problem_source(options.problem)))
        return options
    if _each_feedback(options):
        return dataclasses.replace(options, **{
            f.name: _resolved(getattr(options, f.name)) for f in dataclasses.fields(options)
            if isinstance(getattr(options, f.name), FeedbackOptions)})
    return options


def resolve_tunings(options: Mapping[str, Any]) -> dict[str, Any]:
    """The strategies' options with every gain-tuning problem solved into its number f.

    Raises
    ------
    NoSolutionError
        When a gain-tuning problem has no solution.
    """
    return {name: _resolved(opts) for name, opts in options.items()}
