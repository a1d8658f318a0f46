"""``kind = "torque-ocp"``: optimal MG1/MG2 torques for one engine start or stop.

The OCP of :mod:`hevopt.ocp` is solved on the event plant (nominal vehicle), its torques are
replayed by the event controller as feedforward (``ocp``) and with the transfer-path feedback
(``ocp_feedback``), beside the paper's strategies, on the nominal and the perturbed plants;
a sweep over the cranking time gives the Pareto front of peak |a_x| against cranking time
(some of its solves on a Dask worker process beside the main solve,
:mod:`hevopt.kinds.ocp_sweep`; a sweep time equal to the given cranking time is the main solve
itself), and the optimal torques are re-simulated with CVODES. The strategies ``ocp`` and
``ocp_feedback`` (for the event and compare kinds too) are this kind's:
:data:`EVENT_STRATEGIES` (:mod:`hevopt.kinds.ocp_strategies`), which :mod:`hevopt.strategies`
finds here by name.

Tables::

    kind = "torque-ocp"
    event = "start"                       # or "stop"
    strategies = ["uncontrolled", "compensation", "compensation_feedback", "ocp",
                  "ocp_feedback"]          # evaluated beside each other

    [cruise]  [controller]  [simulation]  # as in kind = "event"
    [start]                               # the event (as in kind = "event"); its ramp_time_s
                                          # plans the warm start and the paper's strategies
    [ocp]
    crank_time_s = [0.4, 0.8]             # s: free within bounds, or a number (given)
    ignition = "after-crank"              # start: fire fire_delay_s after the crank ends
    target_rest_crank_deg = 90.0          # stop only, optional
    [ocp.weights]    accel, jerk, torque_rate, energy       (dimensionless)
    [ocp.limits]     wheel_torque_band_nm, battery_power_w, limit_margin, ...
    [ocp.transcription]  method, N, rk4_steps, degree, solver, hessian, tol, max_iter

    [strategy.compensation_feedback]      # gain_f / gains / tuning
    [strategy.ocp_feedback]               # gain_f / gains / tuning
    [robustness]                          # as in kind = "compare"
    [pareto]
    crank_time_s = [0.3, 0.4, 0.6, 0.8]   # optional sweep (given cranking times)

Outputs: ``result.json`` (:class:`OCPResult`; ``ocp.*``: ``ocp.status`` hevopt's word and
``ocp.solver_status`` the solver's, ``ocp.iterations`` counts every solver run, ``ocp.phases``
each phase (first solve, polish, sweep) with its iterations, status, solver_status and wall
time, see :mod:`hevopt.ocp.phases`; ``events.<event>.<strategy>.<metric>``, ``robustness``,
``pareto`` (status and solver_status likewise), ``resimulation``), ``trajectory.csv`` +
``trajectory.json`` (the lookup table of :func:`hevopt.ocp.write_lookup_table`),
``timeseries.npz`` and figures.
"""

from __future__ import annotations

import json
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from ..config import Table
from ..errors import NoSolutionError
from ..metrics import METRIC_UNITS, EventMetrics, Target
from ..ocp import (
    OCPSolution,
    Resimulation,
    TorqueOCP,
    Transcription,
    build_event_nlp,
    ocp_feedback_strategy,
    ocp_strategy,
    resimulate,
    solve_event_ocp,
    write_lookup_table,
)
from ..ocp.phases import attempt_phases, describe, solve_phases, sweep_phase, total_iterations
from ..ocp.startcheck import check_start_limits
from ..problem import Problem, ProblemContext
from ..records import ProblemRecord, Record, Status, attachment
from ..results import atomic_write
from ..simulate import EVENTS, EventRun, EventSetup, EventSpec, PlantPerturbation
from ..strategies import (
    Strategy,
    gain_lines,
    known_strategies,
    parse_feedback_gain,
    strategy_kind,
)
from .event import _event_spec, _fmt, _perturbations, parse_settings
from .event_records import StrategyRecord, TimeseriesRef, TrajectoryRef
from .ocp_records import OCPBlock, ParetoRow, PhaseRecord, solver_outcome
from .ocp_strategies import EVENT_STRATEGIES, parse_ocp_table
from .ocp_sweep import solve_points, solve_task, sweep_workers
from .targets import NO_TARGETS, TargetsSpec, ocp_feedback_targets, parse_targets

