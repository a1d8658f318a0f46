"""Reading TOML tables into validated values, with one-line errors.

A :class:`Table` wraps one TOML table and the file it came from. Every getter checks the type
and range of one key and raises :class:`~hevopt.errors.ProblemError` naming the file, the dotted
key, the value and what is allowed. :meth:`Table.done` rejects keys nobody asked for, with a
suggestion; :func:`parse_with_suggestions` reports a misspelt required key that way too.

The limits on untrusted input live here, where values are parsed: file size and type
(:func:`read_input_bytes`), integer length and nesting depth (:func:`read_toml`), magnitude of
numbers, length of strings and lists, paths of included files (the getters).
"""

from __future__ import annotations

import contextlib
import contextvars
import copy
import difflib
import math
import os
import re
import stat
import sys
import tomllib
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any, NamedTuple, TypeVar

from .errors import Described, ProblemError

__all__ = ["GUARDED", "MAX_INPUT_BYTES", "MAX_LIST_LENGTH", "MAX_MAGNITUDE", "MAX_NESTING",
           "MAX_STRING_CHARS", "REQUIRED", "GetterCall", "MissingKeyError", "Table",
           "UnknownKeyError", "parse_with_suggestions", "read_input_bytes", "read_input_text",
           "read_toml", "recording_getters", "recording_reads"]

_MISSING = object()
_T = TypeVar("_T")

MAX_MAGNITUDE = 1e12
"""Largest magnitude accepted for any number (integer or real) in a problem or vehicle file."""

MAX_LIST_LENGTH = 1000
"""Most items in any list of a problem or vehicle file (an analysis ``[feedback] sweep`` holds
at most 1000 gains; robustness scales, strategies, ``[[locus]]`` tables alike)."""

MAX_STRING_CHARS = 10_000
"""Longest string value (characters); descriptions are the longest, a few hundred today."""

MAX_NESTING = 20
"""Deepest nesting of tables and arrays in an input file (the files here nest 3 deep)."""

MAX_PATH_BYTES = 4096
MAX_PATH_PART_BYTES = 255
"""Longest path of an included file and longest name in it (Linux PATH_MAX, NAME_MAX)."""

_READS: contextvars.ContextVar[list[Path] | None] = contextvars.ContextVar("_READS", default=None)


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
    reads = _READS.get()
    if reads is not None:
        reads.append(p)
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


def read_input_text(path: str | Path, format_name: str) -> str:
    """:func:`read_input_bytes` decoded as UTF-8 (``format_name``, e.g. "TOML", for the message)."""
    raw = read_input_bytes(path)
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError:
        raise ProblemError(Path(path), None, "<bytes>",
                           f"a UTF-8 {format_name} file is expected") from None


@contextlib.contextmanager
def _collecting(var: contextvars.ContextVar[list[Any] | None]) -> Iterator[list[Any]]:
    """Within the block, ``var`` holds a list the code it records appends to."""
    items: list[Any] = []
    token = var.set(items)
    try:
        yield items
    finally:
        var.reset(token)


@contextlib.contextmanager
def recording_reads() -> Iterator[list[Path]]:
    """Within the block, every file passed to :func:`read_input_bytes`, in order, once each."""
    with _collecting(_READS) as files:
        try:
            yield files
        finally:
            files[:] = list(dict.fromkeys(files))


def read_toml(path: str | Path) -> dict[str, Any]:
    """Read a TOML file; unreadable or malformed files are a :class:`ProblemError`.

    Beyond TOML's syntax: integers over Python's int-to-str digit limit (4300 digits), tables
    and arrays nested over :data:`MAX_NESTING` deep, are errors naming the key where known.
    """
    p = Path(path)
    text = read_input_text(p, "TOML")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ProblemError(p, None, str(exc), "valid TOML is expected") from None
    except RecursionError:  # tomllib recurses into nested arrays and inline tables
        raise ProblemError(p, None, Described("<arrays or tables nested too deep to read>"),
                           f"arrays and tables nested at most {MAX_NESTING} deep are expected"
                           ) from None
    except ValueError as exc:  # int(): over sys.get_int_max_str_digits() digits
        raise _huge_integer_error(p, text, exc) from None
    _check_nesting(data, p)
    return data


