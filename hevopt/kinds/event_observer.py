"""The compare kind on the sensors a car has: the ``sensors`` key, the cost of realism and the
observer-based strategies' targets (:mod:`hevopt.kinds.event` calls these).

``sensors`` (top level): ``"ideal"`` (the default when absent: the plant's outputs, as before
sensors were modelled), ``"default"`` or a ``[sensors]`` table (:func:`hevopt.sensors.parse_sensors`).

Cost of realism. With sensors that are not ideal, every strategy runs once more on the nominal
plant with ideal measurements (an observer-based one with its estimators designed for them):
``realism.<event>.<strategy>`` holds both peaks.

Targets (``targets_observer.<event>.<plant>``): the best observer-based strategy's peak |a_x|
on each plant against the limits the file's ``[targets.observer]`` sets
(:mod:`hevopt.kinds.targets`).
``lmi_check.<event>``: ``lmi_feedback`` through the estimator within 25 % of the same gain on
the plant's exact states (ideal measurements).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from ..config import Table
from ..records import Record, omit_none
from ..sensors import IDEAL, SensorSet, parse_sensors

__all__ = ["LmiCheck", "ObserverTarget", "Realism", "lmi_check", "parse_event_sensors",
           "realism_runs", "summary_lines"]

OBSERVER_STRATEGIES = ("compensation_observer", "compensation_observer_feedback",
                       "lmi_feedback", "ocp_observer_feedback")
"""The observer-based strategies the targets compare."""



@dataclass(frozen=True)
class ObserverTarget(Record):
    """The best observer-based strategy on one plant against its limit.

    Attributes
    ----------
    best_strategy
        The observer-based strategy with the lowest peak |a_x| that reached its goal (``None``
        when none did).
    peak_abs_accel
        Its peak (m/s^2).
    compensation_feedback
        ``compensation_feedback``'s peak on the same plant and sensors (m/s^2), if compared.
    limit
        The limit applied (m/s^2).
    rule
        The rule in words, with its numbers.
    met
        Whether the peak is within the limit.
    """

    best_strategy: str | None
    peak_abs_accel: float | None
    compensation_feedback: float | None
    limit: float
    rule: str
    met: bool


@dataclass(frozen=True)
class Realism(Record):
    """One strategy's nominal peak |a_x| with ideal measurements and with the sensors (m/s^2)."""

    ideal: float
    sensors: float


@dataclass(frozen=True)
class LmiCheck(Record):
    """``lmi_feedback`` through the estimator against the same gain on exact states.

    Attributes
    ----------
    estimator, full_state
        The two nominal peaks |a_x| (m/s^2).
    ratio
        ``estimator / full_state``.
    ratio_max
        The file's ``[targets.lmi_feedback] estimator_ratio_max`` (left out when not set).
    met
        ``ratio <= ratio_max`` (left out when no target is set).
    """

    estimator: float
    full_state: float
    ratio: float
    ratio_max: float | None = omit_none()
    met: bool | None = omit_none()


def parse_event_sensors(t: Table, vehicle_plant: bool) -> SensorSet:
    """The problem's ``sensors`` key (absent: ideal), on either plant (``vehicle_plant``: the
    sensors read the vehicle plant's own signals, :mod:`hevopt.observed`)."""
    if not t.has("sensors"):
        return IDEAL
    return parse_sensors(t.raw("sensors"), str(t.file), t.key("sensors"))


def realism_runs(setups: Mapping[str, Any], kinds: Mapping[str, Any],
                 options: Mapping[str, Any], peaks: Mapping[str, Mapping[str, float]]
                 ) -> dict[str, dict[str, Realism]]:
    """Each strategy's nominal run again with ideal measurements (``setups`` with sensors);
    ``peaks`` the nominal peaks with the sensors by event and strategy."""
    from dataclasses import replace

    from ..simulate import NOMINAL, run_event

    out: dict[str, dict[str, Realism]] = {}
    for ev, setup in setups.items():
        ideal = replace(setup, sensors=IDEAL)
        out[ev] = {}
        for name, kind in kinds.items():
            run = run_event(ideal, kind.build(options[name], ideal), NOMINAL)
            out[ev][name] = Realism(ideal=run.metrics.peak_abs_accel,
                                    sensors=peaks[ev][name])
    return out


def lmi_check(setups: Mapping[str, Any], options: Any, peaks: Mapping[str, float],
              ratio_max: float | None = None) -> dict[str, LmiCheck]:
    """``lmi_feedback``'s nominal peak (``peaks`` by event) against the same gain on the
    plant's exact states with ideal measurements; ``ratio_max`` the file's target on their
    ratio, if any."""
    from dataclasses import replace

    from ..observer_strategies import lmi_full_state
    from ..simulate import NOMINAL, run_event

    out = {}
    for ev, setup in setups.items():
        ideal = replace(setup, sensors=IDEAL)
        full = run_event(ideal, lmi_full_state(options, ideal), NOMINAL).metrics.peak_abs_accel
        est = peaks[ev]
        ratio = est / full if full > 0 else float("inf")
        out[ev] = LmiCheck(estimator=est, full_state=full, ratio=ratio, ratio_max=ratio_max,
                           met=None if ratio_max is None else ratio <= ratio_max)
    return out


def summary_lines(result: Any) -> list[str]:
    """The cost of realism, the observer targets (one line per event) and the LMI check."""
    lines: list[str] = []
    if result.realism:
        lines.append("  cost of realism, nominal peak |a_x| (m/s^2), ideal -> sensors:")
        for ev, by in result.realism.items():
            lines.append(f"  {ev:5s} " + ", ".join(f"{name} {r.ideal:.3f} -> {r.sensors:.3f}"
                                                   for name, r in by.items()))
    for ev, tg in (result.targets_observer or {}).items():
        met = [lb for lb, v in tg.items() if v.met]
        missed = [f"{lb} ({v.best_strategy or 'none reached its goal'} "
                  f"{_f(v.peak_abs_accel)} > {v.limit:.3f})" for lb, v in tg.items() if not v.met]
        lines.append(f"  {ev}: the best observer-based strategy meets [targets.observer] on "
                     f"{len(met)} of {len(tg)} plants"
                     + (f"; it misses on {', '.join(missed)} m/s^2" if missed else ""))
    for ev, c in (result.lmi_check or {}).items():
        verdict = "" if c.met is None else (
            f", {'within' if c.met else 'above'} the {c.ratio_max:g} of "
            "[targets.lmi_feedback]")
        lines.append(f"  {ev}: lmi_feedback through the estimator {c.estimator:.3f} m/s^2 "
                     f"against {c.full_state:.3f} on exact states (ratio {c.ratio:.2f}"
                     f"{verdict})")
    return lines


def _f(x: float | None) -> str:
    return "-" if x is None else f"{x:.3f}"