__all__ = ["EVENT_STRATEGIES", "OCPProblemSpec", "OCPResult", "parse", "solve", "summary",
           "write_outputs"]

_OCP_STRATEGIES = ("ocp", "ocp_feedback")


@dataclass(frozen=True)
class OCPProblemSpec:
    """A parsed torque-OCP problem.

    Attributes
    ----------
    event
        The event spec (its ramp time plans the warm start and the paper's strategies).
    ocp
        The OCP.
    transcription
        How it is solved.
    strategies, strategy_options
        Strategies evaluated beside each other and their parsed options.
    perturbations
        Plants of the robustness study.
    pareto_crank_times_s
        Cranking times of the Pareto sweep (empty for none).
    targets
        The limits the file sets (:mod:`hevopt.kinds.targets`; none by default).
    """

    event: EventSpec
    ocp: TorqueOCP
    transcription: Transcription
    strategies: tuple[str, ...]
    strategy_options: Mapping[str, Any]
    perturbations: tuple[PlantPerturbation, ...]
    pareto_crank_times_s: tuple[float, ...] = ()
    targets: TargetsSpec = NO_TARGETS

    def planned_ocp(self) -> TorqueOCP:
        """The OCP as it is planned: with a robustness term and ``ocp_feedback`` among the
        strategies, its ripple path in closed loop with that strategy's ``f``."""
        ocp = self.ocp
        if ocp.weights.robust and ocp.feedback_gain is None and \
                "ocp_feedback" in self.strategies:
            from .tuned_gain import resolve_tunings

            fb = resolve_tunings({"f": self.strategy_options["ocp_feedback"]})["f"]
            ocp = replace(ocp, feedback_gain=fb.resolve())
        return ocp

    def to_dict(self) -> dict[str, Any]:
        return {"event": self.event, "ocp": self.ocp, "transcription": self.transcription,
                "strategies": list(self.strategies),
                "robustness": [p.to_dict() for p in self.perturbations],
                "pareto_crank_times_s": list(self.pareto_crank_times_s)} | (
                    {"targets": targets} if (targets := self.targets.to_dict()) else {})


def parse(t: Table, ctx: ProblemContext) -> OCPProblemSpec:
    """Validate a torque-OCP problem's tables."""
    event = t.string("event", choices=EVENTS)
    names = t.strings("strategies", ("compensation_feedback", "ocp", "ocp_feedback"))
    if len(set(names)) != len(names):
        raise t.error("strategies", list(names), "each strategy once")
    for n in names:
        if n not in known_strategies():
            raise t.error("strategies", list(names),
                          "allowed: " + ", ".join(repr(s) for s in known_strategies()))
    st = t.table("strategy", None)
    options: dict[str, Any] = {}
    for n in names:
        sub = st.table(n, None) if st is not None else None
        if n == "ocp":
            if sub is not None:
                sub.done()
            options[n] = None
        elif n == "ocp_feedback":
            options[n] = parse_feedback_gain(sub, ctx, n)
        else:
            options[n] = strategy_kind(n, ctx.file, "strategies").parse(sub, ctx)
    if st is not None:
        st.done()
    from .tuned_gain import load_tunings

    load_tunings(options)  # in full, with their vehicles: errors now, not after a long run
    cruise, ctrl, substeps = parse_settings(t)
    spec = _event_spec(t.sub(event), event, cruise, ctrl, substeps)
    other = "stop" if event == "start" else "start"
    if t.has(other):
        raise t.error(other, t.raw(other), f"the problem solves the '{event}' event only")
    ot = t.sub("ocp")
    fields = parse_ocp_table(ot, event)
    ot.done()
    tr = fields.pop("transcription")
    ct = fields.pop("crank_time_s", (spec.ramp_time_s, spec.ramp_time_s))
    if ct[1] >= spec.duration_s:
        raise ot.error("crank_time_s", list(ct), f"a cranking time shorter than the event's "
                       f"duration_s ({spec.duration_s:g} s) is expected")
    ocp = TorqueOCP(event=event, crank_time_s=ct, **fields)
    if tr.N is not None:
        h = (spec.pre_time_s + spec.duration_s) / tr.N
        if ct[1] > spec.duration_s - h:
            raise ot.error("crank_time_s", list(ct), f"at least one interval of {h * 1e3:.3g} ms "
                           "(N) is expected after the cranking time")
        if ct[0] < 3 * h:
            raise ot.error("crank_time_s", list(ct), f"at least 3 intervals of {h * 1e3:.3g} ms "
                           "(N) are expected in the cranking time")
    perturbations = _perturbations(t.table("robustness", None))
    pt = t.table("pareto", None)
    sweep: tuple[float, ...] = ()
    if pt is not None:
        sweep = tuple(sorted(pt.numbers("crank_time_s", positive=True, min_length=1)))
        if sweep[-1] >= spec.duration_s:
            raise pt.error("crank_time_s", list(sweep), "cranking times shorter than the "
                           f"event's duration_s ({spec.duration_s:g} s) are expected")
        pt.done()
    return OCPProblemSpec(event=spec, ocp=ocp, transcription=tr, strategies=tuple(names),
                          strategy_options=options, perturbations=perturbations,
                          pareto_crank_times_s=sweep, targets=parse_targets(t, tuple(names)))


