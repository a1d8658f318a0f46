"""``kind = "event"`` (one event) and ``kind = "compare"`` (several events and strategies).

Both simulate engine start and/or stop events on the torsional plant under control strategies
(:mod:`hevopt.strategies`) and compare the metrics of :mod:`hevopt.metrics`; ``compare`` adds
the robustness study (the same controllers on perturbed plants) and the paper's figures.

Tables::

    kind = "compare"                      # or "event" with  event = "start"
    events = ["start", "stop"]            # compare only
    strategies = ["uncontrolled", "compensation", "compensation_feedback"]

    [cruise]                              # the car in electric mode
    speed_kmh = 30.0
    rolling_resistance = 0.010            # -
    drag_area_m2 = 0.60                   # C_d A
    air_density_kg_m3 = 1.2

    [controller]
    control_period_s = 0.001              # 1 kHz, zero-order hold
    delay_periods = 1                     # one period from measurement to motor command
    speed_loop_hz = 0.5                   # engine-speed tracking loop (0 = off)
    speed_loop_damping = 1.0
    lead_compensation = false             # optional

    [simulation]                          # optional
    substeps = 2                          # RK4 steps per control period

    [start]                               # one table per simulated event
    ramp_time_s = 1.0
    profile = "cubic"                     # linear | cubic | quintic
    pre_time_s = 0.1
    duration_s = 1.5
    fire_delay_s = 0.05
    fire_ramp_s = 0.1
    rest_crank_deg = 90.0

    [strategy.compensation_feedback]      # a strategy's options
    gain_f = 150.0                        # or  gains = "gains.json"

    [robustness]                          # optional (compare)
    ripple_scale = [0.8, 1.2]
    crank_error_deg = [5.0]
    k_b_scale = [0.8, 1.2]                # k_Ds and k_Ti together
    mass_scale = [0.85, 1.15]

    [paper]                               # optional: the paper's peak |a_x| to print beside ours
    source = "..."
    start = { uncontrolled = 1.2, compensation = 0.7, compensation_feedback = 0.4 }

Outputs: ``result.json`` (``events.<event>.<strategy>.<metric>``, ``robustness``, ``paper``,
``goals``), ``timeseries.npz`` (see :func:`write_timeseries`) and figures.

Goals. Every run (each event, strategy and plant) is checked against its event's goal
(:func:`hevopt.metrics.event_goal`: start, idle reached and held; stop, the engine at rest). A
run that misses it is ``failed``, with the reason, in ``goals.<event>.<strategy>.<plant>`` and
``runs.<event>.<strategy>`` of ``result.json`` and in the summary; its metrics are still
reported; ``failed_runs`` counts them. When, for some event, no strategy reaches the goal on
the nominal plant, the problem has no solution (exit 3 with every strategy's reason); other
failures (some strategies, or perturbed plants) are results: ``status`` stays
``"simulated"``.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..config import Table
from ..errors import NoSolutionError
from ..keyref.kinds import DEFAULT_STRATEGIES
from ..metrics import METRIC_UNITS, EventMetrics, Target, wd_filter
from ..perturb import parse_sensor_perturbations
from ..plant import DRIVELINE, PlantConfig
from ..problem import Problem, ProblemContext
from ..records import ProblemRecord, Record, Status, attachment, omit_none
from ..results import atomic_write
from ..sensors import IDEAL, SensorSet
from ..simulate import EVENTS, EventRun, EventSpec, PlantPerturbation
from ..strategies import gain_lines, known_strategies, strategy_kind
from ..vehicle_analysis import parse_plant
from .event_observer import (
    LmiCheck,
    ObserverTarget,
    Realism,
    lmi_check,
    parse_event_sensors,
    realism_runs,
    summary_lines,
)
from .event_records import (
    ComparisonRow,
    GoalRecord,
    PaperRecord,
    RunRecord,
    StrategyRecord,
    TimeseriesRef,
)
from .targets import NO_TARGETS, TargetsSpec, observer_targets, ocp_feedback_targets, parse_targets
from .tuned_gain import load_tunings, resolve_tunings

__all__ = [
    "EventProblemSpec",
    "EventResult",
    "TIMESERIES_SIGNALS",
    "parse",
    "solve",
    "summary",
    "write_outputs",
    "write_timeseries",
]

KMH = 1 / 3.6

EVENT_MOVING_DOFS = ("powertrain_x", "body_x", "crank", "carrier", "ring", "wheel_spin")
"""Vehicle coordinates an event moves (the car rolls, the engine turns): never held."""


@dataclass(frozen=True)
class EventProblemSpec:
    """A parsed event or compare problem.

    Attributes
    ----------
    events
        Event specs by name, in the file's order.
    strategies
        Strategy names, in the file's order; ``strategy_options`` holds each one's parsed
        options (``None`` when it has none).
    perturbations
        Plants of the robustness study (empty for none).
    paper
        The paper's peak |a_x| (m/s^2) by event and strategy, and its source.
    sensors
        What the controller measures (:mod:`hevopt.kinds.event_observer`; ideal by default).
    targets
        The limits the file sets (:mod:`hevopt.kinds.targets`; none by default).
    """

    events: Mapping[str, EventSpec]
    strategies: tuple[str, ...]
    strategy_options: Mapping[str, Any]
    perturbations: tuple[PlantPerturbation, ...]
    paper: Mapping[str, Any]
    plant: PlantConfig = DRIVELINE
    sensors: SensorSet = IDEAL
    targets: TargetsSpec = NO_TARGETS

    def to_dict(self) -> dict[str, Any]:
        out = {"events": dict(self.events), "strategies": list(self.strategies),
               "robustness": [p.to_dict() for p in self.perturbations],
               "paper": dict(self.paper)}
        if self.plant.is_vehicle:
            out["plant"] = {"kind": self.plant.kind, "fixed": list(self.plant.fixed)}
        if not self.sensors.ideal:
            out["sensors"] = self.sensors.to_dict()
        if targets := self.targets.to_dict():
            out["targets"] = targets
        return out


def _event_spec(t: Table, name: str, cruise: dict[str, float], ctrl: dict[str, Any],
                substeps: int) -> EventSpec:
    # defaults and bounds: the declared keys (hevopt.keyref.events.event_table), which are
    # hevopt.simulate.EventSpec's, each with its source
    spec = EventSpec(
        event=name, ramp_time_s=t.number("ramp_time_s"), profile=t.string("profile"),
        pre_time_s=t.number("pre_time_s"), duration_s=t.number("duration_s"),
        fire_delay_s=t.number("fire_delay_s") if name == "start" else 0.0,
        fire_ramp_s=t.number("fire_ramp_s"),
        rest_crank_rad=math.radians(t.number("rest_crank_deg")),
        substeps=substeps, **cruise, **ctrl)
    if spec.duration_s < spec.ramp_time_s:
        raise t.error("duration_s", spec.duration_s,
                      f"at least the ramp time ({spec.ramp_time_s:g} s) is expected")
    if spec.samples > 200_000:
        raise t.error("duration_s", spec.duration_s, "at most 200,000 control periods in all")
    t.done()
    return spec


def _perturbations(t: Table | None, *, vehicle: bool = False, body_share: float = 0.0
                   ) -> tuple[PlantPerturbation, ...]:
    """The ``[robustness]`` plants; ``body_share`` is the vehicle plant's body mass over the
    vehicle's (a lighter car loses its payload from the body, which must keep some mass)."""
    if t is None:
        return ()
    out: list[PlantPerturbation] = []

    def pct(x: float) -> str:
        return f"{(x - 1) * 100:+.0f}%"

    for x in t.numbers("ripple_scale", (), positive=True):
        out.append(PlantPerturbation(f"ripple{pct(x)}", ripple_scale=x))
    for d in t.numbers("crank_error_deg", ()):
        out.append(PlantPerturbation(f"crank{d:+g}deg", crank_error_rad=math.radians(d)))
    for x in t.numbers("k_b_scale", (), positive=True):
        out.append(PlantPerturbation(f"k_b{pct(x)}", k_b_scale=x))
    masses = t.numbers("mass_scale", (), positive=True)
    if vehicle and any(x <= 1.0 - body_share for x in masses):
        raise t.error("mass_scale", list(masses), f"factors above {1.0 - body_share:.3f} on the "
                      "vehicle plant (the removed mass comes off the body)")
    for x in masses:
        out.append(PlantPerturbation(f"mass{pct(x)}", mass_scale=x))
    for x in t.numbers("damper_damping_scale", (), positive=True):
        out.append(PlantPerturbation(f"c_Dp{pct(x)}", damper_damping_scale=x))
    for key, label, field in (("mount_stiffness_scale", "mounts", "mount_stiffness_scale"),
                              ("mount_loss_scale", "mount_loss", "mount_loss_scale")):
        values = t.numbers(key, (), positive=True)
        if values and not vehicle:
            raise t.error(key, list(values), 'mount perturbations need plant = "vehicle"')
        for x in values:
            out.append(PlantPerturbation(f"{label}{pct(x)}", **{field: x}))
    out += parse_sensor_perturbations(t, PlantPerturbation)  # the engine's mismatch, faults
    t.done()
    return tuple(out)


