"""The torque OCP's tables in problem files and the strategies ``ocp`` and ``ocp_feedback``.

Parsing: :func:`parse_ocp_table` (``[ocp]`` of ``kind = "torque-ocp"``, ``[strategy.ocp]`` and
``[strategy.ocp_feedback]`` of the event and compare kinds) and :func:`parse_transcription`.
The strategies (:data:`EVENT_STRATEGIES`, registered with :mod:`hevopt.strategies` through
:mod:`hevopt.kinds.ocp`) solve their OCP on each event's setup once per process (the memo
:data:`_SOLVED`); a comparison's OCPs are solved before the strategies are built, half of them
on a Dask worker process (:mod:`hevopt.kinds.ocp_sweep`).
"""

from __future__ import annotations

import dataclasses
import math
from collections import OrderedDict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from ..config import Table
from ..errors import NoSolutionError, ProblemError
from ..ocp import (
    OCPLimits,
    OCPSolution,
    OCPWeights,
    TorqueOCP,
    Transcription,
    ocp_feedback_strategy,
    ocp_strategy,
    solve_event_ocp,
)
from ..strategies import Strategy, StrategyKind, parse_feedback_gain
from .ocp_sweep import solve_task, sweep_workers

if TYPE_CHECKING:
    from ..problem import ProblemContext
    from ..simulate import EventSetup

__all__ = ["EVENT_STRATEGIES", "OCPStrategyOptions", "parse_ocp_table", "parse_transcription"]


def parse_transcription(t: Table | None) -> Transcription:
    """The ``[transcription]`` table (all keys optional; defaults and bounds: the declared
    keys, :func:`hevopt.keyref.events.ocp_tables`)."""
    if t is None:
        return Transcription()
    out = Transcription(
        method=t.string("method"), N=t.integer("N"), rk4_steps=t.integer("rk4_steps"),
        degree=t.integer("degree"), solver=t.string("solver"), hessian=t.string("hessian"),
        tol=t.number("tol"), max_iter=t.integer("max_iter"), jit=t.boolean("jit"))
    t.done()
    return out


def _crank_time(t: Table, key: str) -> tuple[float, float] | None:
    if not t.has(key):
        return None
    v = t.raw(key)
    if isinstance(v, list):
        lo, hi = t.numbers(key, length=2, positive=True)
        if hi < lo:
            raise t.error(key, v, "[lo, hi] with lo <= hi (s) is expected")
        return (lo, hi)
    x = t.number(key, positive=True)
    return (x, x)


def parse_ocp_table(t: Table | None, event: str | None = None) -> dict[str, Any]:
    """Options of an OCP table (``[ocp]`` or ``[strategy.ocp]``): cranking time, ignition,
    rest angle, ``weights`` and ``limits`` sub-tables, ``transcription`` sub-table.

    Returns a dict of :class:`TorqueOCP` fields (without ``event``) and ``transcription``.
    """
    out: dict[str, Any] = {}
    if t is None:
        return {"transcription": Transcription()}
    ct = _crank_time(t, "crank_time_s")
    if ct is not None:
        out["crank_time_s"] = ct
    if t.has("ignition"):
        out["ignition"] = t.string("ignition", choices=("after-crank", "scheduled"))
    if t.has("target_rest_crank_deg"):
        if event == "start":
            raise t.error("target_rest_crank_deg", t.raw("target_rest_crank_deg"),
                          "a rest angle target applies to the stop event only")
        out["target_rest_crank_rad"] = math.radians(
            t.number("target_rest_crank_deg", lo=-720.0, hi=720.0))
    w = t.table("weights", None)
    if w is not None:
        out["weights"] = OCPWeights(**{k: w.number(k) for k in (
            "accel", "jerk", "torque_rate", "energy", "ripple_robust", "crank_robust")})
        if out["weights"].accel <= 0:
            raise w.error("accel", out["weights"].accel, "a positive weight is expected")
        w.done()
    lt = t.table("limits", None)
    if lt is not None:
        out["limits"] = OCPLimits(**{k: lt.number(k) for k in (
            "wheel_torque_band_nm", "battery_power_w", "limit_margin", "post_speed_band",
            "rest_speed_tol_rad_s")})
        lt.done()
    out["transcription"] = parse_transcription(t.table("transcription", None))
    return out


