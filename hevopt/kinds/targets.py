"""The ``[targets]`` table: limits on peak |a_x| that a problem file sets, checked per plant.

A comparison (``event``/``compare``) or a ``torque-ocp`` problem may set targets; only the
targets a file sets are checked, reported in ``result.json`` and summarised::

    [targets.ocp_feedback]        # ocp_feedback on each plant, against compensation_feedback
    nominal_max_m_s2 = 0.15       # peak |a_x| on the nominal plant at most this (m/s^2)
    nominal_ratio_max = 0.5       # ... and at most this times compensation_feedback's there
    perturbed_max_m_s2 = 0.25     # on every perturbed plant at most this (m/s^2)
    perturbed_ratio_max = 1.0     # ... and at most this times compensation_feedback's there

    [targets.observer]            # the best observer-based strategy on each plant
    nominal_max_m_s2 = 0.10
    perturbed_max_m_s2 = 0.20
    perturbed_ratio_max = 0.6

    [targets.lmi_feedback]        # the LMI gain through the estimator against exact states
    estimator_ratio_max = 1.25    # nominal peak through the estimator <= this times exact states

Each sub-table needs at least one limit; a ratio needs ``compensation_feedback`` among the
strategies. ``targets.<event>.<plant>`` (``ocp_feedback``) and
``targets_observer.<event>.<plant>`` (the best observer-based strategy) hold each plant's
verdict with its rule in words; ``lmi_check.<event>`` the LMI gain's ratio and, when set,
its verdict.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from ..config import Table
from ..metrics import EventMetrics, Target
from .event_observer import OBSERVER_STRATEGIES, ObserverTarget

__all__ = ["Limits", "TargetsSpec", "observer_targets", "ocp_feedback_targets", "parse_targets"]

REFERENCE = "compensation_feedback"
"""The strategy a ratio is taken against: the paper's compensation plus feedback."""


@dataclass(frozen=True)
class Limits:
    """Limits on one strategy's peak |a_x| (``None``: not checked).

    Attributes
    ----------
    nominal_max_m_s2, perturbed_max_m_s2
        Absolute limits (m/s^2) on the nominal and on every perturbed plant.
    nominal_ratio_max, perturbed_ratio_max
        Limits relative to ``compensation_feedback``'s peak on the same plant (-).
    """

    nominal_max_m_s2: float | None = None
    nominal_ratio_max: float | None = None
    perturbed_max_m_s2: float | None = None
    perturbed_ratio_max: float | None = None

    def to_dict(self) -> dict[str, float]:
        return {k: v for k, v in self.__dict__.items() if v is not None}

    def on(self, label: str) -> tuple[float | None, float | None]:
        """The absolute and relative limit on plant ``label``."""
        if label == "nominal":
            return self.nominal_max_m_s2, self.nominal_ratio_max
        return self.perturbed_max_m_s2, self.perturbed_ratio_max

    def rule(self, label: str, ref: float | None) -> tuple[float, str]:
        """The limit (m/s^2) on plant ``label`` given the reference's peak ``ref``, and the
        rule in words with its numbers."""
        absolute, ratio = self.on(label)
        limit, words = float("inf"), []  # the caller skips plants without a limit
        if absolute is not None:
            limit = absolute
            words.append(f"peak |a_x| <= {absolute:g} m/s^2")
        if ratio is not None and ref is not None:
            limit = min(limit, ratio * ref)
            words.append(f"<= {ratio:g} x {REFERENCE}'s {ref:.4f} = {ratio * ref:.4f} m/s^2")
        return limit, " and ".join(words)


@dataclass(frozen=True)
class TargetsSpec:
    """The file's ``[targets]``: limits for ``ocp_feedback`` and for the best observer-based
    strategy, and the bound on ``lmi_feedback``'s estimator-to-exact-states ratio (``None``:
    not set)."""

    ocp_feedback: Limits | None = None
    observer: Limits | None = None
    lmi_estimator_ratio_max: float | None = None

    def to_dict(self) -> dict[str, dict[str, float]]:
        out = {k: v.to_dict() for k, v in (("ocp_feedback", self.ocp_feedback),
                                           ("observer", self.observer)) if v is not None}
        if self.lmi_estimator_ratio_max is not None:
            out["lmi_feedback"] = {"estimator_ratio_max": self.lmi_estimator_ratio_max}
        return out


NO_TARGETS = TargetsSpec()