@dataclass(frozen=True)
class OCPResult(Record):
    """Result of a torque-OCP problem; ``to_json()`` is what ``result.json`` holds.

    Attributes
    ----------
    ocp
        The OCP's outcome: status, objective, the solver phases behind it
        (:mod:`hevopt.ocp.phases`: first solve, polish with a free cranking time, the sweep;
        ``iterations`` is their total), the problem solved.
    events
        Nominal metrics by event and strategy (one event).
    robustness
        Metrics by event, strategy and plant label (``nominal`` included).
    targets
        The targets for ``ocp_feedback`` against ``compensation_feedback`` by plant.
    pareto
        Sweep points: cranking time, status, objective, peak |a_x| of ``ocp`` replayed on the
        nominal plant, MG1 and battery peak power, binding constraints.
    resimulation
        The optimal torques re-simulated with CVODES.
    solution, runs, setup, source
        Not in the JSON form: the optimal torques (:class:`hevopt.ocp.OCPSolution`), the
        nominal event runs by strategy (time series and metrics), the event setup they ran
        on, the live problem.
    """

    kind: str
    status: Status
    problem: ProblemRecord
    ocp: OCPBlock
    metric_units: Mapping[str, str]
    events: Mapping[str, Mapping[str, EventMetrics]]
    robustness: Mapping[str, Mapping[str, Mapping[str, EventMetrics]]]
    targets: Mapping[str, Target]
    strategies: Mapping[str, StrategyRecord]
    pareto: tuple[ParetoRow, ...]
    resimulation: Resimulation | None
    trajectory: TrajectoryRef
    timeseries: TimeseriesRef
    stats: Mapping[str, Any]
    solution: OCPSolution | None = attachment()
    runs: Mapping[str, EventRun] = attachment(default_factory=dict)
    setup: EventSetup | None = attachment()
    source: Problem | None = attachment()

    @classmethod
    def build(cls, problem: Problem, sol: OCPSolution, runs: Mapping[str, EventRun],
              robustness: Mapping[str, Mapping[str, EventMetrics]],
              pareto: Sequence[ParetoRow], resimulation: Resimulation | None, setup: EventSetup,
              stats: Mapping[str, Any], phases: Sequence[Mapping[str, Any]]) -> OCPResult:
        """The result of the solution ``sol``, the strategies' nominal ``runs`` and
        ``robustness`` metrics (by strategy and plant), the sweep and the re-simulation."""
        ev = sol.ocp.event
        return cls(
            kind="torque-ocp", status=Status.SOLVED, problem=problem.record(),
            ocp=OCPBlock.of(sol, phases), metric_units=dict(METRIC_UNITS),
            events={ev: {name: run.metrics for name, run in runs.items()}},
            robustness={ev: dict(robustness)}, targets=ocp_feedback_targets(
                problem.spec.targets.ocp_feedback, robustness),
            strategies={n: StrategyRecord.of(r.strategy) for n, r in runs.items()},
            pareto=tuple(pareto), resimulation=resimulation,
            trajectory=TrajectoryRef(csv="trajectory.csv", json="trajectory.json"),
            timeseries=TimeseriesRef(file="timeseries.npz",
                                     key="<strategy>.<signal>; time in t_s"),
            stats=dict(stats), solution=sol, runs=dict(runs), setup=setup, source=problem)

    @property
    def iterations(self) -> int:
        """Solver iterations of every phase together."""
        return self.ocp.iterations

    @property
    def phases(self) -> tuple[PhaseRecord, ...]:
        return self.ocp.phases

    @property
    def event(self) -> str:
        return self.ocp.problem.event


