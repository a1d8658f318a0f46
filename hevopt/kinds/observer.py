"""``kind = "observer-design"``: the state and ripple estimators alone, their eigenvalues and
the margins of the loops that close through them.

Tables::

    kind = "observer-design"
    vehicle = "reference-vehicle.toml"
    sensors = "default"                 # or "ideal", or a [sensors] table (hevopt.sensors)

    [controller]
    control_period_s = 0.001            # the estimators run at the controller's rate
    delay_periods = 1                   # one period from measurement to command (only 1)

    [estimator]                         # the chain's Kalman filter (hevopt.estimation.chain)
    engine_torque_nm = 2.0              # random walk of the engine-torque error, per sample
    motor_torque_nm = 0.5
    shaft_speed_rad_s = 0.002

    [ripple]                            # the ripple estimator (hevopt.estimation.ripple)
    harmonics = 3                       # firing order and multiples
    coefficient_std_nm = 0.3
    observation_std_nm = 20.0

    [loops]                             # optional: gains closed through the estimator
    feedback = { tuning = "paper-gain-tuning.toml" }   # or gain_f = ..., gains = "..."
    lmi = "lmi-chain.toml"              # an LMI gain on the chain's twists (method = "lmi")

    [verification]                      # optional: the estimators beside a simulated event
    event = "start"                     # or "stop" (EventSpec defaults)
    ripple_scale = 1.2                  # the plant's ripple against the controller's model
    learn_time_s = 0.3                  # score the learnt ripple after this time

The observer-based event strategies (:mod:`hevopt.observer_strategies`) are this kind's
(:data:`hevopt.problem.KIND_STRATEGIES`).

Outputs: ``result.json`` (``estimator``, ``ripple``, ``loops.<name>.through_estimator`` and
``.full_state``, ``verification``), ``estimator.png`` (the error dynamics' eigenvalues) and,
when ``[loops].feedback`` names a gain-tuning problem at the same sample time, ``gains.json``
(schema 2.0, :mod:`hevopt.gains`): that problem's controller with this estimator in front of
it, for ``hevopt export c``.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from ..config import Table
from ..errors import NoSolutionError
from ..observer_strategies import EVENT_STRATEGIES, check_lmi_problem, lmi_gain
from ..problem import Problem, ProblemContext
from ..records import Status
from ..sensors import SensorSet, parse_sensors
from ..strategies import FeedbackOptions, parse_feedback_gain
from .observer_records import (
    EstimateErrors,
    InputMargins,
    ObserverDesignResult,
    ObserverLoop,
    Verification,
)

__all__ = ["EVENT_STRATEGIES", "ObserverDesignResult", "ObserverSpec", "parse", "solve",
           "summary", "write_outputs"]


@dataclass(frozen=True)
class ObserverSpec:
    """A parsed observer-design problem (see the module docstring for the keys)."""

    sensors: SensorSet
    sample_time_s: float
    noise: Any
    harmonics: int
    coefficient_std_nm: float
    observation_std_nm: float
    feedback: FeedbackOptions | None
    lmi: Path | None
    verification: dict[str, Any] | None

    def to_dict(self) -> dict[str, Any]:
        return {"sensors": self.sensors.to_dict(), "sample_time_s": self.sample_time_s,
                "estimator": vars(self.noise).copy(), "ripple": {
                    "harmonics": self.harmonics, "coefficient_std_nm": self.coefficient_std_nm,
                    "observation_std_nm": self.observation_std_nm},
                "loops": {"feedback": None if self.feedback is None else self.feedback.source,
                          "lmi": None if self.lmi is None else self.lmi.name},
                "verification": self.verification}


def parse(t: Table, ctx: ProblemContext) -> ObserverSpec:
    """Validate an observer-design problem's tables."""
    from ..estimation.chain import EstimatorNoise

    sensors = parse_sensors(t.raw("sensors", None), str(ctx.file))
    # defaults and bounds: the declared keys (hevopt.keyref.kinds.OBSERVER_DESIGN)
    c = t.sub("controller")
    Ts = c.number("control_period_s")
    c.integer("delay_periods")
    c.done()
    et = t.sub("estimator")
    noise = EstimatorNoise(**{k: et.number(k) for k in (
        "engine_torque_nm", "motor_torque_nm", "shaft_speed_rad_s")})
    et.done()
    rt = t.sub("ripple")
    harmonics = rt.integer("harmonics")
    cstd, ostd = rt.number("coefficient_std_nm"), rt.number("observation_std_nm")
    rt.done()
    feedback = None
    lmi = None
    lt = t.table("loops", None)
    if lt is not None:
        if lt.has("feedback"):
            feedback = parse_feedback_gain(lt.table("feedback"), ctx, "loops.feedback")
        if lt.has("lmi"):
            rel = lt.string("lmi")
            lmi = ctx.resolve(lt, "lmi", rel)
            check_lmi_problem(lt, rel, lmi)
        lt.done()
    ver = None
    vt = t.table("verification", None)
    if vt is not None:
        ver = {k: (vt.string if k == "event" else vt.number)(k)
               for k in ("event", "ripple_scale", "learn_time_s")}
        vt.done()
    return ObserverSpec(sensors=sensors, sample_time_s=Ts, noise=noise, harmonics=harmonics,
                        coefficient_std_nm=cstd, observation_std_nm=ostd, feedback=feedback,
                        lmi=lmi, verification=ver)


