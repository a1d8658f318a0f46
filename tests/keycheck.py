"""Helpers of tests/test_keys.py: parse files while recording the getters, and compare each
recorded call with the key reference (:mod:`hevopt.keyref`)."""

from __future__ import annotations

import functools
import math
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from hevopt.config import GUARDED, REQUIRED, GetterCall, read_toml, recording_getters
from hevopt.keyref import REQUIRED as DECLARED_REQUIRED
from hevopt.keyref import Varies, allowed_text, find

BOUNDS_DEPEND = {
    ("sensors.crank_wheel", "missing"): "hi = teeth // 4",
    ("parameter[]", "mean"): "positive for a lognormal only",
    ("", "samples"): "lo 2 for sobol; 1 to 1 when nothing is sampled",
    ("parameter[]", "values"): "numbers or strings",
}
"""Keys whose getter bounds depend on another key: their declared ``allowed`` says it in words."""


def file_kind(call: GetterCall, parsed: Path) -> str:
    """The kind whose declarations cover a recorded call (``vehicle`` for a vehicle file)."""
    label = str(call.file)
    path = call.file
    if "(base " in label:  # a study's base problem, parsed from a dict
        path = parsed.parent / label.split("(base ", 1)[1][:-1]
    elif label == "default-gain-tuning":
        return "gain-tuning"
    return _kind_of(path)


@functools.lru_cache(maxsize=256)
def _kind_of(path: Path) -> str:
    return read_toml(path).get("kind", "vehicle")


def record(path: Path, load: Any) -> list[GetterCall]:
    with recording_getters() as calls:
        load(path)
    return list(calls)


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, list | tuple) and isinstance(b, list | tuple):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, bool) or isinstance(b, bool):
        return a is b
    if isinstance(a, int | float) and isinstance(b, int | float):
        return math.isclose(a, b, rel_tol=1e-12, abs_tol=0.0)
    return bool(a == b)


def mismatches(calls: Iterable[GetterCall], parsed: Path) -> list[str]:
    """What in the recorded calls the reference does not declare, or declares otherwise."""
    out = []
    for c in calls:
        kind = file_kind(c, parsed)
        k = find(kind, c.table, c.name)
        where = f"{kind}: [{c.table}] {c.name} ({c.getter})"
        if k is None:
            out.append(f"{where}: not declared")
            continue
        types = k.type.split("|")
        if c.getter != "raw" and c.getter not in types and not (
                c.getter == "string" and "path" in types):
            out.append(f"{where}: declared {k.type}")
        d = c.default
        if d is GUARDED or c.getter == "raw" or isinstance(k.default, Varies) and \
                not k.default.values:
            pass
        elif isinstance(k.default, Varies):
            if not any(_same(d, v) for v in k.default.values):
                out.append(f"{where}: default {d!r} not among {k.default.values}")
        elif d is REQUIRED:
            if k.default is not DECLARED_REQUIRED:
                out.append(f"{where}: required, declared default {k.default!r}")
        elif k.default is DECLARED_REQUIRED:
            out.append(f"{where}: default {d!r}, declared required")
        elif not _same(d, k.default):
            out.append(f"{where}: default {d!r}, declared {k.default!r}")
        if (k.table, k.name) in BOUNDS_DEPEND or c.getter == "raw":
            continue
        words = allowed_text(c.getter, c.bounds)
        if words and not (k.allowed.startswith(words) or len(types) > 1 and words in k.allowed):
            out.append(f"{where}: bounds {words!r}, declared {k.allowed!r}")
    return sorted(set(out))

