"""The keys of problem and vehicle files, declared once: type, unit, default, range, meaning.

Each kind's parser (:mod:`hevopt.kinds`) and the vehicle file's (:mod:`hevopt.params`) read
their keys through the getters of :class:`hevopt.config.Table`; this package declares every key
they accept as a :class:`Key`, from which ``hevopt keys [KIND]`` prints the reference and
``docs/reference.md`` is generated (:mod:`hevopt.keyref.render`). The tests tie the two: every
getter call made while parsing the catalogue, the templates and fixture files that set every
optional table must match a declaration (type, default, bounds), and every key name the parsing
modules can read must be declared.

Pure data and the standard library: ``hevopt keys`` imports no model (no CasADi, no NumPy).

Tables are spelt as files spell them: ``""`` the top level, ``"cruise"``,
``"strategy.compensation_feedback"``, ``"parameter[]"`` for an array of tables; a part in angle
brackets (``"paper.<event>"``, name ``"<strategy>"``) stands for any name, explained in the
description.
"""

from __future__ import annotations

import functools

from .key import REQUIRED, TYPE_NAMES, Key, Varies, allowed_text
from .kinds import KIND_KEYS
from .vehicle import VEHICLE_KEYS

__all__ = ["KIND_NAMES", "REQUIRED", "TYPE_NAMES", "Key", "Varies", "allowed_text",
           "declarations", "find", "vehicle_keys"]

KIND_NAMES = ("analysis", "gain-tuning", "event", "compare", "torque-ocp", "study",
              "observer-design")
"""The kinds the reference covers, in the order it prints them (:data:`hevopt.problem.KINDS`)."""


def declarations(kind: str) -> tuple[Key, ...]:
    """Every key a problem of ``kind`` accepts (``"vehicle"``: the vehicle file's).

    Raises
    ------
    KeyError
        For an unknown kind.
    """
    if kind == "vehicle":
        return vehicle_keys()
    return KIND_KEYS[kind]


def vehicle_keys() -> tuple[Key, ...]:
    """The vehicle file's keys."""
    return VEHICLE_KEYS


def find(kind: str, table: str, name: str) -> Key | None:
    """The declaration of key ``name`` of ``table`` (array indices as ``[]``) in ``kind``:
    an exact one before one with ``<...>`` parts; ``None`` when undeclared."""
    exact, patterned = _index(kind)
    k = exact.get((table, name))
    if k is not None:
        return k
    return next((k for k in patterned if k.matches(table, name)), None)


@functools.lru_cache(maxsize=16)  # one per kind
def _index(kind: str) -> tuple[dict[tuple[str, str], Key], tuple[Key, ...]]:
    keys = declarations(kind)
    return ({(k.table, k.name): k for k in reversed(keys)},
            tuple(k for k in keys if "<" in k.dotted))
