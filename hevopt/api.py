"""One call from Python for what ``hevopt solve`` does from the shell."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from .problem import Problem, kind_module, load_problem

__all__ = ["solve"]


def solve(problem: str | Path | Problem, *, progress: bool = False) -> Any:
    """Solve a problem file (or a loaded :class:`Problem`) and return its result.

    Raises
    ------
    ProblemError
        For invalid input.
    NoSolutionError
        When the problem has no solution.
    """
    p = problem if isinstance(problem, Problem) else load_problem(problem)
    return kind_module(p.kind).solve(p, progress=progress)