def _huge_integer_error(file: Path, text: str, exc: ValueError) -> ProblemError:
    """Where the file has an integer too long for ``int()``: its key, line and length."""
    limit = sys.get_int_max_str_digits()
    # maximal runs of digits (linear; a pattern with a repeat count backtracks on every run)
    runs = (m for m in re.finditer(r"[0-9][0-9_]*", text) if m.end() - m.start() > limit)
    m = next(runs, None) if limit else None
    if m is None:
        return ProblemError(file, None, str(exc), "valid TOML is expected")
    digits = len(m.group().replace("_", ""))
    line_no = text.count("\n", 0, m.start()) + 1
    line_start = text.rfind("\n", 0, m.start()) + 1
    head = text[line_start:m.start()]
    key = head.split("=", 1)[0].strip() if "=" in head else None
    if key is not None:
        # the last table header above it, for a dotted key like the getters'
        headers = re.findall(r"^[ \t]*\[\[?[ \t]*([^\]\n]+?)[ \t]*\]", text[:line_start], re.M)
        if headers:
            key = f"{headers[-1]}.{key}"
    return ProblemError(file, key, Described(f"<integer of {digits} digits>"),
                        f"a number of magnitude <= {MAX_MAGNITUDE:g} is expected (line {line_no})")


def _check_nesting(data: dict[str, Any], file: Path) -> None:
    """Reject tables and arrays nested deeper than :data:`MAX_NESTING` (walked without recursion,
    so that a dotted key thousands of parts long is an error here, not a RecursionError later)."""
    stack: list[tuple[Any, int, tuple[str | int, ...]]] = [(data, 0, ())]
    while stack:
        value, depth, path = stack.pop()
        if depth > MAX_NESTING:
            key = "".join(f"[{k}]" if isinstance(k, int) else (f".{k}" if i else k)
                          for i, k in enumerate(path[:8])) + ("..." if len(path) > 8 else "")
            raise ProblemError(file, key or None, Described("<nested deeper>"),
                               f"arrays and tables nested at most {MAX_NESTING} deep are expected")
        if isinstance(value, dict):
            stack.extend((v, depth + 1, (*path, k)) for k, v in value.items())
        elif isinstance(value, list):
            stack.extend((v, depth + 1, (*path, i)) for i, v in enumerate(value))


def check_path(file: str | Path, key: str, value: str) -> str:
    """``value`` as the path of an included file: non-empty, without NUL, within the system's
    limits on path and name length. Raises :class:`ProblemError` naming ``file`` and ``key``."""
    if not value:
        raise ProblemError(file, key, value, "a file path is expected")
    if "\0" in value:
        raise ProblemError(file, key, value, "a file path without NUL characters is expected")
    try:
        encoded = os.fsencode(value)
    except UnicodeError:
        raise ProblemError(file, key, value, "a file path the file system can encode is expected"
                           ) from None
    if len(encoded) > MAX_PATH_BYTES or any(len(part) > MAX_PATH_PART_BYTES
                                            for part in encoded.split(b"/")):
        raise ProblemError(file, key, value,
                           f"too long: a file path of at most {MAX_PATH_BYTES} bytes, each name "
                           f"in it at most {MAX_PATH_PART_BYTES} bytes, is expected")
    return value


class MissingKeyError(ProblemError):
    """A required key is absent."""

    def __init__(self, table: Table, name: str, allowed: str) -> None:
        super().__init__(table.file, table.key(name), "<missing>", allowed)
        self.table = table
        self.name = name


class UnknownKeyError(ProblemError):
    """:meth:`Table.done` found keys no getter asked for (``unknown``, in file order)."""

    def __init__(self, table: Table, name: str, unknown: list[str], allowed: str) -> None:
        super().__init__(table.file, table.key(name), table.data[name], allowed)
        self.table = table
        self.unknown = unknown


_TABLES: contextvars.ContextVar[list[Table] | None] = contextvars.ContextVar("_TABLES",
                                                                             default=None)

_GETTERS: contextvars.ContextVar[list[GetterCall] | None] = contextvars.ContextVar(
    "_GETTERS", default=None)


class GetterCall(NamedTuple):
    """One getter call recorded by :func:`recording_getters`: ``table`` is the dotted prefix
    with array indices as ``[]`` (``"locus[]"``), ``default`` the call's (:data:`REQUIRED` when
    none), ``bounds`` the keyword limits it applied (``positive``, ``lo``, ``choices``, ...)."""

    file: Path
    table: str
    name: str
    getter: str
    default: Any
    bounds: dict[str, Any]