def _limits(t: Table, strategies: tuple[str, ...]) -> Limits:
    lim = Limits(**{k: t.number(k, None, nonnegative=True) for k in (
        "nominal_max_m_s2", "nominal_ratio_max", "perturbed_max_m_s2", "perturbed_ratio_max")})
    t.done()
    if not lim.to_dict():
        raise t.error("nominal_max_m_s2", "<missing>", "at least one of nominal_max_m_s2, "
                      "nominal_ratio_max, perturbed_max_m_s2, perturbed_ratio_max")
    for k in ("nominal_ratio_max", "perturbed_ratio_max"):
        if getattr(lim, k) is not None and REFERENCE not in strategies:
            raise t.error(k, getattr(lim, k), f"a ratio needs '{REFERENCE}' among the strategies")
    return lim


def parse_targets(t: Table, strategies: tuple[str, ...]) -> TargetsSpec:
    """The problem's optional ``[targets]`` table (see the module); ``strategies`` the ones the
    problem runs."""
    tt = t.table("targets", None)
    if tt is None:
        return NO_TARGETS
    ocp = observer = None
    sub = tt.table("ocp_feedback", None)
    if sub is not None:
        if "ocp_feedback" not in strategies:
            raise tt.error("ocp_feedback", tt.raw("ocp_feedback"),
                           "a target for 'ocp_feedback' needs it among the strategies")
        ocp = _limits(sub, strategies)
    sub = tt.table("observer", None)
    if sub is not None:
        if not any(s in strategies for s in OBSERVER_STRATEGIES):
            raise tt.error("observer", tt.raw("observer"), "a target for the observer-based "
                           "strategies needs one of " + ", ".join(OBSERVER_STRATEGIES))
        observer = _limits(sub, strategies)
    ratio = None
    sub = tt.table("lmi_feedback", None)
    if sub is not None:
        if "lmi_feedback" not in strategies:
            raise tt.error("lmi_feedback", tt.raw("lmi_feedback"),
                           "a target for 'lmi_feedback' needs it among the strategies")
        ratio = sub.number("estimator_ratio_max", positive=True)
        sub.done()
    tt.done()
    return TargetsSpec(ocp_feedback=ocp, observer=observer, lmi_estimator_ratio_max=ratio)


def ocp_feedback_targets(limits: Limits | None,
                         robustness: Mapping[str, Mapping[str, EventMetrics]],
                         failures: Mapping[str, Mapping[str, str | None]] | None = None
                         ) -> dict[str, Target]:
    """``ocp_feedback`` against ``limits`` on each plant of one event (``robustness``: metrics
    by strategy and plant label). On a plant where ``ocp_feedback`` missed its event's goal
    (``failures``: reason by strategy and plant label) the target is not met; ``failed_goal``
    lists the strategies that missed it there. Empty without limits or without the strategy."""
    if limits is None or "ocp_feedback" not in robustness:
        return {}
    ref = robustness.get(REFERENCE, {})
    failures = failures or {}
    out: dict[str, Target] = {}
    for label, m in robustness["ocp_feedback"].items():
        if limits.on(label) == (None, None):
            continue
        rp = ref[label].peak_abs_accel if label in ref else None
        limit, rule = limits.rule(label, rp)
        failed = tuple(n for n in ("ocp_feedback", REFERENCE)
                       if failures.get(n, {}).get(label))
        out[label] = Target(ocp_feedback=float(m.peak_abs_accel),
                            compensation_feedback=None if rp is None else float(rp), rule=rule,
                            met=bool(m.peak_abs_accel <= limit) and "ocp_feedback" not in failed,
                            failed_goal=failed or None)
    return out


def observer_targets(limits: Limits | None,
                     robustness: Mapping[str, Mapping[str, EventMetrics]],
                     failures: Mapping[str, Mapping[str, str]]) -> dict[str, ObserverTarget]:
    """The best observer-based strategy that reached its goal against ``limits`` on each plant
    of one event. Empty without limits or without an observer-based strategy."""
    present = [s for s in OBSERVER_STRATEGIES if s in robustness]
    if limits is None or not present:
        return {}
    ref = robustness.get(REFERENCE, {})
    out: dict[str, ObserverTarget] = {}
    for label in robustness[present[0]]:
        if limits.on(label) == (None, None):
            continue
        ok = [(robustness[s][label].peak_abs_accel, s) for s in present
              if label in robustness[s] and label not in failures.get(s, {})]
        best = min(ok) if ok else None
        rp = ref[label].peak_abs_accel if label in ref else None
        limit, rule = limits.rule(label, rp)
        out[label] = ObserverTarget(
            best_strategy=None if best is None else best[1],
            peak_abs_accel=None if best is None else best[0], compensation_feedback=rp,
            limit=limit, rule=rule, met=best is not None and best[0] <= limit)
    return out
