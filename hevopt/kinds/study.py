"""``kind = "study"``: a base problem solved over sampled variants of the vehicle and problem.

Tables::

    kind = "study"
    base = "paper-start-stop.toml"      # any other kind, relative to this file
    vehicle = "reference-vehicle.toml"  # the nominal vehicle (replaces the base's)
    events = ["start"]                  # optional (compare): replaces the base's
    strategies = ["uncontrolled", "compensation"]   # optional (event, compare)
    samples = 256                       # points of the design (SALib's N for sobol sensitivity)
    sampler = "sobol"                   # sobol | lhs | random (scipy.stats.qmc)
    seed = 1
    retune = false                      # design the controller for each sample (see below)
    sensitivity = "rank"                # rank (Spearman) | sobol (SALib's design and indices)
    metrics = ["peak_abs_accel", "vdv"] # optional: event metrics, or dotted result paths

    [[parameter]]
    key = "vehicle.inertia.mass_kg"     # dotted key as the files spell it (hevopt.study.apply)
    distribution = "uniform"            # normal truncnormal uniform lognormal choice grid
    low = 1350.0
    high = 1725.0
    source = "empty car plus driver to gross vehicle mass"

    [requirements]                      # optional: bounds on metrics, per event and strategy
    peak_abs_accel = { max = 0.3 }      # m/s^2

``retune = false`` (the default) keeps the controller an engineer would ship (gains, plans and
model of the nominal vehicle) and asks how it holds up on each sample's car; ``true`` re-tunes
for each sample (event and compare bases). The base's ``[robustness]`` plants are not run: the
study is the robustness study. See :mod:`hevopt.study.run` for what one sample is.

Outputs: ``result.json`` (``study.samples``, ``study.failed``, ``study.stats.<...>``,
``study.probability.<...>``, ``study.sensitivity.<...>``), ``samples.parquet`` and
``samples.csv`` (one row a sample, :mod:`hevopt.study.tables`), ``ecdf.png`` and
``tornado.png``. ``hevopt study extract RESULT SAMPLE`` writes one sample as its own problem.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..config import Table, read_toml
from ..errors import ProblemError
from ..problem import KINDS, Problem, ProblemContext
from ..records import ProblemRecord, Record, attachment
from ..study.apply import check_key
from ..study.spec import SAMPLERS, SENSITIVITY, Parameter, parse_parameter

__all__ = ["DEFAULT_METRICS", "StudyResult", "StudySpec", "parse", "solve", "summary",
           "write_outputs"]

EVENT_KINDS = ("event", "compare")
DEFAULT_METRICS: dict[str, tuple[str, ...]] = {
    "event": ("peak_abs_accel", "vdv", "peak_jerk", "peak_shaft_torque"),
    "compare": ("peak_abs_accel", "vdv", "peak_jerk", "peak_shaft_torque"),
    "analysis": ("two_mass.peak_hz", "closed_loop.attenuation_db"),
    "gain-tuning": ("gain.f", "closed_loop.settling_time_s", "closed_loop.pole_damping_min"),
    "torque-ocp": ("ocp.objective", "ocp.iterations"),
}
"""Metrics of a study that names none, by base kind."""

MAX_SAMPLES = 1_000_000


@dataclass(frozen=True)
class StudySpec:
    """A parsed study (see the module); ``nominal`` is the validated base problem."""

    base_file: Path
    base_kind: str
    base_data: Mapping[str, Any]
    vehicle_file: Path
    vehicle_data: Mapping[str, Any]
    parameters: tuple[Parameter, ...]
    samples: int
    sampler: str
    seed: int
    retune: bool
    sensitivity: str
    metrics: tuple[str, ...]
    requirements: Mapping[str, Mapping[str, float]]
    nominal: Problem = dataclasses.field(compare=False, repr=False)
    overrides: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    """The study's own ``events`` and ``strategies``, when it gives them."""
    digest: str = ""

    @property
    def groups(self) -> tuple[str, ...]:
        """``<event>.<strategy>`` for event and compare bases, else ``("",)``."""
        if self.base_kind not in EVENT_KINDS:
            return ("",)
        s = self.nominal.spec
        return tuple(f"{ev}.{n}" for ev in s.events for n in s.strategies)

    def to_dict(self) -> dict[str, Any]:
        return {"base": self.base_file.name, "base_kind": self.base_kind,
                "vehicle": self.vehicle_file.name, "base_path": str(self.base_file),
                "vehicle_path": str(self.vehicle_file), "overrides": dict(self.overrides),
                "parameters": [p.to_dict() for p in self.parameters], "samples": self.samples,
                "sampler": self.sampler, "seed": self.seed, "retune": self.retune,
                "sensitivity": self.sensitivity, "metrics": list(self.metrics),
                "requirements": {k: dict(v) for k, v in self.requirements.items()},
                "groups": list(self.groups), "digest": self.digest}


