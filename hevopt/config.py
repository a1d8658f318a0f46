"""Reading TOML tables into validated values, with one-line errors.

A :class:`Table` wraps one TOML table and the file it came from. Every getter checks the type
and range of one key and raises :class:`~hevopt.errors.ProblemError` naming the file, the dotted
key, the value and what is allowed. :meth:`Table.done` rejects keys nobody asked for.
"""

from __future__ import annotations

import math
import os
import stat
import tomllib
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from .errors import ProblemError

__all__ = ["MAX_INPUT_BYTES", "Table", "read_input_bytes", "read_toml"]

_MISSING = object()
MAX_MAGNITUDE = 1e12
"""Largest magnitude accepted for any number in a problem or vehicle file."""


MAX_INPUT_BYTES = 10_000_000
"""Largest input file hevopt reads (problem, vehicle, tuning and gains files), bytes."""


def read_input_bytes(path: str | Path, *, limit: int = MAX_INPUT_BYTES) -> bytes:
    """The bytes of an input file that is a regular file of at most ``limit`` bytes.

    Every file hevopt reads is untrusted: a FIFO would block, ``/dev/zero`` would never end and
    a huge file would fill memory. The file is opened without blocking and checked on the open
    descriptor (no race between the check and the read), and at most ``limit + 1`` bytes are read.

    Raises
    ------
    ProblemError
        Naming the file, for a missing or unreadable file, one that is not a regular file, or
        one over the limit.
    """
    p = Path(path)
    try:
        fd = os.open(p, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0))
    except (OSError, ValueError) as exc:
        why = getattr(exc, "strerror", None) or str(exc)
        raise ProblemError(p, None, str(p), f"cannot read the file ({why})") from None
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            raise ProblemError(p, None, str(p), "a regular file is expected (not a folder, "
                                                "device, FIFO or socket)")
        if info.st_size > limit:
            raise ProblemError(p, None, f"{info.st_size} bytes",
                               f"an input file of at most {limit} bytes is expected")
        chunks, size = [], 0
        while size <= limit:
            chunk = os.read(fd, min(1 << 20, limit + 1 - size))
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
    except OSError as exc:
        raise ProblemError(p, None, str(p), f"cannot read the file ({exc.strerror})") from None
    finally:
        os.close(fd)
    if size > limit:
        raise ProblemError(p, None, f"more than {limit} bytes",
                           f"an input file of at most {limit} bytes is expected")
    return b"".join(chunks)


def read_toml(path: str | Path) -> dict[str, Any]:
    """Read a TOML file; unreadable or malformed files are a :class:`ProblemError`."""
    p = Path(path)
    raw = read_input_bytes(p)
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise ProblemError(p, None, "<bytes>", "a UTF-8 TOML file is expected") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ProblemError(p, None, str(exc), "valid TOML is expected") from None


