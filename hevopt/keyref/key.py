"""A declared key (:class:`Key`), its default markers and the canonical words for bounds."""

from __future__ import annotations

import functools
import re
from dataclasses import dataclass
from typing import Any

__all__ = ["REQUIRED", "TYPE_NAMES", "Key", "Varies", "allowed_text"]


class _Required:
    """The default of a required key."""

    _instance: _Required | None = None

    def __new__(cls) -> _Required:
        if cls._instance is None:
            cls._instance = super().__new__(cls)
        return cls._instance

    def __repr__(self) -> str:
        return "REQUIRED"


REQUIRED: Any = _Required()
"""The ``default`` of a key the file must give."""


@dataclass(frozen=True)
class Varies:
    """A default that depends on the file (``text`` says how); ``values`` are the defaults it
    can take where they are few (empty: any, e.g. the file's own name)."""

    text: str
    values: tuple[Any, ...] = ()


TYPE_NAMES = {
    "number": "number", "integer": "integer", "string": "string", "boolean": "true/false",
    "numbers": "list of numbers", "strings": "list of strings", "path": "file path",
    "table": "table", "tables": "array of tables", "any": "string or table",
}
"""How the reference names each ``Key.type`` (the getter's name)."""


@dataclass(frozen=True)
class Key:
    """One key of a problem or vehicle file.

    Attributes
    ----------
    table
        The dotted table as files spell it (``""`` top level, ``"parameter[]"`` an array of
        tables; ``<...>`` a part that stands for any name, ``<name...>`` (ending in ``...``)
        for a dotted path of names).
    name
        The key (``<...>``: any name, as the description says; ``<name...>``: a dotted path,
        a TOML key in quotes).
    type
        The getter that reads it: ``number``, ``integer``, ``string``, ``boolean``,
        ``numbers``, ``strings``, ``path``, ``table``, ``tables``, ``any`` (a string or a
        table); two joined by ``|`` when either is accepted.
    unit
        SI unit or the unit the key's name says (``km/h``, ``deg``, ``rpm``); ``""`` for none.
    default
        The value taken when the key is left out; :data:`REQUIRED` when it must be given,
        ``None`` when leaving it out means "not set", a :class:`Varies` when it depends.
    allowed
        What values are accepted, in words (``"> 0"``, ``"1e-05 to 0.02"``,
        ``"'linear', 'cubic', 'quintic'"``).
    description
        One line: what it means and where its default comes from.
    """

    table: str
    name: str
    type: str
    unit: str = ""
    default: Any = REQUIRED
    allowed: str = ""
    description: str = ""
    bounds: tuple[tuple[str, Any], ...] = ()
    """The getter's keywords ``allowed`` puts in words (``(("positive", True),)``): the getters
    of :class:`hevopt.config.Table` apply them to a call that gives none."""

    @property
    def dotted(self) -> str:
        return f"{self.table}.{self.name}" if self.table else self.name

    @property
    def required(self) -> bool:
        return self.default is REQUIRED

    def matches(self, table: str, name: str) -> bool:
        """Whether the key a getter read (``table`` with ``[]`` for array indices) is this one."""
        return _pattern(self.table).fullmatch(table) is not None and \
            _pattern(self.name).fullmatch(name) is not None


@functools.lru_cache(maxsize=512)
def _pattern(spelt: str) -> re.Pattern[str]:
    parts = re.split(r"(<[^>]+>)", spelt)
    return re.compile("".join((r"[^\[\]]+" if p.endswith("...>") else r"[^.\[\]]+")
                              if p.startswith("<") else re.escape(p) for p in parts if p))


def allowed_text(getter: str, bounds: dict[str, Any]) -> str:
    """The canonical words for a getter's bounds (``positive`` -> ``"> 0"``); a key's
    ``allowed`` starts with them (a declaration may add what the parser checks beyond)."""
    parts: list[str] = []
    lo, hi = bounds.get("lo"), bounds.get("hi")
    if bounds.get("positive"):
        parts.append("each > 0" if getter == "numbers" else "> 0")
    if bounds.get("nonnegative"):
        parts.append(">= 0")
    if bounds.get("nonzero"):
        parts.append("!= 0")
    if lo is not None and hi is not None:
        parts.append(f"{lo:g} to {hi:g}")
    elif lo is not None:
        parts.append(f">= {lo:g}")
    elif hi is not None:
        parts.append(f"<= {hi:g}")
    if bounds.get("choices") is not None:
        parts.append(("each of " if getter == "strings" else "")
                     + ", ".join(repr(c) for c in bounds["choices"]))
    if bounds.get("length") is not None:
        parts.append(f"{bounds['length']} numbers")
    if bounds.get("min_length"):
        parts.append(f"at least {bounds['min_length']}")
    if bounds.get("max_length") is not None:
        parts.append(f"at most {bounds['max_length']}"
                     + (" characters" if getter == "string" else " items"))
    return ", ".join(parts)
