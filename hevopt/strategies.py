"""Control strategies for the start and stop events, as data, and their registry.

A :class:`Strategy` says what the event controller adds to the steady references of
Eqs. (17)-(18) (which every strategy keeps, unless it brings its own feedforward table):

``compensation``
    The ripple compensation of Eqs. (19)-(20) as derived in
    :func:`hevopt.models.gearset.ripple_compensation`, fed with the controller's own engine
    model at the measured crank angle.
``feedback_gain``
    ``f`` (N m s/rad) of the transfer-path feedback of Eqs. (31)-(36):
    ``dT = f (w_d - w_b)`` at the differential, ``T_r = -dT / eta`` on the ring, split to the
    motors as a pure ring torque.
``feedforward``
    A :class:`FeedforwardTable` of motor torques against time from the event's start that
    replaces the steady references (for example an optimal-control solution). The engine-speed
    tracking loop, when on, adds its pure carrier torque on top; compensation and feedback,
    when on, are added as usual.
``speed_loop``
    Whether the engine-speed tracking loop of the event runs (see
    :class:`hevopt.simulate.EventSpec`).

Registry. :data:`STRATEGY_MODULES` maps a strategy's name to the module that provides it.
Such a module has ``EVENT_STRATEGIES: dict[str, StrategyKind]``. A :class:`StrategyKind`
parses the strategy's options table ``[strategy.<name>]`` of a problem file at load time
(``parse(table_or_None, ctx) -> options``; raise ``ProblemError`` for bad input) and builds the
:class:`Strategy` at solve time (``build(options, setup) -> Strategy``, with ``setup`` the
:class:`hevopt.simulate.EventSetup` of the event: nominal plant, plan, initial state, steady
references). Kinds provide strategies of their own (:data:`hevopt.problem.KIND_STRATEGIES`:
``ocp`` and ``ocp_feedback`` are the torque-OCP kind's), from their kind module's
``EVENT_STRATEGIES``, imported when a problem first names one (so the CLI starts without
CasADi); :func:`register_strategy` adds one at run time (tests, notebooks).
"""

from __future__ import annotations

import copy
import importlib
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .config import Table
from .errors import ProblemError

if TYPE_CHECKING:
    from .problem import ProblemContext
    from .simulate import EventSetup

__all__ = [
    "BUILTIN",
    "EVENT_STRATEGIES",
    "STRATEGY_MODULES",
    "FeedbackOptions",
    "FeedforwardTable",
    "default_gain",
    "gain_lines",
    "default_gain_on",
    "known_strategies",
    "parse_feedback_gain",
    "Strategy",
    "StrategyKind",
    "register_strategy",
    "strategy_kind",
]