def _paper(t: Table | None) -> dict[str, Any]:
    if t is None:
        return {}
    out: dict[str, Any] = {"source": t.string("source", ""), "metric": "peak_abs_accel"}
    for ev in EVENTS:
        sub = t.table(ev, None)
        if sub is None:
            continue
        vals = {k: sub.number(k, positive=True) for k in list(sub.data)}
        unknown = [k for k in vals if k not in known_strategies()]
        if unknown:
            raise sub.error(unknown[0], vals[unknown[0]],
                            "a strategy name is expected: " + ", ".join(known_strategies()))
        sub.done()
        out[ev] = vals
    t.done()
    return out


def parse_settings(t: Table) -> tuple[dict[str, Any], dict[str, Any], int]:
    """The ``[cruise]``, ``[controller]`` and ``[simulation]`` tables of an event problem; each
    key (and each table) may be left out for its declared default (:mod:`hevopt.keyref.events`,
    :class:`hevopt.simulate.EventSpec`'s)."""
    cr = t.sub("cruise")
    cruise = dict(speed_m_s=cr.number("speed_kmh") * KMH,
                  rolling_resistance=cr.number("rolling_resistance"),
                  drag_area_m2=cr.number("drag_area_m2"),
                  air_density_kg_m3=cr.number("air_density_kg_m3"))
    cr.done()
    c = t.sub("controller")
    ctrl = dict(control_period_s=c.number("control_period_s"),
                delay_periods=c.integer("delay_periods"),
                speed_loop_hz=c.number("speed_loop_hz"),
                speed_loop_damping=c.number("speed_loop_damping"),
                lead_compensation=c.boolean("lead_compensation"))
    c.done()
    sim = t.sub("simulation")
    substeps = sim.integer("substeps")
    sim.done()
    return cruise, ctrl, substeps