def _strategy(name: str, spec: OCPProblemSpec, sol: OCPSolution, setup: Any) -> Strategy:
    if name == "ocp":
        return ocp_strategy(sol, setup)
    if name == "ocp_feedback":
        return ocp_feedback_strategy(sol, setup, spec.strategy_options[name].resolve())
    return strategy_kind(name).build(spec.strategy_options[name], setup)


def _eval_setup(plan: Any, sol: OCPSolution) -> Any:
    """The setup the strategies are simulated on: for a start, the ramp (and so the ignition)
    at the OCP's cranking time; for a stop, the planned one (the fuel cut is at t = 0)."""
    from ..simulate import with_spec

    if plan.spec.event == "start" and abs(plan.spec.ramp_time_s - sol.crank_time_s) > 1e-12:
        return with_spec(plan, ramp_time_s=sol.crank_time_s)
    return plan


def solve(problem: Problem, *, progress: bool = False, resolver: Any = None) -> OCPResult:
    """Solve the OCP, replay it beside the other strategies, sweep, re-simulate.

    ``resolver``: a study worker's :class:`hevopt.ocp.warm.OCPResolver` (its NLP re-used and
    its nominal solution the warm start, when it solves this OCP)."""
    from ..simulate import NOMINAL, event_setup, run_event

    spec: OCPProblemSpec = problem.spec
    t0 = time.perf_counter()
    plan = event_setup(spec.event, problem.vehicle)
    # limits the steady start already breaks: exit 3 at once, before the feedback's tuning
    # and the NLP's build
    check_start_limits(spec.ocp, plan)
    from .tuned_gain import resolve_tunings

    spec = replace(spec, strategy_options=resolve_tunings(spec.strategy_options))
    spec = replace(spec, ocp=spec.planned_ocp())
    if resolver is not None and resolver.serves(spec.ocp, spec.transcription):
        nlp, _ = resolver.nlp_for(plan)
    else:
        resolver = None
        nlp = build_event_nlp(spec.ocp, plan, spec.transcription)
    if progress:
        print(f"  torque OCP ({spec.ocp.event}): N = {nlp.N}, {spec.transcription.method}, "
              f"{spec.transcription.solver}; NLP built in {nlp.build_time_s:.2f} s", flush=True)
    # the sweep's worker starts after the build: it finds the compiled stage functions in the
    # cache
    sweep = _start_sweep(spec, plan)
    try:
        sol = (resolver.solve(plan, nlp=nlp, progress=progress)[0] if resolver is not None
               else solve_event_ocp(spec.ocp, plan, spec.transcription, nlp=nlp,
                                    progress=progress))
        if progress:
            print(f"  solved: {sol.status}, objective {sol.objective:.6g}, "
                  f"{describe(solve_phases(sol.stats))}; cranking time {sol.crank_time_s:.3f} s",
                  flush=True)
        setup = _eval_setup(plan, sol)
        runs: dict[str, EventRun] = {}
        robustness: dict[str, dict[str, EventMetrics]] = {}
        for name in spec.strategies:
            strategy = _strategy(name, spec, sol, setup)
            run = run_event(setup, strategy, NOMINAL)
            runs[name] = run
            by = {"nominal": run.metrics}
            for pert in spec.perturbations:
                by[pert.label] = run_event(setup, strategy, pert).metrics
            robustness[name] = by
            if progress:
                print(f"  {name:22s} peak |a_x| {run.metrics.peak_abs_accel:.3f} m/s^2", flush=True)
        resim = resimulate(sol, nlp)
        solved = _finish_sweep(spec, plan, nlp, sweep, progress)
        pareto: list[ParetoRow] = []
        points: list[dict[str, Any]] = []
        for T in spec.pareto_crank_times_s:
            s, where = (sol, "main solve") if T in sweep.same else solved[T]
            spent = attempt_phases(s)
            if isinstance(s, NoSolutionError) and not (
                    s.solver_status and "Infeasible" in s.solver_status):
                # the compensation strategy's warm start was not good enough: start again from
                # the optimal solution, its phases stretched to T (starting there first was
                # measured: no faster overall, and other local optima)
                try:
                    s = solve_event_ocp(spec.ocp, plan, spec.transcription, nlp=nlp,
                                        crank_time_s=(T, T), warm=sol)
                except NoSolutionError as exc:
                    s = exc
                spent += attempt_phases(s)
                where = "here" if where == "here" else f"{where}, then here"
            missed = isinstance(s, NoSolutionError)
            points.append({"crank_time_s": T, "where": where,
                           "status": Status.NO_SOLUTION.value if missed else s.status,
                           "solver_status": s.solver_status if missed else s.status,
                           "iterations": total_iterations(spent),
                           "wall_time_s": sum(p["wall_time_s"] for p in spent),
                           "attempts": 1 if where == "main solve" else len(
                               [p for p in spent if p["phase"] == "first solve"])})
            if isinstance(s, NoSolutionError):
                pareto.append(ParetoRow(crank_time_s=T, status=Status.NO_SOLUTION,
                                        solver_status=s.solver_status, message=str(s)))
                if progress:
                    print(f"  pareto T = {T:.3f} s: no solution", flush=True)
                continue
            st = _eval_setup(plan, s)
            r = run_event(st, ocp_strategy(s, st), NOMINAL)
            win = s.t_s[:-1] >= 0
            row = ParetoRow(
                crank_time_s=T, status=solver_outcome(s.status), solver_status=s.status,
                objective=float(s.objective), iterations=int(s.iterations),
                solve_time_s=float(s.solve_time_s), peak_abs_accel=r.metrics.peak_abs_accel,
                planned_peak_abs_accel=float(np.max(np.abs(s.outputs["a_x"][win]))),
                mg1_peak_power_w=r.metrics.mg1_peak_power_w,
                battery_peak_power_w=r.metrics.battery_peak_power_w,
                duration_s=r.metrics.duration_s,
                binding=tuple(b["constraint"] for b in s.stats.get("binding", [])))
            pareto.append(row)
            if progress:
                print(f"  pareto T = {T:.3f} s: peak |a_x| {row.peak_abs_accel:.4f} m/s^2, "
                      f"MG1 {(row.mg1_peak_power_w or 0.0) / 1e3:.1f} kW", flush=True)
    finally:
        sweep.stop()
    stats = {"wall_time_s": time.perf_counter() - t0, "sweep": sweep.summary()}
    below = _sweep_below_plan(spec, sol, pareto)
    if below is not None:
        stats["sweep_below_plan"] = below
    phases = solve_phases(sol.stats)
    if points:
        phases.append(sweep_phase(points))
    return OCPResult.build(problem, sol, runs, robustness, pareto, resim, setup, stats, phases)


