"""Strategies that run on estimates: the paper's laws and an LMI state feedback through the
chain estimator, with the ripple the engine actually makes learnt while it cranks.

``compensation_observer``
    The ripple compensation of Eqs. (19)-(20) at the estimated crank angle, with the
    controller's engine model plus the learnt correction (:mod:`hevopt.estimation.ripple`).
``compensation_observer_feedback``
    The same plus the transfer-path feedback ``f (w_d - w_b)`` on the estimated speeds
    (``[strategy.compensation_observer_feedback]``: ``gain_f``, ``gains`` or ``tuning``).
``lmi_feedback``
    The ripple compensation at the estimated crank angle (the learnt ripple only with
    ``learn_ripple = true``) plus the LMI state feedback of an LMI gain-tuning problem on the
    chain (``lmi = "lmi-chain.toml"``, the motors as inputs) on the estimated twists and
    twist rates (their deviations from those the plan implies, washed out below 3 Hz,
    :class:`hevopt.estimation.observer.Observer`): state feedback on an event. Optionally
    (``gain_f``, ``gains`` or ``tuning``) the transfer-path feedback too, on the estimated
    relative speed.

Each designs its estimators for the event's sensors (:attr:`hevopt.simulate.EventSetup.sensors`)
when it is built: the chain's Kalman filter (:func:`hevopt.estimation.chain.chain_estimator`,
default tuning) and the ripple estimator at the firing order and two multiples.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .config import Table
from .strategies import FeedbackOptions, Strategy, StrategyKind, parse_feedback_gain

if TYPE_CHECKING:
    from .problem import ProblemContext
    from .simulate import EventSetup

__all__ = ["EVENT_STRATEGIES", "LmiOptions", "check_lmi_problem", "lmi_full_state", "lmi_gain",
           "observer_for"]


def observer_for(setup: EventSetup, *, ripple: bool = True, state_gain: np.ndarray | None = None,
                 full_state: bool = False) -> Any:
    """The :class:`~hevopt.estimation.observer.Observer` of an event: estimators designed for
    its vehicle, sensors and sample time."""
    from .estimation.chain import chain_estimator
    from .estimation.observer import Observer
    from .estimation.ripple import ripple_estimator

    v, Ts = setup.vehicle, setup.spec.control_period_s
    est = chain_estimator(v, setup.sensors, Ts)
    rip = ripple_estimator(v.engine.cylinders, Ts) if ripple else None
    c = v.compliance
    return Observer(estimator=est, ripple=rip, state_gain=state_gain, full_state=full_state,
                    chain_numbers=(v.inertia.J_e, c.k_Dp, c.k_Ds, c.k_Ti))


def _no_options(t: Table | None, ctx: ProblemContext) -> None:
    if t is not None:
        t.done()
    return None


def _build_comp_observer(opts: None, setup: EventSetup) -> Strategy:
    return Strategy("compensation_observer", compensation=True, observer=observer_for(setup),
                    description="ripple compensation at the estimated crank angle, engine model "
                                "plus the learnt ripple")


def _parse_cof(t: Table | None, ctx: ProblemContext) -> FeedbackOptions:
    return parse_feedback_gain(t, ctx, "compensation_observer_feedback")


def _build_cof(opts: FeedbackOptions, setup: EventSetup) -> Strategy:
    f = opts.resolve()
    return Strategy("compensation_observer_feedback", compensation=True, feedback_gain=f,
                    observer=observer_for(setup),
                    description=f"learnt-ripple compensation plus transfer-path feedback f = "
                                f"{f:g} N m s/rad ({opts.source}) on the estimated speeds")


@dataclass(frozen=True)
class LmiOptions:
    """The LMI gain-tuning problem of ``lmi_feedback`` (resolved path) and its name, and
    whether the compensation adds the learnt ripple (``learn_ripple``, default off: on the
    reference vehicle the learnt correction raised this strategy's peaks on most perturbed
    plants, while it lowers the transfer-path feedback's); ``feedback``, optionally, the
    transfer-path feedback's gain f on the estimated relative speed added to the state
    feedback (``gain_f``, ``gains`` or ``tuning``, as ``compensation_feedback``'s)."""

    path: Path
    name: str
    learn_ripple: bool = False
    feedback: FeedbackOptions | None = None


def _parse_lmi(t: Table | None, ctx: ProblemContext) -> LmiOptions:
    from .errors import ProblemError

    if t is None or not t.has("lmi"):
        raise ProblemError(ctx.file, "strategy.lmi_feedback", "<missing>",
                           "strategy 'lmi_feedback' needs [strategy.lmi_feedback] with "
                           "lmi = \"<LMI gain-tuning problem on the chain>\"")
    rel = t.string("lmi")
    path = ctx.resolve(t, "lmi", rel)
    learn = t.boolean("learn_ripple", False)
    feedback = None
    if any(t.has(k) for k in ("gain_f", "gains", "tuning")):
        feedback = parse_feedback_gain(t, ctx, "lmi_feedback")  # checks the rest of t
    else:
        t.done()
    check_lmi_problem(t, rel, path)
    return LmiOptions(path=path, name=rel, learn_ripple=learn, feedback=feedback)


def check_lmi_problem(t: Table, rel: str, path: Path) -> None:
    """The file must be an LMI gain-tuning problem on the chain with the motors as inputs."""
    from .config import read_toml
    from .errors import _short

    data = read_toml(path)
    lmi = data.get("lmi", {}) if isinstance(data.get("lmi", {}), dict) else {}
    if (data.get("kind") != "gain-tuning" or data.get("method") != "lmi"
            or lmi.get("model", "chain") != "chain" or lmi.get("inputs", "motors") != "motors"):
        raise t.error("lmi", rel, "an LMI gain-tuning problem on the chain with the motors as "
                                  f"inputs is expected (kind {_short(data.get('kind'))}, "
                                  f"method {_short(data.get('method'))})")


def _solve_lmi_gain(path: Path) -> np.ndarray:
    from .errors import NoSolutionError
    from .lmi import CHAIN_RELATIVE_STATES
    from .problem import kind_module, load_problem

    problem = load_problem(path)
    result = kind_module(problem.kind).solve(problem)
    c = result.gains.controller if result.gains is not None else None
    if c is None or tuple(s.name for s in c.inputs) != CHAIN_RELATIVE_STATES:
        raise NoSolutionError(f"the gain-tuning problem {path.name} gave no gain on the "
                              "chain's twists and twist rates")
    return np.array(c.gain, dtype=float)


@lru_cache(maxsize=4)
def _lmi_gain_cached(path: str, digest: str) -> np.ndarray:
    return _solve_lmi_gain(Path(path))



def lmi_gain(path: Path) -> np.ndarray:
    """``K`` (2 x 6) of an LMI gain-tuning problem, solved once per content."""
    digest = hashlib.sha256(path.read_bytes()).hexdigest()
    return _lmi_gain_cached(str(path), digest)


def _build_lmi(opts: LmiOptions, setup: EventSetup, *, full_state: bool = False) -> Strategy:
    from .estimation.loops import relative_state_gain

    K = relative_state_gain(setup.vehicle, lmi_gain(opts.path))
    name = "lmi_feedback"
    f = None if opts.feedback is None else opts.feedback.resolve()
    extra = "" if f is None else f" and transfer-path feedback f = {f:g} N m s/rad"
    return Strategy(name, compensation=True, feedback_gain=f,
                    observer=observer_for(setup, ripple=opts.learn_ripple, state_gain=K,
                                          full_state=full_state),
                    description=("learnt-ripple " if opts.learn_ripple else "")
                    + "compensation plus the LMI state feedback of "
                    + f"{opts.name}{extra} on the " + ("exact" if full_state else "estimated")
                    + " states")


def lmi_full_state(opts: LmiOptions, setup: EventSetup) -> Strategy:
    """``lmi_feedback`` on the plant's exact states (the reference for its estimator)."""
    return _build_lmi(opts, setup, full_state=True)


EVENT_STRATEGIES: dict[str, StrategyKind] = {
    "compensation_observer": StrategyKind(
        "compensation_observer", _no_options, _build_comp_observer,
        "compensation with the learnt ripple, on estimates"),
    "compensation_observer_feedback": StrategyKind(
        "compensation_observer_feedback", _parse_cof, _build_cof,
        "learnt-ripple compensation + transfer-path feedback, on estimates"),
    "lmi_feedback": StrategyKind(
        "lmi_feedback", _parse_lmi, _build_lmi,
        "compensation + LMI state feedback, on estimates"),
}
"""The observer-based strategies."""

OBSERVER_STRATEGIES = tuple(EVENT_STRATEGIES)