def parse(t: Table, ctx: ProblemContext) -> EventProblemSpec:
    """Validate an ``event`` or ``compare`` problem's tables."""
    if ctx.kind == "event":
        events = (t.string("event", choices=EVENTS),)
    else:
        events = t.strings("events", choices=EVENTS)
        if not events:
            raise t.error("events", [], "at least one of 'start', 'stop' is expected")
        if len(set(events)) != len(events):
            raise t.error("events", list(events), "each event once")
    names = t.strings("strategies", DEFAULT_STRATEGIES)
    if not names:
        raise t.error("strategies", [], "at least one strategy is expected")
    if len(set(names)) != len(names):
        raise t.error("strategies", list(names), "each strategy once")
    kinds = {n: strategy_kind(n, ctx.file, "strategies") for n in names}
    st = t.table("strategy", None)
    options: dict[str, Any] = {}
    for n in names:
        sub = st.table(n, None) if st is not None else None
        options[n] = kinds[n].parse(sub, ctx)
    if st is not None:
        st.done()
    load_tunings(options)  # in full, with their vehicles: errors now, not after a long run
    cruise, ctrl, substeps = parse_settings(t)
    specs: dict[str, EventSpec] = {}
    for ev in events:
        specs[ev] = _event_spec(t.sub(ev), ev, cruise, ctrl, substeps)
    for other in EVENTS:
        if other not in events and t.has(other):
            raise t.error(other, t.raw(other), f"the problem does not simulate '{other}'")
    rob = t.table("robustness", None)
    if ctx.kind == "event" and rob is not None:
        raise t.error("robustness", t.raw("robustness"), "robustness needs kind = \"compare\"")
    plant, vp = parse_plant(t, ctx.vehicle)
    fixed = vp.fixed if vp is not None else ()
    moving = [d for d in fixed if d in EVENT_MOVING_DOFS]
    if moving:
        raise t.error("vehicle_plant.fixed", list(fixed),
                      f"an event moves {', '.join(EVENT_MOVING_DOFS)}: they cannot be held")
    v = ctx.vehicle
    share = (v.plant.body.mass_kg / v.inertia.mass_kg) if v.plant is not None else 0.0
    perturbations = _perturbations(rob, vehicle=plant == "vehicle", body_share=share)
    paper = _paper(t.table("paper", None))
    sensors = parse_event_sensors(t, plant == "vehicle")
    return EventProblemSpec(events=specs, strategies=tuple(names), strategy_options=options,
                            perturbations=perturbations, paper=paper,
                            plant=PlantConfig(plant, tuple(fixed)), sensors=sensors,
                            targets=parse_targets(t, tuple(names)))