def _base_data(t: Table, ctx: ProblemContext, data: dict[str, Any], kind: str
               ) -> dict[str, Any]:
    """The base's tables as a sample starts from them (overrides applied; no robustness, and no
    targets: the study's ``[requirements]`` are what its samples are judged by)."""
    base = {k: v for k, v in data.items() if k not in ("vehicle", "robustness", "targets")}
    base.setdefault("name", Path(t.data["base"]).stem)  # not the label naming it in messages
    if t.has("events") or t.has("strategies"):
        if kind not in EVENT_KINDS:
            raise t.error("strategies" if t.has("strategies") else "events",
                          t.raw("strategies" if t.has("strategies") else "events"),
                          "events and strategies replace an event or compare base's")
    if t.has("events"):
        if kind != "compare":
            raise t.error("events", t.raw("events"), "events replace a compare base's")
        events = list(t.strings("events", choices=("start", "stop")))
        base["events"] = events
        for ev in ("start", "stop"):
            if ev not in events:
                base.pop(ev, None)
    if t.has("strategies"):
        names = list(t.strings("strategies"))
        base["strategies"] = names
        tables = base.get("strategy")
        if isinstance(tables, dict):
            base["strategy"] = {k: v for k, v in tables.items() if k in names}
    if isinstance(base.get("paper"), dict):  # the paper's numbers of the strategies kept
        names = set(base.get("strategies", ()))
        base["paper"] = {k: ({s: x for s, x in v.items() if s in names}
                             if isinstance(v, dict) else v)
                         for k, v in base["paper"].items() if k in ("source",) or k in base}
    return base


def _requirements(t: Table | None, metrics: tuple[str, ...]) -> dict[str, dict[str, float]]:
    if t is None:
        return {}
    out: dict[str, dict[str, float]] = {}
    for name in list(t.data):
        if name not in metrics:
            raise t.error(name, t.data[name], "a requirement on one of the study's metrics is "
                                              "expected: " + ", ".join(metrics))
        sub = t.table(name)
        assert sub is not None
        bound = {k: sub.number(k) for k in ("max", "min") if sub.has(k)}
        sub._seen.update(("max", "min"))
        if not bound:
            raise sub.error("max", "<missing>", "a bound: max = <value> and/or min = <value>")
        sub.done()
        out[name] = bound
    t.done()
    return out


def _digest(spec_dict: dict[str, Any], base: Mapping[str, Any], vehicle: Mapping[str, Any]
            ) -> str:
    text = json.dumps({"spec": spec_dict, "base": base, "vehicle": vehicle}, sort_keys=True,
                      default=str)
    return hashlib.sha256(text.encode()).hexdigest()