def solve(problem: Problem, *, progress: bool = False) -> ObserverDesignResult:
    """Design the estimators, check their eigenvalues, take the loops' margins and (if asked)
    run them beside a simulated event.

    Raises
    ------
    NoSolutionError
        When the estimator's error dynamics are not stable, or a named gain cannot be found.
    """
    from ..estimation.chain import chain_estimator
    from ..estimation.loops import (
        observer_loop_margins,
        relative_speed_gain,
        relative_state_gain,
        state_loop_margins,
    )
    from ..estimation.ripple import ripple_estimator
    from ..lmi import chain_relative
    from ..models.gearset import ring_torque_split
    from .tuned_gain import resolve_tunings

    t0 = time.perf_counter()
    spec: ObserverSpec = problem.spec
    v = problem.vehicle
    Ts = spec.sample_time_s
    try:
        est = chain_estimator(v, spec.sensors, Ts, spec.noise)
    except ValueError as exc:
        raise NoSolutionError(str(exc)) from None
    rip = ripple_estimator(v.engine.cylinders, Ts, harmonics=spec.harmonics,
                           coefficient_std_nm=spec.coefficient_std_nm,
                           observation_std_nm=spec.observation_std_nm)
    t_design = time.perf_counter() - t0
    loops: dict[str, ObserverLoop] = {}
    plot: dict[str, Any] = {"eigenvalues": est.eigenvalues}
    controller_gains = None
    if spec.feedback is not None:
        if spec.feedback.gain_f is None and spec.feedback.tuning is not None:
            # solved here rather than by resolve_tunings: the same solve gives f and the
            # controller's gains document that gains.json carries
            controller_gains = _tuning_gains(spec.feedback.tuning)
            fb = dataclasses.replace(spec.feedback, gain_f=float(controller_gains.controller.f))
        else:
            fb = resolve_tunings({"feedback": spec.feedback})["feedback"]
        f = fb.resolve()
        rel = chain_relative(v, "motors")
        s1, s2 = (float(x) for x in ring_torque_split()(v.gear_set.i01, v.gear_set.i02))
        K_rel = np.vstack([s1, s2]) * (-f / v.gear_set.eta) @ rel.C_rel
        loops["feedback"] = ObserverLoop(
            description=f"transfer-path feedback f = {f:g} N m s/rad ({fb.source}) on the "
                        "estimated relative speed w_d - w_b",
            through_estimator=InputMargins.of(observer_loop_margins(
                v, est, relative_speed_gain(v, f))),
            full_state=InputMargins.of(state_loop_margins(v, K_rel, Ts)))
        if progress:
            print("  margins of the feedback through the estimator: done", flush=True)
    if spec.lmi is not None:
        K_rel = lmi_gain(spec.lmi)
        loops["lmi"] = ObserverLoop(
            description=f"LMI state feedback of {spec.lmi.name} on the estimated twists and "
                        "twist rates",
            through_estimator=InputMargins.of(observer_loop_margins(
                v, est, relative_state_gain(v, K_rel))),
            full_state=InputMargins.of(state_loop_margins(v, K_rel, Ts)))
    verification = None
    if spec.verification is not None:
        verification, plot["traces"] = _verify(problem, spec, est, rip)
    if controller_gains is not None and math.isclose(
            controller_gains.discrete.sample_time_s, Ts, rel_tol=1e-12):
        from ..gainsdoc import estimator_gains

        # an attachment (not in result.json): write_outputs writes it as gains.json
        plot["gains"] = estimator_gains(controller_gains, problem, est, spec.sensors, rip)
    stats = {"wall_time_s": time.perf_counter() - t0, "design_s": t_design}
    return ObserverDesignResult(
        kind=problem.kind, status=Status.SOLVED, problem=problem.record(),
        sensors=spec.sensors.to_dict(), estimator=est.record(), ripple=rip.record(),
        loops=loops, verification=verification, stats=stats, plot=plot)