@dataclass(frozen=True)
class EventResult(Record):
    """Result of an event or compare problem; ``to_json()`` is what ``result.json`` holds.

    Attributes
    ----------
    events
        Nominal metrics by event and strategy.
    comparison
        Peak |a_x| beside the paper's, and each strategy's ratio to uncontrolled, by event and
        strategy (from ``events`` and ``paper``).
    robustness
        Metrics by event, strategy and plant label (``nominal`` included).
    goals
        Whether each run (event, strategy, plant label) reached its event's goal, and why not.
    failed_runs
        How many runs missed their goal.
    targets
        ``ocp_feedback`` against the file's ``[targets.ocp_feedback]`` by event and plant
        (:mod:`hevopt.kinds.targets`; empty when the file sets none).
    strategies
        What each strategy does.
    runs
        Nominal runs by event and strategy: status, failure, statistics, and (attached, not in
        the JSON form) the run with its time series.
    source
        The live problem (not in the JSON form).
    """

    kind: str
    status: Status
    problem: ProblemRecord
    metric_units: Mapping[str, str]
    events: Mapping[str, Mapping[str, EventMetrics]]
    paper: PaperRecord
    comparison: Mapping[str, Mapping[str, ComparisonRow]]
    robustness: Mapping[str, Mapping[str, Mapping[str, EventMetrics]]]
    goals: Mapping[str, Mapping[str, Mapping[str, GoalRecord]]]
    failed_runs: int
    targets: Mapping[str, Mapping[str, Target]]
    strategies: Mapping[str, StrategyRecord]
    runs: Mapping[str, Mapping[str, RunRecord]]
    timeseries: TimeseriesRef
    stats: Mapping[str, Any]
    targets_observer: Mapping[str, Mapping[str, ObserverTarget]] | None = omit_none()
    realism: Mapping[str, Mapping[str, Realism]] | None = omit_none()
    lmi_check: Mapping[str, LmiCheck] | None = omit_none()
    source: Problem | None = attachment()

    @classmethod
    def build(cls, problem: Problem, runs: Mapping[str, Mapping[str, EventRun]],
              robustness: Mapping[str, Mapping[str, Mapping[str, EventMetrics]]],
              failures: Mapping[str, Mapping[str, Mapping[str, str]]],
              stats: Mapping[str, Any], **observer: Any) -> EventResult:
        """The result of nominal ``runs``, the ``robustness`` metrics and the runs that missed
        their goal (``failures``: reason by event, strategy and plant label); ``observer``:
        ``realism`` and ``lmi_check`` (:mod:`hevopt.kinds.event_observer`), when run."""
        paper = PaperRecord.of(problem.spec.paper)
        tspec = problem.spec.targets
        t_obs = {ev: observer_targets(tspec.observer, by, failures.get(ev, {}))
                 for ev, by in robustness.items()}

        def failure(ev: str, name: str, label: str) -> str | None:
            return failures.get(ev, {}).get(name, {}).get(label)

        goals = {ev: {name: {label: GoalRecord(
            status=Status.FAILED if failure(ev, name, label) else Status.SIMULATED,
            reason=failure(ev, name, label)) for label in by_label}
            for name, by_label in by.items()} for ev, by in robustness.items()}
        targets = {ev: ocp_feedback_targets(tspec.ocp_feedback, by, failures.get(ev, {}))
                   for ev, by in robustness.items()}
        strategies = {name: StrategyRecord.of(run.strategy)
                      for by in runs.values() for name, run in by.items()}
        return cls(
            kind=problem.kind, status=Status.SIMULATED, problem=problem.record(),
            metric_units=dict(METRIC_UNITS),
            events={ev: {name: run.metrics for name, run in by.items()}
                    for ev, by in runs.items()},
            paper=paper, comparison=_comparison(runs, paper), robustness=robustness,
            goals=goals, failed_runs=sum(len(lb) for by in failures.values() for lb in by.values()),
            targets={ev: t for ev, t in targets.items() if t}, strategies=strategies,
            runs={ev: {name: RunRecord.of(run) for name, run in by.items()}
                  for ev, by in runs.items()},
            timeseries=TimeseriesRef(file="timeseries.npz",
                                     key="<event>.<strategy>.<signal>; time in <event>.t_s",
                                     signals=tuple(TIMESERIES_SIGNALS)),
            stats=dict(stats), targets_observer={ev: t for ev, t in t_obs.items() if t} or None,
            realism=observer.get("realism"), lmi_check=observer.get("lmi_check"),
            source=problem)

    @property
    def failures(self) -> dict[str, dict[str, dict[str, str]]]:
        """Why a run missed its goal, by event, strategy and plant label (only the runs that
        failed)."""
        out: dict[str, dict[str, dict[str, str]]] = {}
        for ev, by in self.goals.items():
            for name, by_label in by.items():
                for label, g in by_label.items():
                    if g.status is Status.FAILED:
                        out.setdefault(ev, {}).setdefault(name, {})[label] = g.reason or ""
        return out

    def failure(self, event: str, strategy: str, label: str = "nominal") -> str | None:
        """Why the run missed its goal, or ``None`` when it reached it."""
        g = self.goals.get(event, {}).get(strategy, {}).get(label)
        return None if g is None or g.status is not Status.FAILED else (g.reason or "")

    def metrics(self, event: str, strategy: str) -> EventMetrics:
        return self.events[event][strategy]


