"""Serialising results and writing single files atomically.

A single file (``gains.json``, the exported C source) is written to a temporary file beside it,
flushed and renamed into place, so a failed run never leaves it half-written. A solve's whole
output set goes through :class:`hevopt.outputs.OutputSet`, which stages the set and puts it in
place at once. Files get the permissions the user's umask gives (0644 under umask 022).
"""

from __future__ import annotations

import dataclasses
import json
import os
import tempfile
from collections.abc import Callable
from enum import Enum
from pathlib import Path
from typing import Any

import numpy as np

from .errors import NoSolutionError

__all__ = ["atomic_write", "json_bytes", "save_figure", "to_jsonable", "umask", "write_json"]


def to_jsonable(obj: Any) -> Any:
    """Plain JSON data from dataclasses, numpy arrays, complex numbers and paths.

    Complex numbers become ``[re, im]``. NaN and infinities stay floats: :func:`write_json`
    refuses them (a field that is not available must be ``None`` in the result itself).
    """
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        if hasattr(obj, "to_dict"):
            return to_jsonable(obj.to_dict())
        return {f.name: to_jsonable(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, complex | np.complexfloating):
        return [to_jsonable(float(obj.real)), to_jsonable(float(obj.imag))]
    if isinstance(obj, np.bool_ | bool):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, float | np.floating):
        return float(obj)
    if isinstance(obj, Path):
        return str(obj)
    if isinstance(obj, Enum):
        return obj.value
    return obj


def umask() -> int:
    """The process's file-mode creation mask (read without changing it where Linux allows)."""
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def atomic_write(path: str | Path, writer: Callable[[Path], None]) -> Path:
    """Call ``writer(tmp)`` on a temporary path beside ``path``, flush it, rename it into place.

    The file gets the umask's permissions, not ``mkstemp``'s 0600.
    """
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=target.suffix,
                               dir=target.parent)
    tmp_path = Path(tmp)
    try:
        os.fchmod(fd, 0o666 & ~umask())
    finally:
        os.close(fd)
    try:
        writer(tmp_path)
        with open(tmp_path, "rb") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp_path, target)
    except BaseException:
        tmp_path.unlink(missing_ok=True)
        raise
    return target


def write_json(path: str | Path, data: Any) -> Path:
    """Write JSON atomically (indented).

    Raises
    ------
    NoSolutionError
        When a number anywhere is NaN or infinite, naming its JSON path; nothing is written.
    """

    data_bytes = json_bytes(data, Path(path).name)
    return atomic_write(path, lambda p: p.write_bytes(data_bytes))


def save_figure(fig: Any, path: str | Path, dpi: int = 110) -> Path:
    """Save a matplotlib figure atomically.

    Figures are built with ``matplotlib.figure.Figure`` (no pyplot), so no GUI backend or global
    figure registry is involved.
    """
    fmt = Path(path).suffix[1:] or "png"
    return atomic_write(path, lambda p: fig.savefig(p, dpi=dpi, format=fmt))


def _first_nonfinite(data: Any, path: str = "") -> tuple[str, float] | None:
    """The JSON path (``a.b[2]``) and value of the first NaN or infinity in plain data."""
    if isinstance(data, float):
        return None if data - data == 0.0 else (path or "(top)", data)
    if isinstance(data, dict):
        for k, v in data.items():
            hit = _first_nonfinite(v, f"{path}.{k}" if path else str(k))
            if hit:
                return hit
    elif isinstance(data, list):
        for i, v in enumerate(data):
            hit = _first_nonfinite(v, f"{path}[{i}]")
            if hit:
                return hit
    return None


def json_bytes(data: Any, name: str) -> bytes:
    """``data`` as indented JSON (see :func:`hevopt.results.to_jsonable`).

    Raises
    ------
    NoSolutionError
        When a number anywhere is NaN or infinite: the result is not a solution (a field that
        is not available must be ``None`` in the result itself).
    """
    plain = to_jsonable(data)
    bad = _first_nonfinite(plain)
    if bad is not None:
        raise NoSolutionError(f"{name}: {bad[0]} is {bad[1]!r}: the result is not a finite "
                              "number; nothing was written")
    return (json.dumps(plain, indent=2, allow_nan=False) + "\n").encode("utf-8")