@lru_cache(maxsize=4)
def _solved_tuning(source: Any) -> Any:
    from ..problem import kind_module

    problem = source.problem
    gains = kind_module(problem.kind).solve(problem).gains
    if gains is None or gains.controller.f is None:
        raise NoSolutionError(f"the gain-tuning problem {problem.file.name} gave no gain f")
    return gains


def _tuning_gains(path: Path) -> Any:
    """The gains document (1.0) of the gain-tuning problem at ``path``, solved once per
    content (:func:`hevopt.kinds.tuned_gain.load_tuning`'s key)."""
    from .tuned_gain import load_tuning

    return _solved_tuning(load_tuning(path))


def _verify(problem: Problem, spec: ObserverSpec, est: Any, rip: Any
            ) -> tuple[Verification, dict[str, np.ndarray]]:
    from ..estimation.verify import estimator_traces, verification_errors
    from ..simulate import EventSpec, PlantPerturbation, event_setup
    from ..strategies import Strategy

    ver = spec.verification or {}
    setup = event_setup(EventSpec(ver["event"], control_period_s=spec.sample_time_s),
                        problem.vehicle)
    pert = PlantPerturbation(f"ripple{(ver['ripple_scale'] - 1) * 100:+.0f}%",
                             ripple_scale=ver["ripple_scale"])
    strategy = Strategy("compensation", compensation=True)
    tr = estimator_traces(setup, spec.sensors, est, rip, strategy, pert)
    err = verification_errors(tr, problem.vehicle.gear_set.eta, ver["learn_time_s"])
    return Verification(event=ver["event"], strategy=strategy.name,
                        perturbation=pert.to_dict(), learn_time_s=ver["learn_time_s"],
                        errors=EstimateErrors(**err)), tr


def write_outputs(result: ObserverDesignResult, out: Path, *, figures: bool = True
                  ) -> list[Path]:
    """``result.json``, ``estimator.png`` and (when designed) ``gains.json``, as one set
    (:class:`hevopt.outputs.OutputSet`)."""
    from ..gains import write_gains
    from ..outputs import OutputSet

    gains = (result.plot or {}).get("gains")
    with OutputSet(out) as s:
        s.result(result)
        if gains is not None:
            write_gains(s.path("gains.json"), gains)
        if figures:
            s.figure("estimator.png", _figure(result))
    return s.written


