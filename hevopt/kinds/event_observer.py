"""The compare kind on the sensors a car has: the ``sensors`` key, the cost of realism and the
observer-based strategies' targets (:mod:`hevopt.kinds.event` calls these).

``sensors`` (top level): ``"ideal"`` (the default when absent: the plant's outputs, as before
sensors were modelled), ``"default"`` or a ``[sensors]`` table (:func:`hevopt.sensors.parse_sensors`).

Cost of realism. With sensors that are not ideal, every strategy runs once more on the nominal
plant with ideal measurements (an observer-based one with its estimators designed for them):
``realism.<event>.<strategy>`` holds both peaks.

Targets (``targets_observer.<event>.<plant>``), the best observer-based strategy's peak |a_x|
on each plant against: 0.10 m/s^2 on the nominal plant; on a perturbed one, 0.20 m/s^2 and 0.6
times ``compensation_feedback``'s peak on the same plant with the same sensors.
``lmi_check.<event>``: ``lmi_feedback`` through the estimator within 25 % of the same gain on
the plant's exact states (ideal measurements).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from ..config import Table
from ..metrics import EventMetrics
from ..records import Record
from ..sensors import IDEAL, SensorSet, parse_sensors

__all__ = ["LmiCheck", "ObserverTarget", "Realism", "lmi_check", "observer_targets",
           "parse_event_sensors", "realism_runs", "summary_lines"]

OBSERVER_STRATEGIES = ("compensation_observer", "compensation_observer_feedback",
                       "lmi_feedback", "ocp_observer_feedback")
"""The observer-based strategies the targets compare."""

NOMINAL_LIMIT = 0.10
PERTURBED_LIMIT = 0.20
RATIO_TO_COMP_FEEDBACK = 0.6
LMI_TOLERANCE = 0.25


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
    met
        ``ratio <= 1.25``.
    """

    estimator: float
    full_state: float
    ratio: float
    met: bool


def parse_event_sensors(t: Table, vehicle_plant: bool) -> SensorSet:
    """The problem's ``sensors`` key (absent: ideal)."""
    if not t.has("sensors"):
        return IDEAL
    s = parse_sensors(t.raw("sensors"), str(t.file), t.key("sensors"))
    if vehicle_plant and not s.ideal:
        raise t.error("sensors", t.raw("sensors"), "'ideal' on the vehicle plant (the sensor "
                                                   "models run on the driveline plant)")
    return s


def observer_targets(robustness: Mapping[str, Mapping[str, EventMetrics]],
                     failures: Mapping[str, Mapping[str, str]]
                     ) -> dict[str, ObserverTarget]:
    """The targets of one event by plant label (empty without an observer-based strategy)."""
    present = [s for s in OBSERVER_STRATEGIES if s in robustness]
    if not present:
        return {}
    labels = list(robustness[present[0]])
    cf = robustness.get("compensation_feedback", {})
    out: dict[str, ObserverTarget] = {}
    for label in labels:
        ok = [(robustness[s][label].peak_abs_accel, s) for s in present
              if label in robustness[s] and label not in failures.get(s, {})]
        best = min(ok) if ok else None
        ref = cf[label].peak_abs_accel if label in cf else None
        if label == "nominal":
            limit, rule = NOMINAL_LIMIT, f"peak |a_x| <= {NOMINAL_LIMIT:g} m/s^2"
        else:
            limit = PERTURBED_LIMIT
            rule = f"peak |a_x| <= {PERTURBED_LIMIT:g} m/s^2"
            if ref is not None:
                limit = min(limit, RATIO_TO_COMP_FEEDBACK * ref)
                rule += (f" and <= {RATIO_TO_COMP_FEEDBACK:g} x compensation_feedback's "
                         f"{ref:.4f} = {RATIO_TO_COMP_FEEDBACK * ref:.4f} m/s^2")
        out[label] = ObserverTarget(
            best_strategy=None if best is None else best[1],
            peak_abs_accel=None if best is None else best[0], compensation_feedback=ref,
            limit=limit, rule=rule, met=best is not None and best[0] <= limit)
    return out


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


def lmi_check(setups: Mapping[str, Any], options: Any, peaks: Mapping[str, float]
              ) -> dict[str, LmiCheck]:
    """``lmi_feedback``'s nominal peak (``peaks`` by event) against the same gain on the
    plant's exact states with ideal measurements."""
    from dataclasses import replace

    from ..observer_strategies import lmi_full_state
    from ..simulate import NOMINAL, run_event

    out = {}
    for ev, setup in setups.items():
        ideal = replace(setup, sensors=IDEAL)
        full = run_event(ideal, lmi_full_state(options, ideal), NOMINAL).metrics.peak_abs_accel
        est = peaks[ev]
        ratio = est / full if full > 0 else float("inf")
        out[ev] = LmiCheck(estimator=est, full_state=full, ratio=ratio,
                           met=ratio <= 1.0 + LMI_TOLERANCE)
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
        missed = [f"{lb} ({v.best_strategy} {_f(v.peak_abs_accel)} > {v.limit:.3f})"
                  for lb, v in tg.items() if not v.met]
        lines.append(f"  {ev}: observer targets met on {len(met)} of {len(tg)} plants"
                     + (f"; missed on: {', '.join(missed)}" if missed else ""))
    for ev, c in (result.lmi_check or {}).items():
        lines.append(f"  {ev}: lmi_feedback through the estimator {c.estimator:.3f} vs exact "
                     f"states {c.full_state:.3f} m/s^2 (ratio {c.ratio:.2f}, "
                     + ("within" if c.met else "outside") + " 25 %)")
    return lines


def _f(x: float | None) -> str:
    return "-" if x is None else f"{x:.3f}"