def parse(t: Table, ctx: ProblemContext) -> StudySpec:
    """Validate a study's tables, its base problem (in full) and its parameters' keys."""
    from ..problem import problem_from_dict

    rel = t.path("base")
    base_file = ctx.resolve(t, "base", rel)
    data = read_toml(base_file)
    kind = data.get("kind")
    if kind not in KINDS or kind == "study":
        raise t.error("base", rel, "a problem file of another kind is expected ("
                                   + ", ".join(k for k in KINDS if k != "study") + ")")
    vref = t.data.get("vehicle")
    if not isinstance(vref, str):
        raise t.error("vehicle", "<not a file>", "a study names its vehicle file (vehicle = "
                                                 "\"<vehicle>.toml\"): its keys are varied")
    vehicle_file = ctx.resolve(t, "vehicle", vref)
    vehicle_data = read_toml(vehicle_file)
    base = _base_data(t, ctx, data, kind)
    nominal = problem_from_dict(base, vehicle=ctx.vehicle, base_dir=base_file.parent,
                                name=f"{ctx.file} (base {rel})")
    retune = t.boolean("retune", False)
    if retune and kind not in EVENT_KINDS:
        raise t.error("retune", retune, "retune applies to event and compare bases (the other "
                                        "kinds solve their problem for each sample anyway)")
    params = tuple(parse_parameter(p) for p in t.tables("parameter"))
    if not params:
        raise t.missing("parameter", "at least one [[parameter]] table is expected")
    keys = [p.key for p in params]
    for i, p in enumerate(params):
        check_key(p, base, vehicle_data, kind, ctx.file, f"parameter[{i}].key")
        if p.key in keys[:i]:
            raise ProblemError(ctx.file, f"parameter[{i}].key", p.key, "each key once")
    sampled = [p for p in params if p.distribution.sampled]
    sensitivity = t.string("sensitivity", "rank", choices=SENSITIVITY)
    if sampled:
        samples = t.integer("samples", lo=2 if sensitivity == "sobol" else 1, hi=MAX_SAMPLES)
    else:
        samples = t.integer("samples", 1, lo=1, hi=1)
    sampler = t.string("sampler", "sobol", choices=SAMPLERS)
    seed = t.integer("seed", 0, lo=0, hi=2**32 - 1)
    if sensitivity == "sobol":
        if len(sampled) != len(params) or len(sampled) < 1:
            raise t.error("sensitivity", "sobol", "Sobol' indices need every parameter sampled "
                                                  "(no grid): use sensitivity = \"rank\"")
        if sampler != "sobol":
            raise t.error("sampler", sampler, "sensitivity = \"sobol\" uses SALib's own design "
                                              "(leave sampler out or \"sobol\")")
        if samples & (samples - 1):
            raise t.error("samples", samples, "a power of two for SALib's design")
    total = samples * (len(sampled) + 2 if sensitivity == "sobol" else 1)
    for p in params:
        if not p.distribution.sampled:
            total *= len(p.distribution.values)
    if total > MAX_SAMPLES:
        raise t.error("samples", samples, f"at most {MAX_SAMPLES} samples in all (the grid and "
                                          f"the design give {total})")
    metrics = t.strings("metrics", DEFAULT_METRICS[kind])
    if not metrics or len(set(metrics)) != len(metrics):
        raise t.error("metrics", list(metrics), "at least one metric, each once")
    if kind in EVENT_KINDS:
        from ..metrics import EventMetrics

        names = [f.name for f in dataclasses.fields(EventMetrics)]
        bad = [m for m in metrics if m not in names]
        if bad:
            raise t.error("metrics", bad[0], "an event metric is expected: " + ", ".join(names))
    requirements = _requirements(t.table("requirements", None), tuple(metrics))
    spec = StudySpec(base_file=base_file, base_kind=kind, base_data=base,
                     vehicle_file=vehicle_file, vehicle_data=vehicle_data, parameters=params,
                     samples=samples, sampler=sampler, seed=seed, retune=retune,
                     sensitivity=sensitivity, metrics=tuple(metrics),
                     requirements=requirements, nominal=nominal,
                     overrides={k: list(t.data[k]) for k in ("events", "strategies")
                                if k in t.data})
    return dataclasses.replace(spec, digest=_digest(spec.to_dict(), base, vehicle_data))


@dataclass(frozen=True)
class StudyResult(Record):
    """A study's result; ``to_json()`` is ``result.json``, ``records`` go to the tables."""

    kind: str
    status: str
    problem: ProblemRecord
    study: Mapping[str, Any]
    stats: Mapping[str, Any]
    records: tuple[Mapping[str, Any], ...] = attachment(default=())
    source: Any = attachment()


@dataclass(frozen=True)
class Execution:
    """Where a study runs and where its records are kept (the CLI's options).

    ``workers``: ``0`` in-process, ``N`` a local cluster, ``None`` one worker per core;
    ``scheduler``: an existing cluster's address; ``store``: the folder of
    :class:`hevopt.study.store.SampleStore` (``None``: records kept in memory only);
    ``resume``: continue from the store.
    """

    workers: int | None = 0
    scheduler: str | None = None
    resume: bool = False
    store: Path | None = None


