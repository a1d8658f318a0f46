"""Exceptions that the CLI maps to exit statuses.

``ProblemError`` (exit 2) is bad input: the message names the file, the key, the value and what
is allowed. ``NoSolutionError`` (exit 3) is a well-formed problem without a solution: infeasible
requirements or a failed solve, with what the solver reported.
"""

from __future__ import annotations

__all__ = ["HevoptError", "NoSolutionError", "ProblemError"]


class HevoptError(Exception):
    """Base class of hevopt's own errors."""

    exit_status = 1


class ProblemError(HevoptError, ValueError):
    """Invalid problem or parameter file (CLI exit status 2)."""

    exit_status = 2

    def __init__(self, file: object, key: str | None, value: object, allowed: str) -> None:
        self.file = str(file)
        self.key = key
        self.value = value
        self.allowed = allowed
        where = f"{self.file}: " if self.file else ""
        what = f"key '{key}'" if key else "file"
        shown = _short(value)
        super().__init__(f"{where}{what}: got {shown}; {allowed}")


class NoSolutionError(HevoptError):
    """A valid problem that has no solution (CLI exit status 3).

    Parameters
    ----------
    message
        What cannot be met and the best that can be reached.
    solver_status
        The solver's own word for the outcome, when a solver ran.
    """

    exit_status = 3

    def __init__(self, message: str, solver_status: str | None = None) -> None:
        self.solver_status = solver_status
        text = message if solver_status is None else f"{message} (solver status: {solver_status})"
        super().__init__(text)


def _short(value: object, limit: int = 80) -> str:
    text = repr(value)
    text = " ".join(text.split())
    return text if len(text) <= limit else text[: limit - 3] + "..."