class Table:
    """One TOML table under validation.

    Parameters
    ----------
    data
        The parsed table.
    file
        The file it came from (for messages).
    prefix
        The dotted key of this table inside the file ("" at top level).
    """

    def __init__(self, data: Any, file: str | Path, prefix: str = "") -> None:
        self.file = Path(file)
        self.prefix = prefix
        if not isinstance(data, dict):
            raise ProblemError(self.file, prefix or None, data, "a table is expected")
        self.data: dict[str, Any] = data
        self._seen: set[str] = set()

    def key(self, name: str) -> str:
        return f"{self.prefix}.{name}" if self.prefix else name

    def error(self, name: str, value: Any, allowed: str) -> ProblemError:
        return ProblemError(self.file, self.key(name), value, allowed)

    def has(self, name: str) -> bool:
        return name in self.data

    def raw(self, name: str, default: Any = _MISSING) -> Any:
        self._seen.add(name)
        if name not in self.data:
            if default is _MISSING:
                raise ProblemError(self.file, self.key(name), "<missing>", "this key is required")
            return default
        return self.data[name]

    def number(
        self,
        name: str,
        default: Any = _MISSING,
        *,
        positive: bool = False,
        nonnegative: bool = False,
        lo: float | None = None,
        hi: float | None = None,
        nonzero: bool = False,
    ) -> float:
        """A finite real number (int or float, not bool), with optional bounds."""
        v = self.raw(name, default)
        if v is default and default is not _MISSING:
            return v
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise self.error(name, v, "a number is expected")
        v = float(v)
        if not math.isfinite(v):
            raise self.error(name, v, "a finite number is expected")
        if abs(v) > MAX_MAGNITUDE:
            # No physical parameter here comes near; beyond this, products overflow.
            raise self.error(name, v, f"a number of magnitude <= {MAX_MAGNITUDE:g} is expected")
        if positive and v <= 0:
            raise self.error(name, v, "a positive number is expected")
        if nonnegative and v < 0:
            raise self.error(name, v, "a number >= 0 is expected")
        if nonzero and v == 0:
            raise self.error(name, v, "a non-zero number is expected")
        if lo is not None and v < lo:
            raise self.error(name, v, f"a number >= {lo:g} is expected")
        if hi is not None and v > hi:
            raise self.error(name, v, f"a number <= {hi:g} is expected")
        return v

    def integer(
        self, name: str, default: Any = _MISSING, *, lo: int | None = None, hi: int | None = None
    ) -> int:
        v = self.raw(name, default)
        if v is default and default is not _MISSING:
            return v
        if isinstance(v, bool) or not isinstance(v, int):
            raise self.error(name, v, "an integer is expected")
        if lo is not None and v < lo:
            raise self.error(name, v, f"an integer >= {lo} is expected")
        if hi is not None and v > hi:
            raise self.error(name, v, f"an integer <= {hi} is expected")
        return v

    def string(self, name: str, default: Any = _MISSING, *, choices: Iterable[str] | None = None) -> str:
        v = self.raw(name, default)
        if v is default and default is not _MISSING:
            return v
        if not isinstance(v, str):
            raise self.error(name, v, "a string is expected")
        if choices is not None:
            options = list(choices)
            if v not in options:
                raise self.error(name, v, "allowed: " + ", ".join(repr(c) for c in options))
        return v

    def boolean(self, name: str, default: Any = _MISSING) -> bool:
        v = self.raw(name, default)
        if v is default and default is not _MISSING:
            return v
        if not isinstance(v, bool):
            raise self.error(name, v, "true or false is expected")
        return v

    def numbers(
        self, name: str, default: Any = _MISSING, *, length: int | None = None, min_length: int = 0,
        positive: bool = False,
    ) -> tuple[float, ...]:
        """A list of finite numbers."""
        v = self.raw(name, default)
        if v is default and default is not _MISSING:
            return v
        if not isinstance(v, list):
            raise self.error(name, v, "a list of numbers is expected")
        out = []
        for item in v:
            if isinstance(item, bool) or not isinstance(item, int | float) or not math.isfinite(item):
                raise self.error(name, v, "a list of finite numbers is expected")
            if positive and item <= 0:
                raise self.error(name, v, "a list of positive numbers is expected")
            out.append(float(item))
        if length is not None and len(out) != length:
            raise self.error(name, v, f"a list of {length} numbers is expected")
        if len(out) < min_length:
            raise self.error(name, v, f"a list of at least {min_length} numbers is expected")
        return tuple(out)

    def strings(self, name: str, default: Any = _MISSING, *, choices: Iterable[str] | None = None
                ) -> tuple[str, ...]:
        v = self.raw(name, default)
        if v is default and default is not _MISSING:
            return v
        if not isinstance(v, list) or not all(isinstance(s, str) for s in v):
            raise self.error(name, v, "a list of strings is expected")
        if choices is not None:
            options = list(choices)
            bad = [s for s in v if s not in options]
            if bad:
                raise self.error(name, v, "allowed items: " + ", ".join(repr(c) for c in options))
        return tuple(v)

    def table(self, name: str, default: Any = _MISSING) -> Table | None:
        """A sub-table; ``None`` when absent and ``default=None``."""
        v = self.raw(name, default)
        if v is default and default is not _MISSING:
            return v
        return Table(v, self.file, self.key(name))

    def tables(self, name: str) -> list[Table]:
        """An array of tables (``[[name]]``); empty when absent."""
        v = self.raw(name, [])
        if not isinstance(v, list) or not all(isinstance(t, dict) for t in v):
            raise self.error(name, v, "an array of tables is expected")
        return [Table(t, self.file, f"{self.key(name)}[{i}]") for i, t in enumerate(v)]

    def done(self) -> None:
        """Reject every key that no getter asked for."""
        unknown = [k for k in self.data if k not in self._seen]
        if unknown:
            known = sorted(self._seen)
            allowed = "known keys: " + (", ".join(known) if known else "none")
            raise ProblemError(self.file, self.key(unknown[0]), self.data[unknown[0]],
                               f"unknown key; {allowed}")