def _task(problem: Problem) -> Any:
    from ..study.run import StudyTask, build_event_context

    spec: StudySpec = problem.spec
    nominal = build_event_context(spec.nominal) if spec.base_kind in EVENT_KINDS else None
    return StudyTask(label=problem.file.name, kind=spec.base_kind, base_file=spec.base_file,
                     base_data=spec.base_data, vehicle_data=spec.vehicle_data,
                     metrics=spec.metrics, retune=spec.retune, nominal=nominal)


def run_records(problem: Problem, execution: Execution | None = None, *,
                progress: bool = False) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """Every sample's record, in sample order, and where they ran (see :func:`solve`)."""
    from ..study.execute import open_executor
    from ..study.progress import Progress
    from ..study.run import run_sample
    from ..study.sampling import design
    from ..study.store import SampleStore

    spec: StudySpec = problem.spec
    execution = execution or Execution()
    rows = design(spec.parameters, spec.samples, spec.sampler, spec.seed, spec.sensitivity)
    store = SampleStore(execution.store, spec.digest, execution.resume) \
        if execution.store is not None else None
    records: dict[int, dict[str, Any]] = dict(store.records) if store is not None else {}
    records = {i: r for i, r in records.items() if i < len(rows)}
    todo = [(i, (i, row)) for i, row in enumerate(rows) if i not in records]
    prog = Progress(len(rows), done=len(records),
                    failed=sum(r["status"] != "ok" for r in records.values()), enabled=progress)
    if records:
        prog.note(f"  resumed: {len(records)} of {len(rows)} samples from {execution.store}")
    where: dict[str, Any] = {}
    t0 = time.perf_counter()
    try:
        task = _task(problem) if todo else None
        with open_executor(execution.workers, execution.scheduler) as ex:
            where = ex.describe()
            if ex.dashboard:
                prog.note(f"  Dask dashboard: {ex.dashboard}")
            if todo:
                prog.note(f"  {len(todo)} samples on {ex.name} ({ex.workers} workers)")
            for i, rec in ex.map_unordered(run_sample, task, todo):
                records[i] = rec
                if store is not None:
                    store.add(rec)
                prog.update(rec["status"] != "ok")
    finally:
        if store is not None:
            store.close()
    where["run_wall_s"] = time.perf_counter() - t0
    where["computed"] = len(todo)
    return [records[i] for i in range(len(rows))], where


def solve(problem: Problem, *, progress: bool = False,
          execution: Execution | None = None) -> StudyResult:
    """Run every sample (on ``execution``'s executor; in-process by default) and summarise.

    Raises
    ------
    ProblemError
        When a metric path is in no sample's result (the other kinds' ``metrics``), or
        ``--resume`` finds another study's records.
    """
    from ..study.sampling import salib_problem
    from ..study.stats import summarise

    spec: StudySpec = problem.spec
    t0 = time.perf_counter()
    records, where = run_records(problem, execution, progress=progress)
    ok = [r for r in records if r["status"] == "ok"]
    if not ok and spec.base_kind not in EVENT_KINDS:
        missing = [m for m in spec.metrics if any(f"has no '{m}'" in (r["reason"] or "")
                                                  for r in records)]
        if missing:
            raise ProblemError(problem.file, "metrics", missing[0],
                               f"a dotted path of the {spec.base_kind} result.json is expected")
    keys = [p.key for p in spec.parameters]
    salib = salib_problem(spec.parameters) if spec.sensitivity == "sobol" else None
    summary_ = summarise(records, list(spec.groups), spec.metrics, spec.requirements, keys,
                         spec.sensitivity, salib, spec.seed)
    failed = [r for r in records if r["status"] != "ok"]
    wall = time.perf_counter() - t0
    computed = where.pop("computed", len(records))
    run_wall = where.pop("run_wall_s", wall)
    study = {
        "samples": len(records), "failed": len(failed),
        "failures": [{"sample": r["sample"], "reason": r["reason"]} for r in failed[:200]],
        "parameters": [p.to_dict() for p in spec.parameters], "metrics": list(spec.metrics),
        "groups": list(spec.groups), "requirements": {k: dict(v)
                                                      for k, v in spec.requirements.items()},
        "stats": summary_["stats"], "probability": summary_["requirements"],
        "sensitivity": summary_["sensitivity"],
        "tables": {"parquet": "samples.parquet", "csv": "samples.csv"},
    }
    stats = {"wall_time_s": wall, "samples_run": computed, "resumed": len(records) - computed,
             "samples_per_s": computed / run_wall if run_wall > 0 and computed else None,
             "sample_wall_time_s": sum(r.get("wall_time_s", 0.0) for r in records),
             "sweep": where}
    status = "simulated" if spec.base_kind in EVENT_KINDS else "solved"
    return StudyResult(kind="study", status=status, problem=problem.record(), study=study,
                       stats=stats, records=tuple(records), source=problem)