def _figure(result: ObserverDesignResult) -> Any:
    from matplotlib.figure import Figure

    from ..estimation.chain import ESTIMATOR_STATES

    fig = Figure(figsize=(10, 4.2))
    ax = fig.add_subplot(1, 2, 1)
    th = np.linspace(0, 2 * math.pi, 400)
    ax.plot(np.cos(th), np.sin(th), color="0.6", lw=0.8)
    ev = np.array([complex(re, im) for re, im in result.estimator.eigenvalues])
    ax.plot(ev.real, ev.imag, "x", color="C0")
    ax.set_aspect("equal")
    ax.set_xlabel("Re z")
    ax.set_ylabel("Im z")
    ax.set_title("Chain estimator: error dynamics (z plane)")
    ax2 = fig.add_subplot(1, 2, 2)
    tr = (result.plot or {}).get("traces")
    if tr is not None:
        t = tr["t_s"]
        true_d = tr["sig_T_eng"] - tr["T_model"]
        ax2.plot(t, true_d, lw=0.8, label="plant - model (N m)")
        d_row = ESTIMATOR_STATES.index("d_eng")  # the accelerometer's states follow it
        ax2.plot(t, tr["xh"][d_row], lw=0.8, label="estimated d (N m)")
        ax2.plot(t, tr["d_ripple"], lw=0.8, label="learnt ripple (N m)")
        ax2.set_xlabel("time from the event's start (s)")
        ax2.legend(fontsize=7)
        ax2.set_title("Engine torque the model misses")
    else:
        ax2.axis("off")
    fig.tight_layout()
    return fig


def _fmt(x: float | None, spec: str) -> str:
    return "-" if x is None else format(x, spec)


def summary(result: ObserverDesignResult) -> str:
    e = result.estimator
    r = result.ripple
    lines = [f"{result.problem.name}: observer-design, {result.status} "
             f"({result.stats['wall_time_s']:.1f} s)",
             f"  sensors: {result.sensors['kind']}",
             f"  chain estimator: {len(e.states)} states, {len(e.measurements)} measurements "
             f"({', '.join(e.measurements)}); error dynamics spectral radius "
             f"{e.spectral_radius:.5f} (slowest time constant {1e3 * e.slowest_time_constant_s:.1f}"
             " ms)",
             f"  ripple estimator: orders {', '.join(f'{h:g}' for h in r.orders)} and the steady "
             f"term; learning time constant {r.time_constant_s:.2f} s"]
    for name, lp in result.loops.items():
        for label, m in (("through the estimator", lp.through_estimator),
                         ("on exact states", lp.full_state)):
            lines.append(f"  loop {name} {label}: gain margin {_fmt(m.gain_margin_db, '.1f')} "
                         f"dB, phase margin {_fmt(m.phase_margin_deg, '.1f')} deg, delay margin "
                         f"{_fmt(None if m.delay_margin_s is None else 1e3 * m.delay_margin_s, '.2f')}"
                         f" ms, sensitivity peak {m.sensitivity_peak:.2f}"
                         + ("" if m.closed_loop_stable else "  UNSTABLE"))
    gains = (result.plot or {}).get("gains")
    if gains is not None:
        lines.append(f"  gains.json: the controller of {gains.problem.file} on this estimator "
                     f"(schema {gains.schema_version}; hevopt export c runs both)")
    ver = result.verification
    if ver is not None:
        er = ver.errors
        lines.append(f"  verification ({ver.event}, plant {ver.perturbation['label']}): rms "
                     f"error of w_rel {er.estimated['w_rel']:.4f} rad/s (signal "
                     f"{er.signal_rms['w_rel']:.4f}), of phi_Dp {er.estimated['phi_Dp']:.2e} rad, "
                     f"of d {er.estimated['d_eng']:.2f} N m (signal {er.signal_rms['d_eng']:.2f})")
        lines.append(f"  ripple after {ver.learn_time_s:g} s: model error "
                     f"{er.ripple_error_rms_nm['model']:.2f} N m rms, with the learnt correction "
                     f"{er.ripple_error_rms_nm['learnt']:.2f} N m rms")
    return "\n".join(lines)
