"""The torque trajectory as a replayable lookup table: CSV rows plus a JSON description."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from ..simulate import EventSetup
    from .solve import OCPSolution

__all__ = ["LOOKUP_COLUMNS", "read_lookup_table", "write_lookup_table"]

LOOKUP_COLUMNS: Mapping[str, str] = {
    "t_s": "s, from the event's start (crank start or fuel cut); the row holds from t_s until "
           "the next row (zero-order hold)",
    "T_MG1_cmd_nm": "MG1 torque command, N m (on the small sun S1)",
    "T_MG2_cmd_nm": "MG2 torque command, N m (on the large sun S2)",
    "theta_e_rad": "planned crank angle from cylinder 1's firing TDC, rad (unwrapped)",
    "w_e_rad_s": "planned engine speed, rad/s",
    "w_mg1_rad_s": "planned MG1 speed, rad/s",
    "w_mg2_rad_s": "planned MG2 speed, rad/s",
    "T_mg1_nm": "planned actual MG1 torque (after the 1st-order lag), N m",
    "T_mg2_nm": "planned actual MG2 torque, N m",
    "P_mg1_w": "planned MG1 shaft power T w, W (positive motoring)",
    "P_mg2_w": "planned MG2 shaft power, W",
    "P_battery_w": "planned battery power, sum of P / efficiency (motoring) or P x efficiency "
                   "(generating), W",
    "a_x_m_s2": "planned body longitudinal acceleration, m/s^2",
}
"""Columns of the lookup table (CSV) and their meaning."""


def write_lookup_table(sol: OCPSolution, setup: EventSetup, csv_path: Path, json_path: Path
                       ) -> list[Path]:
    """Write the trajectory as a replayable lookup table: CSV rows plus a JSON description.

    The CSV has a header line with the column names of :data:`LOOKUP_COLUMNS`, one row per
    interval (``N`` rows, the last node's values are in the JSON's ``final``). A runtime
    replays it by applying the row whose ``t_s`` is the latest not after the current time
    (zero-order hold); the commands are those that should act on the motors at ``t_s``, so a
    controller with a computation delay must look ``delay`` periods ahead.
    """
    from ..results import atomic_write, write_json

    n = sol.t_s.size - 1
    y = sol.outputs
    cols = {
        "t_s": sol.t_s[:n], "T_MG1_cmd_nm": sol.controls["T_MG1_cmd"],
        "T_MG2_cmd_nm": sol.controls["T_MG2_cmd"], "theta_e_rad": sol.states["theta_e"][:n],
        "w_e_rad_s": sol.states["w_e"][:n], "w_mg1_rad_s": sol.states["w_mg1"][:n],
        "w_mg2_rad_s": sol.states["w_mg2"][:n], "T_mg1_nm": sol.states["T_mg1"][:n],
        "T_mg2_nm": sol.states["T_mg2"][:n], "P_mg1_w": y["P_mg1"], "P_mg2_w": y["P_mg2"],
        "P_battery_w": y["P_battery"], "a_x_m_s2": y["a_x"],
    }
    arr = np.column_stack([np.asarray(cols[k], dtype=float) for k in LOOKUP_COLUMNS])
    header = ",".join(LOOKUP_COLUMNS)

    def writer(tmp: Path) -> None:
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(header + "\n")
            for row in arr:
                fh.write(",".join(repr(float(v)) for v in row) + "\n")

    spec = setup.spec
    meta = {
        "format": "hevopt torque lookup table, version 1",
        "event": sol.ocp.event, "vehicle": setup.vehicle.name,
        "vehicle_digest": setup.vehicle.digest(), "csv": Path(csv_path).name,
        "rows": n, "interpolation": "zero-order hold: a row holds from its t_s to the next",
        "time_origin": "crank start (start) or fuel cut (stop); negative times are before it",
        "columns": dict(LOOKUP_COLUMNS),
        "controller": {"sample_period_s": spec.control_period_s,
                       "delay_periods": spec.delay_periods,
                       "replay": "at sample t, command the row at t + delay_periods x "
                                 "sample_period_s"},
        "crank_time_s": sol.crank_time_s, "speed_m_s": spec.speed_m_s,
        "final": {"t_s": float(sol.t_s[-1]),
                  **{k: float(v[-1]) for k, v in sol.states.items()}},
        "objective": sol.objective, "status": sol.status,
    }
    return [atomic_write(csv_path, writer), write_json(json_path, meta)]


def read_lookup_table(csv_path: Path) -> dict[str, np.ndarray]:
    """Columns of a lookup table written by :func:`write_lookup_table`."""
    with open(csv_path, encoding="utf-8") as fh:
        names = fh.readline().strip().split(",")
    data = np.loadtxt(csv_path, delimiter=",", skiprows=1, ndmin=2)
    return {n: data[:, i] for i, n in enumerate(names)}