REQUIRED: Any = _MISSING
"""The ``default`` of a recorded getter call that gave none (the key is required)."""

GUARDED: Any = object()
"""The ``default`` of a recorded getter call that gave none after :meth:`Table.has` found the
key (``if t.has(k): t.number(k)``: the key is optional, its default is the parser's)."""


@contextlib.contextmanager
def recording_getters() -> Iterator[list[GetterCall]]:
    """Within the block, every getter call of every :class:`Table` (for the key reference's
    check that each key a parser reads is declared with its type, default and bounds)."""
    with _collecting(_GETTERS) as calls:
        yield calls


_INDEX = re.compile(r"\[\d+\]")


def parse_with_suggestions(data: dict[str, Any], parse: Callable[[dict[str, Any]], _T]) -> _T:
    """``parse(data)``, where a misspelt key is reported as unknown, with a suggestion, first.

    A getter asking for an absent key cannot tell whether a close key not asked for yet is a
    misspelling (``max_overshot`` for ``max_overshoot``) or a key of its own asked later
    (``J_S2`` beside a missing ``J_S1``); and an optional key misspelt gives its default, which
    may fail a later check before :meth:`Table.done` reports the misspelling. So when the parse
    fails and a table holds a key close to one asked for but absent, the parse is run again on
    a copy where the absent key has the close key's value. When :meth:`Table.done` of that run
    finds the close key unknown, that is the error reported, with "did you mean"; otherwise the
    first error is. The copy's result is never returned.
    """
    try:
        return _parse_recording(data, parse)[0]
    except _Failed as failed:
        first, tables = failed.error, failed.tables
    if not any(_close_pairs(t) for t in tables):
        raise first
    memo: dict[int, Any] = {}
    trial = copy.deepcopy(data, memo)
    copies = {id(d): d for d in _dicts(trial)}
    patched: list[tuple[dict[str, Any], str, list[str]]] = []
    for _ in range(8):  # follow a few misspellings
        fresh = False
        for t in tables:
            d = memo.get(id(t.data)) if not patched else t.data
            if not isinstance(d, dict) or id(d) not in copies:
                continue  # a table of another file (an include parsed on its own)
            for name, close in _close_pairs(t):
                if name not in d:
                    d[name] = d[close[0]]
                    patched.append((d, name, close))
                    fresh = True
        if not fresh:
            break
        try:
            _parse_recording(trial, parse)
        except _Failed as failed:
            unknown = failed.error
            if isinstance(unknown, UnknownKeyError):
                for d, name, close in patched:
                    typo = next((c for c in close if c in unknown.unknown), None)
                    if unknown.table.data is d and typo is not None:
                        raise unknown.table.unknown_error(typo, suggest=name) from None
            tables = failed.tables
            continue
        break
    raise first


def _close_pairs(t: Table) -> list[tuple[str, list[str]]]:
    """``(absent key, close keys not asked for)`` of a table, for each key looked for in vain."""
    unseen = [k for k in t.data if k not in t._seen and isinstance(k, str)]
    if not unseen:
        return []
    best: dict[str, tuple[float, str]] = {}  # close key -> the absent key it is closest to
    for name in dict.fromkeys(t._absent):
        for c in difflib.get_close_matches(name, unseen, n=3):
            score = difflib.SequenceMatcher(None, name, c).ratio()
            if c not in best or score > best[c][0]:
                best[c] = (score, name)
    pairs: dict[str, list[str]] = {}
    for c, (_, name) in best.items():
        pairs.setdefault(name, []).append(c)
    return list(pairs.items())


class _Failed(Exception):
    def __init__(self, error: ProblemError, tables: list[Table]) -> None:
        self.error, self.tables = error, tables


def _parse_recording(data: dict[str, Any], parse: Callable[[dict[str, Any]], _T]
                     ) -> tuple[_T, list[Table]]:
    """``parse(data)`` and the tables it made; a :class:`ProblemError` comes as :class:`_Failed`."""
    with _collecting(_TABLES) as tables:
        try:
            return parse(data), tables
        except ProblemError as exc:
            raise _Failed(exc, tables) from None