def _comparison(runs: Mapping[str, Mapping[str, EventRun]], paper: PaperRecord
                ) -> dict[str, dict[str, ComparisonRow]]:
    """Peak |a_x| beside the paper's, and each strategy's ratio to uncontrolled."""
    out: dict[str, dict[str, ComparisonRow]] = {}
    for ev, by in runs.items():
        theirs_by = paper.of_event(ev)
        base = by["uncontrolled"].metrics.peak_abs_accel if "uncontrolled" in by else None
        pbase = theirs_by.get("uncontrolled")
        rows = {}
        for name, run in by.items():
            ours = run.metrics.peak_abs_accel
            theirs = theirs_by.get(name)
            rows[name] = ComparisonRow(
                peak_abs_accel=ours, paper=theirs,
                ratio_to_uncontrolled=ours / base if base else None,
                paper_ratio_to_uncontrolled=(theirs / pbase
                                             if theirs is not None and pbase else None))
        out[ev] = rows
    return out


def solve(problem: Problem, *, progress: bool = False) -> EventResult:
    """Simulate every event under every strategy, then the robustness study.

    Raises
    ------
    NoSolutionError
        When, for some event, no strategy reaches the event's goal on the nominal plant.
    """
    from ..simulate import NOMINAL, event_setup, run_event

    spec: EventProblemSpec = problem.spec
    t0 = time.perf_counter()
    runs: dict[str, dict[str, EventRun]] = {}
    robustness: dict[str, dict[str, dict[str, EventMetrics]]] = {}
    failures: dict[str, dict[str, dict[str, str]]] = {}
    sims = 0
    sim_wall = 0.0
    sim_time = 0.0
    setups = {ev: event_setup(es, problem.vehicle, spec.plant, spec.sensors)
              for ev, es in spec.events.items()}
    kinds = {name: strategy_kind(name, problem.file) for name in spec.strategies}
    options = resolve_tunings(spec.strategy_options)  # f of each tuning, as a number
    # what the strategies need solved beforehand (the torque OCPs of every event, side by side)
    prepare: dict[Any, list[tuple[Any, Any]]] = {}
    for name, kind in kinds.items():
        if kind.prepare is not None:
            prepare.setdefault(kind.prepare, []).extend(
                (options[name], s) for s in setups.values())
    if prepare and progress:
        print("  preparing the strategies (the torque OCPs of every event)", flush=True)
    prepared = [fn(items) for fn, items in prepare.items()]
    for ev, setup in setups.items():
        runs[ev] = {}
        robustness[ev] = {}
        for name in spec.strategies:
            strategy = kinds[name].build(options[name], setup)
            run = run_event(setup, strategy, NOMINAL)
            runs[ev][name] = run
            by_label = {"nominal": run.metrics}
            sims += 1
            sim_wall += run.stats["wall_time_s"]
            sim_time += run.stats["simulated_time_s"]
            failed = {"nominal": run.failure} if run.failure else {}
            for pert in spec.perturbations:
                r = run_event(setup, strategy, pert)
                by_label[pert.label] = r.metrics
                if r.failure:
                    failed[pert.label] = r.failure
                sims += 1
                sim_wall += r.stats["wall_time_s"]
                sim_time += r.stats["simulated_time_s"]
            robustness[ev][name] = by_label
            if failed:
                failures.setdefault(ev, {})[name] = failed
            if progress:
                m = run.metrics
                print(f"  {ev:5s} {name:22s} peak |a_x| {m.peak_abs_accel:.3f} m/s^2"
                      + ("  FAILED" if run.failed else ""), flush=True)
        if all(r.failed for r in runs[ev].values()):
            why = "; ".join(f"{name}: {r.failure}" for name, r in runs[ev].items())
            raise NoSolutionError(f"no strategy reaches the {ev} event's goal on the nominal "
                                  f"plant ({why})")
    stats = {"wall_time_s": time.perf_counter() - t0, "simulations": sims,
             "simulation_wall_time_s": sim_wall, "simulated_time_s": sim_time,
             "real_time_factor": sim_time / sim_wall if sim_wall > 0 else None}
    for p in prepared:
        if p:
            stats.setdefault("prepare", {}).update(p)
    observer: dict[str, Any] = {}
    if not spec.sensors.ideal:
        if progress:
            print("  the cost of realism: every strategy with ideal measurements", flush=True)
        peaks = {ev: {n: r.metrics.peak_abs_accel for n, r in by.items()}
                 for ev, by in runs.items()}
        observer["realism"] = realism_runs(setups, kinds, options, peaks)
    if "lmi_feedback" in spec.strategies:
        observer["lmi_check"] = lmi_check(
            setups, options["lmi_feedback"],
            {ev: by["lmi_feedback"].metrics.peak_abs_accel for ev, by in runs.items()},
            spec.targets.lmi_estimator_ratio_max)
    return EventResult.build(problem, runs, robustness, failures, stats, **observer)