def _sweep_below_plan(spec: OCPProblemSpec, sol: OCPSolution, pareto: list[ParetoRow]
                      ) -> dict[str, Any] | None:
    """With a free cranking time, the sweep point (within the bounds) whose objective is below
    the plan's, if any: the free-time solve then ended in a local optimum (the objective has
    many), and the user should know a better plan exists."""
    lo, hi = spec.ocp.crank_time_s
    rows = [r for r in pareto if r.objective is not None and lo <= r.crank_time_s <= hi
            and r.objective < sol.objective * (1 - 1e-9)] if hi > lo else []
    if not rows:
        return None
    best = min(rows, key=lambda r: r.objective or 0.0)
    return {"crank_time_s": best.crank_time_s, "objective": best.objective,
            "plan_crank_time_s": sol.crank_time_s, "plan_objective": sol.objective}


@dataclass
class _Sweep:
    """How the Pareto sweep's solves are shared: ``same`` are the main solve itself (the given
    cranking time), ``worker`` solves ``there`` on a Dask worker process (:mod:`.ocp_sweep`),
    ``local`` are solved here after the main solve."""

    same: frozenset[float]
    local: tuple[float, ...]
    there: tuple[float, ...] = ()
    worker: Any = None
    """The :class:`hevopt.study.execute.Background` job solving ``there``."""

    def stop(self) -> None:
        if self.worker is not None:
            self.worker.stop()

    def summary(self) -> dict[str, Any]:
        w = self.worker
        return {"same_as_main_solve": sorted(self.same), "here": list(self.local),
                "second_process": list(self.there),
                "second_process_error": w.error if w is not None else None}