def _metric_columns(result: StudyResult) -> tuple[list[str], list[str]]:
    groups = result.study["groups"]
    metrics = result.study["metrics"]
    cols = [f"{g}.{m}" if g else m for g in groups for m in metrics]
    return cols, [g for g in groups if g]


def write_outputs(result: StudyResult, out: Path, *, figures: bool = True) -> list[Path]:
    """``result.json``, ``samples.parquet``, ``samples.csv`` and the figures, as one set."""
    from ..outputs import OutputSet
    from ..study.tables import sample_table, write_csv, write_parquet

    keys = [p["key"] for p in result.study["parameters"]]
    cols, runs = _metric_columns(result)
    table = sample_table(result.records, keys, cols, runs)
    with OutputSet(out) as s:
        s.result(result)
        write_parquet(table, s.path("samples.parquet"))
        write_csv(table, s.path("samples.csv"))
        if figures:
            from ..plots.study import ecdf_figure, tornado_figure

            s.figure("ecdf.png", ecdf_figure(result))
            s.figure("tornado.png", tornado_figure(result))
    return s.written


def _f(x: Any, spec: str = ".3g") -> str:
    return "-" if x is None else format(x, spec)


def summary(result: StudyResult) -> str:
    """Statistics of the first metric per group, requirement probabilities, failures."""
    st, s = result.study, result.stats
    rate = s.get("samples_per_s")
    where = s.get("sweep", {})
    lines = [f"{result.problem.name}: study of {st['samples']} samples of "
             f"{result.problem.spec['base']} ({result.problem.spec['base_kind']}), "
             f"{st['failed']} failed; {s['samples_run']} run on {where.get('executor', '?')} "
             f"({where.get('workers', 0)} workers)"
             + (f", {rate:.2f} samples/s" if rate else "")
             + (f", {s['resumed']} resumed" if s.get("resumed") else "")]
    lines.append(f"  {'group':32s} {'metric':28s} {'mean':>9s} {'std':>9s} {'P5':>9s} "
                 f"{'P50':>9s} {'P95':>9s} {'worst':>9s} {'(sample)':>8s}")
    for g in st["groups"]:
        for m in st["metrics"]:
            node: Any = st["stats"]
            for part in (f"{g}.{m}" if g else m).split("."):
                node = node[part]
            lines.append(f"  {g or '-':32s} {m:28s} {_f(node['mean']):>9s} {_f(node['std']):>9s} "
                         f"{_f(node['p5']):>9s} {_f(node['p50']):>9s} {_f(node['p95']):>9s} "
                         f"{_f(node['worst']):>9s} {_f(node['worst_sample'], 'd'):>8s}")
    if st["requirements"]:
        req = ", ".join(f"{m} {'<=' if 'max' in b else '>='} {b.get('max', b.get('min')):g}"
                        for m, b in st["requirements"].items())
        lines.append(f"  probability of meeting {req} (Wilson 95 % interval):")
        for g in st["groups"]:
            node = st["probability"]
            for part in (g or "all").split("."):
                node = node[part]
            lines.append(f"  {g or 'all':32s} {node['probability']:.3f} "
                         f"[{node['low']:.3f}, {node['high']:.3f}] ({node['met']}/{node['n']})")
    for f in st["failures"][:5]:
        lines.append(f"  FAILED sample {f['sample']}: {f['reason']}")
    if st["failed"] > 5:
        lines.append(f"  ... {st['failed'] - 5} more failed samples (samples.csv, reason)")
    return "\n".join(lines)
