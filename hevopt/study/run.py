"""One sample of a study: the base problem with the sample's values, solved, its metrics kept.

Event and compare bases run here on the nominal event plans (:class:`EventContext`, built once
and shared by every sample of a worker): one simulation per event and strategy, on a plant that
differs from the controller's model by the sample (``vehicle.*`` values are the car that is
built, ``plant.*`` the ripple, crank-angle error, stiffness and mass factors of the base's
``[robustness]`` plants, all at once). Without ``retune`` the controller is the one shipped: its
gains, plans and model are the nominal vehicle's. With ``retune`` (and for a sample that changes
the base problem's own values, such as the cruising speed) the controller is designed for the
sample: events re-planned, gain-tuning problems solved on the sample's vehicle, OCPs re-solved.

Other kinds are solved as the CLI solves them (the kind's ``solve``) and their metrics read from
the result's JSON form at dotted paths (``two_mass.peak_hz``).

A sample whose values are bad input (a negative stiffness: :class:`ProblemError`) or that has no
solution (:class:`NoSolutionError`, a simulation that diverges, an engine that never reaches idle)
is recorded as failed, with the reason; nothing is dropped.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import NoSolutionError, ProblemError
from ..params import VehicleParams, parse_vehicle
from ..plant import DRIVELINE
from ..sensors import IDEAL
from ..simulate import PlantPerturbation
from ..strategies import FeedbackOptions, Strategy
from .apply import apply_sample

__all__ = ["EventContext", "SampledPlant", "StudyTask", "build_event_context", "metric_at",
           "run_sample", "task_digest"]


@dataclass(frozen=True)
class SampledPlant(PlantPerturbation):
    """A perturbed plant whose vehicle is the sample's (``plant``), not the controller's."""

    plant: VehicleParams | None = None

    def plant_vehicle(self, v: VehicleParams) -> VehicleParams:
        return PlantPerturbation.plant_vehicle(self, self.plant if self.plant is not None else v)


@dataclass(frozen=True)
class EventContext:
    """The nominal controller of an event or compare base: plans and built strategies."""

    vehicle: VehicleParams
    options: Mapping[str, Any]
    """Each strategy's options with its gain-tuning problems solved (f as a number)."""
    raw_options: Mapping[str, Any]
    """The options as parsed (for telling whether a sample changed them)."""
    setups: Mapping[str, Any]
    strategies: Mapping[str, Mapping[str, Strategy]]


@dataclass(frozen=True)
class StudyTask:
    """What every sample of a study needs (shipped once to each worker).

    Attributes
    ----------
    label
        The study file, naming a sample in messages (``<file>: sample 17``).
    kind
        The base problem's kind.
    base_file
        The base problem file (its includes are relative to its folder).
    base_data, vehicle_data
        The base problem's tables (without ``vehicle``) and the vehicle file's.
    metrics
        Event and compare: metric names of :class:`hevopt.metrics.EventMetrics`; other kinds:
        dotted paths in the result's JSON form.
    retune
        Design the controller for each sample (see the module).
    nominal
        The nominal controller (event and compare bases).
    """

    label: str
    kind: str
    base_file: Path
    base_data: Mapping[str, Any]
    vehicle_data: Mapping[str, Any]
    metrics: tuple[str, ...]
    retune: bool = False
    nominal: EventContext | None = None


def _kinds(names: tuple[str, ...], file: Path) -> dict[str, Any]:
    from ..strategies import strategy_kind

    return {n: strategy_kind(n, file) for n in names}


def _setup(spec: Any, es: Any, vehicle: VehicleParams) -> Any:
    """An event planned on ``vehicle`` on the plant and with the sensors the problem names, as
    the CLI plans it."""
    from ..simulate import event_setup

    return event_setup(es, vehicle, getattr(spec, "plant", None) or DRIVELINE,
                       getattr(spec, "sensors", None) or IDEAL)