@dataclass(frozen=True)
class OCPStrategyOptions:
    """Options of the ``ocp`` / ``ocp_feedback`` strategies (``[strategy.<name>]``).

    ``crank_time_s`` defaults to the event's ramp time (given); ignition is ``scheduled`` (at
    the event spec's ramp time + fire delay, as the simulator fires).
    """

    fields: Mapping[str, Any]
    feedback: Any = None
    source: str = ""
    """The problem file and table the options came from (for errors found once the event is
    known); empty when built in Python."""

    def __hash__(self) -> int:
        return hash(repr(sorted((k, repr(v)) for k, v in self.fields.items())))

    def to_dict(self) -> dict[str, Any]:
        """What a result records of the options (not where they came from)."""
        return {"fields": self.fields, "feedback": self.feedback}


class _Memo(OrderedDict):
    """The OCP solutions of this process by job, the least recently used dropped beyond
    :data:`SOLVED_MAX` (a solution holds N x 16 numbers and the solver statistics)."""

    def __setitem__(self, key: Any, value: OCPSolution) -> None:
        super().__setitem__(key, value)
        self.move_to_end(key)
        while len(self) > SOLVED_MAX:
            self.popitem(last=False)

    def __getitem__(self, key: Any) -> OCPSolution:
        value = super().__getitem__(key)
        self.move_to_end(key)
        return value


SOLVED_MAX = 16
"""Solutions kept per process: a comparison's events times its OCP strategies, with room."""

_SOLVED: _Memo = _Memo()


def _strategy_job(opts: OCPStrategyOptions, setup: EventSetup,
                  feedback_gain: float | None = None
                  ) -> tuple[Any, TorqueOCP, Transcription]:
    """The memo key, the OCP and the transcription of a strategy's solve on one event."""
    f = dict(opts.fields)
    if feedback_gain is not None and f.get("weights", OCPWeights()).robust:
        f["feedback_gain"] = feedback_gain
    tr = f.pop("transcription", Transcription())
    key = (setup.spec, setup.vehicle.digest(), repr(sorted((k, repr(v)) for k, v in f.items())),
           tr)
    ev = setup.spec.event
    ramp = setup.spec.ramp_time_s
    ocp = TorqueOCP(event=ev, crank_time_s=f.pop("crank_time_s", (ramp, ramp)),
                    ignition=f.pop("ignition", "scheduled"), **f)
    if ocp.crank_time_s[1] > ramp + 1e-12 and ocp.ignition == "scheduled" and ev == "start":
        file, _, table = opts.source.rpartition("::")
        raise ProblemError(file, f"{table or 'strategy.ocp'}.crank_time_s", list(ocp.crank_time_s),
                           f"with scheduled ignition the cranking must end by the event's "
                           f"ramp time ({ramp:g} s)")
    return key, ocp, tr


def _strategy_solution(opts: OCPStrategyOptions, setup: EventSetup,
                       feedback_gain: float | None = None) -> OCPSolution:
    key, ocp, tr = _strategy_job(opts, setup, feedback_gain)
    if key not in _SOLVED:
        _SOLVED[key] = solve_event_ocp(ocp, setup, tr)
    return _SOLVED[key]