TIMESERIES_SIGNALS: Mapping[str, str] = {
    "a_x": "m/s^2", "a_w": "m/s^2", "jerk": "m/s^3", "w_e": "rad/s", "w_ref": "rad/s",
    "w_pc": "rad/s", "w_mg1": "rad/s", "w_mg2": "rad/s", "theta_e": "rad",
    "T_shaft": "N m", "T_eng": "N m", "dT_eng": "N m", "T_mg1": "N m", "T_mg2": "N m",
    "T1_ref": "N m", "T2_ref": "N m", "T1_comp": "N m", "T2_comp": "N m", "T1_fb": "N m",
    "T2_fb": "N m", "T1_cmd": "N m", "T2_cmd": "N m", "P_mg1": "W", "P_mg2": "W", "fired": "-",
}
"""Signals saved in ``timeseries.npz`` and their units."""


def write_timeseries(result: EventResult, path: Path) -> Path:
    """Save the nominal runs' time series as a compressed NPZ.

    Keys: ``<event>.t_s`` (s from the event's start, 1 kHz samples) and
    ``<event>.<strategy>.<signal>`` for each signal of :data:`TIMESERIES_SIGNALS`
    (``a_w`` is the ISO 2631-1 W_d-weighted acceleration), plus ``meta``, a JSON string with
    the units and the problem's name.
    """
    arrays: dict[str, np.ndarray] = {}
    for ev, by in result.runs.items():
        first = next(iter(by.values()))
        arrays[f"{ev}.t_s"] = first.t_s
        dt = float(first.t_s[1] - first.t_s[0])
        for name, run in by.items():
            for sig in TIMESERIES_SIGNALS:
                if sig == "a_w":
                    a = run.signals["a_x"]
                    val = wd_filter(a - a[0], 1.0 / dt)
                else:
                    val = run.signals[sig]
                arrays[f"{ev}.{name}.{sig}"] = np.asarray(val, dtype=float)
    meta = {"problem": result.problem.name, "units": dict(TIMESERIES_SIGNALS),
            "key": "<event>.<strategy>.<signal>; time in <event>.t_s (s from the event start)"}
    arrays["meta"] = np.array(json.dumps(meta))

    def writer(tmp: Path) -> None:
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, **arrays)

    return atomic_write(path, writer)