def _start_sweep(spec: OCPProblemSpec, plan: EventSetup) -> _Sweep:
    lo, hi = spec.ocp.crank_time_s
    same = frozenset(T for T in spec.pareto_crank_times_s if hi == lo and T == lo)
    todo = [T for T in spec.pareto_crank_times_s if T not in same]
    if not todo or sweep_workers() == 0:
        return _Sweep(same, tuple(todo))
    from ..study.execute import Background

    # the main solve counts as about one and a half sweep solves when the cranking time is
    # free (crank-ocp.toml: 188 iterations, polish 2, against 113-128 a sweep point), one when
    # it is given; the worker takes about half of the whole, and the sweep's first times
    own = 1.5 if hi > lo else 1.0
    k = max(1, min(len(todo), int((len(todo) + own) / 2)))
    there = tuple(todo[:k])
    worker = Background(solve_task, [(spec.ocp, plan, spec.transcription)],
                        [(i, (0, T)) for i, T in enumerate(there)])
    return _Sweep(same, tuple(todo[k:]), there, worker)


def _finish_sweep(spec: OCPProblemSpec, plan: EventSetup, nlp: Any, sweep: _Sweep,
                  progress: bool) -> dict[float, tuple[OCPSolution | NoSolutionError, str]]:
    """The sweep's solutions (or why there is none) and where each was solved (``"here"``,
    ``"second process"``): this process's share, then the worker's (what it could not solve,
    its process dead, is solved here)."""
    out: dict[float, tuple[OCPSolution | NoSolutionError, str]] = {}

    def take(rows: list[dict[str, Any]], where: str) -> None:
        for r in rows:
            out[r["T"]] = (r["solution"] if "solution" in r else r["error"], where)

    take(solve_points(spec.ocp, plan, spec.transcription, sweep.local, nlp=nlp), "here")
    if sweep.worker is not None:
        if progress:
            n = len(sweep.there)
            print(f"  waiting for {n} sweep solve{'s' if n > 1 else ''} in a second process",
                  flush=True)
        done = sweep.worker.results()
        take([done[i] for i in sorted(done)], "second process")
        missed = [T for i, T in enumerate(sweep.there) if i not in done]
        if missed:  # the worker failed: the same solves here
            if progress:
                print(f"  the second process failed ({sweep.worker.error}); solving "
                      f"{len(missed)} here", flush=True)
            take(solve_points(spec.ocp, plan, spec.transcription, missed, nlp=nlp), "here")
    return out


TIMESERIES = ("a_x", "jerk", "w_e", "w_ref", "w_mg1", "w_mg2", "theta_e", "T_shaft", "T_mg1",
              "T_mg2", "T1_cmd", "T2_cmd", "P_mg1", "P_mg2", "fired")


def write_timeseries(result: OCPResult, path: Path) -> Path:
    """Nominal runs' time series: ``t_s`` and ``<strategy>.<signal>`` (SI units)."""
    arrays: dict[str, np.ndarray] = {}
    first = next(iter(result.runs.values()))
    arrays["t_s"] = first.t_s
    for name, run in result.runs.items():
        for sig in TIMESERIES:
            arrays[f"{name}.{sig}"] = np.asarray(run.signals[sig], dtype=float)
    arrays["meta"] = np.array(json.dumps({"problem": result.problem.name,
                                          "key": "<strategy>.<signal>; time in t_s"}))

    def writer(tmp: Path) -> None:
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, **arrays)

    return atomic_write(path, writer)


def write_outputs(result: OCPResult, out: Path, *, figures: bool = True) -> list[Path]:
    """``result.json``, the lookup table, ``timeseries.npz`` and the figures, as one set
    (:class:`hevopt.outputs.OutputSet`)."""
    from ..outputs import OutputSet

    with OutputSet(out) as s:
        s.result(result)
        write_lookup_table(result.solution, result.setup, s.path("trajectory.csv"),
                           s.path("trajectory.json"))
        write_timeseries(result, s.path("timeseries.npz"))
        if figures:
            from ..plots.ocp import (
                limits_figure,
                pareto_figure,
                strategies_figure,
                torques_figure,
            )

            s.figure("ocp_torques.png", torques_figure(result))
            s.figure("ocp_limits.png", limits_figure(result))
            s.figure("ocp_strategies.png", strategies_figure(result))
            if result.pareto:
                s.figure("ocp_pareto.png", pareto_figure(result))
    return s.written


