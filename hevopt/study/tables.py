"""One row per sample: ``samples.parquet`` (pyarrow) and the same columns as ``samples.csv``.

Columns: ``sample``, ``status`` (``ok`` / ``failed``), ``reason``, ``wall_time_s``, one column
per parameter (its dotted key), one per metric (``<event>.<strategy>.<metric>`` or the dotted
result path; a number, or text when the result holds words there), and for event and compare
bases one ``<event>.<strategy>.failure`` per run (empty when it reached its goal). Metrics a
failed run has no value for are null (empty in the CSV).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

__all__ = ["sample_table", "write_csv", "write_parquet"]


def sample_table(records: Sequence[Mapping[str, Any]], keys: Sequence[str],
                 metric_columns: Sequence[str], run_columns: Sequence[str]) -> Any:
    """The records as a ``pyarrow.Table`` (in sample order)."""
    import pyarrow as pa

    rows = sorted(records, key=lambda r: r["sample"])
    cols: dict[str, Any] = {
        "sample": pa.array([r["sample"] for r in rows], pa.int64()),
        "status": pa.array([r["status"] for r in rows], pa.string()),
        "reason": pa.array([r.get("reason") for r in rows], pa.string()),
        "wall_time_s": pa.array([float(r.get("wall_time_s", 0.0)) for r in rows], pa.float64()),
    }
    def strings(vals: list[Any]) -> Any:
        return pa.array([None if v is None else str(v) for v in vals], pa.string())

    for k in keys:
        vals = [r["values"].get(k) for r in rows]
        if any(isinstance(v, str) for v in vals):
            cols[k] = strings(vals)
        elif all(isinstance(v, int) and not isinstance(v, bool) for v in vals):
            cols[k] = pa.array(vals, pa.int64())  # an integer key (a choice of integers)
        else:
            cols[k] = pa.array([None if v is None else float(v) for v in vals], pa.float64())
    for c in metric_columns:
        vals = [(r.get("metrics") or {}).get(c) for r in rows]
        if any(isinstance(v, str) for v in vals):  # a word of the result (a solve's mode)
            cols[c] = strings(vals)
            continue
        cols[c] = pa.array([float(v) if isinstance(v, int | float) and not isinstance(v, bool)
                            else None for v in vals], pa.float64())
    for c in run_columns:
        cols[f"{c}.failure"] = pa.array([(r.get("runs") or {}).get(c) for r in rows], pa.string())
    return pa.table(cols)


def write_parquet(table: Any, path: Path) -> Path:
    import pyarrow.parquet as pq

    pq.write_table(table, path)
    return path


def write_csv(table: Any, path: Path) -> Path:
    import pyarrow.csv as pcsv

    pcsv.write_csv(table, path)
    return path