def write_outputs(result: EventResult, out: Path, *, figures: bool = True) -> list[Path]:
    """``result.json``, ``timeseries.npz`` and the figures, as one set
    (:class:`hevopt.outputs.OutputSet`)."""
    from ..outputs import OutputSet

    with OutputSet(out) as s:
        s.result(result)
        write_timeseries(result, s.path("timeseries.npz"))
        if figures:
            from ..plots.events import event_figure, robustness_figure, torque_figure

            for ev in result.runs:
                s.figure(f"event_{ev}.png", event_figure(result, ev))
                s.figure(f"torques_{ev}.png", torque_figure(result, ev))
            if any(len(next(iter(by.values()))) > 1 for by in result.robustness.values()):
                s.figure("robustness.png", robustness_figure(result))
    return s.written


def _fmt(x: float | None, spec: str) -> str:
    return "-" if x is None else format(x, spec)


def summary(result: EventResult) -> str:
    """The metrics table (and the robustness table for a comparison)."""
    from .event_table import metrics_table

    st = result.stats
    lines = [f"{result.problem.name}: {result.problem.kind}, {result.status} "
             f"({st['simulations']} simulations in {st['wall_time_s']:.1f} s, "
             f"{st['real_time_factor']:.0f}x real time"
             + (f"; {result.failed_runs} failed their goal" if result.failed_runs else "")
             + ")"]
    lines += metrics_table(result)
    lines += _path_lines(result)
    lines += gain_lines(result.strategies)
    labels: list[str] = []
    for by in result.robustness.values():
        for by_label in by.values():
            for label in by_label:
                if label not in labels:
                    labels.append(label)
    failures = result.failures
    if len(labels) > 1:
        lines.append("  robustness, peak |a_x| (m/s^2); controllers designed on the nominal "
                     "plant:")
        lines.append(f"  {'event':5s} {'strategy':22s} " + " ".join(f"{lb:>10s}"
                                                                 for lb in labels))
        for ev, by in result.robustness.items():
            for name, by_label in by.items():
                cells = " ".join(
                    (f"{by_label[lb].peak_abs_accel:9.3f}!" if result.failure(ev, name, lb)
                     else f"{by_label[lb].peak_abs_accel:10.3f}") if lb in by_label
                    else f"{'-':>10s}" for lb in labels)
                lines.append(f"  {ev:5s} {name:22s} {cells}")
        if failures:
            lines.append("  ! failed its goal (see below)")
    for ev, by in failures.items():
        for name, by_label in by.items():
            for label, why in by_label.items():
                lines.append(f"  FAILED {ev} {name} ({label}): {why}")
    for ev, tg in result.targets.items():
        met = [lb for lb, v in tg.items() if v.met]
        missed = [lb for lb, v in tg.items() if not v.met]
        lines.append(f"  {ev}: ocp_feedback meets [targets.ocp_feedback] on {len(met)} of "
                     f"{len(tg)} plants" + (f"; it misses on {', '.join(missed)}"
                                            if missed else ""))
    lines += summary_lines(result)
    return "\n".join(lines)



