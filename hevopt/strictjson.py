"""Reading untrusted JSON into plain data, with one-line errors.

:func:`read_json` reads a file through :func:`hevopt.config.read_input_text` (regular files
only, bounded size) and accepts only JSON whose meaning is unambiguous and whose numbers are
usable: no duplicate keys (``json`` would silently keep the last), no ``NaN``/``Infinity`` and
no number that overflows to infinity (``1e400``), no number of magnitude above
:data:`MAX_MAGNITUDE`, no integer of more than :data:`MAX_INT_DIGITS` digits (converting a huge
digit string costs time quadratic in its length) and no nesting deeper than :data:`MAX_DEPTH`.
Every error names the file and the JSON path of the value.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from .config import MAX_MAGNITUDE, read_input_text
from .errors import ProblemError

__all__ = ["MAX_DEPTH", "MAX_INT_DIGITS", "MAX_MAGNITUDE", "check_tree", "json_path", "read_json"]

MAX_DEPTH = 32
"""Deepest nesting of arrays and objects accepted (a gains file needs 4)."""

MAX_INT_DIGITS = 20
"""Longest integer literal converted (any longer one is over :data:`MAX_MAGNITUDE` anyway)."""


class _Raw(str):
    """A number literal kept as its text because it is unusable (too large, not finite)."""


class _Literal(str):
    """Shown without quotes in messages: the number as written in the file."""

    def __repr__(self) -> str:
        return str(self)


class _Duplicate(dict):
    """An object that had ``key`` more than once (the first repeated key)."""

    key: str = ""


def _parse_int(text: str) -> Any:
    return _Raw(text) if len(text) > MAX_INT_DIGITS else int(text)


def _parse_float(text: str) -> Any:
    v = float(text)
    return v if math.isfinite(v) and abs(v) <= MAX_MAGNITUDE else _Raw(text)


def _parse_constant(text: str) -> Any:
    return _Raw(text)  # NaN, Infinity, -Infinity


def _pairs(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out = dict(pairs)
    if len(out) == len(pairs):
        return out
    seen: set[str] = set()
    dup = _Duplicate(out)
    for k, _ in pairs:
        if k in seen:
            dup.key = k
            break
        seen.add(k)
    return dup


def json_path(parts: tuple[Any, ...] | list[Any]) -> str:
    """``("discrete", "x0", 0)`` -> ``"discrete.x0[0]"`` (``"<document>"`` when empty)."""
    out = ""
    for p in parts:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else str(p))
    return out or "<document>"


def check_tree(doc: Any, file: str | Path) -> None:
    """Check nesting depth, numbers and keys of parsed JSON (from :func:`read_json` or not).

    Raises
    ------
    ProblemError
        Naming the file, the JSON path, the value and what is allowed.
    """
    stack: list[tuple[Any, tuple[Any, ...]]] = [(doc, ())]
    while stack:
        v, path = stack.pop()
        if len(path) > MAX_DEPTH:
            raise ProblemError(file, json_path(path), "<nested value>",
                               f"JSON nested at most {MAX_DEPTH} deep")
        if isinstance(v, _Raw):
            raise ProblemError(file, json_path(path), _Literal(v),
                               f"a finite number of magnitude <= {MAX_MAGNITUDE:g}")
        if isinstance(v, _Duplicate):
            raise ProblemError(file, json_path((*path, v.key)), v[v.key],
                               "each key at most once in an object (a repeated key is ambiguous)")
        if isinstance(v, dict):
            stack.extend((x, (*path, str(k))) for k, x in v.items())
        elif isinstance(v, list | tuple):
            stack.extend((x, (*path, i)) for i, x in enumerate(v))
        elif isinstance(v, bool) or v is None or isinstance(v, str):
            continue
        elif isinstance(v, int | float):
            if not math.isfinite(v) or abs(v) > MAX_MAGNITUDE:
                raise ProblemError(file, json_path(path), v,
                                   f"a finite number of magnitude <= {MAX_MAGNITUDE:g}")


def read_json(path: str | Path) -> Any:
    """Read and parse a JSON input file, rejecting what :mod:`hevopt.strictjson` describes.

    Raises
    ------
    ProblemError
        For an unreadable or oversized file, invalid UTF-8 or JSON, or an unusable value,
        naming the file, the JSON path and the value.
    """
    p = Path(path)
    text = read_input_text(p, "JSON")
    try:
        doc = json.loads(text, object_pairs_hook=_pairs, parse_int=_parse_int,
                         parse_float=_parse_float, parse_constant=_parse_constant)
    except json.JSONDecodeError as exc:
        raise ProblemError(p, None, exc.msg, f"valid JSON is expected (line {exc.lineno})"
                           ) from None
    except RecursionError:
        raise ProblemError(p, None, "<deeply nested arrays or objects>",
                           f"JSON nested at most {MAX_DEPTH} deep") from None
    check_tree(doc, p)
    return doc