@dataclass(frozen=True)
class FeedforwardTable:
    """Motor torques against time from the event's start (crank start or fuel cut).

    Attributes
    ----------
    t_s
        Strictly increasing times (s); before the first and after the last, the end values hold.
    T_mg1_nm, T_mg2_nm
        Motor torques on S1 and S2 (N m), linearly interpolated at the controller's samples.
    source
        Where the table comes from (for the result file).
    """

    t_s: np.ndarray
    T_mg1_nm: np.ndarray
    T_mg2_nm: np.ndarray
    source: str = ""

    def __post_init__(self) -> None:
        t = np.asarray(self.t_s, dtype=float)
        if t.ndim != 1 or t.size < 2 or np.any(np.diff(t) <= 0):
            raise ValueError("a feedforward table needs >= 2 strictly increasing times")
        for name in ("T_mg1_nm", "T_mg2_nm"):
            if np.asarray(getattr(self, name)).shape != t.shape:
                raise ValueError(f"{name} must have the shape of t_s")

    def at(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Torques (N m) at times ``t`` (s from the event's start)."""
        return (np.interp(t, self.t_s, self.T_mg1_nm), np.interp(t, self.t_s, self.T_mg2_nm))

    def to_dict(self) -> dict[str, Any]:
        return {"source": self.source, "samples": int(np.asarray(self.t_s).size),
                "t_range_s": [float(self.t_s[0]), float(self.t_s[-1])]}


@dataclass(frozen=True)
class Strategy:
    """What the event controller does beside the steady references (see the module).

    ``observer``: an :class:`hevopt.estimation.observer.Observer` (the controller then reads
    its estimates, not the measurements; :mod:`hevopt.observed`), or ``None``.
    """

    name: str
    compensation: bool = False
    feedback_gain: float | None = None
    feedforward: FeedforwardTable | None = None
    speed_loop: bool = True
    description: str = ""
    observer: Any = None

    def to_dict(self) -> dict[str, Any]:
        out = {"name": self.name, "compensation": self.compensation,
               "feedback_gain": self.feedback_gain,
               "feedforward": None if self.feedforward is None else self.feedforward.to_dict(),
               "speed_loop": self.speed_loop, "description": self.description}
        if self.observer is not None:
            out["observer"] = self.observer.to_dict()
        return out


@dataclass(frozen=True)
class StrategyKind:
    """A named strategy: how to parse its options and how to build it for an event.

    ``prepare``, if given, is called once with every ``(options, setup)`` a comparison will
    build, before it builds any (kinds that share one ``prepare`` get one call): the torque-OCP
    strategies solve their events' OCPs there, side by side. What it returns (statistics) goes
    into the comparison's ``stats.prepare``.
    """

    name: str
    parse: Callable[[Table | None, ProblemContext], Any]
    build: Callable[[Any, EventSetup], Strategy]
    description: str = ""
    prepare: (Callable[[Sequence[tuple[Any, EventSetup]]], Mapping[str, Any] | None]
              | None) = None


# ---------------------------------------------------------------------------------------------
# built-in strategies

def _no_options(t: Table | None, ctx: ProblemContext) -> None:
    if t is not None:
        t.done()
    return None


@dataclass(frozen=True)
class FeedbackOptions:
    """Where the feedback gain f comes from: a number, a gains file, or a gain-tuning problem.

    Attributes
    ----------
    gain_f
        f (N m s/rad) when known at load time (``gain_f`` or ``gains``); ``None`` for
        ``tuning`` until the kind solves that problem and passes f (before any build).
    source
        What the file named.
    tuning
        The gain-tuning problem file (resolved), if that is the source.
    """

    gain_f: float | None
    source: str
    tuning: Path | None = None
    problem: Any = field(default=None, compare=False, repr=False)
    """The validated gain-tuning :class:`~hevopt.problem.Problem` of the default gain (no
    ``[strategy.<name>]`` table: :func:`default_gain`), solved as ``tuning`` is."""

    def resolve(self) -> float:
        """f (N m s/rad).

        Raises
        ------
        ValueError
            For a gain-tuning problem not solved yet: the kind solves it (see
            :func:`hevopt.kinds.tuned_gain.resolve_tunings`) and passes the number here.
        """
        if self.gain_f is None:
            raise ValueError(f"the feedback gain of {self.source} is not solved yet: the kind "
                             "resolves it (hevopt.kinds.tuned_gain.resolve_tunings) first")
        return self.gain_f


_GAIN_KEYS = ("gain_f", "gains", "tuning")


def parse_feedback_gain(t: Table | None, ctx: ProblemContext, name: str) -> FeedbackOptions:
    """One of ``gain_f = <N m s/rad>``, ``gains = "<gains.json>"`` or
    ``tuning = "<gain-tuning problem>.toml"`` in ``[strategy.<name>]``; without the table
    (``t`` ``None``), the default gain (:func:`default_gain`).

    Raises
    ------
    ProblemError
        When none or several are given, the gains file is invalid or has no ``f``, or the
        tuning file is not a gain-tuning problem.
    """
    if t is None:
        return default_gain(ctx)
    given = [k for k in _GAIN_KEYS if t.has(k)]
    if len(given) != 1:
        key = given[1] if len(given) > 1 else "gain_f"
        raise t.error(key, t.data.get(key, "<missing>"),
                      "give exactly one of gain_f (N m s/rad), gains (a gains.json) and "
                      "tuning (a gain-tuning problem file)")
    if given[0] == "gain_f":
        f = t.number("gain_f", nonnegative=True)
        t.done()
        return FeedbackOptions(gain_f=f, source="problem file")
    rel = t.string(given[0])
    path = ctx.resolve(t, given[0], rel)
    t.done()
    if given[0] == "tuning":
        from .config import read_toml
        from .errors import _short

        kind = read_toml(path).get("kind")  # first: a comparison naming itself is no cycle
        if kind != "gain-tuning":
            raise t.error("tuning", rel, f"a gain-tuning problem is expected (its kind is "
                                         f"{_short(kind)})")
        # the kind validates it in full and solves it (hevopt.kinds.tuned_gain)
        return FeedbackOptions(gain_f=None, source=f"gain-tuning problem {rel}", tuning=path)
    from .gains import load_gains

    gains = load_gains(path)
    f = gains.controller.f
    if f is None:
        raise t.error("gains", rel, "a gains file whose controller has a relative-speed gain f")
    return FeedbackOptions(gain_f=float(f), source=f"gains file {rel}")


DEFAULT_GAIN_NAME = "default-gain-tuning"
"""Names the default gain's tuning problem (:func:`default_gain`) in messages and results."""

DEFAULT_GAIN_SOURCE = ("default gain tuning on this vehicle: root locus, least f with 5 % "
                       "overshoot and 0.25 s settling, 1 ms with one period delay")
"""Where a default gain comes from, as summaries and ``result.json`` say it."""


def default_gain(ctx: ProblemContext) -> FeedbackOptions:
    """The feedback gain of a strategy without its ``[strategy.<name>]`` table: the one a
    gain-tuning problem with every default (:data:`hevopt.keyref.kinds.DEFAULT_GAIN_TUNING`:
    method root-locus, objective min-gain, the requirements of
    ``problems/paper-gain-tuning.toml``, 1 ms sampling with one period delay) finds on the
    problem's vehicle. Validated now; the kind solves it with the ``tuning`` ones
    (:func:`hevopt.kinds.tuned_gain.resolve_tunings`)."""
    return default_gain_on(ctx.vehicle)


def default_gain_on(vehicle: Any) -> FeedbackOptions:
    """:func:`default_gain` for ``vehicle`` (:class:`hevopt.params.VehicleParams`; a study's
    ``retune`` tunes it on each sample's vehicle)."""
    from .keyref.kinds import DEFAULT_GAIN_TUNING
    from .problem import problem_from_dict

    problem = problem_from_dict(copy.deepcopy(DEFAULT_GAIN_TUNING), vehicle=vehicle,
                                name=DEFAULT_GAIN_NAME)
    return FeedbackOptions(gain_f=None, source=DEFAULT_GAIN_SOURCE, problem=problem)


def gain_lines(strategies: Mapping[str, Any]) -> list[str]:
    """Summary lines giving each feedback strategy's gain f and where it comes from (the
    source a gain's description ends with: the problem file, a gains file, a gain-tuning
    problem or the default tuning); ``strategies``: name ->
    :class:`hevopt.kinds.event_records.StrategyRecord` or :class:`Strategy`."""
    out = []
    for name, s in strategies.items():
        if s.feedback_gain is None:
            continue
        m = re.search(r"\(([^()]*)\)$", s.description)
        src = m[1] if m else ""
        src = f", the {src}" if src == DEFAULT_GAIN_SOURCE else (f", from the {src}" if src
                                                                  else "")
        out.append(f"  {name}: f = {s.feedback_gain:g} N m s/rad{src}")
    return out


def _parse_comp_feedback(t: Table | None, ctx: ProblemContext) -> FeedbackOptions:
    return parse_feedback_gain(t, ctx, "compensation_feedback")


def _parse_feedback(t: Table | None, ctx: ProblemContext) -> FeedbackOptions:
    return parse_feedback_gain(t, ctx, "feedback")


def _build_uncontrolled(opts: None, setup: EventSetup) -> Strategy:
    return Strategy("uncontrolled", description="steady references of Eqs. (17)-(18) only")


def _build_compensation(opts: None, setup: EventSetup) -> Strategy:
    return Strategy("compensation", compensation=True,
                    description="ripple compensation of Eqs. (19)-(20), controller's engine "
                                "model at the measured crank angle")


def _build_comp_feedback(opts: FeedbackOptions, setup: EventSetup) -> Strategy:
    f = opts.resolve()
    return Strategy("compensation_feedback", compensation=True, feedback_gain=f,
                    description=f"compensation plus transfer-path feedback f = "
                                f"{f:g} N m s/rad ({opts.source})")


def _build_feedback(opts: FeedbackOptions, setup: EventSetup) -> Strategy:
    f = opts.resolve()
    return Strategy("feedback", feedback_gain=f,
                    description=f"transfer-path feedback only, f = {f:g} N m s/rad "
                                f"({opts.source})")


EVENT_STRATEGIES: dict[str, StrategyKind] = {
    "uncontrolled": StrategyKind("uncontrolled", _no_options, _build_uncontrolled,
                                 "steady references only"),
    "compensation": StrategyKind("compensation", _no_options, _build_compensation,
                                 "ripple compensation (Eqs. 19-20)"),
    "compensation_feedback": StrategyKind("compensation_feedback", _parse_comp_feedback,
                                          _build_comp_feedback,
                                          "compensation + transfer-path feedback (Eqs. 31-36)"),
    "feedback": StrategyKind("feedback", _parse_feedback, _build_feedback,
                             "transfer-path feedback only (Eqs. 31-36)"),
}
"""The strategies this module provides."""

BUILTIN = tuple(EVENT_STRATEGIES)

STRATEGY_MODULES: dict[str, str] = {name: "hevopt.strategies" for name in EVENT_STRATEGIES}
"""strategy name -> module with ``EVENT_STRATEGIES`` providing it (the kinds' strategies:
:func:`_kind_strategies`)."""


def _kind_strategies() -> dict[str, str]:
    """strategy name -> the kind module that provides it (:data:`hevopt.problem.KIND_STRATEGIES`,
    by name: the kinds import this module)."""
    from .problem import KIND_STRATEGIES, KINDS

    return {name: KINDS[kind] for name, kind in KIND_STRATEGIES.items()}


_RUNTIME: dict[str, StrategyKind] = {}


def register_strategy(kind: StrategyKind) -> None:
    """Make a strategy available by name (overrides the module registry)."""
    _RUNTIME[kind.name] = kind


def known_strategies() -> tuple[str, ...]:
    """Every name a problem file may use."""
    return tuple(dict.fromkeys([*STRATEGY_MODULES, *_kind_strategies(), *_RUNTIME]))


def strategy_kind(name: str, file: str | Path = "", key: str = "strategies") -> StrategyKind:
    """The :class:`StrategyKind` for a name.

    Raises
    ------
    ProblemError
        For an unknown name, or a known one whose module is not there (yet).
    """
    if name in _RUNTIME:
        return _RUNTIME[name]
    modules = {**STRATEGY_MODULES, **_kind_strategies()}
    if name not in modules:
        raise ProblemError(file, key, name,
                           "allowed: " + ", ".join(repr(s) for s in known_strategies()))
    module = modules[name]
    try:
        mod = importlib.import_module(module)
    except ModuleNotFoundError as exc:
        if exc.name != module:
            raise
        raise ProblemError(file, key, name, f"strategy '{name}' needs {module}, which this "
                           "installation does not have") from None
    kinds = getattr(mod, "EVENT_STRATEGIES", {})
    if name not in kinds:
        raise ProblemError(file, key, name, f"{module} does not provide the event strategy "
                           f"'{name}' (no EVENT_STRATEGIES['{name}'])")
    return kinds[name]