def _path_lines(result: EventResult) -> list[str]:
    """Where each peak comes from: the engine speed at it, where the crank speed fluctuates
    most and, on the vehicle plant, the transfer paths (each path's own peak, and its share of
    the body's peak)."""
    rows = [(ev, name, m) for ev, by in result.events.items() for name, m in by.items()]
    if not rows or rows[0][2].peak_engine_rpm is None:
        return []

    def fluct(m: EventMetrics) -> str:
        if m.speed_fluctuation_rpm is None or m.speed_fluctuation_engine_rpm is None:
            return "-"
        return f"{m.speed_fluctuation_rpm:.1f}@{m.speed_fluctuation_engine_rpm:.0f}"

    if rows[0][2].peak_abs_accel_driveline is None:
        return ["  peak |a_x| at engine speed (rpm), largest crank speed swing (rpm@rpm): "
                + ", ".join(f"{ev} {name} {m.peak_engine_rpm:.0f}, {fluct(m)}"
                            for ev, name, m in rows)]
    out = ["  transfer paths (vehicle plant): peak |a_x| of each path alone (m/s^2), each "
           "path's share of the body's peak, the engine speed there, the seat's peak, the "
           "largest crank speed swing over a firing interval and the speed there (rpm@rpm)",
           f"  {'event':5s} {'strategy':22s} {'driveline':>9s} {'mounts':>7s} {'share':>11s} "
           f"{'rpm':>5s} {'seat':>5s} {'crank swing':>11s}"]
    for ev, name, m in rows:
        share = f"{100 * (m.peak_share_driveline or 0):.0f}/{100 * (m.peak_share_mounts or 0):.0f} %"
        out.append(f"  {ev:5s} {name:22s} {m.peak_abs_accel_driveline:9.3f} "
                   f"{m.peak_abs_accel_mounts:7.3f} {share:>11s} {m.peak_engine_rpm:5.0f} "
                   f"{m.seat_peak_abs_ax:5.2f} {fluct(m):>11s}")
    return out