def _prepare(items: Sequence[tuple[OCPStrategyOptions, EventSetup]]) -> dict[str, Any]:
    """Solve the OCPs that ``items`` will need (memoised by :func:`_strategy_solution`): on
    two or more cores about half of them on a Dask worker process (:mod:`.ocp_sweep`) while
    this one solves the rest. A failed solve (or one the worker could not finish) is left for
    the strategy's build to solve and report. Returns which events' OCPs were solved where."""
    jobs: dict[Any, tuple[TorqueOCP, EventSetup, Transcription]] = {}
    for opts, setup in items:
        f = opts.feedback.resolve() if opts.feedback is not None else None
        key, ocp, tr = _strategy_job(opts, setup, f)
        if key not in _SOLVED and ocp.crank_time_s[0] == ocp.crank_time_s[1]:
            jobs.setdefault(key, (ocp, setup, tr))
    keys = list(jobs)
    there = keys[len(keys) - len(keys) // 2:] if len(keys) >= 2 and sweep_workers() else []
    out: dict[str, Any] = {"second_process": [jobs[k][0].event for k in there],
                           "second_process_error": None}
    if not there:
        return out  # the builds solve them, one after the other
    from ..study.execute import Background

    worker = Background(solve_task, [jobs[k] for k in there],
                        [(i, (i, jobs[k][0].crank_time_s[0])) for i, k in enumerate(there)])
    try:
        for k in keys[: len(keys) - len(there)]:
            try:
                _SOLVED[k] = solve_event_ocp(*jobs[k])
            except NoSolutionError:
                pass  # the build solves it again and reports it
        for i, row in worker.results().items():
            if "solution" in row:
                _SOLVED[there[i]] = row["solution"]
        out["second_process_error"] = worker.error
    finally:
        worker.stop()
    return out


def _parse_ocp_strategy(t: Table | None, ctx: ProblemContext) -> OCPStrategyOptions:
    fields = parse_ocp_table(t) if t is not None else {"transcription": Transcription()}
    if t is not None:
        t.done()
    return OCPStrategyOptions(fields=fields, source=_source(t, ctx, "strategy.ocp"))


def _source(t: Table | None, ctx: ProblemContext, default: str) -> str:
    return f"{ctx.file}::{t.prefix if t is not None else default}"


def _parse_ocp_feedback_strategy(t: Table | None, ctx: ProblemContext) -> OCPStrategyOptions:
    if t is None:  # the default gain, the default OCP
        return OCPStrategyOptions(fields={"transcription": Transcription()},
                                  feedback=parse_feedback_gain(None, ctx, "ocp_feedback"),
                                  source=_source(t, ctx, "strategy.ocp_feedback"))
    gain_keys = ("gain_f", "gains", "tuning")
    sub = {k: t.data[k] for k in gain_keys if k in t.data}
    rest = {k: v for k, v in t.data.items() if k not in gain_keys}
    for k in t.data:
        t.raw(k)
    t.done()
    ot = Table(rest, ctx.file, t.prefix, kind=t.kind)
    for k in gain_keys:  # known here too, so that a misspelt gain key gets its suggestion
        ot.raw(k, None)
    fields = parse_ocp_table(ot)
    ot.done()
    fb = parse_feedback_gain(Table(sub, ctx.file, t.prefix, kind=t.kind), ctx, "ocp_feedback")
    return OCPStrategyOptions(fields=fields, feedback=fb,
                              source=_source(t, ctx, "strategy.ocp_feedback"))


def _build_ocp(opts: OCPStrategyOptions, setup: EventSetup) -> Strategy:
    return ocp_strategy(_strategy_solution(opts, setup), setup)


def _build_ocp_feedback(opts: OCPStrategyOptions, setup: EventSetup) -> Strategy:
    f = opts.feedback.resolve()
    return ocp_feedback_strategy(_strategy_solution(opts, setup, f), setup, f)


def _build_ocp_observer_feedback(opts: OCPStrategyOptions, setup: EventSetup) -> Strategy:
    """``ocp_feedback`` on the sensors: the same plan and loops, the loops reading the chain's
    estimator and compensating the engine model plus the learnt ripple."""
    from ..observer_strategies import observer_for

    s = _build_ocp_feedback(opts, setup)
    return dataclasses.replace(
        s, name="ocp_observer_feedback", observer=observer_for(setup),
        description=s.description + ", on the estimated speeds and crank angle, with the "
                                    "learnt ripple")


EVENT_STRATEGIES: dict[str, StrategyKind] = {
    "ocp": StrategyKind("ocp", _parse_ocp_strategy, _build_ocp,
                        "optimal motor torques (torque OCP) as feedforward", _prepare),
    "ocp_observer_feedback": StrategyKind(
        "ocp_observer_feedback", _parse_ocp_feedback_strategy, _build_ocp_observer_feedback,
        "optimal motor torques + transfer-path feedback, on estimates", _prepare),
    "ocp_feedback": StrategyKind("ocp_feedback", _parse_ocp_feedback_strategy,
                                 _build_ocp_feedback,
                                 "optimal motor torques + transfer-path feedback", _prepare),
}
"""The strategies the torque-OCP kind provides to :mod:`hevopt.strategies` (through
:mod:`hevopt.kinds.ocp`)."""