def _dicts(root: Any) -> Iterator[dict[str, Any]]:
    """Every table inside ``root``, itself included (without recursion)."""
    stack = [root]
    while stack:
        v = stack.pop()
        if isinstance(v, dict):
            yield v
            stack.extend(v.values())
        elif isinstance(v, list):
            stack.extend(v)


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
    kind
        The problem's kind (or ``"vehicle"``): a getter call that gives no default takes the
        declared key's (:mod:`hevopt.keyref`; required when it is declared required or not
        declared), one that gives no bounds the declared bounds. Sub-tables inherit it.
    """

    def __init__(self, data: Any, file: str | Path, prefix: str = "", *,
                 kind: str | None = None) -> None:
        self.file = Path(file)
        self.prefix = prefix
        self.kind = kind
        """The kind whose declared keys (:mod:`hevopt.keyref`) give a getter call without a
        default or bounds its own (``"vehicle"`` for a vehicle file; ``None``: none)."""
        if not isinstance(data, dict):
            raise ProblemError(self.file, prefix or None, data, "a table is expected")
        self.data: dict[str, Any] = data
        self._seen: set[str] = set()
        self._absent: list[str] = []  # keys asked for and not there (for suggestions)
        self._had: set[str] = set()  # keys has() found (a getter after it reads an optional key)
        tables = _TABLES.get()
        if tables is not None:
            tables.append(self)

    def key(self, name: str) -> str:
        return f"{self.prefix}.{name}" if self.prefix else name

    def sub(self, name: str) -> Table:
        """The sub-table ``name``, an empty one when absent (each key then takes its default)."""
        t = self.table(name, None)
        return t if t is not None else Table({}, self.file, self.key(name), kind=self.kind)

    def _declared(self, name: str, default: Any, given: dict[str, Any]) -> tuple[Any, dict]:
        """``default`` and the bounds ``given``, or the declared key's where the call gives none."""
        if self.kind is None or (default is not _MISSING and any(
                v is not None and v is not False for v in given.values())):
            return default, given
        from .keyref import REQUIRED as DECLARED_REQUIRED
        from .keyref import Varies, find

        k = find(self.kind, _INDEX.sub("[]", self.prefix), name)
        if k is None:
            return default, given
        if default is _MISSING and k.default is not DECLARED_REQUIRED and \
                not isinstance(k.default, Varies):  # Varies: the parser gives it
            default = k.default
        if not any(v is not None and v is not False for v in given.values()):
            declared = dict(k.bounds)
            given = {g: declared.get(g, v) for g, v in given.items()}
        return default, given

    def error(self, name: str, value: Any, allowed: str) -> ProblemError:
        return ProblemError(self.file, self.key(name), value, allowed)

    def has(self, name: str) -> bool:
        if name in self.data:
            self._had.add(name)
            return True
        self._absent.append(name)  # looked for: a close key may be its misspelling
        return False

    def missing(self, name: str, allowed: str = "this key is required") -> MissingKeyError:
        """The error for a required key ``name`` that is absent (see
        :func:`parse_with_suggestions`: a close unknown key is then reported instead)."""
        if name not in self._absent:
            self._absent.append(name)
        return MissingKeyError(self, name, allowed)

    def _record(self, getter: str, name: str, default: Any, **bounds: Any) -> None:
        calls = _GETTERS.get()
        if calls is not None:
            given = {k: (tuple(v) if k == "choices" else v) for k, v in bounds.items()
                     if v is not None and v is not False}
            if default is _MISSING and name in self._had:
                default = GUARDED
            calls.append(GetterCall(self.file, _INDEX.sub("[]", self.prefix), name, getter,
                                    default, given))

    def raw(self, name: str, default: Any = _MISSING) -> Any:
        self._record("raw", name, default)
        return self._raw(name, default)

    def _raw(self, name: str, default: Any = _MISSING) -> Any:
        self._seen.add(name)
        if name not in self.data:
            self._absent.append(name)
            if default is _MISSING:
                raise self.missing(name)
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
        default, b = self._declared(name, default, {
            "positive": positive, "nonnegative": nonnegative, "lo": lo, "hi": hi,
            "nonzero": nonzero})
        positive, nonnegative, lo, hi, nonzero = (
            b["positive"], b["nonnegative"], b["lo"], b["hi"], b["nonzero"])
        self._record("number", name, default, positive=positive, nonnegative=nonnegative,
                     lo=lo, hi=hi, nonzero=nonzero)
        v = self._raw(name, default)
        if v is default and default is not _MISSING:
            return v
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise self.error(name, v, "a number is expected")
        if isinstance(v, float) and not math.isfinite(v):  # 1e400 in the file reads as inf
            raise self.error(name, v, "a finite number is expected")
        if abs(v) > MAX_MAGNITUDE:  # before float(): an integer of 400 digits overflows it
            # No physical parameter here comes near; beyond this, products overflow.
            raise self.error(name, v, f"a number of magnitude <= {MAX_MAGNITUDE:g} is expected")
        v = float(v)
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
        default, b = self._declared(name, default, {"lo": lo, "hi": hi})
        lo, hi = b["lo"], b["hi"]
        self._record("integer", name, default, lo=lo, hi=hi)
        v = self._raw(name, default)
        if v is default and default is not _MISSING:
            return v
        if isinstance(v, bool) or not isinstance(v, int):
            raise self.error(name, v, "an integer is expected")
        if lo is not None and v < lo:
            raise self.error(name, v, f"an integer >= {lo} is expected")
        if hi is not None and v > hi:
            raise self.error(name, v, f"an integer <= {hi} is expected")
        if abs(v) > MAX_MAGNITUDE:
            raise self.error(name, v, f"an integer of magnitude <= {MAX_MAGNITUDE:g} is expected")
        return v

    def _declared_choices(self, getter: str, name: str, default: Any,
                          choices: Iterable[str] | None, max_length: int, limit: int
                          ) -> tuple[Any, list[str] | None, int]:
        """:meth:`_declared` for the string getters (``limit``: their usual ``max_length``,
        recorded as none given), and the call recorded."""
        given = None if choices is None else list(choices)  # once: it may be an iterator
        default, b = self._declared(name, default, {
            "choices": given, "max_length": None if max_length == limit else max_length})
        length = limit if b["max_length"] is None else b["max_length"]
        self._record(getter, name, default, choices=b["choices"],
                     max_length=None if length == limit else length)
        return default, b["choices"], length

    def string(self, name: str, default: Any = _MISSING, *, choices: Iterable[str] | None = None,
               max_length: int = MAX_STRING_CHARS) -> str:
        """A string of at most ``max_length`` characters, without NUL, optionally one of
        ``choices``."""
        default, choices, max_length = self._declared_choices(
            "string", name, default, choices, max_length, MAX_STRING_CHARS)
        v = self._raw(name, default)
        if v is default and default is not _MISSING:
            return v
        self._check_string(name, v, v, max_length)
        if choices is not None:
            options = list(choices)
            if v not in options:
                raise self.error(name, v, "allowed: " + ", ".join(repr(c) for c in options))
        return v

    def _check_string(self, name: str, v: Any, shown: Any, max_length: int) -> None:
        if not isinstance(v, str):
            raise self.error(name, shown, "a string is expected")
        if len(v) > max_length:
            raise self.error(name, shown, f"a string of at most {max_length} characters is "
                                          "expected")
        if "\0" in v:
            raise self.error(name, shown, "a string without NUL characters is expected")

    def path(self, name: str) -> str:
        """A required string naming an included file (see :func:`check_path`)."""
        self._record("path", name, _MISSING)
        v = self._raw(name)
        if not isinstance(v, str):
            raise self.error(name, v, "a file path (a string) is expected")
        return check_path(self.file, self.key(name), v)

    def _check_list(self, name: str, v: Any, what: str, max_length: int) -> None:
        if not isinstance(v, list):
            raise self.error(name, v, f"a list of {what} is expected")
        if len(v) > max_length:
            raise self.error(name, Described(f"<list of {len(v)} items>"),
                             f"a list of at most {max_length} {what} is expected")

    def boolean(self, name: str, default: Any = _MISSING) -> bool:
        default, _ = self._declared(name, default, {})
        self._record("boolean", name, default)
        v = self._raw(name, default)
        if v is default and default is not _MISSING:
            return v
        if not isinstance(v, bool):
            raise self.error(name, v, "true or false is expected")
        return v

    def numbers(
        self, name: str, default: Any = _MISSING, *, length: int | None = None, min_length: int = 0,
        positive: bool = False, max_length: int = MAX_LIST_LENGTH,
    ) -> tuple[float, ...]:
        """A list of at most ``max_length`` finite numbers of magnitude <= :data:`MAX_MAGNITUDE`."""
        default, b = self._declared(name, default, {
            "length": length, "min_length": min_length or None, "positive": positive,
            "max_length": None if max_length == MAX_LIST_LENGTH else max_length})
        length, min_length, positive = b["length"], b["min_length"] or 0, b["positive"]
        max_length = MAX_LIST_LENGTH if b["max_length"] is None else b["max_length"]
        self._record("numbers", name, default, length=length, min_length=min_length or None,
                     positive=positive,
                     max_length=None if max_length == MAX_LIST_LENGTH else max_length)
        v = self._raw(name, default)
        if v is default and default is not _MISSING:
            return v
        self._check_list(name, v, "numbers", max_length)
        out = []
        for item in v:
            if isinstance(item, bool) or not isinstance(item, int | float) or (
                    isinstance(item, float) and not math.isfinite(item)):
                raise self.error(name, v, "a list of finite numbers is expected")
            if abs(item) > MAX_MAGNITUDE:
                raise self.error(name, v, f"a list of numbers of magnitude <= {MAX_MAGNITUDE:g} "
                                          "is expected")
            if positive and item <= 0:
                raise self.error(name, v, "a list of positive numbers is expected")
            out.append(float(item))
        if length is not None and len(out) != length:
            raise self.error(name, v, f"a list of {length} numbers is expected")
        if len(out) < min_length:
            raise self.error(name, v, f"a list of at least {min_length} numbers is expected")
        return tuple(out)

    def strings(self, name: str, default: Any = _MISSING, *, choices: Iterable[str] | None = None,
                max_length: int = MAX_LIST_LENGTH) -> tuple[str, ...]:
        """A list of at most ``max_length`` strings (each as :meth:`string`)."""
        default, choices, max_length = self._declared_choices(
            "strings", name, default, choices, max_length, MAX_LIST_LENGTH)
        v = self._raw(name, default)
        if v is default and default is not _MISSING:
            return v
        self._check_list(name, v, "strings", max_length)
        if not all(isinstance(s, str) for s in v):
            raise self.error(name, v, "a list of strings is expected")
        for s in v:
            self._check_string(name, s, v, MAX_STRING_CHARS)
        if choices is not None:
            options = list(choices)
            bad = [s for s in v if s not in options]
            if bad:
                raise self.error(name, v, "allowed items: " + ", ".join(repr(c) for c in options))
        return tuple(v)

    def table(self, name: str, default: Any = _MISSING) -> Table | None:
        """A sub-table; ``None`` when absent and ``default=None``."""
        default, _ = self._declared(name, default, {})
        self._record("table", name, default)
        v = self._raw(name, default)
        if v is default and default is not _MISSING:
            return v
        return Table(v, self.file, self.key(name), kind=self.kind)

    def tables(self, name: str) -> list[Table]:
        """An array of tables (``[[name]]``); empty when absent."""
        self._record("tables", name, [])
        v = self._raw(name, [])
        if not isinstance(v, list) or not all(isinstance(t, dict) for t in v):
            raise self.error(name, v, "an array of tables is expected")
        if len(v) > MAX_LIST_LENGTH:
            raise self.error(name, Described(f"<array of {len(v)} tables>"),
                             f"an array of at most {MAX_LIST_LENGTH} tables is expected")
        return [Table(t, self.file, f"{self.key(name)}[{i}]", kind=self.kind)
                for i, t in enumerate(v)]

    def done(self) -> None:
        """Reject every key that no getter asked for, suggesting a close known key."""
        unknown = [k for k in self.data if k not in self._seen]
        if unknown:
            raise self.unknown_error(unknown[0])

    def unknown_error(self, name: str, suggest: str | None = None) -> UnknownKeyError:
        """The error for key ``name`` that no getter asks for; "did you mean" ``suggest`` or the
        closest known key."""
        unknown = [k for k in self.data if k not in self._seen]
        known = sorted(self._seen)
        if suggest is None:
            close = difflib.get_close_matches(name, known, n=1)
            suggest = close[0] if close else None
        hint = f"did you mean '{suggest}'? " if suggest is not None else ""
        allowed = "known keys: " + (", ".join(known) if known else "none")
        return UnknownKeyError(self, name, unknown, f"unknown key; {hint}{allowed}")