def _build(spec: Any, vehicle: VehicleParams, options: Mapping[str, Any], file: Path
           ) -> tuple[dict[str, Any], dict[str, dict[str, Strategy]]]:
    """Plan every event on ``vehicle`` and build every strategy (OCPs solved first)."""
    setups = {ev: _setup(spec, es, vehicle) for ev, es in spec.events.items()}
    kinds = _kinds(spec.strategies, file)
    prepare: dict[Any, list[tuple[Any, Any]]] = {}
    for name, kind in kinds.items():
        if kind.prepare is not None:
            prepare.setdefault(kind.prepare, []).extend((options[name], s)
                                                        for s in setups.values())
    for fn, items in prepare.items():
        fn(items)
    built = {ev: {name: kinds[name].build(options[name], s) for name in spec.strategies}
             for ev, s in setups.items()}
    return setups, built


def build_event_context(problem: Any) -> EventContext:
    """The nominal controller of an event or compare problem (gains tuned, OCPs solved)."""
    from ..kinds.tuned_gain import resolve_tunings

    spec = problem.spec
    options = resolve_tunings(spec.strategy_options)
    setups, built = _build(spec, problem.vehicle, options, problem.file)
    return EventContext(vehicle=problem.vehicle, options=options,
                        raw_options=dict(spec.strategy_options), setups=setups,
                        strategies=built)


def _retuned(options: Any, vehicle: VehicleParams) -> Any:
    """Options with each gain-tuning problem solved anew on ``vehicle``."""
    if isinstance(options, FeedbackOptions):
        if options.tuning is None and options.problem is not None:  # the default gain
            from ..kinds.tuned_gain import resolve_tunings
            from ..strategies import default_gain_on

            return resolve_tunings({"f": default_gain_on(vehicle)})["f"]
        if options.tuning is None:
            return options
        from ..config import read_toml
        from ..problem import kind_module, problem_from_dict

        data = {k: v for k, v in read_toml(options.tuning).items() if k != "vehicle"}
        tuning = problem_from_dict(data, vehicle=vehicle, base_dir=options.tuning.parent,
                                   name=options.tuning.stem)
        result = kind_module(tuning.kind).solve(tuning)
        f = result.gains.controller.f if result.gains is not None else None
        if f is None:
            raise NoSolutionError(f"the gain-tuning problem {options.tuning.name} gave no gain f "
                                  "on the sample's vehicle")
        return dataclasses.replace(options, gain_f=float(f))
    if dataclasses.is_dataclass(options) and not isinstance(options, type):
        changes = {f.name: _retuned(getattr(options, f.name), vehicle)
                   for f in dataclasses.fields(options)
                   if isinstance(getattr(options, f.name), FeedbackOptions)}
        return dataclasses.replace(options, **changes) if changes else options
    return options


def _sample_problem(task: StudyTask, base: dict[str, Any], vehicle: Any, index: int) -> Any:
    from ..problem import problem_from_dict

    return problem_from_dict(base, vehicle=vehicle, base_dir=task.base_file.parent,
                             name=f"{task.label}: sample {index}")


def _warm_ocps(task: StudyTask, spec: Any, vehicle: VehicleParams,
               options: Mapping[str, Any]) -> None:
    """The OCPs of the ``ocp`` and ``ocp_feedback`` strategies designed on ``vehicle``,
    re-solved from the nominal's on the worker's parametric NLP (one per event and OCP,
    :class:`hevopt.ocp.warm.OCPResolver`) and handed to the strategies' memo, so that the
    build finds them solved. One that fails is left to the build (which solves it cold and
    reports it)."""
    from ..kinds import ocp_strategies as os_
    from ..ocp.warm import OCPResolver
    from .execute import worker_context

    ctx = task.nominal
    assert ctx is not None
    for name in spec.strategies:
        opts = options.get(name)
        if not isinstance(opts, os_.OCPStrategyOptions):
            continue
        f = opts.feedback.resolve() if opts.feedback is not None else None
        for ev, es in spec.events.items():
            setup = _setup(spec, es, vehicle)
            key, ocp, tr = os_._strategy_job(opts, setup, f)
            if key in os_._SOLVED or ev not in ctx.setups or tr.solver != "ipopt":
                continue
            nominal = ctx.setups[ev]
            nkey = os_._strategy_job(opts, nominal, f)[0]  # one resolver per nominal OCP

            def build(ocp: Any = ocp, tr: Any = tr, nominal: Any = nominal) -> Any:
                try:
                    return OCPResolver.build(ocp, nominal, tr)
                except NoSolutionError:
                    return None

            resolver = worker_context(f"ocp-resolver:{task_digest(task)}:{nkey!r}", build)
            if resolver is None or not resolver.serves(ocp, tr):
                continue
            try:
                os_._SOLVED[key] = resolver.solve(setup)[0]
            except NoSolutionError:
                continue


