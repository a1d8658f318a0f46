"""The metrics table of an event or compare summary: one row per event and strategy, each
column as wide as its widest cell, so the units line up under their headers."""

from __future__ import annotations

from typing import Any

__all__ = ["metrics_table"]


def metrics_table(result: Any) -> list[str]:
    """Header, units and one row per run of an
    :class:`~hevopt.kinds.event.EventResult`, each line indented by two spaces.

    The paper's peak is a column only when the problem gives one (``[paper]``), blank where
    the paper reports none (an optimal-control strategy, say), with a line saying where the
    numbers come from.
    """
    with_paper = any(result.paper.of_event(ev) for ev in result.runs)
    cols: list[tuple[str, str, Any]] = [
        ("peak|a_x|", "m/s^2", lambda m, p: f"{m.peak_abs_accel:.3f}")]
    if with_paper:
        cols.append(("paper", "m/s^2", lambda m, p: "" if p is None else f"{p:.2f}"))
    cols += [("p2p", "m/s^2", lambda m, p: f"{m.p2p_accel:.2f}"),
             ("rms", "m/s^2", lambda m, p: f"{m.rms_accel:.3f}"),
             ("VDV", "m/s^1.75", lambda m, p: f"{m.vdv:.3f}"),
             ("jerk", "m/s^3", lambda m, p: f"{m.peak_jerk:.1f}"),
             ("time", "s", lambda m, p: "-" if m.duration_s is None else f"{m.duration_s:.2f}"),
             ("T_shaft", "N m", lambda m, p: f"{m.peak_shaft_torque:.0f}"),
             ("P_MG1", "kW", lambda m, p: f"{m.mg1_peak_power_w / 1e3:.1f}"),
             ("P_MG2", "kW", lambda m, p: f"{m.mg2_peak_power_w / 1e3:.1f}"),
             ("E_MG1", "kJ", lambda m, p: f"{m.mg1_energy_j / 1e3:.2f}"),
             ("E_MG2", "kJ", lambda m, p: f"{m.mg2_energy_j / 1e3:.2f}")]
    rows = []
    for ev, by in result.runs.items():
        paper = result.paper.of_event(ev)
        for name, run in by.items():
            m = result.events[ev][name]
            rows.append((ev, name, [cell(m, paper.get(name)) for _, _, cell in cols],
                         run.failed))
    widths = [max(len(h), len(u), *(len(r[2][i]) for r in rows))
              for i, (h, u, _) in enumerate(cols)]

    def line(ev: str, name: str, cells: list[str]) -> str:
        return f"  {ev:5s} {name:22s} " + " ".join(
            f"{c:>{w}s}" for c, w in zip(cells, widths, strict=True))

    out = [line("event", "strategy", [h for h, _, _ in cols]),
           line("", "", [u for _, u, _ in cols])]
    out += [line(ev, name, cells) + ("  FAILED" if failed else "")
            for ev, name, cells, failed in rows]
    if with_paper:
        blank = any(not cells[1] for _, _, cells, _ in rows)
        out.append(f"  paper: peak |a_x| from {result.paper.source or 'the paper'}"
                   + ("; blank: not in the paper" if blank else ""))
    return out