def summary(result: OCPResult) -> str:
    """Solver statistics, the strategies' metrics, the robustness table, the Pareto table."""
    s = result.ocp
    lines = [f"{result.problem.name}: torque-ocp ({s.problem.event}), {result.status}",
             f"  OCP: {s.solver_status}, objective {s.objective:.6g}, {s.solver}, N = {s.N}, "
             f"build {s.build_time_s:.2f} s, solve {s.solve_time_s:.2f} s, cranking time "
             f"{s.crank_time_s:.3f} s",
             f"  {describe(s.phases or solve_phases(s.stats))}"]
    if "free_crank_time_s" in s.stats:
        lines.append(f"  free cranking time {s.stats['free_crank_time_s']:.4f} s, "
                     f"rounded to the controller grid and polished")
    rs = result.resimulation
    if rs is not None:
        lines.append(f"  re-simulated with {rs.integrator}: objective {rs.objective:.6g} "
                     f"(rel. error {rs.objective_rel_error:.1e}), worst constraint "
                     f"{rs.worst_constraint} violation {rs.constraint_violation:.1e}")
    lines.append(f"  {'strategy':22s} {'peak|a_x|':>9s} {'p2p':>6s} {'rms':>6s} {'VDV':>6s} "
                 f"{'jerk':>6s} {'time':>5s} {'P_MG1':>6s} {'P_bat':>6s} {'E_MG1':>6s}")
    lines.append(f"  {'':22s} {'m/s^2':>9s} {'m/s^2':>6s} {'m/s^2':>6s} {'':>6s} "
                 f"{'m/s^3':>6s} {'s':>5s} {'kW':>6s} {'kW':>6s} {'kJ':>6s}")
    for name, m in result.events[result.event].items():
        lines.append(f"  {name:22s} {m.peak_abs_accel:9.4f} {m.p2p_accel:6.3f} "
                     f"{m.rms_accel:6.4f} {m.vdv:6.4f} {m.peak_jerk:6.2f} "
                     f"{_fmt(m.duration_s, '5.2f')} {m.mg1_peak_power_w / 1e3:6.1f} "
                     f"{m.battery_peak_power_w / 1e3:6.1f} {m.mg1_energy_j / 1e3:6.2f}")
    lines += gain_lines(result.strategies)
    robustness = result.robustness[result.event]
    labels = list(next(iter(robustness.values())))
    if len(labels) > 1:
        lines.append("  robustness, peak |a_x| (m/s^2); controllers designed on the nominal "
                     "plant:")
        lines.append(f"  {'strategy':22s} " + " ".join(f"{lb:>10s}" for lb in labels))
        for name, by in robustness.items():
            lines.append(f"  {name:22s} " + " ".join(f"{by[lb].peak_abs_accel:10.4f}"
                                                    for lb in labels))
    tg = result.targets
    if tg:
        met = [lb for lb, v in tg.items() if v.met]
        missed = [lb for lb, v in tg.items() if not v.met]
        lines.append(f"  ocp_feedback meets [targets.ocp_feedback] on {len(met)} of {len(tg)} "
                     "plants" + (f"; it misses on {', '.join(missed)}" if missed else ""))
    below = result.stats.get("sweep_below_plan")
    if below is not None:
        lines.append(f"  note: the sweep's plan at {below['crank_time_s']:.3f} s has a lower "
                     f"objective ({below['objective']:.4g}) than the free-time plan "
                     f"({below['plan_objective']:.4g}): the free-time solve ended in a local "
                     f"optimum")
    if result.pareto:
        lines.append("  Pareto sweep (ocp replayed on the nominal plant):")
        lines.append(f"  {'T_crank':>8s} {'status':>26s} {'peak|a_x|':>9s} {'P_MG1':>6s} "
                     f"{'P_bat':>6s} {'objective':>10s}")
        for r in result.pareto:
            word = r.solver_status or r.status.value
            if r.solved:
                lines.append(f"  {r.crank_time_s:8.3f} {word:>26s} "
                             f"{r.peak_abs_accel:9.4f} {(r.mg1_peak_power_w or 0.0) / 1e3:6.1f} "
                             f"{(r.battery_peak_power_w or 0.0) / 1e3:6.1f} "
                             f"{r.objective or 0.0:10.4g}")
            else:
                lines.append(f"  {r.crank_time_s:8.3f} {word:>26s}   ({r.message})")
    return "\n".join(lines)