def _run_events(task: StudyTask, index: int, base: dict[str, Any], vdata: dict[str, Any],
                plant: Mapping[str, float]) -> tuple[dict[str, Any], dict[str, str | None]]:
    from ..kinds.tuned_gain import resolve_tunings
    from ..simulate import run_event

    ctx = task.nominal
    assert ctx is not None
    label = f"{task.label}: sample {index}"
    car = ctx.vehicle if vdata == task.vehicle_data else parse_vehicle(vdata, label)
    if task.retune or base != task.base_data:
        designed_on = car if task.retune else ctx.vehicle
        problem = _sample_problem(task, base, designed_on, index)
        spec = problem.spec
        if task.retune:
            options = {n: _retuned(o, car) for n, o in spec.strategy_options.items()}
        elif dict(spec.strategy_options) == dict(ctx.raw_options):
            options = dict(ctx.options)
        else:
            options = resolve_tunings(spec.strategy_options)
        _warm_ocps(task, spec, designed_on, options)
        setups, built = _build(spec, designed_on, options, problem.file)
        events, names = tuple(spec.events), spec.strategies
    else:
        designed_on, setups, built = ctx.vehicle, ctx.setups, ctx.strategies
        events, names = tuple(ctx.setups), tuple(next(iter(ctx.strategies.values())))
    pert = SampledPlant(label="sample", ripple_scale=plant["ripple_scale"],
                        crank_error_rad=math.radians(plant["crank_error_deg"]),
                        k_b_scale=plant["k_b_scale"], mass_scale=plant["mass_scale"],
                        plant=None if car is designed_on else car)
    metrics: dict[str, Any] = {}
    runs: dict[str, str | None] = {}
    for ev in events:
        for name in names:
            where = f"{ev}.{name}"
            try:
                run = run_event(setups[ev], built[ev][name], pert)
            except NoSolutionError as exc:
                runs[where] = str(exc)
                metrics.update({f"{where}.{m}": None for m in task.metrics})
                continue
            runs[where] = run.failure
            values = run.metrics.to_dict()
            metrics.update({f"{where}.{m}": values.get(m) for m in task.metrics})
    return metrics, runs


def metric_at(doc: Any, path: str) -> Any:
    """The value at a dotted ``path`` of a result's JSON form; ``KeyError`` if it has none."""
    node = doc
    for part in path.split("."):
        if isinstance(node, dict) and part in node:
            node = node[part]
        elif isinstance(node, list) and part.isdigit() and int(part) < len(node):
            node = node[int(part)]
        else:
            raise KeyError(path)
    return node


def _ocp_resolver(task: StudyTask) -> Any:
    """The torque-OCP base's NLP built with the vehicle's numbers as parameters and solved on
    the nominal vehicle (:class:`hevopt.ocp.warm.OCPResolver`); ``None`` when the nominal has
    no solution (each sample is then solved cold)."""
    from dataclasses import replace

    from ..kinds.tuned_gain import resolve_tunings
    from ..ocp.warm import OCPResolver
    from ..simulate import event_setup

    problem = _sample_problem(task, dict(task.base_data), dict(task.vehicle_data), 0)
    spec = problem.spec
    spec = replace(spec, strategy_options=resolve_tunings(spec.strategy_options))
    ocp = replace(spec, ocp=spec.planned_ocp()).ocp
    try:
        return OCPResolver.build(ocp, event_setup(spec.event, problem.vehicle),
                                 spec.transcription)
    except NoSolutionError:
        return None


