"""The helper the declaration modules build their :class:`~hevopt.keyref.Key` lists with."""

from __future__ import annotations

from typing import Any

from .key import REQUIRED, Key, allowed_text


def key(table: str, name: str, type: str, unit: str = "", default: Any = REQUIRED,
        description: str = "", *, extra: str = "", **bounds: Any) -> Key:
    """A :class:`Key` whose ``allowed`` is the canonical text of ``bounds`` (the getter's
    keywords: ``positive``, ``lo``, ``hi``, ``choices``, ``length``, ...) then ``extra``."""
    words = allowed_text(type.split("|")[0], bounds)
    allowed = f"{words}; {extra}" if words and extra else (words or extra)
    given = tuple((k, tuple(v) if k == "choices" else v) for k, v in bounds.items()
                  if v is not None and v is not False)
    return Key(table, name, type, unit, default, allowed, description, given)


def under(prefix: str, keys: list[Key] | tuple[Key, ...]) -> list[Key]:
    """``keys`` moved under table ``prefix`` (``"strategy.ocp"`` for ``[ocp]``'s keys)."""
    from dataclasses import replace

    out = []
    for k in keys:
        table = prefix if not k.table else f"{prefix}.{k.table}"
        out.append(replace(k, table=table))
    return out
