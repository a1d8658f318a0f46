"""Exceptions that the CLI maps to exit statuses.

``ProblemError`` (exit 2) is bad input: the message names the file, the key, the value and what
is allowed. ``NoSolutionError`` (exit 3) is a well-formed problem without a solution: infeasible
requirements or a failed solve, with what the solver reported.
"""

from __future__ import annotations

__all__ = ["Described", "HevoptError", "NoSolutionError", "ProblemError"]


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
        where = f"{_printable(self.file, 300, tail=True)}: " if self.file else ""
        what = f"key '{_printable(key, 120)}'" if key else "file"
        shown = _short(value)
        super().__init__(f"{where}{what}: got {shown}; {' '.join(str(allowed).split())}")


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


class Described(str):
    """Stands for a value too large or deep to show (``<integer of 5000 digits>``): shown as it
    is, without quotes."""


def _short(value: object, limit: int = 80) -> str:
    """``repr(value)`` cut to ``limit`` characters on one line; never fails, never slow.

    The value comes from an untrusted file: it may be an integer too long for ``repr``
    (Python's 4300-digit limit), a list of millions of items, or nested thousands deep. Only what
    is shown is rendered.
    """
    try:
        text = _brief(value, limit + 1, 4)
    except Exception:  # noqa: BLE001  (a message must come out whatever the value)
        text = f"<{type(value).__name__}>"
    text = " ".join(text.split())
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _brief(value: object, budget: int, depth: int) -> str:
    """A repr-like text of at most about ``budget`` characters, ``depth`` levels deep."""
    if isinstance(value, Described):
        return str(value)
    if isinstance(value, bool) or value is None or isinstance(value, float):
        return repr(value)
    if isinstance(value, int):
        bits = abs(value).bit_length()
        if bits <= 64:
            return repr(value)
        sign = "-" if value < 0 else ""
        if bits <= 14_000:  # within the int-to-str limit (4300 digits)
            try:
                return f"<integer {sign}{str(abs(value))[:6]}... of {len(str(abs(value)))} digits>"
            except ValueError:
                pass
        return f"<{'negative ' if sign else ''}integer of about {int(bits * 0.30103) + 1} digits>"
    if isinstance(value, str):
        return repr(value[:budget]) if len(value) > budget else repr(value)
    if isinstance(value, list | tuple | dict):
        if depth <= 0:
            return "[...]" if not isinstance(value, dict) else "{...}"
        dict_like = isinstance(value, dict)
        items = iter(value.items()) if isinstance(value, dict) else iter(value)
        parts: list[str] = []
        used = 2
        for item in items:
            if used >= budget:
                parts.append("...")
                break
            if dict_like:
                k, v = item  # type: ignore[misc]
                part = f"{_brief(k, budget - used, depth - 1)}: {_brief(v, budget - used, depth - 1)}"
            else:
                part = _brief(item, budget - used, depth - 1)
            parts.append(part)
            used += len(part) + 2
        inner = ", ".join(parts)
        if dict_like:
            return "{" + inner + "}"
        return ("(" + inner + ("," if len(parts) == 1 else "") + ")" if isinstance(value, tuple)
                else "[" + inner + "]")
    text = repr(value)
    return text[:budget]


def _printable(text: object, limit: int, tail: bool = False) -> str:
    """``text`` on one line: unprintable characters escaped, cut to ``limit`` characters (its
    end kept when ``tail``: a file's name is at the end of its path)."""
    s = str(text)
    if len(s) > limit:
        s = "..." + s[3 - limit:] if tail else s[: limit - 3] + "..."
    if not s.isprintable():
        s = "".join(c if c.isprintable() else repr(c)[1:-1] for c in s)
    return s