def without_unread_sweep(problem: Any, metrics: Sequence[str]) -> Any:
    """A torque-OCP sample without its base's Pareto sweep when no metric reads it (a
    ``pareto`` path): each sweep point is a solve from the compensation strategy, most of a
    sample's time (``crank-ocp.toml``: three points of 113-128 iterations beside a warm re-solve
    of 5), for rows the study does not collect."""
    if any(m.split(".", 1)[0] == "pareto" for m in metrics):
        return problem
    spec = dataclasses.replace(problem.spec, pareto_crank_times_s=())
    return dataclasses.replace(problem, spec=spec)


def task_digest(task: StudyTask) -> str:
    """A digest of what a study's samples start from (the key of a worker's kept objects)."""
    import hashlib
    import json

    text = json.dumps({"kind": task.kind, "base_file": str(task.base_file),
                       "base": task.base_data, "vehicle": task.vehicle_data}, sort_keys=True,
                      default=str)
    return hashlib.sha256(text.encode()).hexdigest()


def _run_kind(task: StudyTask, index: int, base: dict[str, Any], vdata: dict[str, Any]
              ) -> dict[str, Any]:
    from ..problem import kind_module

    problem = _sample_problem(task, base, vdata, index)
    if task.kind == "torque-ocp":
        from .execute import worker_context

        problem = without_unread_sweep(problem, task.metrics)
        # one NLP a worker, re-solved for each sample from the nominal solution
        resolver = worker_context(f"ocp-resolver:{task_digest(task)}",
                                  lambda: _ocp_resolver(task))
        result = kind_module(problem.kind).solve(problem, resolver=resolver)
    else:
        result = kind_module(problem.kind).solve(problem)
    doc = result.to_dict()
    out = {}
    for path in task.metrics:
        try:
            v = metric_at(doc, path)
        except KeyError:
            raise NoSolutionError(f"the {task.kind} result has no '{path}' (metrics name "
                                  "dotted paths of its result.json)") from None
        out[path] = float(v) if isinstance(v, int | float) and not isinstance(v, bool) else v
    return out


def run_sample(task: StudyTask, item: tuple[int, Mapping[str, Any]]) -> dict[str, Any]:
    """Solve sample ``item = (index, values)``; its record (see :mod:`hevopt.study.store`).

    The record: ``sample``, ``values`` (by key), ``status`` (``"ok"`` or ``"failed"``),
    ``reason`` (why it failed, else ``None``), ``metrics`` (by dotted name; ``None`` where a run
    failed), ``runs`` (event and compare: each ``<event>.<strategy>``'s failure or ``None``) and
    ``wall_time_s``.
    """
    index, values = item
    t0 = time.perf_counter()
    metrics: dict[str, Any] = {}
    runs: dict[str, str | None] = {}
    reason: str | None = None
    try:
        base, vdata, plant = apply_sample(task.base_data, task.vehicle_data, values)
        if task.nominal is not None:
            metrics, runs = _run_events(task, index, base, vdata, plant)
            failed = {k: v for k, v in runs.items() if v}
            if failed:
                reason = "; ".join(f"{k}: {v}" for k, v in failed.items())
        else:
            metrics = _run_kind(task, index, base, vdata)
    except ProblemError as exc:
        reason = f"bad values: {exc}"
    except NoSolutionError as exc:
        reason = f"no solution: {exc}"
    return {"sample": index, "values": dict(values), "status": "failed" if reason else "ok",
            "reason": reason, "metrics": metrics, "runs": runs,
            "wall_time_s": time.perf_counter() - t0}
